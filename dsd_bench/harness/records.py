"""Episode records: one JSON object per finished episode in a JSONL file, flushed as it lands.

Every record holds (``None`` where a field is not defined for the suite)::

    suite, task, task_id, episode, seed, success, steps, termination,
    return, dtw, score, first_lap_dtw, first_lap_score, termination_rule,
    path, policy, codec, wall_time_s, init_state

``termination`` is one of :data:`TERMINATIONS` (how the episode ended).
LightTrack records also carry ``dtw``/``score`` of the whole executed path,
``first_lap_dtw``/``first_lap_score`` of its first lap (cut at the first return
to the start or at one reference lap of arc length: see
:class:`~dsd_bench.suites.suite.LightTrackScorer`), and ``termination_rule``, the
env's episode-end rule (``"coverage"`` or ``"paper"``). ``path`` is the executed
marker path in the camera image plane (LightTrack) as a list of ``[u, v]`` pairs. A filmed episode's record
(``dsd-bench run --video``) also has ``video``, its MP4's path relative to the run directory; the others have no
such key, so a run records the same with and without videos but for it.

Records are self-describing: the harness writes ``settings_hash`` into each one, a
hash of the run's settings (:func:`settings_hash` of what ``run.json`` holds: suite,
env id, policy, codec, seed, episodes per task, env overrides, dataset, decoding), so a
record read into another run is refused (:class:`RunMismatchError`; records from
before the hash are matched by their ``suite`` and ``policy``). :func:`read_records`
checks every line: a JSON object with ``task_id``, ``episode``, ``seed`` (integers
>= 0), ``success`` (a boolean), ``termination`` and correctly typed optional fields,
else a :class:`RecordError` naming the line and the field.

>>> import tempfile, pathlib
>>> from dsd_bench.harness.records import RecordWriter, make_record, read_records
>>> out = pathlib.Path(tempfile.mkdtemp()) / "episodes.jsonl"
>>> with RecordWriter(out) as w:
...     w.write(make_record(suite="lighttrack", task="trace", task_id=0, episode=0, seed=1, success=True,
...                         steps=10, termination="success"))
>>> [r["seed"] for r in read_records(out)]
[1]
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

from dsd_bench._io import write_json_atomic  # noqa: F401  (re-exported for the harness)
from dsd_bench.errors import DSDBenchError

__all__ = ["TERMINATIONS", "RECORD_FIELDS", "RecordError", "RunMismatchError", "make_record", "read_records",
           "RecordWriter", "episode_key", "write_json_atomic", "settings_hash", "run_identity", "read_settings",
           "check_record", "check_same_run", "read_located_records", "truncated_tail", "drop_truncated_tail"]

TERMINATIONS = ("success", "safety_stop", "terminated", "truncated", "sim_unstable")
RECORD_FIELDS = ("suite", "task", "task_id", "episode", "seed", "success", "steps", "termination", "return",
                 "dtw", "score", "first_lap_dtw", "first_lap_score", "termination_rule", "path", "policy", "codec",
                 "decode", "temperature", "wall_time_s", "init_state", "settings_hash")
_KEY_FIELDS = ("task_id", "episode", "seed")
_REQUIRED = (*_KEY_FIELDS, "success", "termination")
_OPTIONAL_INT = ("steps",)
_OPTIONAL_NUMBER = ("return", "dtw", "score", "first_lap_dtw", "first_lap_score", "wall_time_s", "temperature")
_OPTIONAL_STR = ("suite", "task", "policy", "codec", "decode", "termination_rule", "settings_hash", "video")
_MAX_INT = 2 ** 63


class RecordError(DSDBenchError, ValueError):
    """A results file holds a line that is not a valid episode record."""


class RunMismatchError(RecordError):
    """Records belong to another run than the one they are read into (settings hash, suite or policy differ)."""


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


def settings_hash(settings: dict) -> str:
    """16 hex digits of the SHA-256 of a run's settings (``run.json``) as canonical JSON (sorted keys).

    Settings from before decoding was a setting decoded by argmax at temperature 1. ``env_id``
    (a setting since issue 28) has no default: settings from before it keep their hash, and
    :func:`~dsd_bench.harness.run_config.resumed_settings` resumes such runs without it. Versions
    are not settings (they are in the run's ``environment.json``), so they never enter the hash.

    >>> settings_hash({"suite": "lighttrack", "policy": "random", "seed": 0})
    'e73473795154ff7d'
    >>> settings_hash({"suite": "lighttrack", "env_id": "DSD/LightTrack-v0", "policy": "random", "seed": 0})
    'cd3493baf8b03677'
    >>> settings_hash({"seed": 0, "policy": "random", "suite": "lighttrack", "decode": "argmax"})
    'e73473795154ff7d'
    """
    if not isinstance(settings, dict):
        raise RecordError(f"run settings: expected a JSON object, received {type(settings).__name__}")
    full = {"decode": "argmax", "temperature": 1.0, **settings}
    try:
        text = json.dumps(full, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise RecordError(f"run settings: not JSON data ({exc})") from exc
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_identity(settings: dict) -> dict:
    """What every record of the run with ``settings`` shares: ``suite``, ``policy`` and ``settings_hash``."""
    return {"suite": settings.get("suite"), "policy": settings.get("policy"), "settings_hash": settings_hash(settings)}


def read_settings(path) -> dict:
    """A run's ``run.json``: its settings as a JSON object, else :class:`RecordError` naming the file."""
    path = Path(path)
    try:
        data = json.loads(path.read_bytes().decode())
    except (OSError, ValueError, RecursionError) as exc:
        raise RecordError(f"{path}: not a readable JSON file ({exc}); delete it to start the run over") from exc
    if not isinstance(data, dict) or not all(isinstance(data.get(k), str) for k in ("suite", "policy")):
        raise RecordError(f"{path}: expected a JSON object with 'suite' and 'policy' strings (the run's settings), "
                          f"received {_short(data)}")
    return data


def _short(value, n: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and 0 <= v < _MAX_INT


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_record(rec, where: str = "record") -> dict:
    """``rec`` if it is a valid episode record, else :class:`RecordError` naming ``where`` and the field."""
    if not isinstance(rec, dict):
        raise RecordError(f"{where}: expected a JSON object (one episode record), received {_short(rec)}")
    missing = [k for k in _REQUIRED if k not in rec]
    if missing:
        raise RecordError(f"{where}: record lacks fields {missing}")

    def bad(field, expected):
        return RecordError(f"{where}: field {field!r}: expected {expected}, received {_short(rec[field])}")

    for k in _KEY_FIELDS:
        if not _is_int(rec[k]):
            raise bad(k, "an integer >= 0")
    if not isinstance(rec["success"], bool):
        raise bad("success", "true or false")
    if not isinstance(rec["termination"], str) or rec["termination"] not in TERMINATIONS:
        raise bad("termination", f"one of {list(TERMINATIONS)}")
    for fields, ok, expected in ((_OPTIONAL_INT, _is_int, "an integer >= 0 or null"),
                                 (_OPTIONAL_NUMBER, _is_number, "a finite number or null"),
                                 (_OPTIONAL_STR, lambda v: isinstance(v, str), "a string or null"),
                                 (("path",), lambda v: isinstance(v, list), "a list of [u, v] pairs or null")):
        for k in fields:
            if rec.get(k) is not None and not ok(rec[k]):
                raise bad(k, expected)
    return rec


def check_same_run(records, run: dict | None = None, *, where=None, run_source: str = "run.json") -> None:
    """Refuse records of another run than ``run`` (:func:`run_identity`; ``None``: the records' first one).

    A record carrying a ``settings_hash`` must carry the run's; every record must have
    the run's ``suite`` and ``policy`` (where it has them). A key missing from ``run`` (or
    ``None``) is taken from the first record that has it. ``where[i]`` names record ``i`` in the message
    (default ``record i``). Raises :class:`RunMismatchError`.
    """
    records = list(records)
    where = [f"record {i}" for i in range(len(records))] if where is None else list(where)
    ref, source = dict(run or {}), {k: run_source for k, v in (run or {}).items() if v is not None}
    for key in ("suite", "policy", "settings_hash"):
        if ref.get(key) is None:
            i = next((i for i, r in enumerate(records) if r.get(key) is not None), None)
            if i is not None:
                ref[key], source[key] = records[i][key], where[i]
    for w, rec in zip(where, records):
        for key in ("suite", "policy", "settings_hash"):
            want, got = ref.get(key), rec.get(key)
            if want is None or got is None or got == want:   # None: a record that does not say
                continue
            what = "settings hash" if key == "settings_hash" else key
            hint = (" (seed, episodes, codec, decoding, env overrides or dataset differ)"
                    if key == "settings_hash" else "")
            raise RunMismatchError(f"{w}: a record of another run: {what} {got!r}, but the run it is read into "
                                   f"({source[key]}) has {want!r}{hint}")


def _lines(path: Path):
    """``(lineno, bytes)`` of each line, and whether the last one lacks its newline."""
    data = path.read_bytes()
    lines = data.split(b"\n")
    unterminated = lines[-1] != b""
    if not unterminated:
        lines.pop()
    return list(enumerate(lines, 1)), unterminated


def _parse(line: bytes):
    return json.loads(line.decode("utf-8"))


def truncated_tail(path) -> tuple[int, int] | None:
    """``(line number, bytes)`` of a truncated last line (no newline, not JSON: a write cut short), else ``None``."""
    path = Path(path)
    if not path.is_file():
        return None
    lines, unterminated = _lines(path)
    if not unterminated:
        return None
    lineno, line = lines[-1]
    try:
        _parse(line)
    except (ValueError, RecursionError):
        return lineno, len(line)
    return None


def drop_truncated_tail(path) -> tuple[int, int] | None:
    """Cut a truncated last line (see :func:`truncated_tail`) from the file; return what was cut, or ``None``."""
    tail = truncated_tail(path)
    if tail is not None:
        path = Path(path)
        with open(path, "r+b") as f:
            f.truncate(path.stat().st_size - tail[1])
            f.flush()
            os.fsync(f.fileno())
    return tail


def read_located_records(path, *, allow_truncated: bool = False) -> tuple[list[dict], list[str]]:
    """``(records, where)``: :func:`read_records` without the run checks, and ``path:line`` of each record."""
    path = Path(path)
    try:
        lines, unterminated = _lines(path)
    except OSError as exc:
        raise RecordError(f"{path}: cannot read the records ({exc})") from exc
    records, where = [], []
    for lineno, line in lines:
        if not line.strip():
            continue
        try:
            rec = _parse(line)
        except (ValueError, RecursionError) as exc:
            if allow_truncated and unterminated and lineno == len(lines):
                break
            msg = getattr(exc, "msg", None) or type(exc).__name__
            raise RecordError(f"{path}:{lineno}: not a valid JSON record ({msg}); fix or delete that line "
                              "(a run killed mid-write leaves a partial last line: --resume drops it)") from exc
        records.append(check_record(rec, f"{path}:{lineno}"))
        where.append(f"{path}:{lineno}")
    return records, where


def read_records(path, *, settings: dict | None = None, same_run: bool = False,
                 allow_truncated: bool = False) -> list[dict]:
    """All records of a JSONL file; a malformed line raises :class:`RecordError` naming its line number.

    ``settings`` (a run's ``run.json``): refuse records of another run (:func:`check_same_run`);
    ``same_run``: without ``settings``, refuse records that are not all of one run.
    ``allow_truncated``: skip a truncated last line (:func:`truncated_tail`), what a
    killed run leaves, instead of raising.
    """
    records, where = read_located_records(path, allow_truncated=allow_truncated)
    if settings is not None or same_run:
        check_same_run(records, None if settings is None else run_identity(settings), where=where)
    return records


class RecordWriter:
    """Appends records to a JSONL file, one ``write`` + flush + fsync per record (nothing finished is lost)."""

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "a+b")
        if self._f.tell() > 0:  # a last record without its newline: end it before appending
            self._f.seek(-1, os.SEEK_END)
            if self._f.read(1) != b"\n":
                self._f.write(b"\n")
        self.written = 0

    def write(self, record: dict) -> None:
        self._f.write((json.dumps(record, separators=(",", ":")) + "\n").encode())
        self._f.flush()
        os.fsync(self._f.fileno())
        self.written += 1

    def close(self) -> None:
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
