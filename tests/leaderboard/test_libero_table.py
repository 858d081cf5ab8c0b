"""The leaderboard's ``libero-style`` table: one row per method over the four LIBERO-style suites (issue 15)."""

import json

import numpy as np
import pytest
from scipy.stats import binomtest

from dsd_bench import leaderboard as lb
from dsd_bench.cli import main
from dsd_bench.harness.config import Execution, RunConfig
from dsd_bench.harness.runner import run
from dsd_bench.leaderboard import SubmissionError
from dsd_bench.leaderboard.libero_table import LIBERO_STYLE_SUITES, method_of, method_rows, render_libero_style


def _sub(suite, method, k, n, codec="BIN", decode="argmax"):
    return {"suite": suite, "name": f"{method} on {suite}", "method": method, "codec": codec, "decode": decode,
            "overall": {"n": n, "successes": k}}


def test_cells_pool_a_methods_submissions_and_average_the_four_suites_like_brute_force():
    rng = np.random.default_rng(0)
    subs = []
    for method in ("A", "B", "C", "D"):
        for suite in LIBERO_STYLE_SUITES:
            for _ in range(int(rng.integers(1, 4))):  # one to three seeds' submissions per suite
                n = int(rng.integers(5, 60))
                subs.append(_sub(suite, method, int(rng.integers(0, n + 1)), n))
    subs.append(_sub("lighttrack", "A", 3, 3))  # other suites stay out of the table
    rows = method_rows(subs)
    assert sorted(r["method"] for r in rows) == ["A", "B", "C", "D"]
    for row in rows:
        rates = []
        for suite in LIBERO_STYLE_SUITES:
            mine = [s["overall"] for s in subs if s["method"] == row["method"] and s["suite"] == suite]
            k, n = sum(o["successes"] for o in mine), sum(o["n"] for o in mine)
            ci = binomtest(k, n).proportion_ci(method="wilson")
            assert row["cells"][suite] == pytest.approx((100 * k / n, 100 * ci.low, 100 * ci.high, n))
            rates.append(100 * k / n)
        assert row["average"] == pytest.approx(sum(rates) / 4)
        assert row["trials"] == sum(s["overall"]["n"] for s in subs
                                    if s["method"] == row["method"] and s["suite"] in LIBERO_STYLE_SUITES)
    assert [r["average"] for r in rows] == sorted((r["average"] for r in rows), reverse=True)


def test_a_method_without_all_four_suites_has_no_average_and_ranks_after_the_complete_ones():
    subs = [_sub(s, "complete", 1, 10) for s in LIBERO_STYLE_SUITES] + [_sub("libero-goal", "partial", 10, 10)]
    rows = method_rows(subs)
    assert [(r["method"], r["average"]) for r in rows] == [("complete", 10.0), ("partial", None)]
    assert rows[1]["cells"]["libero-spatial"] is None and rows[1]["trials"] == 10
    line = render_libero_style(subs)[5]
    assert line == "| 2 | partial | BIN | argmax | - | - | 100.0 [72.2, 100.0] | - | - | 10 |"


def test_the_average_is_rounded_as_the_studys_tables_round_it():
    from dsd_bench.studies.libero_tables import libero_table

    counts = (295, 432, 277, 77)   # 59.0, 86.4, 55.4 and 15.4 %: a mean of 54.05
    subs = [_sub(s, "m", k, 500) for s, k in zip(LIBERO_STYLE_SUITES, counts)]
    study = libero_table({s.removeprefix("libero-"): {"m": {0: [{"task_id": 0, "episode": e, "success": e < k}
                                                                for e in range(500)]}}
                          for s, k in zip(LIBERO_STYLE_SUITES, counts)}, n_boot=10)
    assert f"{method_rows(subs)[0]['average']:.1f}" == f"{study['methods']['m']['average']:.1f}" == "54.1"


def test_the_name_stands_for_a_missing_method_and_mixed_labels_are_joined():
    plain = {"suite": "libero-long", "name": "mine", "codec": None, "overall": {"n": 4, "successes": 2}}
    assert method_of(plain) == "mine" and method_of(_sub("libero-long", "m", 1, 2)) == "m"
    rows = method_rows([plain, _sub("libero-long", "mine", 1, 2, codec="DSD-BIN", decode="median")])
    assert [(r["codec"], r["decode"], r["trials"]) for r in rows] == [("-/DSD-BIN", "argmax/median", 6)]
    assert render_libero_style([_sub("lighttrack", "x", 1, 1)]) == []


def _libero_run(tmp_path, suite):
    out = tmp_path / "runs" / suite
    command = f"dsd-bench run --suite {suite} --policy random --episodes 1 --max-steps 2"
    run(RunConfig(suite, "random", episodes=1, env_options={"max_steps": 2}), out,
        execution=Execution(progress=False, command=command))
    return out


def test_submissions_carry_their_method_into_the_generated_page(tmp_path, board):
    for suite in LIBERO_STYLE_SUITES:
        lb.submit(_libero_run(tmp_path, suite), f"random ({suite})", leaderboard_dir=board, method="random")
    sub = json.loads((board / "submissions" / "random-libero-goal.json").read_text())
    assert sub["method"] == "random" and sub["suite"] == "libero-goal"
    text = lb.build(board, plots=False)
    assert lb.check(board) == []
    table = text.split("## `libero-style`")[1].split("\n## ")[0]
    assert "| 1 | random | - | n/a | 0.0 [0.0, 27.8] | 0.0 [0.0, 27.8] | 0.0 [0.0, 27.8] | 0.0 [0.0, 27.8] | 0.0 | 40 |" \
        in table
    assert text.index("## `libero-style`") < text.index("## `libero-goal`")


def test_a_bad_method_is_refused_by_the_schema_and_the_cli_passes_one_through(tmp_path, board, capsys):
    out = _libero_run(tmp_path, "libero-spatial")
    with pytest.raises(SubmissionError, match=r"submission \$\.method: '\?bad' does not match"):
        lb.make_submission(out, "random", leaderboard_dir=board, method="?bad")
    assert main(["leaderboard", "submit", str(out), "--name", "r", "--method", "random policy",
                 "--dir", str(board)]) == 0
    assert json.loads((board / "submissions" / "r.json").read_text())["method"] == "random policy"
    assert main(["leaderboard", "submit", str(out), "--name", "q", "--method", "", "--dir", str(board)]) == 2
    assert "submission $.method" in capsys.readouterr().err
