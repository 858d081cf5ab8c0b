"""The LightTrack study's statistics, table and resumability (training and rollouts faked: milliseconds)."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from dsd_bench.studies.archive import lighttrack_v1 as S
from dsd_bench.errors import UnknownNameError


def _recs(dtws, scores, stop=()):
    return [{"dtw": d, "score": s, "success": s > 50, "termination": "safety_stop" if i in stop else "success"}
            for i, (d, s) in enumerate(zip(dtws, scores))]


def test_summarize_policy_skips_missing_dtw_and_counts_stops():
    s = S.summarize_policy(_recs([0.02, None, 0.01], [60.0, 0.0, 90.0], stop=(1,)))
    assert s["n"] == 3 and s["n_no_dtw"] == 1 and s["safety_stops"] == 1
    assert s["dtw_mean"] == pytest.approx(0.015) and s["dtw_best"] == 0.01
    assert s["score_mean"] == pytest.approx(50.0) and s["score_best"] == 90.0


def test_study_table_means_intervals_and_paired_deltas():
    per = {"BIN": {0: S.summarize_policy(_recs([0.03], [40.0])), 1: S.summarize_policy(_recs([0.02], [60.0]))},
           "DSD-BIN": {0: S.summarize_policy(_recs([0.02], [50.0])), 1: S.summarize_policy(_recs([0.01], [80.0]))}}
    t = S.study_table(per)
    assert t["BIN"]["score_mean"]["value"] == pytest.approx(50.0)
    assert t["BIN"]["score_mean"]["low"] <= 50.0 <= t["BIN"]["score_mean"]["high"]
    d = t["delta"]["DSD-BIN"]
    assert d["vs"] == "BIN"
    assert d["score_mean"]["value"] == pytest.approx(15.0)      # (10 + 20) / 2, paired by seed
    assert d["dtw_mean"]["value"] == pytest.approx(-0.01)
    md = S.render_markdown({"command": "dsd-bench study lighttrack", "setup": "setup", "codecs": ["BIN", "DSD-BIN"],
                            "table": t, "policies": [], "d_demo": 0.005})
    assert "| DSD-BIN | 1.500 [1.000, 2.000] |" in md           # DTW x1e-2 with the interval over seeds
    assert "Δ (vs. BIN) | +15.000" in md and "+9.230" in md      # our delta, then the paper's


def test_single_seed_has_no_interval():
    t = S.study_table({"BEAST": {0: S.summarize_policy(_recs([0.02], [70.0]))}})
    assert t["BEAST"]["score_mean"] == {"value": 70.0, "low": None, "high": None, "n_seeds": 1}


def test_unknown_codec_is_an_error(tmp_path):
    with pytest.raises(UnknownNameError, match="codecs: expected names among"):
        S.run_study(["BIN", "RAW"], 1, tmp_path)


def test_run_study_skips_trained_checkpoints_and_finished_evaluations(tmp_path, monkeypatch):
    import dsd_bench.baselines.vla.train as T
    import dsd_bench.harness.runner as R
    import dsd_bench.suites.suite as suites
    from dsd_bench.harness.records import make_record

    calls = {"train": [], "run": []}

    def fake_train(cfg, out, demos=None, progress=True, log=print):
        calls["train"].append((cfg.codec, cfg.seed, cfg.steps))
        return {"step": cfg.steps, "finished": True, "train_seconds": 1.0, "metrics": {}}

    def fake_run(config, out, resume, execution):
        calls["run"].append((config.policy, config.seed))
        episodes = config.episodes
        out.mkdir(parents=True, exist_ok=True)
        t = np.linspace(0, 1, 20)[:, None]
        with open(out / R.EPISODES_FILE, "w") as f:
            for e in range(episodes):
                rec = make_record(suite="lighttrack", task="trace", task_id=0, episode=e, seed=e, success=True,
                                  steps=20, termination="success", dtw=0.01 * (1 + e), score=80.0 - e,
                                  path=np.hstack([t, t ** 2]).tolist())
                f.write(json.dumps(rec) + "\n")
        (out / R.SUMMARY_FILE).write_text("{}")

    t = np.linspace(0, 1, 20)[:, None]
    scorer = SimpleNamespace(reference=np.hstack([t, t ** 2]), d_demo=0.005)
    monkeypatch.setattr(T, "train", fake_train)
    monkeypatch.setattr(R, "run", fake_run)
    real = suites.get_suite("lighttrack")
    fake_suite = SimpleNamespace(name=real.name, env_id=real.env_id, tasks=real.tasks,
                                 default_episodes=real.default_episodes, make_scorer=lambda task: scorer)
    monkeypatch.setattr(suites, "get_suite", lambda name: fake_suite)
    kw = dict(episodes=2, demos="unused", progress=False, log=lambda *a: None, train_overrides={"steps": 7})
    doc = S.run_study(["BIN", "DSD-BIN"], 2, tmp_path, **kw)
    assert calls["train"] == [("BIN", 0, 7), ("DSD-BIN", 0, 7), ("BIN", 1, 7), ("DSD-BIN", 1, 7)]
    assert len(calls["run"]) == 4 and all(seed == 0 for _, seed in calls["run"])   # matched evaluation seeds
    assert doc["table"]["delta"]["DSD-BIN"]["score_mean"]["value"] == 0.0
    assert {p.name for p in tmp_path.iterdir()} >= {"study.md", "study.json", "paths.png"}
    assert json.loads((tmp_path / "study.json").read_text())["environment"]["packages"]["numpy"]
    S.run_study(["BIN", "DSD-BIN"], 2, tmp_path, **kw)
    assert len(calls["run"]) == 4                       # finished evaluations are not rerun


def test_rollout_deltas_pair_by_seed_and_episode():
    def recs(vals):
        return [{"episode": e, "dtw": d, "score": s} for e, (d, s) in enumerate(vals)]

    records = {"BEAST": {0: recs([(0.02, 50.0), (None, 0.0)]), 1: recs([(0.03, 40.0)])},
               "DSD-BEAST": {0: recs([(0.01, 70.0), (0.02, 60.0)]), 1: recs([(0.02, 45.0)])}}
    d = S.rollout_deltas(records)["DSD-BEAST"]
    assert d["vs"] == "BEAST" and d["score"]["n_pairs"] == 3 and d["dtw"]["n_pairs"] == 2
    assert d["score"]["value"] == pytest.approx((20 + 60 + 5) / 3)
    assert d["dtw"]["value"] == pytest.approx(-0.01)
