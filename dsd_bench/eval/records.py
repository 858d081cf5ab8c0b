"""Episode records: one JSON object per finished episode in a JSONL file, flushed as it lands.

Every record holds (``None`` where a field is not defined for the suite)::

    suite, task, task_id, episode, seed, success, steps, termination,
    return, dtw, score, first_lap_dtw, first_lap_score, termination_rule,
    path, policy, codec, wall_time_s, init_state

``termination`` is one of :data:`TERMINATIONS` (how the episode ended).
LightTrack records also carry ``dtw``/``score`` of the whole executed path,
``first_lap_dtw``/``first_lap_score`` of its first lap (cut at the first return
to the start or at one reference lap of arc length: see
:class:`~dsd_bench.eval.suites.LightTrackScorer`), and ``termination_rule``, the
env's episode-end rule (``"coverage"`` or ``"paper"``). ``path`` is the executed
marker path in the camera image plane (LightTrack) as a list of ``[u, v]`` pairs.

>>> import tempfile, pathlib
>>> from dsd_bench.eval.records import RecordWriter, make_record, read_records
>>> out = pathlib.Path(tempfile.mkdtemp()) / "episodes.jsonl"
>>> with RecordWriter(out) as w:
...     w.write(make_record(suite="lighttrack", task="trace", task_id=0, episode=0, seed=1, success=True,
...                         steps=10, termination="success"))
>>> [r["seed"] for r in read_records(out)]
[1]
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from dsd_bench._io import write_json_atomic  # noqa: F401  (re-exported for the harness)
from dsd_bench.errors import DSDBenchError

__all__ = ["TERMINATIONS", "RECORD_FIELDS", "RecordError", "make_record", "read_records", "RecordWriter", "episode_key",
           "write_json_atomic"]

TERMINATIONS = ("success", "safety_stop", "terminated", "truncated")
RECORD_FIELDS = ("suite", "task", "task_id", "episode", "seed", "success", "steps", "termination", "return",
                 "dtw", "score", "first_lap_dtw", "first_lap_score", "termination_rule", "path", "policy", "codec",
                 "decode", "temperature", "wall_time_s", "init_state")


class RecordError(DSDBenchError, ValueError):
    """A results file holds a line that is not a valid episode record."""


def make_record(**fields) -> dict:
    """A record with every field of :data:`RECORD_FIELDS` (missing ones ``None``), validated."""
    unknown = sorted(set(fields) - set(RECORD_FIELDS))
    if unknown:
        raise RecordError(f"record: unknown fields {unknown}; expected a subset of {list(RECORD_FIELDS)}")
    rec = {k: fields.get(k) for k in RECORD_FIELDS}
    if rec["termination"] not in TERMINATIONS:
        raise RecordError(f"record: termination must be one of {TERMINATIONS}, received {rec['termination']!r}")
    for k in ("dtw", "score", "first_lap_dtw", "first_lap_score", "return"):
        if rec[k] is not None and not math.isfinite(rec[k]):
            rec[k] = None
    return rec


def episode_key(rec: dict) -> tuple:
    """What identifies an episode across runs and resumes: ``(task_id, episode, seed)``."""
    return (rec["task_id"], rec["episode"], rec["seed"])


def read_records(path) -> list[dict]:
    """All records of a JSONL file; a malformed line raises :class:`RecordError` naming its line number."""
    path = Path(path)
    records = []
    with open(path) as f:
        for lineno, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as exc:
                raise RecordError(f"{path}:{lineno}: not a valid JSON record ({exc.msg}); fix or delete that line "
                                  "(a run killed mid-write leaves a partial last line) and rerun with --resume") from exc
            missing = [k for k in ("task_id", "episode", "seed", "success", "termination") if k not in rec]
            if not isinstance(rec, dict) or missing:
                raise RecordError(f"{path}:{lineno}: record lacks fields {missing}")
            records.append(rec)
    return records


class RecordWriter:
    """Appends records to a JSONL file, one ``write`` + flush + fsync per record (nothing finished is lost)."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "a")

    def write(self, record: dict) -> None:
        self._f.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
