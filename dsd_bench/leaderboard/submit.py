"""Making a submission from a run: its results, per-episode outcomes and provenance.

:func:`make_submission` reads a run's ``summary.json`` (and the ``run.json`` beside
it), recomputes the per-task and overall blocks from the episode records, and
records where the numbers came from (``provenance``): the run's settings (what
``dsd-bench leaderboard verify`` re-runs), the sum of its episodes' wall times, and
for a checkpoint policy the SHA-256 of the files it loads (:func:`checkpoint_files`)
and the command that rebuilds them, and the environment the run's summary records
(``provenance.environment``: versions, platform, CPU, BLAS; absent for runs from before
it was recorded). A new submission is ``reported``; ``verify
--record`` makes it ``reproduced``.

>>> import tempfile, pathlib
>>> ck = pathlib.Path(tempfile.mkdtemp())
>>> _ = (ck / "config.json").write_text('{"format": "my-format"}')
>>> _ = (ck / "weights.bin").write_bytes(b"w")
>>> sorted(checkpoint_files(ck))
['config.json', 'weights.bin']
"""

from __future__ import annotations

import datetime
import json
import os
from pathlib import Path

from dsd_bench._io import sha256_file
from dsd_bench.harness.summary import summarize
from dsd_bench.leaderboard.schema import (DEFAULT_DIR, SCHEMA_VERSION, SubmissionError, files_digest, policy_kind,
                                          slugify, validate_submission)

__all__ = ["make_submission", "submit", "checkpoint_files", "checkpoint_block", "sha256_file"]

_RESULT_KEYS = ("n", "successes", "success_rate", "wilson_low", "wilson_high", "mean_steps", "safety_stops", "n_dtw",
                "dtw_mean", "dtw_best", "score_mean", "score_best")
_DEFAULT_DECODE = "argmax"
_CHECKSUMS_KEY = "sha256"




def checkpoint_files(path) -> dict:
    """``{file name: SHA-256 of its bytes}`` of the files a checkpoint directory's policy loads.

    Those its ``config.json`` lists under ``"sha256"`` when it does (the reference VLA
    records its weights, codec, statistics and config there), else every regular file
    at the top of the directory whose name does not start with ``.``.
    """
    path = Path(path)
    if not path.is_dir():
        raise SubmissionError(f"checkpoint {str(path)!r}: expected a checkpoint directory, found none")
    names = None
    try:
        listed = json.loads((path / "config.json").read_text()).get(_CHECKSUMS_KEY)
        if isinstance(listed, dict) and listed:
            names = sorted(str(k) for k in listed)
    except (OSError, ValueError, AttributeError):
        names = None
    if names is None:
        names = sorted(p.name for p in path.iterdir() if p.is_file() and not p.name.startswith("."))
    missing = [n for n in names if "/" in n or not (path / n).is_file()]
    if missing or not names:
        found = f"missing {missing}" if missing else "found none"
        raise SubmissionError(f"checkpoint {str(path)!r}: expected the files it loads, {found}")
    return {n: sha256_file(path / n) for n in names}


def checkpoint_block(policy: str, rebuild: dict | None = None) -> dict:
    """The ``provenance.checkpoint`` block of a checkpoint policy: its files' hashes when the directory is here
    (``null`` when it is not), its format and ``rebuild`` (``{"command", "seed", "git_commit"}`` or ``None``)."""
    path = Path(policy)
    files = checkpoint_files(path) if path.is_dir() else None
    fmt = None
    if files is not None:
        try:
            fmt = json.loads((path / "config.json").read_text()).get("format")
        except (OSError, ValueError, AttributeError):
            fmt = None
    if rebuild is not None:
        rebuild = {"command": rebuild["command"], "seed": rebuild.get("seed"), "git_commit": rebuild.get("git_commit")}
    return {"path": policy, "format": fmt if isinstance(fmt, str) else None,
            "sha256": None if files is None else files_digest(files), "files": files, "rebuild": rebuild}


def _load_summary(summary_or_run_dir) -> tuple[dict, Path | None]:
    """The run's summary (types checked) and the ``run.json`` beside its file, if any."""
    from dsd_bench.harness.records import RecordError
    from dsd_bench.harness.summary import read_summary

    settings_file = None
    if isinstance(summary_or_run_dir, (str, os.PathLike)):
        path = Path(summary_or_run_dir)
        if path.is_dir():
            path = path / "summary.json"
        if not path.is_file():
            raise SubmissionError(f"results: {path} not found; expected a run directory with summary.json "
                                  "(written by `dsd-bench run`) or that file")
        settings_file = path.parent / "run.json" if (path.parent / "run.json").is_file() else None
        summary_or_run_dir = path
    try:
        return read_summary(summary_or_run_dir, check_run=False), settings_file
    except RecordError as exc:
        raise SubmissionError(f"results: {exc}") from None


def _run_settings(doc: dict, settings_file: Path | None) -> dict:
    """The run's settings: the summary's ``settings`` (or ``run.json``), checked against its records."""
    from dsd_bench.harness.records import RecordError, check_same_run, read_settings, run_identity
    from dsd_bench.harness.summary import check_summary_run

    try:
        check_summary_run(doc, "results")
        settings = doc.get("settings")
        if settings_file is not None:
            on_disk = read_settings(settings_file)
            run = run_identity(on_disk)
            if doc.get("settings_hash") not in (None, run["settings_hash"]):
                raise RecordError(f"results $.settings_hash: {doc['settings_hash']!r}, but {settings_file} has "
                                  f"{run['settings_hash']!r}: the summary was written by another run")
            episodes = doc.get("episodes") or []
            check_same_run([{"suite": doc.get("suite"), "policy": doc.get("policy")}, *episodes], run,
                           where=["results $", *(f"results $.episodes[{i}]" for i in range(len(episodes)))],
                           run_source=str(settings_file))
            settings = settings or on_disk
    except RecordError as exc:
        raise SubmissionError(f"{exc}; submit a run's own, unedited results") from None
    if not isinstance(settings, dict):
        raise SubmissionError("results $.settings: the run records no settings (run.json beside summary.json, or "
                              "the summary's settings); a submission needs them to be re-run: rerun it with "
                              "`dsd-bench run` and submit that run directory")
    return settings


def _result(block: dict) -> dict:
    out = {**block, "safety_stops": block["terminations"]["safety_stop"]}
    return {k: out[k] for k in _RESULT_KEYS if k in out}


def _default_decode(policy) -> str:
    """The decoding of a run that predates the setting: argmax, or n/a for a built-in (scripted, random) policy."""
    from dsd_bench.harness.policies import BUILTIN_POLICIES
    from dsd_bench.tokenizers.decoding import NOT_APPLICABLE

    return NOT_APPLICABLE if policy in BUILTIN_POLICIES else _DEFAULT_DECODE


def _outcomes(episodes: list) -> tuple[dict, dict]:
    """``(seeds, episodes)`` per task id in episode order: the seeds, and each episode's success (and DTW)."""
    seeds, outcomes = {}, {}
    has_dtw = any(r.get("dtw") is not None for r in episodes)
    for r in sorted(episodes, key=lambda r: (r["task_id"], r["episode"])):
        key = str(r["task_id"])
        seeds.setdefault(key, []).append(r["seed"])
        block = outcomes.setdefault(key, {"success": [], **({"dtw": []} if has_dtw else {})})
        block["success"].append(bool(r["success"]))
        if has_dtw:
            block["dtw"].append(r.get("dtw"))
    return seeds, outcomes


def make_submission(summary_or_run_dir, name: str, command: str | None = None, date: str | None = None,
                    leaderboard_dir=None, rebuild: dict | None = None, method: str | None = None) -> dict:
    """A validated submission from a run (its ``summary.json`` document, that file, or its directory).

    ``command``: the exact command that produced the run (default: the summary's
    ``command``, if it has one); ``date``: ``YYYY-MM-DD``, default today; ``rebuild``
    (checkpoint policies): ``{"command": ..., "seed": ..., "git_commit": ...}``, how to
    train the weights again (``seed`` and ``git_commit`` optional); ``method``: the
    method this run is one suite of, which the ``libero-style`` table groups by
    (default: none, the name stands for it).
    """
    doc, settings_file = _load_summary(summary_or_run_dir)
    episodes = doc.get("episodes") or []
    if not episodes:
        raise SubmissionError("results $.episodes: the summary holds no episode records")
    if doc.get("failed_to_run"):
        raise SubmissionError(f"results $.failed_to_run: {len(doc['failed_to_run'])} episode(s) of the run could not "
                              "be played (policy calls failed); finish them with `dsd-bench run ... --resume` first")
    suites = sorted({str(r.get("suite")) for r in episodes})
    if len(suites) != 1:
        raise SubmissionError(f"results $.episodes: a submission covers one suite, the run holds {suites}; "
                              "submit each suite's run separately")
    settings = _run_settings(doc, settings_file)
    command = command or doc.get("command")
    if not command:
        raise SubmissionError("submission $.command: the run does not record its command; pass --command with the "
                              "exact command that produced it")
    for key in ("dsd_bench_version", "git_commit"):
        if not doc.get(key):
            raise SubmissionError(f"submission $.{key}: the run's summary lacks it (a run outside a git checkout "
                                  "has no commit); rerun from a checkout")
    from dsd_bench.harness.records import settings_hash

    summary = summarize(episodes)
    seeds, outcomes = _outcomes(episodes)
    policies = sorted({str(r.get("policy")) for r in episodes})
    policy = doc.get("policy") or ",".join(policies)
    codecs = {r.get("codec") for r in episodes} - {None}
    codec = doc.get("codec") or (next(iter(codecs)) if len(codecs) == 1 else None)
    decode = doc.get("decode") or _default_decode(doc.get("policy"))
    temperature = doc.get("temperature")
    if rebuild is not None and policy_kind(policy) != "checkpoint":
        raise SubmissionError(f"submission $.provenance.checkpoint.rebuild: policy {policy!r} is not a checkpoint "
                              "directory; a rebuild command is for checkpoint weights only")
    walls = [r.get("wall_time_s") for r in episodes]
    data = {
        "schema_version": SCHEMA_VERSION,
        "name": name,
        **({"method": method} if method is not None else {}),
        "status": "reported",
        "policy": policy,
        "codec": codec,
        "decode": decode,
        **({"temperature": float(temperature)} if temperature is not None else {}),
        "suite": suites[0],
        "date": date or datetime.date.today().isoformat(),
        "dsd_bench_version": doc["dsd_bench_version"],
        "git_commit": doc["git_commit"],
        "command": command,
        "settings_hash": settings_hash(settings),
        "provenance": {
            "settings": settings,
            "wall_time_s": None if None in walls else round(float(sum(walls)), 3),
            "checkpoint": checkpoint_block(policy, rebuild) if policy_kind(policy) == "checkpoint" else None,
            **({"environment": doc["environment"]} if doc.get("environment") is not None else {}),
        },
        "n_episodes": len(episodes),
        "seeds": seeds,
        "episodes": outcomes,
        "tasks": [{"task_id": t["task_id"], "task": t["task"], **_result(t)} for t in summary["tasks"]],
        "overall": _result(summary["overall"]),
    }
    return validate_submission(data, leaderboard_dir)


def submit(results, name: str, command: str | None = None, leaderboard_dir=None, force: bool = False,
           rebuild: dict | None = None, method: str | None = None) -> Path:
    """Write :func:`make_submission`'s result to ``submissions/<slug>.json``; refuse to overwrite unless ``force``."""
    board = Path(leaderboard_dir or DEFAULT_DIR)
    data = make_submission(results, name, command, leaderboard_dir=board, rebuild=rebuild, method=method)
    path = board / "submissions" / f"{slugify(name)}.json"
    if path.exists() and not force:
        raise SubmissionError(f"submission $.name: {path} already exists; choose another --name or pass --force")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path
