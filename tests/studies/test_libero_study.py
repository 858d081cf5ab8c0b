"""The LIBERO-style study: its table and pairing against brute force / scipy, the split of initial states, a smoke."""

import json

import numpy as np
import pytest
from scipy.stats import binomtest

from dsd_bench.errors import OutOfRangeError, UnknownNameError
from dsd_bench.studies import libero_tables as LT


def _records(flags):
    """``flags[t][e]``: success of task ``t`` from initial state ``e``."""
    return [{"task_id": t, "episode": e, "success": bool(s)} for t, row in enumerate(flags) for e, s in enumerate(row)]


def _study_records(seed=0, tasks=3, states=8):
    rng = np.random.default_rng(seed)
    rates = {"BIN": 0.5, "DSD-BIN": 0.7, "BEAST": 0.4, "DSD-BEAST": 0.45}
    return {suite: {LT.label(c, d): {s: _records(rng.random((tasks, states)) < p) for s in (0, 1)}
                    for c, p in rates.items() for d in ("argmax", "median")} for suite in ("spatial", "goal")}


def test_cells_average_and_tasks_against_brute_force():
    from dsd_bench.metrics.stats import wilson_interval

    rec = _study_records()
    t = LT.libero_table(rec, n_boot=200)
    for name, row in t["methods"].items():
        rates = []
        for suite in ("spatial", "goal"):
            trials = [r for s in (0, 1) for r in rec[suite][name][s]]
            k, n = sum(r["success"] for r in trials), len(trials)
            cell = row["suites"][suite]
            assert (cell["n"], cell["successes"]) == (n, k) and cell["rate"] == pytest.approx(100 * k / n)
            low, high = wilson_interval(k, n)
            assert (cell["low"], cell["high"]) == pytest.approx((100 * low, 100 * high))
            for task in range(3):
                assert row["tasks"][suite][task] == pytest.approx(
                    100 * np.mean([r["success"] for r in trials if r["task_id"] == task]))
            rates.append(100 * k / n)
        assert row["average"] == pytest.approx(np.mean(rates))


def test_comparisons_pair_dsd_with_raw_per_decoding_suite_and_pooled_with_one_holm_family():
    from dsd_bench.metrics.stats import holm

    rec = _study_records()
    t = LT.libero_table(rec, n_boot=200)
    rows = t["comparisons"]
    assert {(r["b"], r["a"]) for r in rows} == {(LT.label(d, x), LT.label(r, x)) for d, r in
                                               (("DSD-BIN", "BIN"), ("DSD-BEAST", "BEAST"))
                                               for x in ("argmax", "median")}
    assert sorted({r["scope"] for r in rows}) == ["all", "goal", "spatial"] and len(rows) == 4 * 3
    for row in rows:
        suites = ["spatial", "goal"] if row["scope"] == "all" else [row["scope"]]
        b = np.array([r["success"] for s in suites for seed in (0, 1) for r in rec[s][row["b"]][seed]], float)
        a = np.array([r["success"] for s in suites for seed in (0, 1) for r in rec[s][row["a"]][seed]], float)
        assert row["n_pairs"] == len(a) and row["difference"] == pytest.approx(100 * (b - a).mean())
        n01, n10 = int(((b == 1) & (a == 0)).sum()), int(((a == 1) & (b == 0)).sum())
        assert (row["b_only"], row["a_only"]) == (n01, n10)
        assert row["p"] == pytest.approx(binomtest(n01, n01 + n10, 0.5).pvalue if n01 + n10 else 1.0)
        assert row["low"] <= row["difference"] <= row["high"]
    np.testing.assert_allclose([r["p_holm"] for r in rows], holm([r["p"] for r in rows]))
    pooled = next(r for r in rows if r["scope"] == "all" and r["b"] == "DSD-BIN [argmax]")
    per_suite = [r["difference"] for r in rows if r["scope"] != "all" and r["b"] == "DSD-BIN [argmax]"]
    assert pooled["difference"] == pytest.approx(np.mean(per_suite))   # equal trials per suite


def test_the_pooled_scope_takes_only_the_seeds_every_suite_has_and_the_average_needs_every_suite():
    rec = _study_records()   # seeds 0 and 1 on both suites
    rec["spatial"] = {n: {**by_seed, 2: by_seed[0]} for n, by_seed in rec["spatial"].items()}   # seed 2 on one
    rec["goal"]["BEAST/degree=2 [argmax]"] = rec["goal"]["BEAST [argmax]"]                         # one suite only
    t = LT.libero_table(rec, n_boot=200)
    balanced = LT.libero_table({s: {n: {k: v for k, v in by_seed.items() if k in (0, 1)} for n, by_seed in m.items()
                                    if "/" not in n} for s, m in rec.items()}, n_boot=200)
    pooled = {(r["b"], r["a"]): r for r in t["comparisons"] if r["scope"] == "all"}
    oracle = {(r["b"], r["a"]): r for r in balanced["comparisons"] if r["scope"] == "all"}
    assert set(pooled) == set(oracle) and len(pooled) == 4
    for key, row in pooled.items():
        assert (row["seeds"], row["n_pairs"], row["difference"]) == (2, oracle[key]["n_pairs"],
                                                                     pytest.approx(oracle[key]["difference"]))
    spatial = next(r for r in t["comparisons"] if r["scope"] == "spatial" and r["b"] == "DSD-BIN [argmax]")
    assert spatial["seeds"] == 3   # each suite's own rows keep all of its seeds
    assert t["methods"]["BEAST/degree=2 [argmax]"]["average"] is None
    assert t["methods"]["BEAST [argmax]"]["average"] is not None
    variant = [r for r in t["comparisons"] if r["b"] == "BEAST/degree=2 [argmax]"]
    assert [r["scope"] for r in variant] == ["goal"]   # no pool for a method that has not run on every suite
    md = "\n".join(LT.render_tables(t, ["spatial", "goal"]))
    assert "| BEAST/degree=2 [argmax] | - | " in md and md.split("| BEAST/degree=2 [argmax] |")[1].split("\n")[0] \
        .rstrip().endswith("| - |")


def test_pairs_only_matching_trials_and_skips_a_missing_raw_counterpart():
    rec = {"spatial": {"BIN [argmax]": {0: _records([[1, 0, 1]])}, "DSD-BIN [argmax]": {0: _records([[1, 1]])},
                       "DSD-BEAST [argmax]": {0: _records([[1, 1, 1]])}}}
    t = LT.libero_table(rec, n_boot=100)
    assert [(r["b"], r["scope"], r["n_pairs"]) for r in t["comparisons"]] == [("DSD-BIN [argmax]", "spatial", 2)]
    md = "\n".join(LT.render_tables(t, ["spatial"]))
    assert "| DSD-BIN [argmax] vs. BIN [argmax] | Spatial | +50.0" in md and "| BIN (paper) | 83.4 |" in md
    assert "### Spatial" in md and "| task 0 |" in md


def test_a_raw_rival_with_other_bounds_is_compared_too_and_joins_the_holm_family():
    from dsd_bench.metrics.stats import holm

    rec = {"spatial": {"BIN [argmax]": {0: _records([[1, 0, 1, 0]])}, "DSD-BIN [argmax]": {0: _records([[1, 1, 1, 0]])},
                       "BIN[minmax] [argmax]": {0: _records([[1, 1, 1, 1]])},
                       "BIN[minmax] [median]": {0: _records([[0, 0, 0, 0]])}}}
    t = LT.libero_table(rec, n_boot=100)
    rows = [(r["b"], r["a"], r["scope"], r["difference"]) for r in t["comparisons"]]
    # one suite: no pooled "all" scope, so each test is counted once in the Holm family (two tests, not four)
    assert rows == [("DSD-BIN [argmax]", "BIN [argmax]", "spatial", 25.0),
                    ("DSD-BIN [argmax]", "BIN[minmax] [argmax]", "spatial", -25.0)]
    np.testing.assert_allclose([r["p_holm"] for r in t["comparisons"]], holm([r["p"] for r in t["comparisons"]]))
    md = "\n".join(LT.render_tables(t, ["spatial"]))
    assert "| DSD-BIN [argmax] vs. BIN[minmax] [argmax] | Spatial | -25.0" in md


def test_comparison_pairs_are_dsd_against_both_bounds_and_the_ablation_against_dsd_and_raw_each_once():
    methods = ["BIN", "BIN[minmax]", "DSD-BIN", "DSD-BIN/w_min=1", "BEAST", "DSD-BEAST", "my-plugin"]
    names = [LT.label(m, d) for d in ("argmax", "median") for m in methods]
    pairs = LT.comparison_pairs(names + names[:3])          # a repeated name adds no test
    want = [(f"{b} [{d}]", f"{a} [{d}]") for d in ("argmax", "median")
            for b, a in (("DSD-BIN", "BIN"), ("DSD-BIN", "BIN[minmax]"), ("DSD-BIN/w_min=1", "DSD-BIN"),
                         ("DSD-BIN/w_min=1", "BIN"), ("DSD-BIN/w_min=1", "BIN[minmax]"), ("DSD-BEAST", "BEAST"))]
    assert pairs == want
    # the ablation's default missing, it is still compared with the raw rivals; across decodings nothing is
    assert LT.comparison_pairs(["DSD-BIN/w_min=1 [argmax]", "DSD-BIN [median]", "BIN [median]"]) == [
        ("DSD-BIN [median]", "BIN [median]")]
    assert LT.comparison_pairs(["DSD-BIN/w_min=1 [argmax]", "BIN [argmax]"]) == [
        ("DSD-BIN/w_min=1 [argmax]", "BIN [argmax]")]
    # a variant that changes more than the direction weighting is not compared with the default's raw rivals
    assert LT.comparison_pairs(["DSD-BIN/w_min=1/pad=zero [argmax]", "BIN [argmax]", "BIN/pad=zero [argmax]"]) == [
        ("BIN/pad=zero [argmax]", "BIN [argmax]")]


def test_the_direction_weighting_options_leave_raw_codecs_uniform():
    """Why DSD-BIN/w_min=1 is compared with BIN: a raw codec's token weights are all ones whatever w_min and tau
    say, so the ablation and the raw rivals train with the same uniform loss (DSD-BIN's default does not)."""
    from dsd_bench.codecs import make_codec

    rng = np.random.default_rng(0)
    chunks = rng.normal(0, 0.01, (64, 20, 7))
    chunks[:8, :, :6] = 0.0                                   # still steps: the DSD direction tokens get w_min
    assert LT.DSD_LOSS_OPTIONS == {"w_min", "tau"}
    for name in ("BIN", "BIN[minmax]"):
        raw = make_codec(name, chunk_len=20).fit({"d": chunks})
        for tau, w_min in ((0.005, 0.1), (0.5, 0.0), (0.0, 1.0)):
            assert np.array_equal(raw.loss_weights(chunks, tau, w_min, dataset="d"),
                                  np.ones((64, raw.tokens_per_chunk)))
    dsd = make_codec("DSD-BIN", chunk_len=20).fit({"d": chunks})
    assert dsd.loss_weights(chunks, 0.005, 0.1, dataset="d").min() == pytest.approx(0.1)
    assert np.array_equal(dsd.loss_weights(chunks, 0.005, 1.0, dataset="d"), np.ones((64, dsd.tokens_per_chunk)))


def _seed_records(per_seed_rates, tasks=2, states=8, rng=None):
    return {s: _records(rng.random((tasks, states)) < p) for s, p in enumerate(per_seed_rates)}


@pytest.mark.parametrize("suites", [("spatial", "goal"), ("spatial",)])
def test_three_seeds_use_the_two_level_interval_with_the_seed_spread_and_one_holm_family(suites):
    from dsd_bench.metrics.stats import holm
    from dsd_bench.studies.common import cluster_bootstrap

    rng = np.random.default_rng(7)
    rates = {"BIN": (0.3, 0.5, 0.4), "BIN[minmax]": (0.5, 0.6, 0.5), "DSD-BIN": (0.7, 0.5, 0.8),
             "DSD-BIN/w_min=1": (0.6, 0.6, 0.6)}
    rec = {suite: {LT.label(m, "argmax"): _seed_records(r, rng=rng) for m, r in rates.items()} for suite in suites}
    t = LT.libero_table(rec, n_boot=2000)
    rows = t["comparisons"]
    scopes = list(suites) + (["all"] if len(suites) > 1 else [])
    assert sorted((r["b"], r["a"], r["scope"]) for r in rows) == sorted(
        (f"{b} [argmax]", f"{a} [argmax]", sc) for sc in scopes
        for b, a in (("DSD-BIN", "BIN"), ("DSD-BIN", "BIN[minmax]"), ("DSD-BIN/w_min=1", "DSD-BIN"),
                     ("DSD-BIN/w_min=1", "BIN"), ("DSD-BIN/w_min=1", "BIN[minmax]")))
    np.testing.assert_allclose([r["p_holm"] for r in rows], holm([r["p"] for r in rows]))   # each test once
    for row in rows:
        here = list(suites) if row["scope"] == "all" else [row["scope"]]
        per_seed = {s: np.array([r["success"] for su in here for r in rec[su][row["b"]][s]], float)
                    - np.array([r["success"] for su in here for r in rec[su][row["a"]][s]], float) for s in range(3)}
        means = [100 * per_seed[s].mean() for s in range(3)]
        assert (row["interval"], row["seeds"], row["n_pairs"]) == ("two-level", 3, 3 * 16 * len(here))
        assert [row["by_seed"][str(s)] for s in range(3)] == pytest.approx(means)
        assert row["seed_sd"] == pytest.approx(np.std(means, ddof=1))
        d = np.concatenate([per_seed[s] for s in range(3)])
        _, low, high = cluster_bootstrap(d, np.repeat([0, 1, 2], [len(per_seed[s]) for s in range(3)]), n_boot=2000)
        assert (row["low"], row["high"]) == pytest.approx((100 * low, 100 * high))
    md = "\n".join(LT.render_tables(t, list(suites)))
    assert "| DSD-BIN/w_min=1 [argmax] vs. DSD-BIN [argmax] | Spatial |" in md and "| 3 x 16 (two-level) |" in md
    assert "two-level paired bootstrap (resample the training seeds" in md


def test_one_seed_says_so_in_the_table():
    rec = {"spatial": {"BIN [argmax]": {0: _records([[1, 0, 1, 0]])}, "DSD-BIN [argmax]": {0: _records([[1, 1, 1, 0]])}}}
    t = LT.libero_table(rec, n_boot=100)
    (row,) = t["comparisons"]
    assert (row["interval"], row["seeds"], row["seed_sd"], row["by_seed"]) == ("trials", 1, None, {"0": 25.0})
    assert "| one training seed x 4 | - |" in "\n".join(LT.render_tables(t, ["spatial"]))


def test_seed_costs_sum_a_seed_only_when_every_policy_recorded_its_cpu_time():
    def policy(suite, codec, seed, train, evals):
        return {"suite": suite, "codec": codec, "seed": seed, "train_cpu_seconds": train, "eval_cpu_seconds": evals}

    doc = {"suites": ["spatial", "goal"], "decodings": ["argmax", "median"],
           "data": {"spatial/seed1": {"seconds": 10.0}, "goal/seed1": {"seconds": 20.0},
                    "spatial/seed2": {"seconds": 5.0}},
           "policies": [policy("spatial", "BIN", 1, 100.0, {"argmax": 30.0, "median": 40.0}),
                        policy("goal", "BIN", 1, 200.0, {"argmax": 50.0, "median": 70.0}),
                        policy("goal", "BEAST", 1, 60.0, {"argmax": 8.0, "median": 12.0}),
                        policy("spatial", "BIN", 2, 100.0, {"argmax": 30.0}),  # median unrecorded
                        policy("spatial", "BIN", 3, None, {"argmax": 30.0, "median": 40.0})]}
    costs = LT.seed_costs(doc)
    assert list(costs) == [1]
    assert costs[1] == {"policies": 3, "train": 360.0, "eval": 210.0, "demos": 30.0, "two_core_min": 5.0}
    assert LT.seed_costs(doc, codecs={"BEAST"}) == {
        1: {"policies": 1, "train": 60.0, "eval": 20.0, "demos": 20.0, "two_core_min": 0.8}}
    assert "| 1 | 3 | 6.0 | 3.5 | 0.5 | 5.0 |" in LT._seed_cost_lines(doc)


def test_the_default_methods_and_the_direction_weighting_ablation():
    from dsd_bench.studies.libero import STUDY_PRESET, LiberoStudyConfig, _train_config, method_folder

    assert LiberoStudyConfig().codecs == ("BIN", "BIN[minmax]", "DSD-BIN", "BEAST", "DSD-BEAST")
    config = LiberoStudyConfig(codecs=["DSD-BIN", "DSD-BIN/w_min=1"])
    assert config.to_command() == "dsd-bench study libero --codecs DSD-BIN DSD-BIN/w_min=1"
    ablation, default = _train_config("DSD-BIN/w_min=1", 2, False, None), _train_config("DSD-BIN", 2, False, None)
    assert (ablation.codec, ablation.w_min, ablation.seed, default.w_min) == ("DSD-BIN", 1.0, 2, 0.1)
    assert {k: v for k, v in ablation.to_dict().items() if k != "w_min"} == {
        k: v for k, v in default.to_dict().items() if k != "w_min"}
    assert ablation.steps == STUDY_PRESET["steps"] and method_folder("DSD-BIN/w_min=1") == "DSD-BIN+w_min=1"


def test_study_rejects_bad_arguments(tmp_path):
    from dsd_bench.studies.libero import LiberoStudyConfig, run_libero_study

    with pytest.raises(UnknownNameError, match=r"suites: expected names among \['spatial', 'object', 'goal', "
                                               r"'long'\], received 'kitchen'"):
        run_libero_study(LiberoStudyConfig(suites=["kitchen"]), tmp_path)
    with pytest.raises(UnknownNameError, match="codecs: expected names among .* received 'BIM'"):
        run_libero_study(LiberoStudyConfig(suites=["goal"], codecs=["BIM"]), tmp_path)
    with pytest.raises(OutOfRangeError, match="states: expected 1..50, received 51"):
        run_libero_study(LiberoStudyConfig(suites=["goal"], states=51), tmp_path)
    for bad in (0, 4996):    # the field is named; above the stride, two seeds' demo sets would overlap
        with pytest.raises(OutOfRangeError, match=rf"demos_per_task: expected 1\.\.4995 successful demos per task "
                                                  rf"\(demo sets of different seeds must not overlap\), received {bad}"):
            run_libero_study(LiberoStudyConfig(suites=["goal"], demos_per_task=bad), tmp_path)
    with pytest.raises(UnknownNameError, match=r"method 'DSD-BIN/lr=3': expected options field=value with field in "
                                               r"\['degree', 'n_ctrl', 'pad', 'tau', 'w_min'\], received 'lr=3'"):
        LiberoStudyConfig(suites=["goal"], codecs=["BIN", "DSD-BIN/lr=3"])
    with pytest.raises(UnknownNameError, match="codecs: expected names among .* received 'BIM'"):
        LiberoStudyConfig(suites=["goal"], codecs=["BIM/w_min=1"])
    with pytest.raises(OutOfRangeError, match=r"codecs: expected distinct methods, received \['BIN', 'DSD-BIN', "
                                              r"'BIN'\]"):
        LiberoStudyConfig(suites=["goal"], codecs=["BIN", "DSD-BIN", "BIN"])
    from dsd_bench.tokenizers.decoding import DecodingError

    with pytest.raises(DecodingError, match="codec 'FAST' has non-ordinal tokens .* so 'median' does not apply"):
        run_libero_study(LiberoStudyConfig(suites=["goal"], codecs=["FAST"]), tmp_path)


@pytest.mark.parametrize("suite", ["spatial", "long"])
def test_training_initial_states_are_disjoint_from_the_evaluation_states(suite):
    from dsd_bench.envs.libero_style import init_states, train_init_state

    evaluation = init_states(suite, 0)
    train = np.array([train_init_state(suite, 0, i) for i in range(60)])
    assert len(evaluation) == 50 and train.shape[1] == evaluation.shape[1]
    gaps = np.abs(train[:, None, :] - evaluation[None, :, :]).max(-1)
    assert gaps.min() > 1e-6           # no training state is an evaluation state
    assert len(np.unique(train.round(9), axis=0)) == 60


def test_an_env_starts_from_a_training_state_and_refuses_bad_splits():
    import gymnasium as gym

    from dsd_bench.envs.libero_style import train_init_state

    env = gym.make("DSD/LIBERO-Goal-v0", task_id=7, obs_mode="state")
    _, info = env.reset(options={"init_state": 120, "split": "train"})
    assert (info["init_state"], info["init_split"]) == (120, "train")
    np.testing.assert_array_equal(env.unwrapped.data.qpos, train_init_state("goal", 7, 120))
    with pytest.raises(UnknownNameError, match=r"split: expected one of \['eval', 'train'\], received 'test'"):
        env.reset(options={"init_state": 0, "split": "test"})
    with pytest.raises(OutOfRangeError, match=r"init_state: expected an integer in 0..49 for split 'eval', "
                                              r"received 50"):
        env.reset(options={"init_state": 50})
    with pytest.raises(OutOfRangeError, match=r"init_state: expected an integer in 0, 1, ... for split 'train', "
                                              r"received -1"):
        env.reset(options={"init_state": -1, "split": "train"})
    env.close()


def test_demos_from_training_states_until_enough_succeed(tmp_path):
    from dsd_bench.demos.libero_style import generate_libero_dataset

    path, kept, tried = generate_libero_dataset(tmp_path, "goal", tasks=[7], split="train", successes_per_task=2,
                                                progress=False)
    gen = json.loads((path / "generation.json").read_text())
    assert kept == 2 and tried >= 2 and (gen["split"], gen["successes_per_task"]) == ("train", 2)
    with pytest.raises(OutOfRangeError, match="successes_per_task: .* needs split='train'"):
        generate_libero_dataset(tmp_path / "b", "goal", tasks=[7], successes_per_task=2, progress=False)


def test_demos_of_another_demo_seed_start_from_other_training_states(tmp_path):
    import minari

    from dsd_bench.demos.lighttrack import _minari_root
    from dsd_bench.demos.libero_style import generate_libero_dataset

    path, kept, _ = generate_libero_dataset(tmp_path, "goal", tasks=[7], split="train", successes_per_task=2,
                                            progress=False, first_state=10_000)
    assert kept == 2 and json.loads((path / "generation.json").read_text())["first_state"] == 10_000
    with _minari_root(path.parent):
        episodes = list(minari.load_dataset(path.name).iterate_episodes())
    assert [int(e.infos["init_state"][0]) for e in episodes] == [10_000, 10_001]
    path0, _, _ = generate_libero_dataset(tmp_path / "zero", "goal", tasks=[7], split="train", successes_per_task=1,
                                          progress=False)
    assert "first_state" not in json.loads((path0 / "generation.json").read_text())   # seed 0: as before
    with pytest.raises(OutOfRangeError, match="first_state: expected an integer >= 0, received -1"):
        generate_libero_dataset(tmp_path / "b", "goal", tasks=[7], split="train", successes_per_task=1,
                                progress=False, first_state=-1)


def _tiny_study(jobs: int, codecs=("BIN", "DSD-BIN"), seeds=1):
    """The whole study at toy size: one suite, demos of one task, two initial states, a few optimizer steps."""
    from dsd_bench.studies.libero import LiberoStudyConfig

    return LiberoStudyConfig(suites=["goal"], codecs=codecs, seeds=seeds, demos_per_task=2, states=2,
                             tasks=[7], jobs=jobs, env_overrides={"max_steps": 12},
                             train_overrides=dict(steps=4, batch_size=16, val_every=2, save_every=2, d_model=16,
                                                  chunk_len=8, horizon=4))


@pytest.fixture(scope="module")
def libero_smoke(tmp_path_factory):
    """The study of :func:`_tiny_study`, two policies side by side."""
    pytest.importorskip("torch")
    from dsd_bench.studies.libero import run_libero_study

    out = tmp_path_factory.mktemp("libero") / "study"
    doc = run_libero_study(_tiny_study(jobs=2), out, progress=False, log=lambda *a: None)
    return doc, out


def test_libero_study_end_to_end_smoke(libero_smoke):
    doc, out = libero_smoke
    assert doc["data"]["goal"]["kept"] == 2
    for name in ("BIN [argmax]", "BIN [median]", "DSD-BIN [argmax]", "DSD-BIN [median]"):
        cell = doc["table"]["methods"][name]["suites"]["goal"]
        assert cell["n"] == 10 * 2                  # ten tasks x two initial states
    assert {(r["b"], r["scope"]) for r in doc["table"]["comparisons"]} == {
        ("DSD-BIN [argmax]", "goal"), ("DSD-BIN [median]", "goal")}
    recs = [json.loads(x) for x in (out / "runs/goal/BIN/median/seed0/episodes.jsonl").read_text().splitlines()]
    assert sorted({r["init_state"] for r in recs}) == [0, 1] and len(recs) == 20
    summary = json.loads((out / "runs/goal/BIN/median/seed0/summary.json").read_text())
    assert summary["decode"] == "median"
    ck = json.loads((out / "checkpoints/goal/DSD-BIN/seed0/config.json").read_text())
    assert ck["state_keys"] == ["state", "objects"] and ck["train"]["pad"] == "mask"
    md = (out / "study.md").read_text()
    assert "| Method | Goal | Average |" in md and "DSD-BIN [argmax] vs. BIN [argmax]" in md
    assert (out / "success.png").read_bytes()[:4] == b"\x89PNG"
    # the codec ceiling: both codecs fitted on the 2 demos of task 7, replayed on 1 held-out one, 8-step chunks
    ceiling = json.loads((out / "ceiling.json").read_text())
    assert ceiling["request"]["chunk_len"] == 8 and ceiling["request"]["held_out"] == 1
    rows = ceiling["tables"]["libero-goal"]["rows"]
    assert [r["codec"] for r in rows] == ["none", "BIN", "DSD-BIN"] and all(r["n"] == 1 for r in rows)
    assert "## Codec ceiling (held-out demos)" in md and doc["ceiling"] in md
    # every job's CPU time (the 2-core budget whatever shares the cores), and the page's sum of it
    for p in doc["policies"]:
        assert p["train_cpu_seconds"] > 0 and set(p["eval_cpu_seconds"]) == {"argmax", "median"}
    total = sum(p["train_cpu_seconds"] + sum(p["eval_cpu_seconds"].values()) for p in doc["policies"])
    assert f"on 2 cores, {total / 120:.1f} min of wall time" in md


def test_libero_study_rerun_keeps_finished_work(libero_smoke, monkeypatch):
    from dsd_bench.studies.libero import run_libero_study

    doc, out = libero_smoke
    import dsd_bench.harness.runner as runner

    calls = []
    real_run = runner.run
    monkeypatch.setattr(runner, "run", lambda *a, **k: calls.append(a) or real_run(*a, **k))
    import dsd_bench.analysis.ceiling as ceiling_module

    monkeypatch.setattr(ceiling_module, "held_out_ceiling", lambda *a, **k: pytest.fail("ceiling measured again"))
    again = run_libero_study(_tiny_study(jobs=1), out, progress=False, log=lambda *a: None)
    assert again["table"] == doc["table"] and again["ceiling"] == doc["ceiling"]
    # the rerun found everything done: it keeps the times the first call recorded and adds its own wall time
    key = lambda p: (p["suite"], p["codec"], p["seed"])   # noqa: E731
    first = {key(p): p for p in doc["policies"]}
    for p in again["policies"]:
        assert p["eval_seconds"] == first[key(p)]["eval_seconds"] and None not in p["eval_seconds"].values()
        assert p["job_train_seconds"] == first[key(p)]["job_train_seconds"]
        assert (p["train_cpu_seconds"], p["eval_cpu_seconds"]) == (first[key(p)]["train_cpu_seconds"],
                                                                    first[key(p)]["eval_cpu_seconds"])
    assert again["wall_seconds"] >= doc["wall_seconds"]
    assert "every call of the command together" in (out / "study.md").read_text()


def test_a_cell_trained_by_a_call_that_died_before_its_record_keeps_its_training_cpu_seconds(libero_smoke, tmp_path):
    """A call stopped after a policy trained and before the study wrote its record (no study.json, no runs): the
    next call trains nothing and takes the training CPU seconds from the checkpoint."""
    import shutil

    from dsd_bench.studies.libero import run_libero_study

    doc, out = libero_smoke
    copy = tmp_path / "stopped"
    for part in ("checkpoints", "data"):
        shutil.copytree(out / part, copy / part)
    again = run_libero_study(_tiny_study(jobs=1), copy, progress=False, log=lambda *a: None)
    for p in again["policies"]:
        state = json.loads((copy / "checkpoints" / p["suite"] / p["codec"] / f"seed{p['seed']}" /
                            "trainer_state.json").read_text())
        assert p["job_train_seconds"] is None and p["train_cpu_seconds"] == round(state["train_cpu_seconds"], 1) > 0
        assert set(p["eval_cpu_seconds"]) == {"argmax", "median"}


def test_a_study_of_committed_runs_resumes_without_its_checkpoints_and_demos(libero_smoke, tmp_path, monkeypatch):
    """A study folder as git holds it (runs and study.json; checkpoints and demos are not committed): a rerun on
    a fresh machine trains nothing, generates nothing and plays nothing."""
    import shutil

    import dsd_bench.baselines.vla.train as train_module
    import dsd_bench.demos.libero_style as demos_module
    from dsd_bench.studies.libero import run_libero_study

    doc, out = libero_smoke
    copy = tmp_path / "committed"
    shutil.copytree(out / "runs", copy / "runs")
    shutil.copy(out / "study.json", copy / "study.json")
    refuse = lambda *a, **k: pytest.fail("a finished cell was trained, generated or played again")   # noqa: E731
    monkeypatch.setattr(train_module, "train", refuse)
    monkeypatch.setattr(demos_module, "generate_libero_dataset", refuse)
    import dsd_bench.harness.runner as runner

    monkeypatch.setattr(runner, "run", refuse)
    again = run_libero_study(_tiny_study(jobs=1), copy, progress=False, log=lambda *a: None)
    assert again["table"] == doc["table"] and again["data"] == doc["data"]
    assert not (copy / "checkpoints").exists() and not (copy / "data").exists()


def test_a_study_grown_by_a_seed_and_a_method_reuses_every_finished_cell(libero_smoke, monkeypatch):
    """Runs last on the smoke's folder: the first call's seed-0 cells are reused as they are, demo set 1 is new."""
    from dsd_bench.studies.libero import SEED_PROTOCOL, run_libero_study

    doc, out = libero_smoke
    kept = {p: p.read_bytes() for p in [out / "data/goal/study_data.json", *out.glob("runs/goal/*/*/seed0/*"),
                                        *out.glob("checkpoints/goal/*/seed0/*.json"),
                                        *out.glob("checkpoints/goal/*/seed0/model.safetensors")]}
    names = [p.name for p in kept]
    assert (names.count("episodes.jsonl"), names.count("trainer_state.json"), names.count("model.safetensors")) == (
        4, 2, 2)
    import dsd_bench.harness.runner as runner

    calls = []
    real_run = runner.run
    monkeypatch.setattr(runner, "run", lambda config, run_dir, **k: calls.append(str(run_dir)) or
                        real_run(config, run_dir, **k))
    grown = run_libero_study(_tiny_study(jobs=1, codecs=("BIN", "DSD-BIN", "DSD-BIN/w_min=1"), seeds=2), out,
                             progress=False, log=lambda *a: None)
    assert all(p.read_bytes() == b for p, b in kept.items())              # finished cells untouched
    assert sorted(c.split("/runs/")[1] for c in calls) == sorted(
        f"goal/{m}/{d}/seed{s}" for d in ("argmax", "median") for m, s in
        (("BIN", 1), ("DSD-BIN", 1), ("DSD-BIN+w_min=1", 0), ("DSD-BIN+w_min=1", 1)))
    # demo set 1: a folder of its own, from training state 10000 on; demo set 0 keeps its request
    assert grown["data"]["goal"] == doc["data"]["goal"] and "demo_seed" not in grown["data"]["goal"]["request"]
    assert grown["data"]["goal/seed1"]["request"]["demo_seed"] == 1
    (gen,) = (out / "data/goal/seed1").glob("*/generation.json")
    assert json.loads(gen.read_text())["first_state"] == 10_000
    ck = json.loads((out / "checkpoints/goal/DSD-BIN+w_min=1/seed1/config.json").read_text())["train"]
    assert (ck["codec"], ck["w_min"], ck["seed"]) == ("DSD-BIN", 1.0, 1)
    first = {(p["suite"], p["codec"], p["seed"]): p for p in doc["policies"]}
    for p in grown["policies"]:
        if (p["suite"], p["codec"], p["seed"]) in first:
            assert p["eval_seconds"] == first[p["suite"], p["codec"], p["seed"]]["eval_seconds"]
    rows = {(r["b"], r["a"]): r for r in grown["table"]["comparisons"]}
    assert set(rows) == {(f"{b} [{d}]", f"{a} [{d}]") for d in ("argmax", "median")
                         for b, a in (("DSD-BIN", "BIN"), ("DSD-BIN/w_min=1", "DSD-BIN"), ("DSD-BIN/w_min=1", "BIN"))}
    assert all((r["seeds"], r["interval"], r["n_pairs"]) == (2, "two-level", 40) for r in rows.values())
    assert grown["seed_protocol"] == SEED_PROTOCOL and grown["seeds"] == [0, 1]
    md = (out / "study.md").read_text()
    assert "## What a training seed varies" in md and "| goal/seed1 | 2 /" in md


def test_the_page_renders_a_cell_whose_first_evaluation_went_unrecorded(libero_smoke):
    """A study stopped after a cell's first evaluation finished but before the cell was recorded resumes with that
    evaluation's time unknown (None): the page sums the times it knows."""
    from dsd_bench.studies.libero import render_markdown

    doc, _ = libero_smoke
    p = {**doc["policies"][0], "eval_seconds": {"argmax": None, "median": 7.0}}
    md = render_markdown({**doc, "policies": [p]})
    assert f"| {p['suite']} | {p['codec']} | {p['seed']} |" in md and "| 7 |" in md

