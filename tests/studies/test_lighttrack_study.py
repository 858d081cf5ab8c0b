"""The LightTrack study, protocol v2: method names, comparisons, the table and a real end-to-end smoke run."""

import json

import numpy as np
import pytest

from dsd_bench.errors import UnknownNameError
from dsd_bench.studies import lighttrack as S


def test_method_names_parse_to_codec_and_training_overrides():
    assert S.parse_method("BIN") == ("BIN", {})
    assert S.parse_method("BIN[minmax]") == ("BIN[minmax]", {})
    assert S.parse_method("DSD-BIN/pad=zero/w_min=1") == ("DSD-BIN", {"pad": "zero", "w_min": 1.0})
    with pytest.raises(UnknownNameError, match="method 'RAW': codec: expected one of"):
        S.parse_method("RAW")
    with pytest.raises(UnknownNameError, match="termination: expected one of \\['coverage', 'paper'\\], received 'x'"):
        S.run_study(S.LighttrackStudyConfig(codecs=["BIN"], seeds=1, termination="x", demos="unused", ceiling=False),
                    "unused")
    with pytest.raises(UnknownNameError, match="expected options field=value with field in \\['degree', 'n_ctrl', 'pad', 'tau', 'w_min'\\]"
                                               ", received 'lr=3'"):
        S.parse_method("BIN/lr=3")
    from dsd_bench.tokenizers.decoding import DecodingError

    with pytest.raises(DecodingError, match="codec 'FAST' has non-ordinal tokens .* so 'median' does not apply"):
        S.run_study(S.LighttrackStudyConfig(codecs=["BIN", "FAST"], seeds=1, decodings=["argmax", "median"],
                                            demos="unused", ceiling=False), "unused")


def test_comparisons_pair_dsd_with_raw_and_variants_with_their_baseline():
    pairs = S.comparisons(S.STUDY_METHODS)
    assert ("DSD-BIN", "BIN") in pairs and ("DSD-BEAST", "BEAST") in pairs
    assert ("DSD-BIN/pad=zero", "BIN/pad=zero") in pairs
    assert ("BIN[minmax]", "BIN") in pairs and ("DSD-BIN/w_min=1", "DSD-BIN") in pairs
    assert ("DSD-BIN", "BIN[minmax]") in pairs and ("DSD-BIN/pad=zero", "BIN[minmax]") not in pairs
    assert S.raw_rivals("DSD-BIN", S.STUDY_METHODS) == ["BIN", "BIN[minmax]"]
    assert ("BIN/pad=zero", "BIN") in pairs and ("DSD-BIN/pad=zero", "DSD-BIN") in pairs
    assert all(a in S.STUDY_METHODS for _, a in pairs)


def _records(success, dtw):
    return [{"task_id": 0, "episode": e, "success": bool(s), "dtw": d, "first_lap_dtw": d, "score": 50.0,
             "termination": "success"} for e, (s, d) in enumerate(zip(success, dtw))]


def test_table_pairs_matched_trials_and_reports_power():
    recs = {"BIN @ argmax": {0: _records([0] * 10, [0.1] * 10), 1: _records([0] * 10, [0.1] * 10)},
            "DSD-BIN @ argmax": {0: _records([1] * 10, [0.05] * 10), 1: _records([1] * 5 + [0] * 5, [0.05] * 10)}}
    t = S.study_table(recs, ["BIN", "DSD-BIN"], ["argmax"], n_boot=500)
    row = next(r for r in t["comparisons"] if r["metric"] == "success")
    assert (row["b"], row["a"], row["n_pairs"], row["b_only"], row["a_only"]) == ("DSD-BIN @ argmax",
                                                                                 "BIN @ argmax", 20, 15, 0)
    assert row["difference"] == pytest.approx(0.75) and row["p_holm"] < 1e-3 and row["mde80"] > 0
    # two seeds: the two-level interval; per-seed differences 1.0 and 0.5, their SD by hand
    assert (row["interval"], row["seeds"], row["by_seed"]) == ("two-level", 2, {"0": 1.0, "1": 0.5})
    assert row["seed_sd"] == pytest.approx(np.sqrt(0.125))
    dtw = next(r for r in t["comparisons"] if r["metric"] == "dtw")
    assert dtw["difference"] == pytest.approx(-0.05)
    robust = {(r["dsd"], r["metric"]): r for r in t["robust"]}
    assert robust[("DSD-BIN", "success")]["significant_everywhere"]
    md = S.render_markdown({"command": "c", "setup": "s", "table": t})
    assert "| DSD-BIN @ argmax vs. BIN @ argmax | success | +75.00" in md
    assert f"| 2 x 10 (two-level) | {100 * np.sqrt(0.125):.2f} | {100 * row['mde80']:.2f} | 15 / 0 |" in md
    assert "two-level paired bootstrap (resample the training seeds, then the matched trials" in md


def test_a_tiny_study_runs_end_to_end_and_resumes(tmp_path):
    pytest.importorskip("torch")
    from dsd_bench.demos.lighttrack import generate_lighttrack_dataset

    demos = generate_lighttrack_dataset(tmp_path / "demos", n_speeds=2, reps=2, progress=False)
    config = S.LighttrackStudyConfig(codecs=["BIN", "DSD-BIN/pad=zero"], seeds=1, decodings=["argmax", "median"],
                                     episodes=2, demos=str(demos), jobs=1, ceiling=True,
                                     train_overrides={"steps": 6, "val_every": 3, "save_every": 3, "warmup_steps": 1,
                                                      "val_fraction": 0.25})
    doc = S.run_study(config, tmp_path / "study", progress=False, log=lambda *a: None)
    pol = doc["table"]["policies"]
    assert sorted(pol) == ["BIN @ argmax", "BIN @ median", "DSD-BIN/pad=zero @ argmax", "DSD-BIN/pad=zero @ median"]
    assert all(p["n"] == 2 for p in pol.values())
    cfg = json.loads((tmp_path / "study/checkpoints/DSD-BIN+pad=zero/seed0/config.json").read_text())
    assert cfg["train"]["pad"] == "zero" and cfg["train"]["trunk"] == "mlp"
    summary = json.loads((tmp_path / "study/runs/BIN/median/seed0/summary.json").read_text())
    assert summary["decode"] == "median" and summary["env_overrides"] == {"termination": "paper"}
    md = (tmp_path / "study" / "study.md").read_text()
    assert md.startswith("# LightTrack representation study") and "## Codec ceiling" in md
    assert "| DSD-BIN |" in doc["ceiling"] and "| none |" in doc["ceiling"]
    before = (tmp_path / "study/runs/BIN/argmax/seed0/episodes.jsonl").read_text()
    again = S.run_study(config, tmp_path / "study", progress=False, log=lambda *a: None)    # nothing left to do
    assert (tmp_path / "study/runs/BIN/argmax/seed0/episodes.jsonl").read_text() == before
    assert again["table"]["policies"] == pol
    assert np.isfinite([p["success"] for p in pol.values()]).all()


def test_cluster_bootstrap_resamples_seeds_then_starts():
    from dsd_bench.studies.common import cluster_bootstrap

    rng = np.random.default_rng(0)
    same = cluster_bootstrap(np.full(40, 0.25), np.repeat([0, 1, 2, 3], 10), n_boot=500)
    assert same == (0.25, 0.25, 0.25)
    # seeds that disagree widen the interval far beyond the trial-level one
    d = np.r_[rng.normal(1.0, 0.1, 30), rng.normal(-1.0, 0.1, 30)]
    _, lo, hi = cluster_bootstrap(d, np.repeat([0, 1], 30), n_boot=2000)
    assert lo < -0.9 and hi > 0.9
    # one cluster: the ordinary percentile bootstrap of the mean (brute-force oracle with numpy)
    d = rng.normal(0.3, 1.0, 200)
    _, lo, hi = cluster_bootstrap(d, np.zeros(200), n_boot=4000)
    boot = np.array([rng.choice(d, 200).mean() for _ in range(4000)])
    assert abs(lo - np.quantile(boot, 0.025)) < 0.05 and abs(hi - np.quantile(boot, 0.975)) < 0.05
