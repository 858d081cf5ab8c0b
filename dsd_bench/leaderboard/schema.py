"""Checking a submission: the JSON Schema in ``leaderboard/schema.json`` plus what a schema cannot state.

:func:`validate_submission` raises :class:`SubmissionError` whose message starts with
the offending field's JSON path. Beyond the schema it checks that counts add up, that
rates and Wilson intervals match the counts, that the per-episode outcomes give the
per-task blocks (successes, DTW mean and best), that ``settings_hash`` is the hash of
``provenance.settings``, that a checkpoint policy carries its checkpoint block (whose
``sha256`` is the digest of its ``files``) and that ``status`` agrees with
``verification``.

>>> policy_kind("scripted"), policy_kind("my_pkg.policies:make"), policy_kind("runs/ckpt")
('builtin', 'factory', 'checkpoint')
>>> files_digest({"model.safetensors": "0" * 64})[:16]
'a4b145c91641c2a6'
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path

from dsd_bench.errors import DSDBenchError
from dsd_bench.metrics.stats import wilson_interval

__all__ = ["SubmissionError", "SCHEMA_VERSION", "SCHEMA_PATH", "DEFAULT_DIR", "STATUSES", "DTW_TOLERANCE",
           "slugify", "load_schema", "validate_submission", "policy_kind", "files_digest"]

DEFAULT_DIR = Path(__file__).resolve().parents[2] / "leaderboard"
"""The repository's ``leaderboard/`` directory (present in a source checkout)."""
SCHEMA_PATH = DEFAULT_DIR / "schema.json"
SCHEMA_VERSION = 2
STATUSES = ("reproduced", "reported")
DTW_TOLERANCE = 1e-6
"""how far a re-run episode's DTW may be from the submitted one and still match"""
_TOL = 1e-6
_FACTORY = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]*:[A-Za-z_][A-Za-z0-9_]*$")
_SERVED = ("ws://", "wss://")


class SubmissionError(DSDBenchError, ValueError):
    """A leaderboard submission is malformed; the message starts with the offending field's JSON path."""


def slugify(name: str) -> str:
    """File-name form of a submission name: lower case, runs of other characters as ``-``.

    >>> slugify("DSD-BIN (mix) v2")
    'dsd-bin-mix-v2'
    """
    slug = re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")
    if not slug:
        raise SubmissionError(f"submission $.name: {name!r} has no letters or digits to make a file name from")
    return slug


def policy_kind(policy: str) -> str:
    """What ``--policy`` named: ``builtin`` (scripted, random), ``served`` (``ws://``), ``factory``
    (``module:factory``) or ``checkpoint`` (a directory)."""
    from dsd_bench.harness.policies import BUILTIN_POLICIES

    if policy in BUILTIN_POLICIES:
        return "builtin"
    if policy.startswith(_SERVED):
        return "served"
    return "factory" if _FACTORY.match(policy) else "checkpoint"


def files_digest(files: dict) -> str:
    """SHA-256 of a checkpoint's files manifest: one ``<sha256>  <name>`` line per file, sorted by name
    (what ``sha256sum`` prints), so one hash names the whole checkpoint."""
    text = "".join(f"{files[name]}  {name}\n" for name in sorted(files))
    return hashlib.sha256(text.encode()).hexdigest()


def load_schema(leaderboard_dir=None) -> dict:
    """The submission JSON Schema in ``leaderboard_dir`` (default: the repository's ``leaderboard/``)."""
    path = Path(leaderboard_dir or DEFAULT_DIR) / "schema.json"
    if not path.is_file():
        raise SubmissionError(f"schema: {path} not found; pass the leaderboard directory of a dsd-bench checkout")
    return json.loads(path.read_text())


def _json_path(parts) -> str:
    return "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in parts)


def _result(block, where, problems) -> None:
    n, k = block["n"], block["successes"]
    for key, v in (("n", n), ("successes", k)):
        if isinstance(v, float):    # JSON Schema's "integer" admits 2.0; counts are written as integers
            problems.append((f"{where}.{key}", f"expected an integer count, received {v!r}"))
            return
    if k > n:
        problems.append((f"{where}.successes", f"{k} successes out of n = {n}"))
        return
    if abs(block["success_rate"] - k / n) > _TOL:
        problems.append((f"{where}.success_rate", f"{block['success_rate']} is not successes / n = {k / n}"))
    low, high = wilson_interval(k, n)
    for key, want in (("wilson_low", low), ("wilson_high", high)):
        if abs(block[key] - want) > _TOL:
            problems.append((f"{where}.{key}", f"{block[key]} is not the Wilson 95 % bound {want:.6f} of {k}/{n}"))
    for best, mean, sign in (("dtw_best", "dtw_mean", 1), ("score_best", "score_mean", -1)):
        b, m = block.get(best), block.get(mean)
        if b is not None and m is not None and sign * (b - m) > _TOL:
            problems.append((f"{where}.{best}", f"{block[best]} is worse than the mean {block[mean]}"))


def _episodes(task: dict, outcome: dict, where: str, problems) -> None:
    """A task's per-episode outcomes give its block: one per episode, the successes and the DTW mean and best."""
    success, dtw = outcome["success"], outcome.get("dtw")
    if len(success) != task["n"]:
        problems.append((f"{where}.success", f"{len(success)} episodes, but the task block has n = {task['n']}"))
        return
    if sum(success) != task["successes"]:
        problems.append((f"{where}.success", f"{sum(success)} episodes succeed, but the task block has successes = "
                                             f"{task['successes']}"))
    if dtw is None:
        if task.get("n_dtw"):
            problems.append((where, f"no per-episode dtw, but the task block has n_dtw = {task['n_dtw']}"))
        return
    if len(dtw) != task["n"]:
        problems.append((f"{where}.dtw", f"{len(dtw)} values for n = {task['n']} episodes"))
        return
    values = [d for d in dtw if d is not None]
    if len(values) != task.get("n_dtw", 0):
        problems.append((f"{where}.dtw", f"{len(values)} episodes with a DTW, but the task block has n_dtw = "
                                         f"{task.get('n_dtw')}"))
        return
    if values:
        for key, want in (("dtw_mean", sum(values) / len(values)), ("dtw_best", min(values))):
            if task.get(key) is None or abs(task[key] - want) > _TOL:
                problems.append((f"{where}.dtw", f"the episodes' {key.split('_')[1]} is {want!r}, but the task block "
                                                 f"has {key} = {task.get(key)!r}"))


def _provenance(data: dict, problems) -> None:
    from dsd_bench.harness.records import settings_hash

    prov = data["provenance"]
    settings = prov["settings"]
    for key in ("suite", "policy"):
        if settings[key] != data[key]:
            problems.append((f"$.provenance.settings.{key}", f"{settings[key]!r}, but the submission's {key} is "
                                                             f"{data[key]!r}"))
    try:
        own = settings_hash(settings)
    except DSDBenchError as exc:
        problems.append(("$.provenance.settings", str(exc)))
        own = None
    if own is not None and own != data["settings_hash"]:
        problems.append(("$.settings_hash", f"{data['settings_hash']!r} is not the hash of provenance.settings, "
                                            f"{own!r}"))
    n = settings["episodes_per_task"]
    for task_id, seeds in sorted(data["seeds"].items()):
        if len(seeds) != n:
            problems.append((f"$.seeds.{task_id}", f"{len(seeds)} seeds, but provenance.settings.episodes_per_task "
                                                   f"is {n}"))
    kind, block = policy_kind(data["policy"]), prov["checkpoint"]
    if (kind == "checkpoint") != (block is not None):
        want = "a checkpoint block" if kind == "checkpoint" else "null"
        problems.append(("$.provenance.checkpoint", f"expected {want} for a {kind} policy {data['policy']!r}, "
                                                    f"received {'null' if block is None else 'a checkpoint block'}"))
    elif block is not None:
        if block["path"] != data["policy"]:
            problems.append(("$.provenance.checkpoint.path", f"{block['path']!r} is not the policy "
                                                             f"{data['policy']!r}"))
        if (block["sha256"] is None) != (block["files"] is None):
            problems.append(("$.provenance.checkpoint.sha256", "sha256 and files are given together or both null"))
        elif block["files"] is not None and files_digest(block["files"]) != block["sha256"]:
            problems.append(("$.provenance.checkpoint.sha256", f"{block['sha256'][:16]}... is not the digest of "
                                                               f"files, {files_digest(block['files'])[:16]}..."))
    check = data.get("verification")
    if data["status"] == "reproduced" and (kind == "served" or (block is not None and block["sha256"] is None)):
        what = "a served policy" if kind == "served" else "a checkpoint whose weights were not hashed"
        problems.append(("$.status", f"'reproduced' for {what}: no re-run can show it is the submitted policy; "
                                     "expected 'reported'"))
    elif (data["status"] == "reproduced") != (check is not None):
        problems.append(("$.status", f"{data['status']!r} with{'out' if check is None else ''} a verification "
                                     "block; expected 'reproduced' with the verification that re-ran it, or "
                                     "'reported' without one (run `dsd-bench leaderboard verify --record`)"))
    elif check is not None and check["episodes_per_task"] != n:
        problems.append(("$.verification.episodes_per_task", f"{check['episodes_per_task']} episodes per task were "
                                                             f"re-run, not all {n}: a subset does not reproduce a row"))


def _consistency(data: dict) -> list[tuple[str, str]]:
    """What the schema cannot state: counts add up, rates and intervals match the counts and episodes."""
    problems = []
    ids = [t["task_id"] for t in data["tasks"]]
    for i, t in enumerate(data["tasks"]):
        _result(t, f"$.tasks[{i}]", problems)
        if ids.count(t["task_id"]) > 1:
            problems.append((f"$.tasks[{i}].task_id", f"task_id {t['task_id']} appears more than once"))
        seeds = data["seeds"].get(str(t["task_id"]))
        if seeds is None or len(seeds) != t["n"]:
            problems.append((f"$.seeds.{t['task_id']}", f"expected {t['n']} seeds for task {t['task_id']} (its n), "
                                                        f"received {None if seeds is None else len(seeds)}"))
        outcome = data["episodes"].get(str(t["task_id"]))
        if outcome is None:
            problems.append((f"$.episodes.{t['task_id']}", f"no episode outcomes for task {t['task_id']}"))
        else:
            _episodes(t, outcome, f"$.episodes.{t['task_id']}", problems)
    _result(data["overall"], "$.overall", problems)
    for key in ("n", "successes"):
        total = sum(t[key] for t in data["tasks"])
        if data["overall"][key] != total:
            problems.append((f"$.overall.{key}", f"{data['overall'][key]} is not the sum over tasks, {total}"))
    if data["n_episodes"] != data["overall"]["n"]:
        problems.append(("$.n_episodes", f"{data['n_episodes']} is not overall.n = {data['overall']['n']}"))
    for key in ("seeds", "episodes"):
        extra = sorted(set(data[key]) - {str(i) for i in ids})
        if extra:
            problems.append((f"$.{key}", f"{key} for task ids {extra} that have no task block"))
    _provenance(data, problems)
    return problems


def _check_numbers(value, where: list) -> None:
    """Every number finite and every integer within 2**53 (JSON's exact range): NaN passes a schema's bounds."""
    if isinstance(value, dict):
        for k, v in value.items():
            _check_numbers(v, [*where, k])
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_numbers(v, [*where, i])
    elif isinstance(value, float) and not math.isfinite(value):
        raise SubmissionError(f"submission {_json_path(where)}: {value} is not a finite number")
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > 2 ** 53:
        raise SubmissionError(f"submission {_json_path(where)}: an integer of {value.bit_length()} bits is out of "
                              "range (|x| <= 2**53)")


def validate_submission(data, leaderboard_dir=None) -> dict:
    """Check a submission against the schema and for consistency; return it, or raise :class:`SubmissionError`.

    The message names the first offending field as a JSON path, e.g.
    ``submission $.overall.wilson_low: ...`` or ``submission $: 'name' is a required property``.
    """
    import jsonschema
    from jsonschema.exceptions import best_match

    if isinstance(data, dict) and data.get("schema_version") == 1:
        raise SubmissionError(f"submission $.schema_version: 1 is the format before provenance (no settings or "
                              f"per-episode outcomes); expected {SCHEMA_VERSION}: make it again from its run with "
                              "`dsd-bench leaderboard submit RUN_DIR --name NAME --force`")
    validator = jsonschema.Draft202012Validator(load_schema(leaderboard_dir))
    error = best_match(validator.iter_errors(data))
    if error is not None:
        raise SubmissionError(f"submission {_json_path(error.absolute_path)}: {error.message}")
    _check_numbers(data, [])
    problems = _consistency(data)
    if problems:
        where, what = problems[0]
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise SubmissionError(f"submission {where}: {what}{more}")
    return data
