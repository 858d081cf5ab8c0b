"""The settings of a ``dsd-bench run`` and the checks that guard its output directory.

A run directory holds ``run.json`` (the run's settings: suite, its gymnasium env id, policy,
codec, seed, episodes per task, env overrides, dataset, decoding, exactly as requested),
``episodes.jsonl`` (one record per finished episode, each carrying the
:func:`~dsd_bench.harness.records.settings_hash` of those settings), ``environment.json`` (the
versions, platform, CPU and BLAS the run started under, :func:`~dsd_bench.provenance.environment`)
and ``summary.json`` (which holds the environment of the call that wrote it, and
``environment_changes``, how it differs from ``environment.json``). Versions are not
settings: they stay out of ``run.json`` and its hash, so a run may be resumed on a patched
numpy; ``--resume`` prints one line per difference (:func:`record_environment`).

**The env id as a setting** (since issue 28): ``run.json`` names ``env_id``, so a suite whose
env changes version starts new runs under a new settings hash. Runs from before carry no
``env_id``; :func:`resumed_settings` resumes them under their old settings (without
``env_id``: :func:`~dsd_bench.harness.records.settings_hash` fills no default for it, so their
records keep their hash), as long as the suite still makes the env their ``summary.json``
names.
Before anything is written, :func:`previous_records` checks what the directory
already holds: with ``--resume`` the settings must equal ``run.json``'s, and every
record must belong to this run (its settings hash, or for records from before the
hash its suite and policy, and its ``(task_id, episode, seed)`` one of this run's
episodes, recorded once), with or without ``run.json``. A truncated last line (a
run killed while writing) is an unfinished episode: it is reported by
:func:`previous_records` and cut by :func:`drop_tail` once the run is known good,
then played again.
"""

from __future__ import annotations

import json
from pathlib import Path

from dsd_bench._io import write_json_atomic
from dsd_bench.errors import DSDBenchError
from dsd_bench.harness.records import (RecordError, RunMismatchError, check_same_run, drop_truncated_tail, episode_key,
                                    read_located_records, read_settings, run_identity, settings_hash, truncated_tail)
from dsd_bench.provenance import environment, environment_differences, git_commit  # noqa: F401  (re-exported)

__all__ = ["RunConfigError", "RUN_FILE", "EPISODES_FILE", "SUMMARY_FILE", "check_out_dir", "previous_records",
           "drop_tail", "recorded_codec", "recorded_decoding", "git_commit", "check_tasks", "ENVIRONMENT_FILE",
           "resumed_settings", "record_environment"]

RUN_FILE, EPISODES_FILE, SUMMARY_FILE, ENVIRONMENT_FILE = "run.json", "episodes.jsonl", "summary.json", \
    "environment.json"


class RunConfigError(DSDBenchError, ValueError):
    """An output directory holds a different run, or results already exist without ``--resume``."""


def check_out_dir(out: Path) -> None:
    """Refuse an ``--out`` that exists and is not a directory."""
    if out.exists() and not out.is_dir():
        raise RunConfigError(f"--out {str(out)!r}: expected a directory (new or a run's), received an existing file")


def check_tasks(suite, tasks) -> list[int]:
    """The sorted task ids a run plays: every task of ``suite`` for ``None``, else ``tasks`` checked.

    >>> from dsd_bench.suites.suite import get_suite
    >>> check_tasks(get_suite("libero-spatial"), [3, 1]), len(check_tasks(get_suite("libero-spatial"), None))
    ([1, 3], 10)
    """
    n = len(suite.tasks)
    if tasks is None:
        return list(range(n))
    if isinstance(tasks, (str, bytes)) or not hasattr(tasks, "__iter__"):
        raise RunConfigError(f"tasks: expected a list of task ids in 0..{n - 1}, received {tasks!r}")
    out = list(tasks)
    bad = [t for t in out if isinstance(t, bool) or not isinstance(t, int) or not 0 <= t < n]
    if not out or bad or len(set(out)) != len(out):
        raise RunConfigError(f"tasks: expected distinct task ids in 0..{n - 1} for suite {suite.name!r}, received "
                             f"{tasks!r}")
    return sorted(out)


def _normalized(settings: dict) -> dict:
    # runs from before decoding was a setting decoded by argmax
    return json.loads(json.dumps({"decode": "argmax", "temperature": 1.0, **settings}))


def _is_legacy(out: Path, config: dict) -> bool:
    """Whether ``out`` holds a run from before the env id was a setting: its ``run.json`` lacks ``env_id``, or
    (without ``run.json``) its records carry the hash of ``config`` without it."""
    if (out / RUN_FILE).exists():
        return "env_id" not in read_settings(out / RUN_FILE)
    if not (out / EPISODES_FILE).exists():
        return False
    legacy = settings_hash({k: v for k, v in config.items() if k != "env_id"})
    hashes = {r.get("settings_hash") for r in read_located_records(out / EPISODES_FILE, allow_truncated=True)[0]}
    return legacy in hashes and settings_hash(config) not in hashes


def _recorded_env_id(out: Path) -> str | None:
    try:
        env_id = json.loads((out / SUMMARY_FILE).read_text()).get("env_id")
    except (OSError, ValueError, AttributeError):
        return None
    return env_id if isinstance(env_id, str) else None


def resumed_settings(out: Path, config: dict, resume: bool) -> dict:
    """The settings a run goes on under: ``config`` (which names its ``env_id``), or, on ``--resume`` of a run
    from before the env id was a setting, ``config`` without ``env_id``, so that its records keep their hash.

    That migration holds only while the suite makes the env the run was played on (the ``env_id`` of its
    ``summary.json``, where it has one); else :class:`RunConfigError`.

    >>> import tempfile
    >>> resumed_settings(Path(tempfile.mkdtemp()), {"suite": "s", "policy": "p", "env_id": "E-v0"}, True)
    {'suite': 's', 'policy': 'p', 'env_id': 'E-v0'}
    """
    if not resume or "env_id" not in config or not _is_legacy(out, config):
        return config
    played = _recorded_env_id(out)
    if played not in (None, config["env_id"]):
        raise RunConfigError(f"{out / SUMMARY_FILE}: --resume of a run played on env {played!r}, but suite "
                             f"{config.get('suite')!r} now makes {config['env_id']!r}; expected the same env: "
                             "choose another --out")
    return {k: v for k, v in config.items() if k != "env_id"}


def record_environment(out: Path, resume: bool, log) -> list[str]:
    """Write ``out/environment.json`` (this process's :func:`~dsd_bench.provenance.environment`) for a new run, or
    one without it; on ``--resume`` keep the recorded one, ``log`` one line per difference and return them.

    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp())
    >>> record_environment(out, False, print), record_environment(out, True, print)
    ([], [])
    """
    path = out / ENVIRONMENT_FILE
    try:
        recorded = json.loads(path.read_text()) if resume else None
    except (OSError, ValueError):
        recorded = None
    if not isinstance(recorded, dict):
        write_json_atomic(path, environment())
        return []
    changes = environment_differences(recorded)
    for line in changes:
        log(f"{path}: --resume under another environment: {line}")
    return changes


def previous_records(out: Path, config: dict, resume: bool, planned: set) -> tuple[list[dict], tuple | None]:
    """``(records, tail)``: the records ``out`` holds for this run, all checked, and a truncated last line
    ``(line number, bytes)`` (``None`` if none); writes nothing.

    ``planned``: this run's ``(task_id, episode, seed)`` keys.
    """
    episodes_path, run_path = out / EPISODES_FILE, out / RUN_FILE
    if not episodes_path.exists():
        existing, where, tail = [], [], None
    else:
        tail = truncated_tail(episodes_path) if resume else None
        existing, where = read_located_records(episodes_path, allow_truncated=resume)
    if existing and not resume:
        raise RunConfigError(f"{episodes_path}: already holds {len(existing)} episodes; pass --resume to continue "
                             "that run or choose another --out")
    if resume and run_path.exists():
        previous = _normalized(read_settings(run_path))
        wanted = _normalized(config)
        if previous != wanted:
            diff = sorted(k for k in {**wanted, **previous} if previous.get(k) != wanted.get(k))
            raise RunConfigError(f"{run_path}: --resume with different settings {diff}: was {previous}")
    hint = "; --resume continues only the run that wrote these records: rerun its command or choose another --out"
    try:
        check_same_run(existing, run_identity(config), where=where, run_source="this run")
    except RunMismatchError as exc:
        raise RunMismatchError(f"{exc}{hint}") from None
    seen: dict = {}
    for w, rec in zip(where, existing):
        key = episode_key(rec)
        if key not in planned:
            raise RunMismatchError(f"{w}: episode (task_id, episode, seed) = {key} is not one of this run's "
                                   f"episodes ({config['episodes_per_task']} per task from run seed "
                                   f"{config['seed']}): a record of another run{hint}")
        if key in seen:
            raise RecordError(f"{w}: episode (task_id, episode, seed) = {key} is already recorded at {seen[key]}; "
                              "delete one of the two lines and rerun with --resume")
        seen[key] = w
    return existing, tail


def drop_tail(out: Path, tail, log) -> None:
    """Cut the truncated last line that :func:`previous_records` found, saying so in one line."""
    if tail is not None and drop_truncated_tail(out / EPISODES_FILE) is not None:
        log(f"{out / EPISODES_FILE}:{tail[0]}: dropped a truncated last line ({tail[1]} bytes, an episode cut short "
            "when the run stopped); that episode is played again")


def recorded_codec(codec, policy) -> str | None:
    """The codec name a run records: the requested one, else the policy's own (a checkpoint's), else ``None``."""
    if codec is not None:
        return getattr(codec, "name", codec)
    own = getattr(policy, "codec", None)
    name = own if isinstance(own, str) else getattr(own, "name", None)
    return name if isinstance(name, str) else None


def recorded_decoding(policy, decode: str, temperature: float) -> dict:
    """``{"decode", "temperature"}`` a run records for ``policy`` built with the requested decoding.

    The policy's own ``decode``/``temperature`` attributes when it has them; else the
    requested ones where they are not the defaults (a factory that took them); else
    ``"n/a"`` and ``None``: the policy decodes no tokens (scripted, random).
    """
    from dsd_bench.tokenizers.decoding import DECODINGS, NOT_APPLICABLE

    chosen = decode != DECODINGS[0] or temperature != 1.0
    d = getattr(policy, "decode", decode if chosen else NOT_APPLICABLE)
    t = getattr(policy, "temperature", temperature if chosen else None)
    return {"decode": str(d), "temperature": None if d == NOT_APPLICABLE or t is None else float(t)}
