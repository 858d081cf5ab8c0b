"""A dsd-bench run as vla-eval's result files (``dsd-bench export RUN --format vla-eval --out DIR``).

vla-eval records a run in a SQLite file (``recording-<eval_id>.sqlite``: run and benchmark metadata, one row per
episode, optional step rows) and materializes it with ``vla_eval.results.export.export_db`` into
``<benchmark>_aggregate.json`` (per task its episodes and their metrics, the ``{agg}_{metric}`` aggregates, the
config) and one step JSONL per episode that has step rows. :func:`export_run` writes both through vla-eval's own
code: its ``RecordingStore`` and ``EpisodeRecorder`` write the SQLite file as its orchestrator would, and
``export_db`` writes the JSON, so ``vla-eval export --db DIR/recording-*.sqlite`` reproduces them.

What goes where: the benchmark is named as in ``examples/vla-eval/`` (:func:`~dsd_bench.interop.vla_eval.
benchmark_name`), its ``config`` is the vla-eval entry that plays the run again (the benchmark class of
:mod:`dsd_bench.interop.vla_eval`, ``episodes_per_task``, ``params: {seed, env_options, [suite]}``); each
record becomes an episode of task ``task`` (the instruction) with ``episode_id`` its episode, ``steps``,
``elapsed_sec`` its wall time, ``metrics`` its success, termination, return and seed (LightTrack: DTW and Score
of the whole path and the first lap, aggregated as means, and the marker path as step rows ``marker_uv``), and the
context vla-eval's runner keeps (``task_id``, ``episode_idx``, ``seed``, ``init_state``). ``server_info`` holds the
dsd-bench side: policy, codec, decoding, settings and their hash, version. The eval id is
``dsd-bench-<settings hash>``, so the same run always exports to the same files. Episodes that failed to run
(``failed.jsonl``) are not records and are not exported.

>>> import tempfile
>>> from pathlib import Path
>>> from dsd_bench.harness.config import Execution, RunConfig
>>> from dsd_bench.harness.runner import run
>>> out = Path(tempfile.mkdtemp())
>>> _ = run(RunConfig("bridge", "random", episodes=2, tasks=[0], env_options={"max_steps": 3}), out / "run",
...         execution=Execution(progress=False))
>>> (aggregate,) = export_run(out / "run", out / "vla-eval")
>>> aggregate["benchmark"], aggregate["num_episodes_total"], aggregate["mean_success"]
('dsd-bench-bridge', 2, 0.0)
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from dsd_bench.errors import MissingDependencyError, UsageError

try:
    from vla_eval import __version__ as VLA_EVAL_VERSION
    from vla_eval.config import EvalConfig
    from vla_eval.recording import DEFAULT_FILENAME_STEM, EpisodeRecorder, RecordingStore, db_path_for_eval
    from vla_eval.results.export import export_db
except ImportError as _exc:
    raise MissingDependencyError.needs("dsd-bench export --format vla-eval", "vla-eval", "vla-eval",
                                       detail=str(_exc)) from None

from dsd_bench.interop.vla_eval import LIBERO_STYLE_SUITES, benchmark_name

__all__ = ["export_run", "vla_eval_entry", "EXPORT_SID"]

EXPORT_SID = "dsd-bench-export"
"""the session id of every exported episode (vla-eval's is one per shard process)"""
_LIGHTTRACK_METRICS = ("dtw", "score", "first_lap_dtw", "first_lap_score")


def vla_eval_entry(settings: dict) -> dict:
    """The vla-eval ``benchmarks:`` entry that plays a run of ``settings`` (its ``run.json``) again.

    >>> vla_eval_entry({"suite": "libero-goal", "seed": 2, "episodes_per_task": 5, "env_overrides": {}})["params"]
    {'suite': 'goal', 'seed': 2, 'env_options': {}}
    """
    suite = settings["suite"]
    short = suite[len("libero-"):] if suite.startswith("libero-") else None
    if suite == "lighttrack":
        cls, params = "LightTrackBenchmark", {}
    elif suite == "bridge":
        cls, params = "BridgeBenchmark", {}
    elif short in LIBERO_STYLE_SUITES:
        cls, params = "LIBEROStyleBenchmark", {"suite": short}
    else:
        cls, params = "SuiteBenchmark", {"suite": suite}
    params.update(seed=settings.get("seed", 0), env_options=dict(settings.get("env_overrides") or {}))
    entry = {"benchmark": f"dsd_bench.interop.vla_eval:{cls}", "name": benchmark_name(suite),
             "episodes_per_task": settings["episodes_per_task"], "params": params}
    if settings.get("tasks") is not None:
        from dsd_bench.suites.suite import get_suite

        entry["tasks"] = [get_suite(suite).tasks[t] for t in settings["tasks"]]
    return entry


def _read_run(run_dir: Path) -> tuple[dict, list[dict], dict]:
    from dsd_bench.harness.records import read_records, read_settings
    from dsd_bench.harness.run_config import EPISODES_FILE, RUN_FILE, SUMMARY_FILE

    if not (run_dir / RUN_FILE).is_file() or not (run_dir / EPISODES_FILE).is_file():
        raise UsageError(f"RUN {str(run_dir)!r}: expected a dsd-bench run directory (run.json and episodes.jsonl, as "
                         "`dsd-bench run --out` writes), found none")
    settings = read_settings(run_dir / RUN_FILE)
    records = read_records(run_dir / EPISODES_FILE, settings=settings)
    if not records:
        raise UsageError(f"RUN {str(run_dir)!r}: episodes.jsonl holds no episode; expected at least one to export")
    try:
        summary = json.loads((run_dir / SUMMARY_FILE).read_text())
    except (OSError, ValueError):
        summary = {}
    return settings, records, summary if isinstance(summary, dict) else {}


def _check_out(out: Path, keep: set) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r}: expected a directory, received an existing file")
    others = sorted(p.name for p in out.iterdir() if p.name not in keep) if out.is_dir() else []
    if others:
        raise UsageError(f"--out {str(out)!r} holds other files ({others[:3]}); expected a new or empty directory, "
                         "or this run's earlier export")


def export_run(run_dir, out) -> list[dict]:
    """Write the run in ``run_dir`` as vla-eval's result files into ``out``; return vla-eval's aggregates (one).

    ``out`` must be new, empty, or hold this run's earlier export (replaced).
    """
    from dsd_bench import __version__
    from dsd_bench.harness.records import settings_hash

    run_dir, out = Path(run_dir), Path(out)
    settings, records, summary = _read_run(run_dir)
    entry = EvalConfig.from_dict(vla_eval_entry(settings))
    name = entry.resolved_name()
    eval_id = f"dsd-bench-{settings_hash(settings)}"
    db = db_path_for_eval(out, eval_id)
    _check_out(out, {db.name, f"{name}_aggregate.json", name})
    db.unlink(missing_ok=True)
    shutil.rmtree(out / name, ignore_errors=True)
    lighttrack = settings["suite"] == "lighttrack"
    metric_keys = {"success": "mean", **(dict.fromkeys(_LIGHTTRACK_METRICS, "mean") if lighttrack else {})}
    store = RecordingStore(db)
    try:
        store.set_run_metadata(eval_id, {})
        store.upsert_eval_metadata(eval_id, name, {
            "benchmark": name, "mode": entry.mode, "config": entry.to_dict(), "metric_keys": metric_keys,
            "harness_version": VLA_EVAL_VERSION,
            "server_info": {"exported_by": f"dsd-bench {__version__}", "run": str(run_dir.resolve()),
                            "policy": settings.get("policy"), "codec": summary.get("codec", settings.get("codec")),
                            "decode": summary.get("decode"), "temperature": summary.get("temperature"),
                            "settings": settings, "settings_hash": settings_hash(settings),
                            "action_spec": summary.get("action_spec")}})
        for rec in sorted(records, key=lambda r: (r["task_id"], r["episode"])):
            _write_episode(store, eval_id, name, rec, metric_keys, out)
        store.set_shard_complete(eval_id, 0, 1, complete=True)
    finally:
        store.close()
    return export_db(db, out)


def _write_episode(store, eval_id: str, name: str, rec: dict, metric_keys: dict, out: Path) -> None:
    status = "success" if rec["success"] else "fail"
    context = {"name": rec["task"], "suite": rec["suite"], "task_id": rec["task_id"], "episode_idx": rec["episode"],
               "seed": rec["seed"], **({"init_state": rec["init_state"]} if rec.get("init_state") is not None else {}),
               "task_idx": rec["task_id"]}
    recorder = EpisodeRecorder(
        store=store, sid=EXPORT_SID, eid=f"t{rec['task_id']}-e{rec['episode']}-s{rec['seed']}", eval_id=eval_id,
        output_dir=out, filename_stem=DEFAULT_FILENAME_STEM, context=context,
        filename_context={"benchmark_safe_name": name, "task_idx": rec["task_id"], "episode_id": rec["episode"]},
        record_step=rec.get("path") is not None)
    for uv in rec.get("path") or ():
        recorder.record_step(marker_uv=uv)
    metrics = {"success": rec["success"], "termination": rec["termination"], "return": rec.get("return"),
               "seed": rec["seed"], **{k: rec.get(k) for k in metric_keys if k != "success"}}
    recorder.close(status=status, metrics=metrics, task_name=rec["task"], episode_id=rec["episode"],
                   steps=rec.get("steps") or 0, elapsed_sec=float(rec.get("wall_time_s") or 0.0))
