"""The RL study: its table against brute force, and the whole study at toy size."""

import json

import numpy as np
import pytest

from dsd_bench.studies.rl import PAIRS, method_table, render_markdown


def _records(rng, p, mean):
    return {s: [{"task_id": 0, "episode": e, "success": bool(rng.random() < p), "return": float(rng.normal(mean, .1)),
                 "dtw": float(rng.random())} for e in range(10)] for s in range(3)}


def test_table_against_brute_force():
    rng = np.random.default_rng(0)
    recs = {m: _records(rng, p, mu) for m, p, mu in [(("ppo", "raw"), .2, 0.1), (("ppo", "dsd"), .6, 0.3),
                                                     (("sac", "raw"), .5, 0.2)]}
    t = method_table(recs, n_boot=500)
    flat = [r for rs in recs[("ppo", "dsd")].values() for r in rs]
    cell = t["methods"]["ppo/dsd"]
    assert cell["success"]["successes"] == sum(r["success"] for r in flat) and cell["success"]["n"] == 30
    per_seed = [np.mean([r["return"] for r in recs[("ppo", "dsd")][s]]) for s in range(3)]
    assert cell["return_mean"] == pytest.approx(np.mean(per_seed))
    assert cell["return_sd_seeds"] == pytest.approx(np.std(per_seed, ddof=1))
    assert cell["dtw_mean"] == pytest.approx(np.mean([r["dtw"] for r in flat]))
    # only the PAIRS whose both methods ran; the difference is the mean over matched (seed, episode) trials
    assert [(c["b"], c["a"]) for c in t["comparisons"]] == [("ppo/dsd", "ppo/raw")]
    c = t["comparisons"][0]
    diffs = [b["return"] - a["return"] for s in range(3)
             for a, b in zip(recs[("ppo", "raw")][s], recs[("ppo", "dsd")][s])]
    assert c["return"]["difference"] == pytest.approx(np.mean(diffs)) and c["return"]["n_pairs"] == 30
    assert c["return"]["low"] <= c["return"]["difference"] <= c["return"]["high"]
    b_only = sum(b["success"] and not a["success"] for s in range(3)
                 for a, b in zip(recs[("ppo", "raw")][s], recs[("ppo", "dsd")][s]))
    assert c["success"]["b_only"] == b_only and 0 <= c["success"]["p"] <= 1
    assert len(PAIRS) == 3


def test_rl_study_at_toy_size(tmp_path):
    pytest.importorskip("stable_baselines3")
    from dsd_bench.baselines.rl.env import RLTask
    from dsd_bench.studies.rl import RLStudyConfig, run_rl_study

    tiny = {"ppo": {"steps": 64, "eval_every": 64, "hyper": {"n_steps": 64, "batch_size": 32, "n_epochs": 1}}}
    config = RLStudyConfig(seeds=2, tasks=(RLTask("lighttrack", max_steps=20),),
                           methods=(("ppo", "raw"), ("ppo", "dsd")), budgets=tiny, eval_episodes=2, jobs=1)
    doc = run_rl_study(config, tmp_path, progress=False, command="toy")
    t = doc["tasks"]["lighttrack-0"]
    assert t["methods"]["ppo/dsd"]["success"]["n"] == 4 and t["comparisons"][0]["return"]["n_pairs"] == 4
    assert json.loads((tmp_path / "study.json").read_text())["tasks"] == json.loads(json.dumps(doc["tasks"]))
    env = json.loads((tmp_path / "study.json").read_text())["environment"]
    assert env["packages"]["numpy"] and env["packages"]["stable_baselines3"] and env["packages"]["torch"]
    md = (tmp_path / "study.md").read_text()
    assert md == render_markdown(doc) and "| ppo/dsd vs ppo/raw |" in md
    assert (tmp_path / "curves_lighttrack-0.png").exists()
    again = run_rl_study(config, tmp_path, progress=False, command="toy")
    assert again["tasks"] == doc["tasks"]          # everything was finished: nothing was trained again
