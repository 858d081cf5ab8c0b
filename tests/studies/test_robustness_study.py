"""The robustness study: its tables against brute force / scipy, its config's errors, and a toy end-to-end run
on a toy LIBERO-style study's checkpoints (resumable, every arm paired with the control)."""

import json
import shlex

import numpy as np
import pytest
from scipy.stats import binomtest

from dsd_bench.errors import OutOfRangeError, UnknownNameError, UsageError
from dsd_bench.studies import robustness_tables as RT
from dsd_bench.studies.robustness import RobustnessStudyConfig, arm_folder, arm_names

ARMS = ("control", "layout:1", "dynamics:2")
RATES = {"scripted": (0.9, 0.8, 0.85), "BIN [argmax]": (0.7, 0.3, 0.6), "DSD-BIN [argmax]": (0.75, 0.6, 0.7)}


def _synthetic(tasks=3, states=6, seeds=(0, 1)):
    rng = np.random.default_rng(5)
    out = {}
    for suite in ("spatial", "goal"):
        for name, rates in RATES.items():
            for arm, p in zip(ARMS, rates):
                for s in ((0,) if name == "scripted" else seeds):
                    flags = rng.random((tasks, states)) < p
                    out.setdefault(suite, {}).setdefault(name, {}).setdefault(arm, {})[s] = [
                        {"task_id": t, "episode": e, "success": bool(flags[t, e])} for t in range(tasks)
                        for e in range(states)]
    return out


def _flags(rec, suites, name, arm):
    return np.array([r["success"] for s in suites for seed in sorted(rec[s][name][arm]) for r in rec[s][name][arm][seed]],
                    float)


def test_cells_and_drops_against_brute_force_and_scipy():
    from dsd_bench.metrics.stats import holm, wilson_interval

    rec = _synthetic()
    t = RT.robustness_table(rec, n_boot=200)
    assert sorted(t["cells"]) == ["all", "goal", "spatial"]
    for scope, suites in (("spatial", ["spatial"]), ("all", ["spatial", "goal"])):
        for name in RATES:
            for arm in ARMS:
                x = _flags(rec, suites, name, arm)
                cell = t["cells"][scope][name][arm]
                assert (cell["n"], cell["successes"]) == (len(x), int(x.sum()))
                assert (cell["low"], cell["high"]) == pytest.approx(tuple(100 * v for v in wilson_interval(int(x.sum()),
                                                                                                         len(x))))
    rows = t["drops"]
    assert len(rows) == 3 * 3 * 2   # scopes x methods x perturbed arms
    for row in rows:
        suites = ["spatial", "goal"] if row["scope"] == "all" else [row["scope"]]
        p, c = _flags(rec, suites, row["method"], row["arm"]), _flags(rec, suites, row["method"], "control")
        assert row["difference"] == pytest.approx(100 * (p - c).mean()) and row["n_pairs"] == len(p)
        n01, n10 = int(((p == 1) & (c == 0)).sum()), int(((c == 1) & (p == 0)).sum())
        assert (row["b_only"], row["a_only"]) == (n01, n10)
        assert row["p"] == pytest.approx(binomtest(min(n01, n10), n01 + n10, 0.5).pvalue if n01 + n10 else 1.0)
        assert row["low"] <= row["difference"] <= row["high"]
        assert row["interval"] == ("trials" if row["method"] == "scripted" else "two-level")
    np.testing.assert_allclose([r["p_holm"] for r in rows], holm([r["p"] for r in rows]))


def test_dsd_minus_raw_is_the_mean_difference_of_the_paired_drops():
    rec = _synthetic()
    t = RT.robustness_table(rec, n_boot=200)
    rows = t["dsd_vs_raw"]
    assert {(r["dsd"], r["raw"]) for r in rows} == {("DSD-BIN [argmax]", "BIN [argmax]")} and len(rows) == 3 * 2
    for row in rows:
        suites = ["spatial", "goal"] if row["scope"] == "all" else [row["scope"]]
        f = {n: (_flags(rec, suites, n, row["arm"]) - _flags(rec, suites, n, "control"))
             for n in ("DSD-BIN [argmax]", "BIN [argmax]")}
        assert row["difference"] == pytest.approx(100 * (f["DSD-BIN [argmax]"] - f["BIN [argmax]"]).mean())
        under = _flags(rec, suites, "DSD-BIN [argmax]", row["arm"]) - _flags(rec, suites, "BIN [argmax]", row["arm"])
        assert row["under"]["difference"] == pytest.approx(100 * under.mean())
        assert row["under"]["low"] <= row["under"]["difference"] <= row["under"]["high"]
        assert row["seeds"] == 2 and row["interval"] == "two-level" and row["low"] <= row["difference"] <= row["high"]
    md = "\n".join(RT.render_tables(t, list(ARMS)))
    assert "| DSD-BIN [argmax] vs. BIN [argmax] | all suites |" in md and "### Every drop" in md


def _doc(table, **extra):
    return {"command": "dsd-bench study robustness --states 6", "table": table, "arms": list(ARMS), "seeds": [0, 1],
            "checkpoints": "leaderboard/libero_study_v3", "codecs": ["BIN", "DSD-BIN"], "decodings": ["argmax"],
            "states": 6, "tasks": None, "axes": ["layout", "dynamics"], "levels": [1, 2], "image": False,
            "env_overrides": {}, "reduction": None, **extra}


def test_the_analysis_counts_every_verdict_by_its_interval():
    t = RT.robustness_table(_synthetic(), n_boot=200)
    md = RT.render_analysis(_doc(t))
    for scope, title in (("spatial", "Spatial"), ("all", "all suites")):
        mine = [r for r in t["dsd_vs_raw"] if r["scope"] == scope]
        n = {v: sum((r["low"] > 0) - (r["high"] < 0) == v for r in mine) for v in (1, -1, 0)}
        assert (f"## {title}\n\nOf {len(mine)} settings, DSD loses less in {n[1]}, loses more in {n[-1]}, shows "
                f"no detectable difference in {n[0]}, and 0 have both methods at the floor") in md
        for r in mine:
            assert f"| {r['dsd']} vs. {r['raw']} | {r['arm']} | {RT._interval(r)} |" in md
            assert f" | {RT._interval(r['under'])} |" in md
    hurt = sum(r["p_holm"] < 0.05 for r in t["drops"] if r["method"] != "scripted")
    assert f"{hurt} of {sum(r['method'] != 'scripted' for r in t['drops'])} policy drops differ" in md
    assert "One training seed" not in md and "* Trials: 6 fixed initial states per task" in md


def test_a_setting_with_both_perturbed_arms_at_the_floor_gets_no_robustness_verdict():
    # both collapse to 0 %: DSD's drop (-80) is larger only because its control is higher, a floor effect
    rates = {"BIN [argmax]": (0.4, 0.0, 0.0), "DSD-BIN [argmax]": (0.8, 0.0, 0.5)}
    rec = {"spatial": {n: {arm: {0: [{"task_id": t, "episode": e, "success": e < 10 * p} for t in range(4)
                                     for e in range(10)]} for arm, p in zip(ARMS, r)} for n, r in rates.items()}}
    t = RT.robustness_table(rec, n_boot=200)
    md = RT.render_analysis(_doc(t, seeds=[0]))
    row = next(r for r in t["dsd_vs_raw"] if r["arm"] == "layout:1")
    assert row["difference"] == pytest.approx(-40.0) and RT.verdict(row) == -1
    assert "| DSD-BIN [argmax] vs. BIN [argmax] | layout:1 | -40.0 [" in md
    assert "| both at the floor (<= 5 %) |" in md and "and 1 have both methods at the floor" in md
    assert "| layout | 1 | 0 | 0 | 0 | 1 |" in md


@pytest.mark.parametrize("rates, flagged", [((1.0, 0.5, 1.0), "Below 80 % at level 1-2: layout:1 (Spatial: 50.0 %)"),
                                            ((1.0, 1.0, 0.9), "Every arm at level 1-2 is solved by the expert")])
def test_the_analysis_flags_an_arm_the_expert_cannot_solve(rates, flagged):
    rec = {"spatial": {"scripted": {arm: {0: [{"task_id": 0, "episode": e, "success": e < 10 * p} for e in range(10)]}
                                    for arm, p in zip(ARMS, rates)}}}
    md = RT.render_analysis(_doc(RT.robustness_table(rec, n_boot=50), seeds=[0]))
    assert flagged in md and "**One training seed:**" in md and "nothing to compare" in md
    assert "| Spatial | 100.0 | " in md


def test_the_analysis_says_when_the_expert_was_not_played():
    rec = {"spatial": {"BIN [argmax]": {arm: {0: [{"task_id": 0, "episode": e, "success": e < 2} for e in range(4)]}
                                        for arm in ARMS}}}
    md = RT.render_analysis(_doc(RT.robustness_table(rec, n_boot=50)))
    assert "The scripted expert was not played (`--no-scripted`)" in md


def test_only_trials_every_run_shares_are_paired():
    rec = {"goal": {"BIN [argmax]": {"control": {0: [{"task_id": 0, "episode": e, "success": True} for e in range(3)]},
                                     "layout:1": {0: [{"task_id": 0, "episode": e, "success": e == 0}
                                                      for e in range(2)]}}}}
    row = RT.robustness_table(rec, n_boot=50)["drops"][0]
    assert (row["n_pairs"], row["a_only"], row["difference"]) == (2, 1, -50.0)


def test_arms_and_folders():
    assert arm_names(["layout"], [1, 3]) == ["control", "layout:1", "layout:3"]
    assert [arm_folder(a) for a in arm_names(["action-noise"], [2])] == ["control", "action-noise-L2"]


@pytest.mark.parametrize("kwargs, error, match", [
    ({"axes": ["layot"]}, UnknownNameError, r"^axes: unknown axis 'layot'; expected names among \['layout'"),
    ({"axes": ["camera", "layout"]}, UsageError, r"^axes: \['camera'\] change only camera images; expected --image"),
    ({"levels": [0]}, OutOfRangeError, r"^levels: expected levels in 1\.\.3 \(0 is the control\), received \[0\]$"),
    ({"levels": ["4"]}, OutOfRangeError, r"received \['4'\]$"),
    ({"levels": [1, 1]}, OutOfRangeError, r"^levels: expected distinct values, at least one, received \[1, 1\]$"),
    ({"axes": []}, OutOfRangeError, r"^axes: expected distinct values"),
    ({"states": 51}, OutOfRangeError, r"^states: expected 1\.\.50, received 51$"),
    ({"suites": ["kitchen"]}, UnknownNameError, r"^suites: expected names among"),
    ({"codecs": ["BIM"]}, UnknownNameError, r"codecs: expected names among"),
    ({"state_clips": ["clip"]}, UnknownNameError, r"^state_clip: expected one of \['none', 'range'\], received 'clip'$"),
    ({"state_clips": []}, OutOfRangeError, r"^state_clips: expected distinct values, at least one, received \[\]$"),
])
def test_bad_configs_are_refused(kwargs, error, match):
    with pytest.raises(error, match=match):
        RobustnessStudyConfig(**kwargs)


def test_defaults_and_the_command_line():
    from dsd_bench.cli import build_parser
    from dsd_bench.cli.study import config_of

    c = RobustnessStudyConfig()
    assert c.axes == ("layout", "robot-init", "distractor", "language", "obs-noise", "dynamics", "action-noise")
    assert c.levels == (1, 2) and c.to_command() == "dsd-bench study robustness"
    assert RobustnessStudyConfig(image=True, axes=["camera"]).axes == ("camera",)
    assert c.state_clips == ("none",) and list(c.variants) == ["argmax", "median"]
    mine = RobustnessStudyConfig(axes=["layout", "dynamics"], levels=[1, 3], states=4, checkpoints="x/y", seeds=3,
                                 state_clips=["none", "range"])
    assert list(mine.variants) == ["argmax", "median", "argmax, state clipped", "median, state clipped"]
    assert mine.levels == (1, 3)
    parsed = config_of(build_parser().parse_args(shlex.split(mine.to_command())[1:]))
    assert parsed == mine


def test_missing_checkpoints_stop_the_study_before_any_work(tmp_path):
    from dsd_bench.studies.robustness import run_robustness_study

    config = RobustnessStudyConfig(suites=["goal"], codecs=["BIN", "DSD-BIN"], checkpoints=str(tmp_path / "none"))
    with pytest.raises(UsageError, match=r"^checkpoints: 2 of the LIBERO-style study's policies are missing or "
                                         r"unfinished \(.*goal/BIN/seed0, .*\); expected them trained first: "
                                         r"dsd-bench study libero --out .*none --suites goal --codecs BIN DSD-BIN"):
        run_robustness_study(config, tmp_path / "out", progress=False, log=lambda *a: None)
    assert not (tmp_path / "out").exists()


# -- end to end at toy size (the study's fixture, robustness_smoke, is in tests/conftest.py) ---------------------


def _read(folder):
    return [json.loads(x) for x in (folder / "episodes.jsonl").read_text().splitlines()]


def test_the_study_plays_every_arm_on_the_controls_trials(robustness_smoke):
    doc, root, _ = robustness_smoke
    out = root / "out"
    assert doc["arms"] == ["control", "layout:1", "action-noise:1"]
    pair = lambda r: (r["task_id"], r["episode"], r["seed"], r["init_state"])  # noqa: E731
    for method in ("BIN/argmax/seed0", "DSD-BIN/argmax/seed0", "BIN/argmax-clipped/seed0", "scripted"):
        control = _read(out / "runs/goal" / method / "control")
        assert len(control) == 2 and all("perturb" not in r for r in control)
        for arm, folder in (("layout", "layout-L1"), ("action-noise", "action-noise-L1")):
            recs = _read(out / "runs/goal" / method / folder)
            assert [pair(r) for r in recs] == [pair(r) for r in control] and all(r["perturb"] == {arm: 1} for r in recs)
    summary = json.loads((out / "runs/goal/DSD-BIN/argmax/seed0/layout-L1/summary.json").read_text())
    assert summary["settings"]["policy"].endswith("checkpoints/goal/DSD-BIN/seed0")
    assert "state_clip" not in summary["settings"]
    clipped = json.loads((out / "runs/goal/DSD-BIN/argmax-clipped/seed0/layout-L1/run.json").read_text())
    assert clipped["state_clip"] == "range" and doc["state_clips"] == ["none", "range"]
    cells = doc["table"]["cells"]["goal"]
    assert set(cells) == {"scripted", "BIN [argmax]", "DSD-BIN [argmax]", "BIN [argmax, state clipped]",
                          "DSD-BIN [argmax, state clipped]"} and cells["scripted"]["control"]["n"] == 2
    assert len(doc["table"]["drops"]) == 5 * 2 and len(doc["table"]["dsd_vs_raw"]) == 2 * 2
    assert {(r["dsd"], r["raw"]) for r in doc["table"]["dsd_vs_raw"]} == {
        ("DSD-BIN [argmax]", "BIN [argmax]"), ("DSD-BIN [argmax, state clipped]", "BIN [argmax, state clipped]")}
    md = (out / "study.md").read_text()
    for part in ("## Perturbation levels", "| layout:1 | each standing object moved 3 cm |", "## Drop against the control",
                 "## DSD minus raw", "## Choices this table rests on"):
        assert part in md, part
    analysis = (out / "analysis.md").read_text()
    assert "Of 4 settings, DSD loses less in" in analysis and "**One training seed:**" in analysis
    assert "* State input: as the env gives it (unlabelled rows); each channel clipped" in analysis


def test_a_rerun_plays_only_what_is_unfinished(robustness_smoke, monkeypatch):
    from dsd_bench.harness import runner
    from dsd_bench.studies.robustness import run_robustness_study

    doc, root, config = robustness_smoke
    out = root / "out"
    (out / "runs/goal/BIN/argmax/seed0/layout-L1/summary.json").unlink()
    played = []
    real = runner.run
    monkeypatch.setattr(runner, "run", lambda config, folder, **kw: played.append(str(folder)) or real(config, folder,
                                                                                                      **kw))
    again = run_robustness_study(config, out, progress=False, log=lambda *a: None, n_boot=100)
    assert played == [str(out / "runs/goal/BIN/argmax/seed0/layout-L1")]
    assert again["table"]["cells"] == doc["table"]["cells"]
    assert again["wall_seconds"] >= doc["wall_seconds"]
