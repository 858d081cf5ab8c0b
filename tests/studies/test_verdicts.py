"""The verdicts page: the rule (every branch), reading tiny study folders, the committed folders, the CLI."""

import json
import math
from pathlib import Path

import pytest

from dsd_bench.cli import main
from dsd_bench.errors import OutOfRangeError, UsageError
from dsd_bench.studies import verdicts as V
from dsd_bench.studies.verdict_rules import NOT_MEASURED, VERDICTS, paper_position, paper_side, verdict

ROOT = Path(__file__).resolve().parents[2]


# -- the rule --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("low, high, paper, side, word", [
    (2.0, 6.0, 3.8, None, "replicated"),          # + claim, interval above 0 (paper inside)
    (8.0, 12.0, 3.8, None, "replicated"),         # ... the size does not enter the word (paper below)
    (-12.97, -2.85, -0.409, None, "replicated"),  # - claim, interval below 0
    (0.1, 0.2, None, 1, "replicated"),            # a direction-only claim
    (-0.3, -0.1, None, -1, "replicated"),
    (-9.9, -5.8, 3.9, None, "reversed"),          # + claim, interval below 0
    (1.2, 8.0, -1.4, None, "reversed"),           # - claim, interval above 0
    (0.1, 0.2, None, -1, "reversed"),
    (-5.0, 5.0, 10.3, None, "not replicated"),    # contains 0, paper above
    (-14.0, 0.0, 0.7, None, "not replicated"),    # an endpoint at 0 contains 0; paper above
    (-2.0, 3.0, -7.0, None, "not replicated"),    # paper below
    (-15.0, 15.0, 10.3, None, "inconclusive"),    # contains 0 and the paper's value
    (0.0, 7.6, 3.4, None, "inconclusive"),        # an endpoint at 0 contains 0
    (-1.0, 1.0, None, 1, "inconclusive"),         # no number: containing 0 is inconclusive
    (-2.0, 2.0, 2.0, None, "inconclusive"),       # paper on the endpoint: inside
])
def test_verdict_every_branch(low, high, paper, side, word):
    assert verdict(low, high, paper, side) == word
    assert word in VERDICTS


@pytest.mark.parametrize("low, high, paper, where", [
    (2.0, 6.0, 3.8, "inside"), (2.0, 6.0, 6.0, "inside"), (2.0, 6.0, 7.0, "above"), (2.0, 6.0, 1.0, "below"),
    (2.0, 6.0, None, "-")])
def test_paper_position(low, high, paper, where):
    assert paper_position(low, high, paper) == where


@pytest.mark.parametrize("args, match", [
    ((3.0, 1.0, 2.0), r"interval: expected finite low <= high, received \[3\.0, 1\.0\]"),
    ((math.nan, 1.0, 2.0), r"interval: expected finite low <= high"),
    ((0.0, math.inf, 2.0), r"interval: expected finite low <= high"),
    ((0.0, 1.0, 0.0), r"paper: expected a nonzero finite value, or side=\+1/-1"),
    ((0.0, 1.0, None), r"paper: expected a nonzero finite value"),
    ((0.0, 1.0, None, 2), r"side: expected \+1 or -1, received 2"),
    ((0.0, 1.0, 3.0, -1), r"side: -1 contradicts the paper's value 3\.0"),
])
def test_verdict_refuses_bad_input(args, match):
    with pytest.raises(OutOfRangeError, match=match):
        verdict(*args)


def test_paper_side():
    assert paper_side(3.8) == 1 and paper_side(-0.4) == -1 and paper_side(None, -1) == -1 and paper_side(0.0, 1) == 1
    with pytest.raises(OutOfRangeError, match=r"interval: expected"):
        paper_position(1.0, 0.0, None)


# -- tiny study folders ----------------------------------------------------------------------------------------


def _cmp(b, a, d, lo, hi, n, **extra):
    return {"b": b, "a": a, "metric": extra.pop("metric", "success"), "difference": d, "low": lo, "high": hi,
            "n_pairs": n, **extra}


def _write(root, folder, doc, name="study.json"):
    (root / folder).mkdir(parents=True, exist_ok=True)
    (root / folder / name).write_text(json.dumps(doc))


def _lighttrack(seeds=(0, 1, 2)):
    rows = [_cmp(f"DSD-BIN @ {d}", f"BIN @ {d}", -0.05, -0.08, -0.02, 90, metric="dtw") for d in ("argmax", "median")]
    rows += [_cmp("DSD-BIN @ argmax", "BIN @ argmax", 0.1, -0.1, 0.3, 90),   # a success row: another metric
             _cmp("DSD-BEAST @ argmax", "BEAST @ argmax", 0.03, 0.01, 0.05, 90, metric="dtw")]
    return {"format": "dsd-bench-lighttrack-study", "version": 2, "seeds": list(seeds), "table": {"comparisons": rows}}


def _libero(suites, rows, seeds=(0,), version=1):
    return {"format": "dsd-bench-libero-study", "version": version, "seeds": list(seeds), "suites": list(suites),
            "table": {"methods": {}, "comparisons": rows}}


def _bridge():
    by = {d: {"comparisons": [_cmp("DSD-BIN-mix", "BIN-mix", -5.0, -15.0, 5.0, 100, tasks=[0, 0, 0, 0]),
                              _cmp("BIN-mix", "BIN-bridge", 16.0, 5.0, 27.0, 100)],
              "interactions": [{"dsd": "DSD-BIN", "raw": "BIN", "difference": -14.0, "low": -26.0, "high": -2.0,
                                "n_trials": 100}]} for d in ("argmax",)}
    return {"format": "dsd-bench-bridge-mix-study", "version": 2, "seeds": [0], "tables": {"by_decoding": by}}


def _problems():
    rows = [{"codec": c, "speed_invariance": s, "cross_dataset_agreement": a, "distortion_mean_deg": d, "n_eval": 1000}
            for c, s, a, d in (("BIN", 0.03, 0.15, 35.4), ("DSD-BIN", 1.0, 1.0, 0.17))]
    return {"data": "synthetic", "seed": 0, "rows": rows}


@pytest.fixture
def studies(tmp_path):
    root = tmp_path / "board"
    _write(root, "lighttrack_study_v2", _lighttrack())
    _write(root, "lighttrack_study", {**_lighttrack(), "version": 1,
                                      "table": {"comparisons": [_cmp("DSD-BIN @ argmax", "BIN[minmax] @ argmax",
                                                                     0.5, 0.4, 0.6, 30, metric="dtw")]}})
    _write(root, "libero_study", _libero(V.SUITES, [_cmp("DSD-BIN [argmax]", "BIN [argmax]", 4.2, 2.0, 6.3, 2000,
                                                         scope="all"),
                                                    _cmp("DSD-BIN [argmax]", "BIN [argmax]", 2.6, -2.6, 7.8, 500,
                                                         scope="spatial")]
                                  + [_cmp("DSD-BIN [argmax]", "BIN [argmax]", 4.0, 0.5, 7.5, 500, scope=s)
                                     for s in V.SUITES[1:]]))
    _write(root, "libero_study_v3", _libero(V.SUITES, [
        _cmp("DSD-BIN [argmax]", "BIN [argmax]", 12.0, 4.0, 20.0, 500, scope="spatial", seeds=[0, 1, 2],
             seed_sd=5.5, interval="two-level"),
        _cmp("DSD-BIN [median]", "BIN[minmax] [median]", 1.0, -3.0, 5.0, 500, scope="spatial"),
        # a study still running: its pooled scope covers one suite of the four its study.json names
        _cmp("DSD-BIN [argmax]", "BIN [argmax]", 12.0, 4.0, 20.0, 500, scope="all")], seeds=(0,)))
    _write(root, "libero_study_spatial_seeds", _libero(["spatial"], [
        _cmp("DSD-BIN [median]", "BIN [median]", 11.5, 8.5, 14.5, 1000, scope="spatial"),
        _cmp("DSD-BEAST [median]", "BEAST [median]", -13.1, -16.4, -9.9, 1000, scope="spatial", seeds=2,
             interval="trials"),
        _cmp("DSD-BIN [argmax]", "BIN [argmax]", 12.2, 8.9, 15.4, 1000, scope="all")], seeds=(0, 1)))
    _write(root, "bridge_mix_study_v2", _bridge())
    _write(root, "problems", _problems(), "analysis.json")
    _write(root, "rl_study", {"format": "dsd-bench-rl-study", "version": 1})          # not a verdict study
    _write(root, "notes", {"rows": [{"codec": "BIN"}]}, "analysis.json")               # not Problems 1-3
    (root / "empty").mkdir()
    return root


def _rows(root):
    return {(r["claim"].text, r["decoding"]): r for r in V.build_rows(root)}


def test_rows_read_each_study_newest_protocol_first(studies):
    rows = _rows(studies)
    m = rows[("LightTrack mean DTW, DSD-BIN vs BIN", "argmax")]["measurement"]
    assert (m.study, m.level, m.seeds, m.trials) == ("lighttrack_study_v2", "run-level, 3 seeds", 3, 90)
    assert (m.difference, m.low, m.high) == pytest.approx((-5.0, -8.0, -2.0))             # DTW in x1e-2
    assert rows[("LightTrack mean DTW, DSD-BIN vs BIN", "argmax")]["verdict"] == "replicated"
    assert rows[("LightTrack mean DTW, DSD-BEAST vs BEAST", "argmax")]["verdict"] == "reversed"
    assert rows[("LightTrack mean DTW, DSD-BEAST vs BEAST", "median")]["verdict"] == NOT_MEASURED
    # v1 holds the only DSD-BIN vs BIN[minmax] row: a claim falls back to an older folder, and says which
    bounds = rows[("LightTrack mean DTW, DSD-BIN vs BIN[minmax]", "argmax")]
    assert bounds["measurement"].study == "lighttrack_study" and bounds["verdict"] == "reversed"
    # the average needs all four suites measured: neither the one-suite folder's "all" scope nor that of v3,
    # which names four suites and has measured one so far, is an average
    avg = rows[("LIBERO average success, DSD-BIN vs BIN", "argmax")]
    assert (avg["measurement"].study, avg["measurement"].level, avg["verdict"]) == (
        "libero_study", "trial-level, 1 seed", "replicated")
    # _v3 before the unsuffixed folder; the row's own seeds, seed_sd and interval
    sp = rows[("LIBERO Spatial success, DSD-BIN vs BIN", "argmax")]["measurement"]
    assert (sp.study, sp.seeds, sp.seed_sd, sp.level) == ("libero_study_v3", 3, 5.5, "run-level, 3 seeds")
    # v3 lacks the median row; of the two unsuffixed folders the one with more seeds
    sp = rows[("LIBERO Spatial success, DSD-BIN vs BIN", "median")]["measurement"]
    assert (sp.study, sp.level) == ("libero_study_spatial_seeds", "trial-level, 2 seeds pooled")
    beast = rows[("LIBERO Spatial success, DSD-BEAST vs BEAST", "median")]
    assert (beast["measurement"].level, beast["verdict"]) == ("trial-level, 2 seeds pooled", "reversed")
    assert rows[("LIBERO Spatial success, DSD-BIN vs BIN[minmax]", "median")]["verdict"] == "not replicated"  # P=10.2
    assert rows[("LIBERO Spatial success, DSD-BIN vs BIN[minmax]", "argmax")]["verdict"] == NOT_MEASURED


def test_average_comes_from_a_study_once_it_has_measured_every_suite(studies):
    rows = [_cmp("DSD-BIN [argmax]", "BIN [argmax]", 5.0, 1.0, 9.0, 500, scope=s) for s in V.SUITES]
    average = _cmp("DSD-BIN [argmax]", "BIN [argmax]", 5.0, 3.0, 7.0, 2000, scope="all")
    _write(studies, "libero_study_v3", _libero(V.SUITES, rows + [average]))
    avg = _rows(studies)[("LIBERO average success, DSD-BIN vs BIN", "argmax")]["measurement"]
    assert (avg.study, avg.trials, avg.low) == ("libero_study_v3", 2000, 3.0)
    # one suite ahead by two seeds: the pool is not the average yet, the older folder's is
    rows[0] = {**rows[0], "seeds": 3}
    _write(studies, "libero_study_v3", _libero(V.SUITES, rows + [average]))
    avg = _rows(studies)[("LIBERO average success, DSD-BIN vs BIN", "argmax")]["measurement"]
    assert avg.study == "libero_study"


def test_bridge_and_problems_rows(studies):
    rows = _rows(studies)
    assert rows[("Bridge co-trained, DSD-BIN-mix vs BIN-mix", "argmax")]["verdict"] == "not replicated"
    assert rows[("Bridge co-training gain of BIN (mix vs bridge-only)", "argmax")]["verdict"] == "reversed"
    inter = rows[("Bridge interaction: DSD-BIN's co-training gain minus BIN's", "argmax")]
    assert (inter["verdict"], inter["measurement"].trials) == ("reversed", 100)
    assert rows[("Bridge co-trained, DSD-BIN-mix vs BIN-mix", "median")]["verdict"] == NOT_MEASURED
    p3 = rows[("Problem 3: direction distortion, mean, DSD-BIN vs BIN", "-")]
    assert p3["measurement"].difference == pytest.approx(0.17 - 35.4) and p3["verdict"] == "replicated"
    assert p3["measurement"].level.startswith("exact") and p3["position"] == "-"
    assert rows[("Problem 1: speed invariance of direction tokens, DSD-BEAST vs BEAST", "-")]["verdict"] == NOT_MEASURED


def test_a_folder_without_studies_says_not_measured_everywhere(tmp_path):
    rows = V.build_rows(tmp_path)
    assert len(rows) == len(V.CLAIMS) and {r["verdict"] for r in rows} == {NOT_MEASURED}
    page = V.render_page(rows, "dsd-bench verdicts", "2026-01-01")
    assert _table_verdicts(page) == [NOT_MEASURED] * len(rows)


def test_page_names_its_command_rule_and_decoding_question(studies):
    page = V.render_page(V.build_rows(studies), "dsd-bench verdicts --studies-dir x", "2026-01-01")
    assert "Made by `dsd-bench verdicts --studies-dir x`" in page and "\nDate: 2026-01-01\n" in page
    assert "**not replicated**: the interval contains 0 (L <= 0 <= H) and excludes P" in page
    assert "| LightTrack mean DTW, DSD-BIN vs BIN | replicated | replicated | same |" in page
    assert "| Bridge co-trained, DSD-BIN-mix vs BIN-mix | not replicated | not measured | not measured |" in page


def test_missing_folder_and_unreadable_json_are_errors(tmp_path):
    with pytest.raises(UsageError, match=r"--studies-dir '.*nowhere': not a directory; expected the leaderboard/"):
        V.build_rows(tmp_path / "nowhere")
    _write(tmp_path, "x", {})
    (tmp_path / "x" / "study.json").write_text("{not json")
    with pytest.raises(UsageError, match=r"x/study\.json: not valid JSON \(.*\); expected a study\.json"):
        V.build_rows(tmp_path)
    (tmp_path / "x" / "study.json").write_bytes(b"\xff\xfe")
    with pytest.raises(UsageError, match=r"x/study\.json: not valid JSON"):
        V.build_rows(tmp_path)
    (tmp_path / "x" / "study.json").write_text("[1, 2]")
    with pytest.raises(UsageError, match=r"x/study\.json: expected a JSON object, received a list"):
        V.build_rows(tmp_path)


# -- the committed folders -------------------------------------------------------------------------------------


def _table_verdicts(page: str) -> list[str]:
    """The last cell of every row of the page's verdict tables (those whose header ends in ``verdict``)."""
    out, inside = [], False
    for line in page.splitlines():
        if line.startswith("| claim |"):
            inside = line.rstrip().endswith("| verdict |")
        elif inside and line.startswith("| ") and not line.startswith("|---"):
            out.append(line.rstrip(" |").rsplit("| ", 1)[-1].strip("*"))
        elif not line.startswith("|"):
            inside = False
    return out


def test_committed_folders_give_every_row_a_verdict_or_not_measured():
    rows = V.build_rows(ROOT / "leaderboard")
    assert all(r["verdict"] in (*VERDICTS, NOT_MEASURED) for r in rows)
    assert any(r["verdict"] in VERDICTS for r in rows)
    words = _table_verdicts(V.render_page(rows, "dsd-bench verdicts", "2026-01-01"))
    assert len(words) == len(rows) and set(words) <= {*VERDICTS, NOT_MEASURED}


def test_committed_page_is_what_the_command_writes():
    """leaderboard/verdicts.md is up to date: rerun `dsd-bench verdicts` and commit it when this fails."""
    made = V.render_page(V.build_rows(ROOT / "leaderboard"), "dsd-bench verdicts", "2026-01-01")
    strip = lambda text: [ln for ln in text.splitlines() if not ln.startswith(V.DATE_PREFIX)]
    assert strip(made) == strip((ROOT / "leaderboard" / "verdicts.md").read_text())


# -- the command line ------------------------------------------------------------------------------------------


def test_cli_writes_the_same_page_twice_apart_from_the_date(studies, tmp_path, monkeypatch, capsys):
    import datetime as dt

    out = tmp_path / "sub" / "verdicts.md"
    argv = ["verdicts", "--studies-dir", str(studies), "--out", str(out)]
    assert main(argv) == 0
    first = out.read_text()
    assert f"written: {out} ({len(V.build_rows(studies))} rows: " in capsys.readouterr().out

    class Later(dt.datetime):
        @classmethod
        def now(cls, tz=None):
            return dt.datetime(2031, 5, 6, tzinfo=tz)

    monkeypatch.setattr(dt, "datetime", Later)
    assert main(argv) == 0
    second = out.read_text()
    assert "\nDate: 2031-05-06\n" in second and first != second
    strip = lambda text: [ln for ln in text.splitlines() if not ln.startswith(V.DATE_PREFIX)]
    assert strip(first) == strip(second)
    assert not list(out.parent.glob("*.tmp"))


def test_cli_default_out_is_in_the_studies_dir(studies, monkeypatch):
    monkeypatch.chdir(studies.parent)
    (studies.parent / "leaderboard").symlink_to(studies)
    assert main(["verdicts"]) == 0
    assert (studies / "verdicts.md").read_text().startswith("# Verdicts")
    assert "Made by `dsd-bench verdicts` from" in (studies / "verdicts.md").read_text()


@pytest.mark.parametrize("make, argv, message", [
    (lambda root: None, ["--studies-dir", "{root}/nowhere"], r"--studies-dir '.*nowhere': not a directory"),
    (lambda root: _write(root, "x", {}) or (root / "x" / "study.json").write_text("{"),
     ["--studies-dir", "{root}"], r"x/study\.json: not valid JSON"),
    (lambda root: (root / "out.md").mkdir(), ["--studies-dir", "{root}", "--out", "{root}/out.md"],
     r"--out '.*out\.md': is a directory; expected the markdown file to write"),
])
def test_cli_errors_are_one_line_exit_2(tmp_path, capsys, monkeypatch, make, argv, message):
    import re

    monkeypatch.delenv("DSD_BENCH_DEBUG", raising=False)
    make(tmp_path)
    assert main(["verdicts", *(a.format(root=tmp_path) for a in argv)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and re.search(message, err), err
