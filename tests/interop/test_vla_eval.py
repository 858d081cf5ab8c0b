"""dsd-bench's suites as vla-eval benchmarks: vla-eval's own runner plays one episode of each, through the bridge,
against a policy served by `dsd-bench serve`, and records what `dsd-bench run` records."""

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("vla_eval")
pytest.importorskip("websockets")

from vla_eval import api  # noqa: E402
from vla_eval.benchmarks.base import StepBenchmark  # noqa: E402
from vla_eval.cli.config_loader import load_config  # noqa: E402
from vla_eval.recording import NullEpisodeRecorder  # noqa: E402

from dsd_bench.errors import MissingDependencyError, ShapeError, UnknownNameError  # noqa: E402
from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.records import read_records  # noqa: E402
from dsd_bench.harness.runner import run  # noqa: E402
from dsd_bench.interop.vla_eval import (BridgeBenchmark, LIBEROStyleBenchmark, LightTrackBenchmark,  # noqa: E402
                                        SuiteBenchmark, benchmark_name)
from dsd_bench.interop.vla_eval_server import DSDBenchModelServer  # noqa: E402
from dsd_bench.serving.serve import PolicyServer  # noqa: E402

CONFIGS = Path(__file__).resolve().parents[2] / "examples" / "vla-eval"
SUITES = ["lighttrack", "libero-spatial", "libero-object", "libero-goal", "libero-long", "bridge"]
MAX_STEPS = {"lighttrack": 60, "bridge": 30}   # the LIBERO-style ones: 40


def _vla_eval_episode(config: Path, url: str, out: Path, max_steps: int) -> dict:
    """One episode of task 0 by vla-eval's own runner (in this process, as `vla-eval run --no-docker` runs it)."""
    (result,) = api.run(config, server_url=url, output_dir=out, docker=False,
                        benchmark_overrides={"episodes_per_task": 1, "max_tasks": 1,
                                             "params": {"env_options": {"max_steps": max_steps}}})
    assert result["num_episodes_total"] == 1 and result["num_errors"] == 0, result
    (task,) = result["tasks"]
    (episode,) = task["episodes"]
    return {"aggregate": result, "task": task, "episode": episode}


def _dsd_bench_episode(suite: str, tmp_path: Path, max_steps: int) -> dict:
    config = RunConfig(suite, "scripted", episodes=1, tasks=[0], env_options={"max_steps": max_steps})
    run(config, tmp_path / "dsd-bench", execution=Execution(progress=False))
    (record,) = read_records(tmp_path / "dsd-bench" / "episodes.jsonl")
    return record


@pytest.mark.parametrize("suite", SUITES)
def test_vla_evals_runner_plays_an_episode_of_each_suite_against_dsd_bench_serve(suite, tmp_path):
    max_steps = MAX_STEPS.get(suite, 40)
    served = PolicyServer("scripted", suite, port=0).start()   # `dsd-bench serve`: openpi's protocol
    bridge = DSDBenchModelServer(served.url, suite)            # vla-eval's protocol -> that server
    try:
        with api.serve_background(bridge) as handle:
            got = _vla_eval_episode(CONFIGS / f"{suite}.yaml", handle.url, tmp_path / "vla-eval", max_steps)
    finally:
        bridge.close()
        served.stop()
    want = _dsd_bench_episode(suite, tmp_path, max_steps)
    metrics = got["episode"]["metrics"]
    assert got["aggregate"]["benchmark"] == benchmark_name(suite) and got["task"]["task"] == want["task"]
    assert (metrics["success"], got["episode"]["steps"], metrics["termination"], metrics["seed"]) == \
        (want["success"], want["steps"], want["termination"], want["seed"])
    assert metrics["return"] == want["return"] and got["aggregate"]["mean_success"] == float(want["success"])
    if suite == "lighttrack":   # the suite's metrics in the episode result, aggregated by vla-eval
        assert metrics["dtw"] == want["dtw"] and metrics["score"] == want["score"]
        assert got["aggregate"]["mean_dtw"] == round(want["dtw"], 4)
    assert list((tmp_path / "vla-eval").glob(f"{benchmark_name(suite)}_aggregate.json"))


def test_an_in_process_policy_behind_the_bridge_and_its_declared_spec_in_hello(tmp_path):
    bridge = DSDBenchModelServer("scripted", "lighttrack")
    with api.serve_background(bridge) as handle:
        got = _vla_eval_episode(CONFIGS / "lighttrack.yaml", handle.url, tmp_path / "v", 25)
    want = _dsd_bench_episode("lighttrack", tmp_path, 25)
    assert got["episode"]["metrics"]["dtw"] == want["dtw"] and got["episode"]["steps"] == want["steps"] == 25
    assert got["aggregate"]["server_info"]["action_spec"]["rotation"]["format"] == "euler_xyz"
    assert got["aggregate"]["server_info"]["model_server"] == "DSDBenchModelServer"


def test_the_committed_configs_name_the_classes_and_the_benchmarks_are_vla_evals_own():
    for suite in SUITES:
        (entry,) = load_config(str(CONFIGS / f"{suite}.yaml"))["benchmarks"]
        cls = importlib.import_module(entry["benchmark"].split(":")[0]).__dict__[entry["benchmark"].split(":")[1]]
        assert issubclass(cls, StepBenchmark) and entry["name"] == benchmark_name(suite)
        bench = cls(**entry["params"])
        assert bench.suite.name == suite
        bench.cleanup()


def test_episodes_use_dsd_bench_runs_seeds_initial_states_and_the_suites_metrics():
    bench = BridgeBenchmark(seed=3, env_options={"max_steps": 2})
    task = {**bench.get_tasks()[1], "episode_idx": 27}
    bench._task = task
    bench.reset(task)
    from dsd_bench.harness.runner import episode_seeds

    assert task["seed"] == episode_seeds(3, 1, 28)[27] and task["init_state"] == 27 % 25 and task["action_dim"] == 7
    assert bench.get_metadata()["max_episodes_per_task"] == 25 and bench.get_metric_keys() == {"success": "mean"}
    assert set(LightTrackBenchmark().get_metric_keys()) == {"success", "dtw", "score", "first_lap_dtw",
                                                            "first_lap_score"}
    bench.cleanup()


def test_a_chunk_or_a_wrong_width_is_refused_and_bad_suites_are_named():
    bench = LightTrackBenchmark(env_options={"max_steps": 3})
    task = {**bench.get_tasks()[0], "episode_idx": 0}
    bench._task, bench._recorder = task, NullEpisodeRecorder()
    bench.reset(task)
    bench.step({"actions": np.zeros((1, 7))})   # a one-step chunk is one action
    for bad, got in ((np.zeros((2, 7)), r"\(2, 7\)"), (np.zeros(6), r"\(6,\)"), (None, "None")):
        with pytest.raises(ShapeError, match=rf"^LightTrackBenchmark: expected one action of shape \(7,\) under "
                                             rf"'actions' .*received {got}$"):
            bench.step({"actions": bad})
    bench.cleanup()
    with pytest.raises(UnknownNameError, match=r"LIBEROStyleBenchmark: suite: expected one of \['spatial'"):
        LIBEROStyleBenchmark(suite="kitchen")
    with pytest.raises(UnknownNameError, match=r"SuiteBenchmark: suite: expected a registered dsd-bench suite"):
        SuiteBenchmark()
    with pytest.raises(UnknownNameError, match=r"suite: expected one of \[.*\], received 'nope'"):
        SuiteBenchmark("nope")
    assert LIBEROStyleBenchmark(suite="libero-long").suite.name == "libero-long"


def test_without_vla_eval_the_module_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "vla_eval.benchmarks.base", None)
    monkeypatch.delitem(sys.modules, "dsd_bench.interop.vla_eval")
    with pytest.raises(MissingDependencyError, match=r"^dsd_bench.interop.vla_eval needs vla-eval: pip install "
                                                     r"'dsd-bench\[vla-eval\]'"):
        importlib.import_module("dsd_bench.interop.vla_eval")
