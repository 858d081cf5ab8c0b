"""Per-task and overall blocks of a run's episode records (the ``summary.json`` layout).

One block per ``(suite, task_id)`` and one over all records, as LeRobot's
``eval_info.json`` has them. Every block holds ``n``, ``successes``,
``success_rate`` (pooled over episodes), its Wilson 95 % interval, the mean number
of steps and the count of each termination; blocks whose episodes carry a path
metric (LightTrack) also hold ``dtw_mean``/``dtw_best`` (minimum)/``dtw_std`` and
``score_mean``/``score_best`` (maximum) over the ``n_dtw`` episodes that have one,
and the same for the first lap of each episode (``first_lap_dtw_mean``/``_best``/
``_std``, ``first_lap_score_mean``/``_best`` over ``n_first_lap_dtw`` episodes;
``None`` for records written before episodes carried it).

A run's summary also holds ``environment`` (:func:`~dsd_bench.provenance.environment`:
versions, platform, CPU, BLAS of the call that wrote it) and ``environment_changes`` (how
that differs from the run's ``environment.json``, one line each; empty when it does not).

:func:`read_summary` reads a ``summary.json`` back: a JSON object whose episodes are
valid records (:func:`~dsd_bench.harness.records.check_record`) of the run the summary
describes (its ``settings_hash``, ``suite`` and ``policy``), else a
:class:`~dsd_bench.harness.records.RecordError` naming the file and the field.

>>> from dsd_bench.harness.records import make_record
>>> recs = [make_record(suite="lighttrack", task="triangle", task_id=0, episode=i, seed=i, success=i < 3,
...                     steps=100 + i, termination="success" if i < 3 else "safety_stop", dtw=0.01 * (i + 1),
...                     score=90.0 - 10 * i, first_lap_dtw=0.01 * (i + 1) - 0.001 * i,
...                     first_lap_score=91.0 - 10 * i) for i in range(4)]
>>> s = summarize(recs)
>>> t = s["tasks"][0]
>>> t["successes"], t["success_rate"], t["terminations"]["safety_stop"], t["dtw_best"], t["score_best"]
(3, 0.75, 1, 0.01, 90.0)
>>> s["overall"]["n"], round(s["overall"]["dtw_mean"], 4), round(s["overall"]["first_lap_dtw_mean"], 4)
(4, 0.025, 0.0235)
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from dsd_bench.harness.records import (TERMINATIONS, RecordError, RunMismatchError, check_record, check_same_run,
                                    settings_hash)
from dsd_bench.metrics.stats import wilson_interval

__all__ = ["summarize", "summary_document", "format_overall", "read_summary", "check_summary_run", "SCHEMA_VERSION",
           "SUMMARY_FILE"]

SUMMARY_FILE = "summary.json"
_META_STRINGS = ("suite", "policy", "codec", "command", "dsd_bench_version", "git_commit", "decode", "settings_hash",
                 "env_id")

SCHEMA_VERSION = 1
_RESERVED = ("schema_version", "episodes", "tasks", "overall")


def _mean(values):
    return float(np.mean(values)) if len(values) else None


def _block(records) -> dict:
    n = len(records)
    successes = sum(bool(r["success"]) for r in records)
    low, high = wilson_interval(successes, n)
    steps = [r["steps"] for r in records if r.get("steps") is not None]
    block = {
        "n": n,
        "successes": successes,
        "success_rate": successes / n,
        "wilson_low": low,
        "wilson_high": high,
        "mean_steps": _mean(steps),
        "terminations": {t: sum(r["termination"] == t for r in records) for t in TERMINATIONS},
    }
    dtw = [r["dtw"] for r in records if r.get("dtw") is not None]
    score = [r["score"] for r in records if r.get("score") is not None]
    lap_dtw = [r["first_lap_dtw"] for r in records if r.get("first_lap_dtw") is not None]
    lap_score = [r["first_lap_score"] for r in records if r.get("first_lap_score") is not None]
    if dtw or score or lap_dtw or lap_score:
        block.update({
            "n_dtw": len(dtw),
            "dtw_mean": _mean(dtw),
            "dtw_best": float(min(dtw)) if dtw else None,
            "dtw_std": float(np.std(dtw, ddof=1)) if len(dtw) > 1 else None,
            "n_first_lap_dtw": len(lap_dtw),
            "first_lap_dtw_mean": _mean(lap_dtw),
            "first_lap_dtw_best": float(min(lap_dtw)) if lap_dtw else None,
            "first_lap_dtw_std": float(np.std(lap_dtw, ddof=1)) if len(lap_dtw) > 1 else None,
            "score_mean": _mean(score),
            "score_best": float(max(score)) if score else None,
            "first_lap_score_mean": _mean(lap_score),
            "first_lap_score_best": float(max(lap_score)) if lap_score else None,
        })
    return block


def summarize(records) -> dict:
    """``{"tasks": [per-task blocks, sorted by (suite, task_id)], "overall": block}`` of a list of records."""
    records = list(records)
    if not records:
        raise RecordError("summarize: no episode records (is the results file empty?)")
    groups: dict[tuple, list] = {}
    for r in records:
        groups.setdefault((r.get("suite"), r["task_id"]), []).append(r)
    tasks = []
    for (suite, task_id), recs in sorted(groups.items(), key=lambda kv: (str(kv[0][0]), kv[0][1])):
        tasks.append({"suite": suite, "task_id": task_id, "task": recs[0].get("task"), **_block(recs)})
    suites = sorted({str(r.get("suite")) for r in records})
    return {"tasks": tasks, "overall": {"suite": suites[0] if len(suites) == 1 else None, **_block(records)}}


def summary_document(records, meta: dict) -> dict:
    """The ``summary.json`` document: ``{"schema_version": 1, **meta, "episodes", "tasks", "overall"}``.

    ``episodes`` are the records without their (long) ``path``; ``meta`` carries what
    produced the run (package version, git commit, env spec, codec, seeds, policy, suite)
    and may not use the keys this function writes.

    >>> from dsd_bench.harness.records import make_record
    >>> doc = summary_document([make_record(suite="s", task="t", task_id=0, episode=0, seed=0, success=True,
    ...                                     steps=3, termination="success", path=[[0, 0], [1, 1]])], {"policy": "p"})
    >>> list(doc), "path" in doc["episodes"][0]
    (['schema_version', 'policy', 'episodes', 'tasks', 'overall'], False)
    """
    clash = sorted(set(meta) & set(_RESERVED))
    if clash:
        raise RecordError(f"summary_document: meta may not set {clash}; those keys are written from the records")
    records = list(records)
    return {"schema_version": SCHEMA_VERSION, **meta,
            "episodes": [{k: v for k, v in r.items() if k != "path"} for r in records],
            **summarize(records)}


def format_overall(summary: dict) -> str:
    """One line per block of a summary: success rate with its Wilson interval, and the path metrics if any.

    DTW and Score are given as mean and best over the whole paths, then the mean over
    first laps (``first lap``), where the block has it.

    >>> from dsd_bench.harness.records import make_record
    >>> recs = [make_record(suite="s", task="t", task_id=0, episode=i, seed=i, success=i > 0, steps=5,
    ...                     termination="success" if i else "truncated") for i in range(4)]
    >>> print(format_overall(summarize(recs)))
    s task 0 (t): 3/4 = 75.0 % success (95 % Wilson CI 30.1-95.4 %)
    overall: 3/4 = 75.0 % success (95 % Wilson CI 30.1-95.4 %)
    >>> rec = make_record(suite="lighttrack", task="t", task_id=0, episode=0, seed=0, success=True, steps=5,
    ...                   termination="success", dtw=0.02, score=67.8, first_lap_dtw=0.015, first_lap_score=79.2)
    >>> print(format_overall(summarize([rec])).splitlines()[-1])
    overall: 1/1 = 100.0 % success (95 % Wilson CI 20.7-100.0 %);
    DTW x1e-2 mean 2.000, best 2.000, first lap 1.500; Score mean 67.80, best 67.80, first lap 79.20
    """
    def line(head, b):
        text = (f"{head}: {b['successes']}/{b['n']} = {100 * b['success_rate']:.1f} % success "
                f"(95 % Wilson CI {100 * b['wilson_low']:.1f}-{100 * b['wilson_high']:.1f} %)")
        if b.get("dtw_mean") is not None:
            text += f"; DTW x1e-2 mean {100 * b['dtw_mean']:.3f}, best {100 * b['dtw_best']:.3f}"
            if b.get("first_lap_dtw_mean") is not None:
                text += f", first lap {100 * b['first_lap_dtw_mean']:.3f}"
        if b.get("score_mean") is not None:
            text += f"; Score mean {b['score_mean']:.2f}, best {b['score_best']:.2f}"
            if b.get("first_lap_score_mean") is not None:
                text += f", first lap {b['first_lap_score_mean']:.2f}"
        return text

    lines = [line(f"{t['suite']} task {t['task_id']} ({t['task']})", t) for t in summary["tasks"]]
    return "\n".join(lines + [line("overall", summary["overall"])])


def _short(value, n: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def read_summary(source, *, check_run: bool = True) -> dict:
    """A run's summary (a ``summary.json`` path, its run directory, or the parsed document), checked.

    It must be a JSON object whose meta fields have their types and whose ``episodes``
    are valid records; with ``check_run`` also records of the run it describes
    (:func:`check_summary_run`). Raises :class:`~dsd_bench.harness.records.RecordError`
    (:class:`~dsd_bench.harness.records.RunMismatchError` for another run's records).
    """
    if not isinstance(source, (str, os.PathLike)):
        doc, name = source, "summary"
    else:
        path = Path(source)
        path = path / SUMMARY_FILE if path.is_dir() else path
        name = str(path)
        try:
            raw = path.read_bytes()
        except (OSError, ValueError) as exc:
            why = getattr(exc, "strerror", None) or exc
            raise RecordError(f"{path}: cannot read the summary ({why}); expected a run directory with "
                              f"{SUMMARY_FILE} (written by `dsd-bench run`) or that file") from None
        try:
            doc = json.loads(raw.decode("utf-8"))
        except (ValueError, RecursionError) as exc:
            raise RecordError(f"{path} is not valid JSON ({type(exc).__name__}: {_short(str(exc), 80)})") from None
    if not isinstance(doc, dict):
        raise RecordError(f"{name}: expected a JSON object (a run's summary), received {_short(doc)}")

    def bad(key, expected):
        return RecordError(f"{name} $.{key}: expected {expected}, received {_short(doc[key])}")

    for key in _META_STRINGS:
        if doc.get(key) is not None and not isinstance(doc[key], str):
            raise bad(key, "a string or null")
    t = doc.get("temperature")
    if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t)):
        raise bad("temperature", "a finite number or null")
    for key, expected in (("settings", "a JSON object (the run's run.json) or null"),
                          ("environment", "a JSON object (dsd_bench.provenance.environment()) or null")):
        if doc.get(key) is not None and not isinstance(doc[key], dict):
            raise bad(key, expected)
    episodes = doc.get("episodes")
    if episodes is not None and not isinstance(episodes, list):
        raise bad("episodes", "a list of episode records")
    for i, rec in enumerate(episodes or []):
        check_record(rec, f"{name} $.episodes[{i}]")
    if check_run:
        check_summary_run(doc, name)
    return doc


def check_summary_run(doc: dict, name: str = "summary") -> None:
    """Refuse a summary whose episodes are not all of the run it describes (:class:`RunMismatchError`).

    The run is the summary's ``settings_hash`` (which must be the hash of its
    ``settings``, where it has them), ``suite`` and ``policy``.
    """
    want = doc.get("settings_hash")
    settings = doc.get("settings")
    if settings is not None:
        own = settings_hash(settings)
        if want is not None and own != want:
            raise RunMismatchError(f"{name} $.settings_hash: {want!r} is not the hash of its settings, {own!r}")
        for key in ("suite", "policy"):
            if doc.get(key) is not None and settings.get(key) != doc[key]:
                raise RunMismatchError(f"{name} $.settings.{key}: {_short(settings.get(key))} where the summary "
                                       f"has {doc[key]!r}")
        want = own
    episodes = doc.get("episodes") or []
    check_same_run(episodes, {"suite": doc.get("suite"), "policy": doc.get("policy"), "settings_hash": want},
                   where=[f"{name} $.episodes[{i}]" for i in range(len(episodes))], run_source=name)
