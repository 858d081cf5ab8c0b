"""The Bridge co-training study: statistics against brute force / scipy, mixture samples, and an end-to-end smoke."""

import json

import numpy as np
import pytest
from scipy.stats import binomtest

from dsd_bench.studies import bridge_mix as B
from dsd_bench.errors import OutOfRangeError, UnknownNameError


def _records(success_by_task, seed_offset=0):
    """Harness-like records: ``success_by_task[t][e]`` is configuration ``e`` of task ``t``."""
    return [{"task_id": t, "episode": e, "success": bool(s)} for t, row in enumerate(success_by_task)
            for e, s in enumerate(row)]


def test_comparisons_family_dsd_vs_raw_then_mix_vs_bridge():
    assert B.comparisons(["BIN", "DSD-BIN"]) == [("DSD-BIN-mix", "BIN-mix"), ("DSD-BIN-bridge", "BIN-bridge"),
                                                  ("BIN-mix", "BIN-bridge"), ("DSD-BIN-mix", "DSD-BIN-bridge")]
    assert B.comparisons(["BIN"]) == [("BIN-mix", "BIN-bridge")]


def test_dsd_is_compared_with_every_raw_rival_and_each_gets_its_interaction():
    assert B.comparisons(["BIN", "BIN[minmax]", "DSD-BIN"]) == [
        ("DSD-BIN-mix", "BIN-mix"), ("DSD-BIN-mix", "BIN[minmax]-mix"),
        ("DSD-BIN-bridge", "BIN-bridge"), ("DSD-BIN-bridge", "BIN[minmax]-bridge"),
        ("BIN-mix", "BIN-bridge"), ("BIN[minmax]-mix", "BIN[minmax]-bridge"), ("DSD-BIN-mix", "DSD-BIN-bridge")]
    assert B.comparisons(["BIN[minmax]", "DSD-BIN"])[:2] == [("DSD-BIN-mix", "BIN[minmax]-mix"),
                                                              ("DSD-BIN-bridge", "BIN[minmax]-bridge")]
    rec = {"BIN-bridge": {0: _records([[1, 1, 0, 0]])}, "BIN-mix": {0: _records([[1, 0, 0, 0]])},
           "BIN[minmax]-bridge": {0: _records([[0, 0, 0, 0]])}, "BIN[minmax]-mix": {0: _records([[1, 1, 1, 1]])},
           "DSD-BIN-bridge": {0: _records([[0, 1, 0, 0]])}, "DSD-BIN-mix": {0: _records([[1, 1, 1, 0]])}}
    table = B.bridge_mix_table(rec, n_tasks=1, n_boot=500)
    by_pair = {(c["b"], c["a"]): c["difference"] for c in table["comparisons"]}
    assert by_pair[("DSD-BIN-mix", "BIN[minmax]-mix")] == pytest.approx(-25.0)
    assert by_pair[("DSD-BIN-bridge", "BIN[minmax]-bridge")] == pytest.approx(25.0)
    # co-training: DSD +50 points, BIN -25, BIN[minmax] +100
    assert [(i["dsd"], i["raw"], round(i["difference"], 6)) for i in table["interactions"]] == [
        ("DSD-BIN", "BIN", 75.0), ("DSD-BIN", "BIN[minmax]", -50.0)]


def test_table_rates_pairs_mcnemar_and_holm_against_brute_force():
    rng = np.random.default_rng(3)
    records = {}
    for m, p in (("BIN-bridge", 0.4), ("BIN-mix", 0.3), ("DSD-BIN-bridge", 0.45), ("DSD-BIN-mix", 0.6)):
        records[m] = {s: _records(rng.random((4, 6)) < p) for s in range(2)}
    t = B.bridge_mix_table(records, n_boot=2000)
    for m, by_seed in records.items():
        trials = [r for s in (0, 1) for r in by_seed[s]]
        assert t["methods"][m]["overall"] == pytest.approx(100 * np.mean([r["success"] for r in trials]))
        assert t["methods"][m]["n_per_task"] == [12, 12, 12, 12]
        for k in range(4):
            assert t["methods"][m]["tasks"][k] == pytest.approx(
                100 * np.mean([r["success"] for r in trials if r["task_id"] == k]))
    pvals = []
    for row in t["comparisons"]:
        a = np.array([r["success"] for s in (0, 1) for r in records[row["a"]][s]], float)
        b = np.array([r["success"] for s in (0, 1) for r in records[row["b"]][s]], float)
        assert row["n_pairs"] == 48
        assert row["difference"] == pytest.approx(100 * (b - a).mean())
        assert row["low"] <= row["difference"] <= row["high"]
        n01, n10 = int(((b == 1) & (a == 0)).sum()), int(((a == 1) & (b == 0)).sum())
        assert (row["b_only"], row["a_only"]) == (n01, n10)
        oracle = binomtest(n01, n01 + n10, 0.5).pvalue if n01 + n10 else 1.0
        assert row["p"] == pytest.approx(oracle, rel=1e-9)
        pvals.append(row["p"])
    order = np.argsort(pvals)
    m = len(pvals)
    running = 0.0
    for rank, i in enumerate(order):   # Holm step-down, written out
        running = max(running, min(1.0, (m - rank) * pvals[i]))
        assert t["comparisons"][i]["p_holm"] == pytest.approx(running)


def test_interaction_is_the_difference_of_cotraining_gains():
    rec = {"BIN-bridge": {0: _records([[1, 1, 0, 0]])}, "BIN-mix": {0: _records([[1, 0, 0, 0]])},
           "DSD-BIN-bridge": {0: _records([[0, 1, 0, 0]])}, "DSD-BIN-mix": {0: _records([[1, 1, 1, 0]])}}
    (i,) = B.bridge_mix_table(rec, n_tasks=1, n_boot=500)["interactions"]
    # DSD gains 2 of 4 (+50 points), BIN loses 1 of 4 (-25): +75
    assert (i["dsd"], i["raw"], i["n_trials"]) == ("DSD-BIN", "BIN", 4)
    assert i["difference"] == pytest.approx(75.0) and i["low"] <= 75.0 <= i["high"]
    assert B.bridge_mix_table({k: rec[k] for k in ("BIN-bridge", "BIN-mix")}, n_tasks=1)["interactions"] == []


def test_one_holm_family_over_every_decoding_and_the_decoding_comparisons():
    from dsd_bench.metrics.stats import holm

    rng = np.random.default_rng(5)
    by_dec = {d: {m: {0: _records(rng.random((4, 8)) < p)} for m, p in
                  (("BIN-bridge", 0.3), ("BIN-mix", 0.5), ("DSD-BIN-bridge", 0.4), ("DSD-BIN-mix", 0.7))}
              for d in ("argmax", "median")}
    t = B.study_tables(by_dec, n_boot=500)
    rows = [r for d in ("argmax", "median") for r in t["by_decoding"][d]["comparisons"]] + t["decoding_comparisons"]
    assert len(rows) == 4 + 4 + 4
    np.testing.assert_allclose([r["p_holm"] for r in rows], holm([r["p"] for r in rows]))
    row = t["decoding_comparisons"][1]
    assert (row["b"], row["a"]) == ("BIN-mix [median]", "BIN-mix [argmax]")
    b = np.array([r["success"] for r in by_dec["median"]["BIN-mix"][0]], float)
    a = np.array([r["success"] for r in by_dec["argmax"]["BIN-mix"][0]], float)
    assert row["difference"] == pytest.approx(100 * (b - a).mean()) and row["n_pairs"] == 32


def test_three_seeds_give_two_level_intervals_and_the_seed_spread_for_comparisons_and_the_interaction():
    from dsd_bench.studies.common import cluster_bootstrap

    rng = np.random.default_rng(11)
    rates = {"BIN-bridge": (0.4, 0.3, 0.5), "BIN-mix": (0.3, 0.3, 0.2), "DSD-BIN-bridge": (0.4, 0.5, 0.4),
             "DSD-BIN-mix": (0.7, 0.4, 0.6)}
    records = {m: {s: _records(rng.random((4, 5)) < p) for s, p in enumerate(r)} for m, r in rates.items()}
    t = B.bridge_mix_table(records, n_boot=2000)
    flags = {m: {s: np.array([r["success"] for r in records[m][s]], float) for s in range(3)} for m in records}
    for row in t["comparisons"]:
        means = [100 * (flags[row["b"]][s] - flags[row["a"]][s]).mean() for s in range(3)]
        assert (row["interval"], row["seeds"], row["n_pairs"]) == ("two-level", 3, 60)
        assert [row["by_seed"][str(s)] for s in range(3)] == pytest.approx(means)
        assert row["seed_sd"] == pytest.approx(np.std(means, ddof=1))
        d = np.concatenate([flags[row["b"]][s] - flags[row["a"]][s] for s in range(3)])
        _, low, high = cluster_bootstrap(d, np.repeat([0, 1, 2], 20), n_boot=2000)
        assert (row["low"], row["high"]) == pytest.approx((100 * low, 100 * high))
    (i,) = t["interactions"]
    gain = {s: (flags["DSD-BIN-mix"][s] - flags["DSD-BIN-bridge"][s]) - (flags["BIN-mix"][s] - flags["BIN-bridge"][s])
            for s in range(3)}
    means = [100 * gain[s].mean() for s in range(3)]
    assert (i["interval"], i["seeds"], i["n_trials"]) == ("two-level", 3, 60)
    assert i["difference"] == pytest.approx(np.mean(means)) and i["seed_sd"] == pytest.approx(np.std(means, ddof=1))
    _, low, high = cluster_bootstrap(np.concatenate([gain[s] for s in range(3)]), np.repeat([0, 1, 2], 20), n_boot=2000)
    assert (i["low"], i["high"]) == pytest.approx((100 * low, 100 * high))
    doc = {"command": "c", "setup": "s", "methods": list(records), "tables": B.study_tables({"argmax": records},
                                                                                          n_boot=200),
           "policies": [], "data": [], "seed_protocol": B.seed_protocol(0)}
    md = B.render_markdown(doc)
    assert "| 3 x 20 (two-level) |" in md and "(per matched trial, 3 x 20 (two-level))" in md
    assert "## What a training seed varies" in md and "the oxe5 mixture generated with seed 0 + s" in md


def test_table_pairs_only_matching_trials():
    a = {0: _records([[1, 0, 1]])}
    b = {0: _records([[1, 1]])}  # configuration 2 missing: 2 pairs
    t = B.bridge_mix_table({"BIN-bridge": a, "BIN-mix": b}, n_tasks=1, n_boot=200)
    (row,) = t["comparisons"]
    assert row["n_pairs"] == 2 and row["difference"] == pytest.approx(50.0) and row["b_only"] == 1


def test_study_rejects_bad_arguments(tmp_path):
    with pytest.raises(UnknownNameError, match="codecs: expected names among .* received 'BIM'"):
        B.run_bridge_mix_study(B.BridgeMixStudyConfig(codecs=["BIM"], seeds=1), tmp_path)
    with pytest.raises(OutOfRangeError, match=r"bridge_weight: expected a fraction in \(0, 1\), received 1.5"):
        B.run_bridge_mix_study(B.BridgeMixStudyConfig(codecs=["BIN"], seeds=1, bridge_weight=1.5), tmp_path)
    with pytest.raises(OutOfRangeError, match="configs: expected 1..25, received 0"):
        B.run_bridge_mix_study(B.BridgeMixStudyConfig(codecs=["BIN"], seeds=1, configs=0), tmp_path)
    with pytest.raises(OutOfRangeError, match=r"decodings: expected distinct decoding names, received \['argmax', "
                                              r"'argmax'\]"):
        B.run_bridge_mix_study(B.BridgeMixStudyConfig(codecs=["BIN"], seeds=1, decodings=["argmax", "argmax"]),
                               tmp_path)
    from dsd_bench.tokenizers.decoding import DecodingError

    with pytest.raises(DecodingError, match="codec 'FAST' has non-ordinal tokens .* so 'median' does not apply"):
        B.run_bridge_mix_study(B.BridgeMixStudyConfig(codecs=["FAST"], seeds=1), tmp_path)
    with pytest.raises(UnknownNameError, match=r"config: expected one of \['small', 'mlp', 'base'\], received 'huge'"):
        B.default_train_config("BIN", 0, "huge")


@pytest.fixture(scope="module")
def mixture(tmp_path_factory):
    from dsd_bench.demos.mixture import generate_mixture

    root = tmp_path_factory.mktemp("mix")
    generate_mixture(root, episodes=2, seed=0)
    return root


def test_mixture_samples_keep_stored_units_and_standardize_the_gripper(mixture):
    from dsd_bench.baselines.vla.mixture_samples import load_mixture_samples
    from dsd_bench.demos.mixture import OXE5, load_mixture_actions

    samples, factors = load_mixture_samples(mixture, chunk_len=4)
    assert list(samples.by_dataset()) == [d.name for d in OXE5]
    assert factors["taco_play"] == (0.01, 1.0) and factors["bridge"] == (1.0, 1.0)
    assert samples.states.shape[1] == 7 + 14 and samples.chunks.shape[1:] == (4, 7)
    assert set(np.unique(samples.chunks[..., 6])) <= {-1.0, 1.0}
    physical = load_mixture_actions(mixture)
    for spec in OXE5:
        first = samples.chunks[samples.by_dataset()[spec.name][0], 0]
        want = spec.to_stored(physical[spec.name][0][0])
        np.testing.assert_allclose(first[:6], want[:6])                      # stored units kept
        assert first[6] == physical[spec.name][0][0, 6]                        # gripper: -1 open, +1 closed
    eps = [np.unique(samples.episode[idx]) for idx in samples.by_dataset().values()]
    assert len(np.unique(np.concatenate(eps))) == sum(len(e) for e in eps)  # episode numbers run on


def test_mixture_samples_errors(tmp_path, mixture):
    from dsd_bench.baselines.vla.mixture_samples import load_mixture_samples
    from dsd_bench.baselines.vla.samples import DemosError

    with pytest.raises(DemosError, match="no mixture.json"):
        load_mixture_samples(tmp_path)
    with pytest.raises(DemosError, match=r"datasets: \['droid'\] are not in"):
        load_mixture_samples(mixture, ["bridge", "droid"])


def test_draw_probabilities_give_each_dataset_its_share():
    from dsd_bench.baselines.vla.samples import DemosError
    from dsd_bench.baselines.vla.train import _draw_probabilities

    groups = {"bridge": np.arange(0, 3), "viola": np.arange(3, 10)}
    p = _draw_probabilities(groups, 10, {"bridge": 1.0, "viola": 3.0})
    assert p[:3].sum() == pytest.approx(0.25) and np.allclose(p[3:], 0.75 / 7)
    assert _draw_probabilities(groups, 10, None) is None
    with pytest.raises(DemosError, match="expected one weight per training dataset"):
        _draw_probabilities(groups, 10, {"bridge": 1.0})
    with pytest.raises(OutOfRangeError, match="non-negative weights with a positive sum"):
        _draw_probabilities(groups, 10, {"bridge": -1.0, "viola": 1.0})


def _tiny_study(jobs: int, seeds: int = 1) -> B.BridgeMixStudyConfig:
    """The whole study at toy size: 2 tries per dataset, 2 optimizer steps, 1 configuration per task."""
    return B.BridgeMixStudyConfig(codecs=["BIN", "DSD-BIN"], seeds=seeds, episodes_per_dataset=2, configs=1, jobs=jobs,
                                  workers=1, train_overrides=dict(steps=2, batch_size=8, val_every=2, save_every=2,
                                                                  d_model=16, n_heads=2, n_layers=1))


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """The study of :func:`_tiny_study`, two policies side by side."""
    pytest.importorskip("torch")
    out = tmp_path_factory.mktemp("study") / "study"
    doc = B.run_bridge_mix_study(_tiny_study(jobs=2), out, progress=False, log=lambda *a: None)
    return doc, out


def test_study_end_to_end_smoke(smoke):
    doc, out = smoke
    assert doc["methods"] == ["BIN-bridge", "BIN-mix", "DSD-BIN-bridge", "DSD-BIN-mix"]
    assert doc["decodings"] == ["argmax", "median"] and doc["version"] == 2
    assert {d["seed"] for d in doc["data"]} == {0} and doc["seed_protocol"] == B.seed_protocol(0)
    assert (out / "data" / "mixture.json").exists() and not (out / "data" / "seed1").exists()
    for table in doc["tables"]["by_decoding"].values():
        for m in doc["methods"]:
            row = table["methods"][m]
            assert row["n"] == 4 and row["n_per_task"] == [1, 1, 1, 1]
        assert [(c["b"], c["a"]) for c in table["comparisons"]] == B.comparisons(["BIN", "DSD-BIN"])
    assert [(c["b"], c["a"]) for c in doc["tables"]["decoding_comparisons"]] == [
        (B.decoded(m, "median"), B.decoded(m, "argmax")) for m in doc["methods"]]
    cfg = json.loads((out / "checkpoints/BIN-mix/seed0/config.json").read_text())["train"]
    assert (cfg["pad"], cfg["trunk"], cfg["val_fraction"], cfg["patience"]) == ("mask", "transformer", 0.1, 0)
    for d in ("argmax", "median"):
        summary = json.loads((out / f"runs/BIN-mix/{d}/seed0/summary.json").read_text())
        assert summary["decode"] == d
    ck = json.loads((out / "checkpoints/DSD-BIN-mix/seed0/config.json").read_text())
    assert ck["dataset"] == "bridge" and len(ck["datasets"]) == 5 and ck["state_keys"] == ["state", "objects"]
    assert json.loads((out / "checkpoints/BIN-bridge/seed0/config.json").read_text())["datasets"] == ["bridge"]
    md = (out / "study.md").read_text()
    assert "| DSD-BIN-mix vs. BIN-mix |" in md and "| Method | Carrot | Spoon | Stack | Eggplant | Overall |" in md
    assert (out / "success.png").stat().st_size > 0
    recs = [json.loads(x) for x in (out / "runs/BIN-mix/median/seed0/episodes.jsonl").read_text().splitlines()]
    assert [r["init_state"] for r in recs] == [0, 0, 0, 0]


def test_study_rerun_keeps_finished_work(smoke, monkeypatch):
    doc, out = smoke
    import dsd_bench.harness.runner as runner

    def no_eval(*a, **k):
        raise AssertionError("a finished evaluation was rerun")

    monkeypatch.setattr(runner, "run", no_eval)
    again = B.run_bridge_mix_study(_tiny_study(jobs=1), out, progress=False, log=lambda *a: None)
    assert again["tables"] == doc["tables"]


def test_a_folder_of_finished_runs_alone_trains_nothing_and_keeps_the_training_records(smoke, tmp_path, monkeypatch):
    """As the committed runs on a fresh machine: no checkpoints, no mixture."""
    import shutil

    doc, out = smoke
    copy = tmp_path / "study"
    shutil.copytree(out, copy, ignore=lambda d, names: [n for n in names if n in ("checkpoints", "data")])

    def refuse(*a, **k):
        raise AssertionError("a policy with finished evaluations was trained again, or its mixture generated")

    monkeypatch.setattr(B, "_train_job", refuse)
    monkeypatch.setattr(B, "_mixture", refuse)
    again = B.run_bridge_mix_study(_tiny_study(jobs=1), copy, progress=False, log=lambda *a: None)
    assert again["tables"] == doc["tables"] and again["data"] == doc["data"]
    kept = ("method", "seed", "decoding", "n", "success_rate", "train_seconds", "steps", "best", "final_metrics")
    assert [{k: p[k] for k in kept} for p in again["policies"]] == [{k: p[k] for k in kept} for p in doc["policies"]]
    assert not (copy / "checkpoints").exists()


def test_cotrained_policy_decodes_with_the_target_and_needs_its_state_keys(smoke):
    from dsd_bench.baselines.vla.policy import load_checkpoint_policy
    from dsd_bench.errors import ShapeError

    _, out = smoke
    policy = load_checkpoint_policy(out / "checkpoints/BIN-mix/seed0")
    assert policy.target == "bridge" and len(policy.codec.datasets) == 5
    obs = {"state": np.zeros(7, np.float32), "objects": np.zeros(14, np.float32), "instruction": "put the carrot"}
    tokens = policy.predict_tokens([obs])
    np.testing.assert_array_equal(policy.act(obs), policy.codec.decode(tokens, dataset="bridge")[0][:5])
    with pytest.raises(ShapeError, match=r"state input needs \['state', 'objects'\]; received keys"):
        policy.act({"state": obs["state"], "instruction": "put the carrot"})


def test_cli_reports_bad_arguments(capsys, tmp_path):
    from dsd_bench.cli import main

    assert main(["study", "bridge-mix", "--configs", "26", "--out", str(tmp_path), "--quiet"]) == 2
    assert "configs: expected 1..25, received 26" in capsys.readouterr().err
    assert main(["study", "bridge-mix", "--bridge-weight", "0", "--out", str(tmp_path), "--quiet"]) == 2
    assert "bridge_weight: expected a fraction in (0, 1), received 0.0" in capsys.readouterr().err


def test_a_study_grown_by_a_seed_reuses_seed_zero_and_trains_seed_one_on_a_mixture_of_its_own(smoke, monkeypatch):
    """Runs last on the smoke's folder."""
    doc, out = smoke
    kept = {p: p.read_bytes() for p in [*out.glob("runs/*/*/seed0/*"), *out.glob("checkpoints/*/seed0/*.json"),
                                        *(out / "data").glob("*.json")]}
    assert [p.name for p in kept].count("episodes.jsonl") == 4 * 2
    import dsd_bench.harness.runner as runner

    calls = []
    real_run = runner.run
    monkeypatch.setattr(runner, "run", lambda config, run_dir, **k: calls.append(str(run_dir)) or
                        real_run(config, run_dir, **k))
    grown = B.run_bridge_mix_study(_tiny_study(jobs=1, seeds=2), out, progress=False, log=lambda *a: None)
    assert all(p.read_bytes() == b for p, b in kept.items())
    assert sorted(c.split("/runs/")[1] for c in calls) == sorted(f"{m}/{d}/seed1" for m in doc["methods"]
                                                                 for d in ("argmax", "median"))
    assert json.loads((out / "data/seed1/study_generation.json").read_text()) == {"episodes": 2, "seed": 1}
    from dsd_bench.demos.content import recorded_content
    from dsd_bench.demos.mixture import OXE5, dataset_id

    for spec in OXE5:       # every dataset's tries differ between the demo seeds
        assert (recorded_content(out / "data" / dataset_id(spec))["sha256"]
                != recorded_content(out / "data/seed1" / dataset_id(spec))["sha256"])
    assert [d for d in grown["data"] if d["seed"] == 0] == doc["data"]
    ck = json.loads((out / "checkpoints/BIN-mix/seed1/config.json").read_text())["train"]
    assert ck["seed"] == 1
    for table in grown["tables"]["by_decoding"].values():
        assert all((c["seeds"], c["interval"], c["n_pairs"]) == (2, "two-level", 8) for c in table["comparisons"])
