"""Re-running a submission here and comparing it episode by episode: ``dsd-bench leaderboard verify``.

:func:`verify_submission` re-runs a submission's ``provenance.settings`` (its ``run.json``, read by
:meth:`RunConfig.from_dict <dsd_bench.harness.config.RunConfig.from_dict>`) through the
harness (:func:`dsd_bench.harness.runner.run`, in a temporary directory) and compares
every episode with the submitted one: the seed, the success and, where the suite has
one, the DTW to :data:`~dsd_bench.leaderboard.schema.DTW_TOLERANCE`. Episode ``e`` of
task ``t`` has the same seed whatever the number of episodes per task, so re-running
the first ``K`` per task (``episodes=K``) replays exactly those episodes of the
submission.

It re-runs ``scripted``, ``random`` and ``module:factory`` policies (the module must be
importable here), and checkpoint policies whose directory is here (a relative path
is taken from the current directory: run it from the checkout's root, where the
submission's command ran) and whose files
have the SHA-256 the submission records (a checkpoint whose files differ is a
mismatch: those are not the submitted weights). It does not re-run a served policy
(``ws://``), a checkpoint whose weights are absent or were never hashed, or one whose
re-run would not fit ``time_limit`` (estimated from the submission's own wall time;
a subset that fits is re-run instead). :func:`record_verification` writes the result
into the submission: ``reproduced`` with its ``verification`` after a full match,
``reported`` after a mismatch.

A mismatch's message ends with the versions (and platform, CPU, BLAS) that differ from
those the submission records (``provenance.environment``, :mod:`dsd_bench.provenance`),
also in :attr:`VerifyResult.environment_differences`; a submission whose settings name
an ``env_id`` that its suite no longer makes is not re-run.

>>> r = VerifyResult("x.json", "tracker", "reported", "mismatch", "task 0 episode 3 ...", 10, 10)
>>> r.failed, r.full
(True, True)
"""

from __future__ import annotations

import dataclasses
import datetime
import importlib.util
import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

from dsd_bench.leaderboard.schema import (DEFAULT_DIR, DTW_TOLERANCE, SubmissionError, policy_kind, slugify,
                                          validate_submission)
from dsd_bench.harness.config import RUN_JSON_KEYS
from dsd_bench.leaderboard.submit import checkpoint_files

__all__ = ["VerifyResult", "verify_submission", "episode_differences", "record_verification", "required_extras",
           "resolve_submission", "FORMAT_EXTRAS"]

FORMAT_EXTRAS = {"dsd-bench-vla": "torch"}
"""the pip extra of dsd-bench that loading each checkpoint format needs"""
_SETTINGS = tuple(k for k in RUN_JSON_KEYS if k != "tasks")   # a submission plays every task
_OUTCOMES = ("matched", "mismatch", "not run")


@dataclass
class VerifyResult:
    """What :func:`verify_submission` found for one submission.

    ``outcome``: ``matched`` (every re-run episode matched), ``mismatch`` (the first
    difference is in ``message``) or ``not run`` (``message`` says why); ``episodes``:
    episodes per task re-run (``None`` when not run) of the submission's ``per_task``;
    ``timed_out``: not run, or cut to a subset, to fit the time limit.
    """

    source: str
    name: str
    status: str
    outcome: str
    message: str
    episodes: int | None
    per_task: int
    timed_out: bool = False
    environment_differences: list | None = None

    @property
    def full(self) -> bool:
        """Every episode of the submission was re-run."""
        return self.episodes == self.per_task

    @property
    def failed(self) -> bool:
        """A mismatch, or a ``reproduced`` row that cannot be re-run here (only a time limit excuses it)."""
        return self.outcome == "mismatch" or (self.outcome == "not run" and self.status == "reproduced"
                                              and not self.timed_out)

    def line(self) -> str:
        """One line for the terminal."""
        head = {"matched": "matched", "mismatch": "MISMATCH", "not run": "not re-run"}[self.outcome]
        return f"{self.source}: {head}: {self.message}"


def resolve_submission(spec, leaderboard_dir=None) -> Path:
    """The file of a submission given as a path, or as the name (or slug) of one in ``submissions/``."""
    path = Path(spec)
    if path.is_file():
        return path
    board = Path(leaderboard_dir or DEFAULT_DIR)
    try:
        slug = slugify(str(spec).removesuffix(".json"))
    except SubmissionError:
        slug = None
    candidate = board / "submissions" / f"{slug}.json"
    if slug and candidate.is_file():
        return candidate
    known = sorted(p.stem for p in (board / "submissions").glob("*.json"))
    raise SubmissionError(f"verify: {str(spec)!r} is neither a submission file nor the name of one in "
                          f"{board / 'submissions'}; expected a path or one of {known}")


def _cannot_run(sub: dict) -> tuple[str | None, bool]:
    """``(why the policy cannot be re-run here or None, whether that is a mismatch)``."""
    policy, kind = sub["policy"], policy_kind(sub["policy"])
    unknown = sorted(set(sub["provenance"]["settings"]) - set(_SETTINGS))
    if unknown:
        return f"its settings hold {unknown}, which this dsd-bench cannot re-run (it knows {list(_SETTINGS)})", False
    moved = _env_id_moved(sub["provenance"]["settings"])
    if moved is not None:
        return moved, False
    if kind == "served":
        return f"{policy} is a served policy; its weights are the server's, not the submission's", False
    if kind == "factory":
        module = policy.partition(":")[0]
        try:
            found = importlib.util.find_spec(module) is not None
        except (ImportError, ValueError):
            found = False
        return (None if found else f"module {module!r} of policy {policy!r} is not importable here (install its "
                                   "package or put it on PYTHONPATH)"), False
    if kind != "checkpoint":
        return None, False
    ck = sub["provenance"]["checkpoint"]
    from dsd_bench.leaderboard.readme import rebuild_text

    hint = f"; rebuild them with {rebuild_text(ck['rebuild'])}" if ck["rebuild"] else ""
    if ck["sha256"] is None:
        return (f"the submission records no SHA-256 of the weights of {policy}, so no re-run could show they are the "
                f"same{hint}"), False
    if not Path(policy).is_dir():
        return f"the weights {policy} are not present here{hint}", False
    try:
        here = checkpoint_files(policy)
    except SubmissionError as exc:
        return f"{exc}: not the submitted weights", True
    for name in sorted(set(here) | set(ck["files"])):
        got, want = here.get(name), ck["files"].get(name)
        if got != want:
            what = ("is missing" if got is None else "is not in the submission" if want is None else
                    f"has SHA-256 {got[:16]}..., the submission records {want[:16]}...")
            return f"the checkpoint {policy} is not the submitted one: {name} {what}", True
    return None, False


def _env_id_moved(settings: dict) -> str | None:
    """Why a submission played on another env than its suite makes now cannot be re-run, or ``None``."""
    from dsd_bench.errors import DSDBenchError
    from dsd_bench.suites.suite import get_suite

    try:
        now = get_suite(settings["suite"]).env_id
    except DSDBenchError:
        return None
    if settings.get("env_id") in (None, now):
        return None
    return (f"it was played on env {settings['env_id']!r}, but suite {settings['suite']!r} now makes {now!r}: a "
            "re-run would play another env")


def environment_note(sub: dict) -> tuple[str, list]:
    """``(text, lines)``: what differs between the environment a submission records and this one.

    >>> environment_note({"provenance": {}})
    ('; the submission records no environment to compare', [])
    """
    from dsd_bench.provenance import environment_differences

    recorded = sub["provenance"].get("environment")
    if recorded is None:
        return "; the submission records no environment to compare", []
    lines = environment_differences(recorded)
    if not lines:
        return "; the same versions as the submission records", []
    return f"; {len(lines)} differ from the submission's: " + "; ".join(lines), lines


def _probe(sub: dict) -> str | None:
    """Build a factory or checkpoint policy once: why it cannot be built here, or ``None``."""
    from dsd_bench.errors import DSDBenchError
    from dsd_bench.harness.config import RunConfig

    s = sub["provenance"]["settings"]
    try:
        RunConfig.from_dict(s).load_policy()
    except (DSDBenchError, ImportError) as exc:
        return f"cannot build policy {s['policy']!r} here ({type(exc).__name__}: {exc})"
    return None


def episode_differences(sub: dict, records, episodes: int) -> list[str]:
    """Every difference between the first ``episodes`` per task of a submission and re-run ``records``.

    >>> sub = {"seeds": {"0": [7, 8]}, "episodes": {"0": {"success": [True, True], "dtw": [0.01, 0.02]}}}
    >>> recs = [{"task_id": 0, "episode": 0, "seed": 7, "success": True, "dtw": 0.0100001},
    ...         {"task_id": 0, "episode": 1, "seed": 8, "success": False, "dtw": 0.02}]
    >>> episode_differences(sub, recs, 2)
    ['task 0 episode 1 (seed 8): success false in the re-run, true in the submission']
    """
    by_key = {(r["task_id"], r["episode"]): r for r in records}
    out = []
    for task in sorted(sub["seeds"], key=int):
        seeds, outcome = sub["seeds"][task], sub["episodes"][task]
        for e in range(min(episodes, len(seeds))):
            where = f"task {task} episode {e} (seed {seeds[e]})"
            rec = by_key.get((int(task), e))
            if rec is None:
                out.append(f"{where}: not played in the re-run")
            elif rec["seed"] != seeds[e]:
                out.append(f"task {task} episode {e}: seed {rec['seed']} in the re-run, {seeds[e]} in the submission")
            elif rec["success"] != outcome["success"][e]:
                out.append(f"{where}: success {json.dumps(rec['success'])} in the re-run, "
                           f"{json.dumps(outcome['success'][e])} in the submission")
            elif "dtw" in outcome:
                got, want = rec.get("dtw"), outcome["dtw"][e]
                if (got is None) != (want is None) or (got is not None and abs(got - want) > DTW_TOLERANCE):
                    diff = "" if got is None or want is None else f" (|difference| {abs(got - want):.2g} > 1e-6)"
                    out.append(f"{where}: DTW {got} in the re-run, {want} in the submission{diff}")
    extra = sorted({r["task_id"] for r in records} - {int(t) for t in sub["seeds"]})
    out += [f"task {t}: played in the re-run, absent from the submission (the suite's tasks changed)" for t in extra]
    return out


def verify_submission(submission, *, episodes: int | None = None, time_limit: float | None = None,
                      workers: int = 1, leaderboard_dir=None, progress: bool = False, log=None) -> VerifyResult:
    """Re-run a submission (a file, or its dict) here and compare it episode by episode; see the module doc.

    ``episodes``: re-run only the first ``episodes`` per task (all of them if it has fewer); ``time_limit`` (seconds):
    re-run the most episodes per task that fit, by the submission's own wall time.
    """
    source = str(submission) if not isinstance(submission, dict) else "submission"
    try:
        data = json.loads(Path(submission).read_text()) if not isinstance(submission, dict) else submission
    except (OSError, ValueError) as exc:
        raise SubmissionError(f"verify: {source}: not a readable JSON file ({exc})") from None
    sub = validate_submission(data, leaderboard_dir)
    settings = sub["provenance"]["settings"]
    n = settings["episodes_per_task"]
    if episodes is not None and (isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1):
        raise SubmissionError(f"verify --episodes: expected an integer >= 1 (episodes per task to re-run), "
                              f"received {episodes!r}")
    k = n if episodes is None else min(episodes, n)

    def result(outcome, message, done=None, timed_out=False):
        return VerifyResult(source, sub["name"], sub["status"], outcome, message, done, n, timed_out)

    why, mismatch = _cannot_run(sub)
    if why is not None:
        return result("mismatch" if mismatch else "not run", why)
    wall, timed_out = sub["provenance"]["wall_time_s"], False
    if time_limit is not None and wall is not None and wall > 0:
        fit = int(time_limit // (wall / n))
        if fit < 1:
            return result("not run", f"one episode per task takes ~{wall / n:.0f} s, over the {time_limit:g} s "
                                     "limit", timed_out=True)
        if fit < k:
            k, timed_out = fit, True
    if policy_kind(sub["policy"]) in ("factory", "checkpoint"):
        why = _probe(sub)
        if why is not None:
            return result("not run", why)
    from dsd_bench.harness.config import Execution, RunConfig
    from dsd_bench.harness.runner import run

    config = dataclasses.replace(RunConfig.from_dict(settings), episodes=k)
    with tempfile.TemporaryDirectory(prefix="dsd-bench-verify-") as tmp:
        summary = run(config, Path(tmp) / "run", execution=Execution(workers=workers, progress=progress, log=log))
    diffs = episode_differences(sub, summary["episodes"], k)
    total = k * len(sub["seeds"])
    subset = f"{k} of {n} episodes per task" + (f" (what fits {time_limit:g} s)" if timed_out else "")
    if diffs:
        note, lines = environment_note(sub)
        mismatch = result("mismatch", f"{len(diffs)} of {total} re-run episodes differ ({subset}); first: {diffs[0]}"
                                      f"{note}", k, timed_out)
        mismatch.environment_differences = lines
        return mismatch
    what = "success and DTW to 1e-6" if any("dtw" in o for o in sub["episodes"].values()) else "success"
    return result("matched", f"all {total} re-run episodes match ({subset}; {what})", k, timed_out)


def record_verification(path, result: VerifyResult, command: str) -> bool:
    """Write ``result`` into the submission file at ``path``: ``reproduced`` (with ``verification``) after a full
    match, ``reported`` (without) after a mismatch; nothing otherwise. Returns whether the file changed."""
    from dsd_bench import __version__
    from dsd_bench.harness.run_config import git_commit

    path = Path(path)
    data = json.loads(path.read_text())
    if result.outcome == "matched" and result.full:
        check = {"date": datetime.date.today().isoformat(), "dsd_bench_version": __version__,
                 "git_commit": git_commit(), "episodes_per_task": result.per_task, "command": command}
        status = "reproduced"
    elif result.outcome == "mismatch":
        check, status = None, "reported"
    else:
        return False
    new = {}
    for key, value in data.items():
        if key == "verification":
            continue
        new[key] = status if key == "status" else value
        if key == "provenance" and check is not None:
            new["verification"] = check
    if new == data:
        return False
    path.write_text(json.dumps(new, indent=2) + "\n")
    return True


def required_extras(submissions) -> list[str]:
    """The dsd-bench extras (``pip install "dsd-bench[X]"``) needed to re-run these submissions here: ``torch``
    for a reference-VLA checkpoint that is present with its recorded hashes, nothing for scripted or random."""
    extras = set()
    for sub in submissions:
        if policy_kind(sub["policy"]) == "checkpoint" and _cannot_run(sub)[0] is None:
            extra = FORMAT_EXTRAS.get(sub["provenance"]["checkpoint"]["format"])
            if extra:
                extras.add(extra)
    return sorted(extras)
