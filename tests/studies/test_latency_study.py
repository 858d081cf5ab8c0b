"""The latency study: its config and every refusal, the checkpoint search, the tables against brute force on a
hand-built fixture, and a toy end-to-end run on tiny trained checkpoints (resume, reuse)."""

import json
import shlex
import shutil

import numpy as np
import pytest
from scipy.stats import binomtest

from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, UnknownNameError, UsageError
from dsd_bench.studies import latency as L
from dsd_bench.studies import latency_tables as T
from dsd_bench.studies.latency import LatencyStudyConfig, run_latency_study
from dsd_bench.tokenizers.decoding import DecodingError

TOY_TRAIN = dict(steps=4, batch_size=16, val_every=2, save_every=2, d_model=16, chunk_len=8, horizon=4,
                 warmup_steps=1, val_fraction=0.25)


def test_defaults_cells_and_the_command_round_trip():
    from dsd_bench.cli import build_parser
    from dsd_bench.cli.study import config_of

    c = LatencyStudyConfig()
    assert (c.suites, c.latencies, c.transitions, c.decodings) == (("lighttrack", "spatial"), (0, 1, 2, 4, 8),
                                                                   ("switch", "skip", "ensemble"), ("argmax", "median"))
    assert c.codecs == ("BIN", "BIN[minmax]", "DSD-BIN", "BEAST", "DSD-BEAST", "DSD-BEAST[hold,fitdir]")
    assert len(c.cells) == 2 + 3 * 4 and c.cells[:3] == ["K=0", "ensemble K=0", "switch K=1"]
    assert (c.trials("lighttrack"), c.trials("spatial")) == (30, 50)
    # K = 0 is always played; the CLI's strings become ints
    mine = LatencyStudyConfig(latencies=["4", "1"], transitions=["skip"], checkpoints=["a", "b"], analysis=True)
    assert mine.latencies == (0, 1, 4) and mine.cells == ["K=0", "skip K=1", "skip K=4"]
    words = shlex.split(mine.to_command())
    assert config_of(build_parser().parse_args(words[1:])) == mine


@pytest.mark.parametrize("options, error, message", [
    (dict(suites=["goal"]), UnknownNameError, r"suites: expected names among \['lighttrack', 'spatial'\], received "
                                              r"'goal'"),
    (dict(codecs=["BIM"]), UnknownNameError, r"method 'BIM': codec: expected one of .* received 'BIM'"),
    (dict(codecs=["BIN", "BIN"]), OutOfRangeError, r"codecs: expected distinct values, at least one"),
    (dict(codecs=["BIN/lr=3"]), UnknownNameError, r"expected options field=value with field in"),
    (dict(codecs=["FAST"]), DecodingError, r"codec 'FAST' has non-ordinal tokens .* so 'median' does not apply"),
    (dict(latencies=[0]), OutOfRangeError, r"latencies: expected at least one K > 0 \(K = 0 is the reference\), "
                                           r"received \[0\]"),
    (dict(latencies=[-1, 2]), OutOfRangeError, r"latencies: expected whole numbers of control steps >= 0, "
                                               r"received -1"),
    (dict(latencies=["x"]), OutOfRangeError, r"latencies: expected whole numbers .* received 'x'"),
    (dict(latencies=[True]), OutOfRangeError, r"latencies: expected whole numbers .* received True"),
    (dict(latencies=[2, 2]), OutOfRangeError, r"latencies: expected distinct values, at least one, received \[2, 2\]"),
    (dict(transitions=["late"]), UnknownNameError, r"transitions: expected names among \['switch', 'skip', "
                                                   r"'ensemble'\], received 'late'"),
    (dict(transitions=[]), OutOfRangeError, r"transitions: expected distinct values, at least one, received \[\]"),
    (dict(seeds=-1), OutOfRangeError, r"seeds: expected a count >= 0"),
    (dict(episodes=0), OutOfRangeError, r"episodes: expected an integer >= 1, received 0"),
    (dict(states=51), OutOfRangeError, r"states: expected 1\.\.50, received 51"),
    (dict(demos_per_task=0), OutOfRangeError, r"demos_per_task: expected an integer >= 1, received 0"),
    (dict(jobs=0), OutOfRangeError, r"jobs: expected an integer >= 1, received 0"),
])
def test_every_bad_option_is_refused_in_one_line(options, error, message):
    with pytest.raises(error, match=message):
        LatencyStudyConfig(**options)


def _fake_checkpoint(path, horizon=10, finished=True):
    path.mkdir(parents=True)
    (path / "trainer_state.json").write_text(json.dumps({"finished": finished}))
    (path / "config.json").write_text(json.dumps({"horizon": horizon}))
    return path


def test_checkpoints_are_found_in_each_study_layout_first_folder_first(tmp_path):
    v2, v3, out = tmp_path / "lighttrack_v2", tmp_path / "libero_v3", tmp_path / "out"
    flat = _fake_checkpoint(v2 / "checkpoints" / "DSD-BIN+w_min=1" / "seed0")
    spatial = _fake_checkpoint(v3 / "checkpoints" / "spatial" / "BIN[minmax]" / "seed1")
    _fake_checkpoint(v3 / "checkpoints" / "spatial" / "BIN" / "seed0", finished=False)      # unfinished: not reused
    assert L.find_checkpoint([v3, v2], out, "lighttrack", "DSD-BIN/w_min=1", 0) == (flat, str(v2))
    assert L.find_checkpoint([v2, v3], out, "spatial", "BIN[minmax]", 1) == (spatial, str(v3))
    assert L.find_checkpoint([v2, v3], out, "spatial", "BIN", 0) == (out / "checkpoints/spatial/BIN/seed0", "here")
    # the LIBERO layout is not read for LightTrack, nor the flat one for Spatial
    assert L.find_checkpoint([v3], out, "lighttrack", "BIN[minmax]", 1)[1] == "here"
    assert L.find_checkpoint([v2], out, "spatial", "DSD-BIN/w_min=1", 0)[1] == "here"
    # a folder trained by this study itself reads like a LIBERO-style one, LightTrack included
    own = _fake_checkpoint(tmp_path / "earlier" / "checkpoints" / "lighttrack" / "BIN" / "seed0")
    assert L.find_checkpoint([tmp_path / "earlier"], out, "lighttrack", "BIN", 0) == (own, str(tmp_path / "earlier"))


def test_refusals_before_any_work(tmp_path):
    with pytest.raises(ArgumentTypeError, match=r"run_latency_study: expected a LatencyStudyConfig, received dict"):
        run_latency_study({"seeds": 1}, tmp_path / "a")
    with pytest.raises(UsageError, match=r"checkpoints: '.*nothing' is not a study folder with checkpoints; expected "
                                         r".*nothing/checkpoints/<method>/seed<s>/ \(a LightTrack v2 study\)"):
        run_latency_study(LatencyStudyConfig(checkpoints=[str(tmp_path / "nothing")]), tmp_path / "a")
    # skip with a policy to train whose horizon (4) is not longer than K = 4
    config = LatencyStudyConfig(suites=["spatial"], codecs=["DSD-BIN"], seeds=1, latencies=[0, 2, 4],
                                train_overrides=TOY_TRAIN)
    with pytest.raises(UsageError, match=r"transition 'skip' needs chunks longer than K: DSD-BIN \(spatial, seed 0\) "
                                         r"acts on 4 actions per chunk \(its horizon\) and K = 4; expected every "
                                         r"K < 4 \(drop the larger K or skip\)"):
        run_latency_study(config, tmp_path / "a")
    # ensemble with a reused checkpoint whose recorded horizon is 3
    _fake_checkpoint(tmp_path / "v2" / "checkpoints" / "BIN" / "seed0", horizon=3)
    config = LatencyStudyConfig(suites=["lighttrack"], codecs=["BIN"], seeds=1, latencies=[0, 3],
                                transitions=["switch", "ensemble"], checkpoints=[str(tmp_path / "v2")])
    with pytest.raises(UsageError, match=r"transition 'ensemble' needs chunks longer than K: BIN \(lighttrack, seed "
                                         r"0\) acts on 3 actions per chunk \(its horizon\) and K = 3"):
        run_latency_study(config, tmp_path / "a")
    assert not (tmp_path / "a").exists()                   # nothing written
    # switch alone plays any K
    L._check_horizons(LatencyStudyConfig(latencies=[0, 8], transitions=["switch"]), [{"horizon": 2}])


def test_skip_and_switch_are_the_same_protocol_at_k0():
    from dsd_bench.harness.timing import ChunkSchedule

    def played(transition):
        s, out = ChunkSchedule(0, transition, np.array([-1.0])), []
        for t in range(12):
            if s.wants_chunk():
                s.submit(np.arange(5.0)[:, None] + 10 * t)
            out.append(float(s.next_action()[0]))
        return out

    assert played("skip") == played("switch")


def _fixture(seeds=(0, 1), n=12, seed=0):
    """``records["lighttrack"][label][cell][seed]``: random success and DTW per trial (a DSD policy that degrades
    less with K than raw)."""
    rng = np.random.default_rng(seed)
    drop = {"BIN": 0.12, "DSD-BIN": 0.04}
    out = {}
    for m, per_k in drop.items():
        for cell in ("K=0", "switch K=1", "switch K=4", "ensemble K=0", "ensemble K=4"):
            k = T.parse_cell(cell)[1]
            out.setdefault(f"{m} [argmax]", {})[cell] = {
                s: [{"task_id": 0, "episode": e, "success": bool(rng.random() < 0.9 - per_k * k),
                     "dtw": float(0.2 + 0.02 * per_k * k * 10 + 0.02 * rng.random()),
                     "first_lap_dtw": None if e == 0 else float(rng.random())} for e in range(n)] for s in seeds}
    return {"lighttrack": out}


def _flat(by_seed, metric):
    return {(s, r["task_id"], r["episode"]): (float(r["success"]) if metric == "success" else r[metric])
            for s, recs in by_seed.items() for r in recs if r[metric] is not None}


def test_changes_interaction_and_slope_against_brute_force():
    from dsd_bench.metrics.stats import holm
    from dsd_bench.studies.common import difference_stats

    rec = _fixture()
    t = T.latency_table(rec, n_boot=300)
    runs = rec["lighttrack"]
    success = []
    for row in t["changes"]:
        arms = runs[row["method"]]
        b, a = _flat(arms[row["cell"]], row["metric"]), _flat(arms[row["reference"]], row["metric"])
        keys = sorted(set(a) & set(b))
        d = np.array([b[k] - a[k] for k in keys])
        assert row["reference"] == ("ensemble K=0" if row["cell"].startswith("ensemble") else "K=0")
        assert row["n_pairs"] == len(keys) == (22 if row["metric"] == "first_lap_dtw" else 24)
        assert row["difference"] == pytest.approx(100 * d.mean()) and row["interval"] == "two-level"
        assert row["low"] <= row["difference"] <= row["high"]
        if row["metric"] == "success":
            n01, n10 = int((d == 1).sum()), int((d == -1).sum())
            assert (row["b_only"], row["a_only"]) == (n01, n10)
            assert row["p"] == pytest.approx(binomtest(n01, n01 + n10, 0.5).pvalue if n01 + n10 else 1.0)
            success.append(row)
    assert len(t["changes"]) == 2 * 3 * 3                              # methods x late cells x metrics
    np.testing.assert_allclose([r["p_holm"] for r in success], holm([r["p"] for r in success]))
    inter = [r for r in t["interaction"] if r["metric"] == "success"]
    assert {(r["kind"], r["cell"]) for r in inter} == {("advantage", "K=0"), ("advantage", "ensemble K=0"),
                                                       ("interaction", "switch K=1"), ("interaction", "switch K=4"),
                                                       ("interaction", "ensemble K=4"), ("slope", "switch"),
                                                       ("slope", "ensemble")}
    v = {n: {c: _flat(by_seed, "success") for c, by_seed in arms.items()} for n, arms in runs.items()}
    dsd, raw = v["DSD-BIN [argmax]"], v["BIN [argmax]"]
    keys = sorted(dsd["K=0"])
    brute = {c: np.array([(dsd[c][k] - dsd[T.reference_of(c)][k]) - (raw[c][k] - raw[T.reference_of(c)][k])
                          for k in keys]) for c in ("switch K=1", "switch K=4", "ensemble K=4")}
    slope = np.array([np.polyfit([0, 1, 4], [0, brute["switch K=1"][i], brute["switch K=4"][i]], 1)[0]
                      for i in range(len(keys))])
    seeds, tasks = np.array([k[0] for k in keys]), np.array([str(k[1]) for k in keys])
    for r in inter:
        want = {"advantage": lambda c: np.array([dsd[c][k] - raw[c][k] for k in keys]),
                "interaction": lambda c: brute[c], "slope": lambda c: slope}[r["kind"]](r["cell"])
        if r["kind"] == "slope" and r["cell"] == "ensemble":
            want = brute["ensemble K=4"] / 4                  # two points, K = 0 and 4
        ref = difference_stats(want, seeds, tasks, n_boot=300)
        assert r["n_pairs"] == len(keys) and (r["dsd"], r["raw"]) == ("DSD-BIN [argmax]", "BIN [argmax]")
        assert (r["difference"], r["low"], r["high"]) == pytest.approx((100 * ref["difference"], 100 * ref["low"],
                                                                        100 * ref["high"]))
        assert r["seeds"] == 2 and r["interval"] == "two-level" and r["seed_sd"] == pytest.approx(100 * ref["seed_sd"])
    # one training seed: the trial-level interval, said so
    one = T.latency_table(_fixture(seeds=(0,)), n_boot=100)
    assert {r["interval"] for r in one["changes"] + one["interaction"]} == {"trials"}


def test_rivals_verdicts_and_pages():
    assert T.rival_pairs(["BIN [argmax]", "BIN[minmax] [argmax]", "DSD-BIN [argmax]", "BEAST [median]",
                          "DSD-BEAST[hold,fitdir] [median]", "DSD-BEAST [argmax]"]) == [
        ("DSD-BIN [argmax]", "BIN [argmax]"), ("DSD-BIN [argmax]", "BIN[minmax] [argmax]"),
        ("DSD-BEAST[hold,fitdir] [median]", "BEAST [median]")]
    row = lambda m, lo, hi: {"metric": m, "low": lo, "high": hi}   # noqa: E731
    assert [T.favours(row("success", 1, 2)), T.favours(row("dtw", 1, 2)), T.favours(row("dtw", -1, 2))] == [1, -1, 0]
    t = T.latency_table(_fixture(n=40), n_boot=300)
    doc = {"command": "c", "setup": "s", "suites": ["lighttrack"], "latencies": [0, 1, 4],
           "transitions": ["switch", "ensemble"], "table": t, "wall_seconds": 60.0, "env_overrides": {},
           "policies": [], "budget": {"pending": 3, "runs": 4, "estimate_seconds": 90.0}, "seconds": {"x": [2.0, 100]}}
    md = T.render_markdown(doc)
    assert "Budget printed before the evaluation: 3 of 4 runs, at most 1.5 min" in md
    assert "Played: 1 runs, 100 steps in 0.0 min of job time (50 steps/s)" in md
    for metric in ("success %", "DTW (x1e-2)", "first-lap DTW (x1e-2)"):
        assert f"## LightTrack: {metric} per cell" in md
    slope = next(r for r in t["interaction"] if r["kind"] == "slope" and r["metric"] == "dtw" and r["cell"] ==
                 "switch")
    assert slope["high"] < 0                 # DSD's DTW rises less with K: its advantage grows
    base = next(r for r in t["interaction"] if r["kind"] == "advantage" and r["metric"] == "dtw" and r["cell"] == "K=0")
    assert f"| DSD-BIN [argmax] vs. BIN [argmax] | switch | {T._ci(base)} |" in md
    analysis = T.render_analysis(doc)
    assert "| DSD-BIN [argmax] vs. BIN [argmax] | switch | " + T._ci(slope, 2) in analysis
    assert "grows (DSD degrades more gracefully)" in analysis and "## LightTrack: dtw" in analysis


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """A toy study: both suites, two methods, one seed, K in {0, 1, 2}, every transition, tiny checkpoints."""
    pytest.importorskip("torch")
    from dsd_bench.demos.lighttrack import generate_lighttrack_dataset

    root = tmp_path_factory.mktemp("latency")
    demos = generate_lighttrack_dataset(root / "demos", n_speeds=2, reps=2, progress=False)
    config = LatencyStudyConfig(codecs=["BIN", "DSD-BIN"], seeds=1, decodings=["argmax"], latencies=[0, 1, 2],
                                episodes=2, states=1, tasks=[0], demos_per_task=2, lighttrack_demos=str(demos),
                                jobs=1, analysis=True, env_overrides={"max_steps": 12}, train_overrides=TOY_TRAIN)
    lines = []
    doc = run_latency_study(config, root / "study", progress=False, log=lines.append, n_boot=200)
    return config, doc, root / "study", lines


def test_a_toy_study_plays_every_cell_on_the_same_trials(toy):
    config, doc, out, lines = toy
    assert [p["source"] for p in doc["policies"]] == ["here"] * 4 and len(doc["training"]) == 4
    budget = next(x for x in lines if x.startswith("[latency] budget:"))
    assert "32 of 32 runs to play (2 suites x 2 methods x 1 decodings x 1 seeds x 8 cells)" in budget
    assert "steps/s synchronous (horizon 4)" in budget and "ensembling (2 episodes side by side)" in budget
    assert doc["budget"]["pending"] == 32 and doc["budget"]["estimate_seconds"] > 0
    assert len(doc["seconds"]) == 32 and all(s > 0 and n > 0 for s, n in doc["seconds"].values())
    for suite, trials in (("lighttrack", 2), ("spatial", 1)):
        for cell in config.cells:
            folder = out / "runs" / suite / "DSD-BIN" / "argmax" / "seed0" / T.cell_folder(cell)
            recs = [json.loads(x) for x in (folder / "episodes.jsonl").read_text().splitlines()]
            settings = json.loads((folder / "run.json").read_text())
            transition, k = T.parse_cell(cell)
            assert len(recs) == trials and all(r["steps"] <= 12 for r in recs)
            assert (settings.get("latency", 0), settings.get("transition", "switch")) == (k, transition)
            assert [(r["task_id"], r["episode"], r["seed"]) for r in recs] == [
                (r["task_id"], r["episode"], r["seed"]) for r in
                map(json.loads, (folder.parent / "K0" / "episodes.jsonl").read_text().splitlines())]
    cells = doc["table"]["cells"]
    assert sorted(cells) == ["lighttrack", "spatial"] and cells["spatial"]["BIN [argmax]"]["skip K=2"]["n"] == 1
    metrics = {(r["suite"], r["metric"]) for r in doc["table"]["changes"]}
    assert metrics == {("lighttrack", "success"), ("lighttrack", "dtw"), ("lighttrack", "first_lap_dtw"),
                       ("spatial", "success")}
    assert len([r for r in doc["table"]["interaction"] if r["kind"] == "slope"]) == 4 * 3
    md = (out / "study.md").read_text()
    assert md.startswith("# Latency study") and "| lighttrack | DSD-BIN | 0 | 4 |" in md
    assert (out / "analysis.md").read_text().startswith("# Latency study: does DSD's advantage grow with delay?")
    assert json.loads((out / "study.json").read_text())["table"] == doc["table"]


def test_a_rerun_replays_only_what_is_unfinished(toy, monkeypatch):
    import dsd_bench.harness.runner as runner

    config, doc, out, _ = toy
    calls = []
    real = runner.run
    monkeypatch.setattr(runner, "run", lambda c, d, **k: calls.append(str(d)) or real(c, d, **k))
    monkeypatch.setattr(L, "_train_job", lambda job: pytest.fail("trained again"))
    kept = {p: p.read_bytes() for p in out.glob("runs/**/episodes.jsonl")}
    lines = []
    again = run_latency_study(config, out, progress=False, log=lines.append, n_boot=200)
    assert calls == [] and again["table"] == doc["table"] and again["budget"] == doc["budget"]
    assert "0 to train" in lines[0] and not any(x.startswith("[latency] budget") for x in lines)
    assert all(p.read_bytes() == b for p, b in kept.items())
    # an unfinished run (its summary gone) resumes; nothing else is played
    (out / "runs/spatial/BIN/argmax/seed0/skip-K1/summary.json").unlink()
    run_latency_study(config, out, progress=False, log=lambda *a: None, n_boot=200)
    assert [c.split("/runs/")[1] for c in calls] == ["spatial/BIN/argmax/seed0/skip-K1"]


def test_the_studies_checkpoints_are_reused_where_they_are(toy, tmp_path, monkeypatch):
    config, _, out, _ = toy
    shutil.copytree(out / "checkpoints/lighttrack", tmp_path / "lighttrack_v2/checkpoints")     # flat v2 layout
    shutil.copytree(out / "checkpoints/spatial", tmp_path / "libero_v3/checkpoints/spatial")
    monkeypatch.setattr(L, "_train_job", lambda job: pytest.fail("trained although reusable"))
    reuse = LatencyStudyConfig(codecs=config.codecs, seeds=1, decodings=["argmax"], latencies=[0, 1],
                               transitions=["switch"], episodes=2, states=1, tasks=[0], jobs=1,
                               env_overrides={"max_steps": 12}, train_overrides=TOY_TRAIN,
                               checkpoints=[str(tmp_path / "libero_v3"), str(tmp_path / "lighttrack_v2")])
    doc = run_latency_study(reuse, tmp_path / "study", progress=False, log=lambda *a: None, n_boot=100)
    assert [(p["suite"], p["source"]) for p in doc["policies"]] == [
        ("lighttrack", str(tmp_path / "lighttrack_v2"))] * 2 + [("spatial", str(tmp_path / "libero_v3"))] * 2
    settings = json.loads((tmp_path / "study/runs/lighttrack/BIN/argmax/seed0/switch-K1/run.json").read_text())
    assert settings["policy"] == str(tmp_path / "lighttrack_v2/checkpoints/BIN/seed0") and settings["latency"] == 1
    # the same policy and trials as the toy study: its synchronous records, bit for bit but for the policy path
    other = ("policy", "wall_time_s", "settings_hash")
    strip = lambda f: [{k: v for k, v in json.loads(x).items() if k not in other}  # noqa: E731
                       for x in f.read_text().splitlines()]
    assert strip(tmp_path / "study/runs/lighttrack/BIN/argmax/seed0/K0/episodes.jsonl") == strip(
        out / "runs/lighttrack/BIN/argmax/seed0/K0/episodes.jsonl")
