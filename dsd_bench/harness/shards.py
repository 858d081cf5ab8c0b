"""Shards of a run (``dsd-bench run --shard I/N``) and joining them (``dsd-bench merge``): the SLURM-array path.

A run's **manifest** is its list of episodes ``(task_id, episode, seed)`` over its
tasks (every task of the suite, or those of ``run --tasks``), in task, then episode
order (:func:`dsd_bench.harness.runner.episode_seeds`). Shard ``I`` of ``N``
(``0 <= I < N``, as ``$SLURM_ARRAY_TASK_ID`` with ``--array=0-(N-1)``) plays
manifest entries ``I, I + N, I + 2N, ...``: every episode lands in exactly one shard
and the shards of a multi-task suite share its tasks evenly. A shard is an ordinary
run directory (same ``run.json``, same settings hash); its summary says
``"shard": "I/N"``.

:func:`merge_runs` joins finished shards into one run directory whose
``run.json``, ``episodes.jsonl`` and ``summary.json`` are those of the unsharded run
(the summary's ``command`` is the merge's, and ``merged_from`` lists the shards, each
with its own ``environment``: shards may run on other machines). The merged
``environment`` is the first shard's, and ``environment_changes`` has a line
``"SHARD_DIR: numpy A (recorded) != B (now)"`` for each version in which a later
shard (``now``) differs from the first (``recorded``). It
refuses, with a :class:`MergeError` naming the directories, shards of different
settings or code (any summary field but the per-shard ones), an episode recorded
in two shards, a shard with episodes that failed to run or an unfinished one, a
record whose video is not in its shard, and a set of shards that misses episodes of
the manifest. The filmed episodes' videos (``run --video``) are copied to the same
paths under the merged directory.

>>> parse_shard("1/4")
(1, 4)
>>> shard_items([(0, e, 100 + e) for e in range(6)], 1, 4)
[(0, 1, 101), (0, 5, 105)]
>>> parse_shard("4/4")
Traceback (most recent call last):
...
dsd_bench.harness.shards.MergeError: --shard '4/4': expected I/N with integers 0 <= I < N (shard I of N, counted from 0)
"""

from __future__ import annotations

import shutil
from pathlib import Path

from dsd_bench.harness.records import RecordError, episode_key

__all__ = ["MergeError", "parse_shard", "shard_items", "merge_runs", "PER_SHARD_KEYS"]

PER_SHARD_KEYS = ("command", "shard", "failed_to_run", "policy_server", "environment", "environment_changes")
"""summary fields that may differ between the shards of one run (the rest must be equal)"""
_WRITTEN = ("schema_version", "episodes", "tasks", "overall", "merged_from")


class MergeError(RecordError):
    """Shards that cannot be joined into one run, or a ``--shard`` that is not ``I/N``."""


def parse_shard(shard) -> tuple[int, int]:
    """``(I, N)`` from ``"I/N"`` (or a pair), with ``0 <= I < N``; else :class:`MergeError`."""
    try:
        index, count = (shard.split("/") if isinstance(shard, str) else shard)
        index, count = int(index), int(count)
    except (TypeError, ValueError):
        index, count = -1, 0
    if not 0 <= index < count:
        raise MergeError(f"--shard {shard!r}: expected I/N with integers 0 <= I < N (shard I of N, counted from 0)")
    return index, count


def shard_items(manifest: list, index: int, count: int) -> list:
    """Shard ``index`` of ``count`` of a run's manifest: entries ``index, index + count, ...``."""
    return list(manifest[index::count])


def _read_shard(path: Path):
    from dsd_bench.harness.records import read_records, read_settings
    from dsd_bench.harness.run_config import EPISODES_FILE, RUN_FILE
    from dsd_bench.harness.summary import read_summary

    if not (path / RUN_FILE).is_file() or not (path / EPISODES_FILE).is_file():
        raise MergeError(f"{path}: expected a run directory written by `dsd-bench run` (run.json, episodes.jsonl, "
                         "summary.json)")
    settings = read_settings(path / RUN_FILE)
    records = read_records(path / EPISODES_FILE, settings=settings)
    summary = read_summary(path)
    if sorted(map(episode_key, summary.get("episodes") or [])) != sorted(map(episode_key, records)):
        raise MergeError(f"{path}: summary.json does not describe episodes.jsonl (the shard is unfinished or was "
                         "stopped): finish it with the same command and --resume")
    if summary.get("failed_to_run"):
        raise MergeError(f"{path}: {len(summary['failed_to_run'])} episodes failed to run (see its failed.jsonl): "
                         "play them with the shard's command and --resume, then merge")
    return settings, records, summary


def merge_runs(run_dirs, out, command: str | None = None) -> dict:
    """Join finished shards ``run_dirs`` into the run directory ``out``; return its summary (see the module doc)."""
    from dsd_bench._io import write_json_atomic
    from dsd_bench.harness.records import RecordWriter
    from dsd_bench.harness.run_config import EPISODES_FILE, RUN_FILE, SUMMARY_FILE, check_tasks
    from dsd_bench.harness.runner import episode_seeds
    from dsd_bench.suites.suite import get_suite
    from dsd_bench.harness.summary import summary_document
    from dsd_bench.provenance import environment_differences

    dirs = [Path(d) for d in run_dirs]
    out = Path(out)
    if not dirs:
        raise MergeError("merge: expected one or more run directories (the shards), received none")
    if len({d.resolve() for d in dirs}) != len(dirs):
        raise MergeError(f"merge: a run directory is given twice in {[str(d) for d in dirs]}")
    if out.resolve() in {d.resolve() for d in dirs}:
        raise MergeError(f"--out {str(out)!r} is one of the shards; expected a new directory")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise MergeError(f"--out {str(out)!r}: expected a new or empty directory, received one that holds files")
    shards = [(d, *_read_shard(d)) for d in dirs]
    first_dir, settings, _, first = shards[0]
    meta = {k: v for k, v in first.items() if k not in _WRITTEN and k not in PER_SHARD_KEYS}
    owner: dict = {}
    for d, s, records, summary in shards:
        if s != settings:
            diff = sorted(k for k in {**s, **settings} if s.get(k) != settings.get(k))
            theirs, ours = ({k: x.get(k) for k in diff} for x in (s, settings))
            raise MergeError(f"{d}: settings differ from {first_dir}'s in {diff} ({theirs} vs {ours}): shards of one "
                             "run share every setting")
        theirs = {k: v for k, v in summary.items() if k not in _WRITTEN and k not in PER_SHARD_KEYS}
        diff = sorted(k for k in {**theirs, **meta} if theirs.get(k) != meta.get(k))
        if diff:
            raise MergeError(f"{d}: summary fields {diff} differ from {first_dir}'s (another version, checkout or "
                             "env): shards of one run come from the same code and settings")
        for rec in records:
            key = episode_key(rec)
            if key in owner:
                raise MergeError(f"episode (task_id, episode, seed) = {key} is recorded in both {owner[key]} and {d}: "
                                 "overlapping shards (each episode belongs to one --shard I/N)")
            owner[key] = d
    n = settings["episodes_per_task"]
    # the run's own tasks (``run --tasks``, recorded in run.json), else every task of its suite
    tasks = check_tasks(get_suite(settings["suite"]), settings.get("tasks"))
    manifest = [(t, e, s) for t in tasks for e, s in enumerate(episode_seeds(settings["seed"], t, n))]
    missing = [k for k in manifest if k not in owner]
    if missing:
        given = [s.get("shard") or "unsharded" for _, _, _, s in shards]
        raise MergeError(f"merge: {len(missing)} of the run's {len(manifest)} episodes are in none of the shards "
                         f"(first: (task_id, episode, seed) = {missing[0]}; shards given: {given}): merge every "
                         "shard I/N of the run")
    videos = [(d / r["video"], r["video"]) for d, _, recs, _ in shards for r in recs if r.get("video")]
    gone = [str(src) for src, _ in videos if not src.is_file()]
    if gone:
        raise MergeError(f"merge: {len(gone)} videos the shards' records name are not there (first: {gone[0]}); "
                         "expected every shard's videos/ beside its episodes.jsonl")
    records = sorted((r for _, _, recs, _ in shards for r in recs), key=episode_key)
    out.mkdir(parents=True, exist_ok=True)
    for src, name in videos:   # the records keep their paths: each video goes to the same place under --out
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, out / name)
    write_json_atomic(out / RUN_FILE, settings)
    with RecordWriter(out / EPISODES_FILE) as writer:
        for rec in records:
            writer.write(rec)
    first_env = first.get("environment")
    summary = summary_document(records, {
        **meta, "command": command, "failed_to_run": [], "environment": first_env,
        # shards may run on other machines: each keeps its own environment, and the merge lists how they differ
        "environment_changes": [f"{d}: {line}" for d, _, _, s in shards[1:]
                                for line in environment_differences(first_env, s.get("environment") or first_env)],
        "merged_from": [{"run": str(d), "shard": s.get("shard"), "command": s.get("command"),
                         "environment": s.get("environment")} for d, _, _, s in shards]})
    write_json_atomic(out / SUMMARY_FILE, summary)
    return summary
