"""The leaderboard: submission files checked against ``leaderboard/schema.json`` and a generated README.

A submission is one run of ``dsd-bench run`` on one suite, as JSON in
``leaderboard/submissions/<slug>.json`` (data only). ``leaderboard/README.md`` and
``leaderboard/plots/*.png`` are generated from the submissions by :func:`build`; :func:`check`
verifies that every submission validates and that the README is what :func:`build` would write.

* :func:`make_submission`: a submission dict from a run's ``summary.json`` (or its directory);
  per-task and overall blocks are recomputed from the run's episode records.
* :func:`validate_submission`: the JSON Schema plus the checks a schema cannot state
  (counts add up, rates and Wilson intervals match the counts); a failure raises
  :class:`SubmissionError` whose message starts with the offending field's JSON path.

A submission records how its policy decoded tokens (``decode``: one of
:data:`~dsd_bench.tokenizers.decoding.DECODINGS`, or ``"n/a"`` for a policy that emits
actions; ``temperature``). Both are optional: a submission without them decoded by
``argmax`` at temperature 1, the only decoding before it was a setting (``"n/a"`` for
the built-in ``scripted`` and ``random`` policies, which decode no tokens). The tables
show them in a ``decode`` column (``-`` for ``"n/a"``; ``sample T=0.5`` where the
temperature is not 1).

>>> import json, tempfile, pathlib
>>> board = pathlib.Path(tempfile.mkdtemp())
>>> (board / "schema.json").write_text(SCHEMA_PATH.read_text()) > 0
True
>>> print(render_readme([]).splitlines()[-1])
No submissions yet.
>>> try:
...     validate_submission({"schema_version": 1}, board)
... except SubmissionError as exc:
...     print(str(exc).split(":")[0])
submission $
"""

from __future__ import annotations

import datetime
import json
import math
import os
import re
from pathlib import Path

from dsd_bench.errors import DSDBenchError
from dsd_bench.eval.stats import wilson_interval
from dsd_bench.eval.summary import summarize

__all__ = ["SubmissionError", "SCHEMA_PATH", "DEFAULT_DIR", "slugify", "load_schema", "validate_submission",
           "make_submission", "submit", "render_readme", "build", "check"]

DEFAULT_DIR = Path(__file__).resolve().parent.parent / "leaderboard"
"""The repository's ``leaderboard/`` directory (present in a source checkout)."""
SCHEMA_PATH = DEFAULT_DIR / "schema.json"
_RESULT_KEYS = ("n", "successes", "success_rate", "wilson_low", "wilson_high", "mean_steps", "safety_stops", "n_dtw",
                "dtw_mean", "dtw_best", "score_mean", "score_best")
_TOL = 1e-6
_DEFAULT_DECODE = "argmax"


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


def load_schema(leaderboard_dir=None) -> dict:
    """The submission JSON Schema in ``leaderboard_dir`` (default: the repository's ``leaderboard/``)."""
    path = Path(leaderboard_dir or DEFAULT_DIR) / "schema.json"
    if not path.is_file():
        raise SubmissionError(f"schema: {path} not found; pass the leaderboard directory of a dsd-bench checkout")
    return json.loads(path.read_text())


def _json_path(parts) -> str:
    return "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in parts)


def _consistency(data: dict) -> list[tuple[str, str]]:
    """What the schema cannot state: counts add up, rates and intervals match the counts."""
    problems = []

    def result(block, where):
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

    ids = [t["task_id"] for t in data["tasks"]]
    for i, t in enumerate(data["tasks"]):
        result(t, f"$.tasks[{i}]")
        if ids.count(t["task_id"]) > 1:
            problems.append((f"$.tasks[{i}].task_id", f"task_id {t['task_id']} appears more than once"))
        seeds = data["seeds"].get(str(t["task_id"]))
        if seeds is None or len(seeds) != t["n"]:
            problems.append((f"$.seeds.{t['task_id']}", f"expected {t['n']} seeds for task {t['task_id']} (its n), "
                                                        f"received {None if seeds is None else len(seeds)}"))
    result(data["overall"], "$.overall")
    for key in ("n", "successes"):
        total = sum(t[key] for t in data["tasks"])
        if data["overall"][key] != total:
            problems.append((f"$.overall.{key}", f"{data['overall'][key]} is not the sum over tasks, {total}"))
    if data["n_episodes"] != data["overall"]["n"]:
        problems.append(("$.n_episodes", f"{data['n_episodes']} is not overall.n = {data['overall']['n']}"))
    extra = sorted(set(data["seeds"]) - {str(i) for i in ids})
    if extra:
        problems.append(("$.seeds", f"seeds for task ids {extra} that have no task block"))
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


def _load_summary(summary_or_run_dir) -> tuple[dict, Path | None]:
    """The run's summary (types checked) and the ``run.json`` beside its file, if any."""
    from dsd_bench.eval.records import RecordError
    from dsd_bench.eval.summary import read_summary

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


def _check_one_run(doc: dict, settings_file: Path | None) -> None:
    """Refuse a summary whose episodes belong to another run than it (or the ``run.json`` beside it) says."""
    from dsd_bench.eval.records import RecordError, check_same_run, read_settings, run_identity
    from dsd_bench.eval.summary import check_summary_run

    try:
        check_summary_run(doc, "results")
        if settings_file is not None:
            run = run_identity(read_settings(settings_file))
            if doc.get("settings_hash") not in (None, run["settings_hash"]):
                raise RecordError(f"results $.settings_hash: {doc['settings_hash']!r}, but {settings_file} has "
                                  f"{run['settings_hash']!r}: the summary was written by another run")
            episodes = doc.get("episodes") or []
            check_same_run([{"suite": doc.get("suite"), "policy": doc.get("policy")}, *episodes], run,
                           where=["results $", *(f"results $.episodes[{i}]" for i in range(len(episodes)))],
                           run_source=str(settings_file))
    except RecordError as exc:
        raise SubmissionError(f"{exc}; submit a run's own, unedited results") from None


def _result(block: dict) -> dict:
    out = {**block, "safety_stops": block["terminations"]["safety_stop"]}
    return {k: out[k] for k in _RESULT_KEYS if k in out}


def make_submission(summary_or_run_dir, name: str, command: str | None = None, date: str | None = None,
                    leaderboard_dir=None) -> dict:
    """A validated submission from a run (its ``summary.json`` document, that file, or its directory).

    ``command``: the exact command that produced the run (default: the summary's
    ``command``, if it has one); ``date``: ``YYYY-MM-DD``, default today.
    """
    doc, settings_file = _load_summary(summary_or_run_dir)
    episodes = doc.get("episodes") or []
    if not episodes:
        raise SubmissionError("results $.episodes: the summary holds no episode records")
    suites = sorted({str(r.get("suite")) for r in episodes})
    if len(suites) != 1:
        raise SubmissionError(f"results $.episodes: a submission covers one suite, the run holds {suites}; "
                              "submit each suite's run separately")
    _check_one_run(doc, settings_file)
    command = command or doc.get("command")
    if not command:
        raise SubmissionError("submission $.command: the run does not record its command; pass --command with the "
                              "exact command that produced it")
    for key in ("dsd_bench_version", "git_commit"):
        if not doc.get(key):
            raise SubmissionError(f"submission $.{key}: the run's summary lacks it (a run outside a git checkout "
                                  "has no commit); rerun from a checkout")
    summary = summarize(episodes)
    seeds: dict[str, list] = {}
    for r in sorted(episodes, key=lambda r: (r["task_id"], r["episode"])):
        seeds.setdefault(str(r["task_id"]), []).append(r["seed"])
    policies = sorted({str(r.get("policy")) for r in episodes})
    codecs = {r.get("codec") for r in episodes} - {None}
    codec = doc.get("codec") or (next(iter(codecs)) if len(codecs) == 1 else None)
    decode = doc.get("decode") or _default_decode(doc.get("policy"))
    temperature = doc.get("temperature")
    data = {
        "schema_version": 1,
        "name": name,
        "policy": doc.get("policy") or ",".join(policies),
        "codec": codec,
        "decode": decode,
        **({"temperature": float(temperature)} if temperature is not None else {}),
        "suite": suites[0],
        "date": date or datetime.date.today().isoformat(),
        "dsd_bench_version": doc["dsd_bench_version"],
        "git_commit": doc["git_commit"],
        "command": command,
        **({"settings_hash": doc["settings_hash"]} if doc.get("settings_hash") else {}),
        "n_episodes": len(episodes),
        "seeds": seeds,
        "tasks": [{"task_id": t["task_id"], "task": t["task"], **_result(t)} for t in summary["tasks"]],
        "overall": _result(summary["overall"]),
    }
    return validate_submission(data, leaderboard_dir)


def submit(results, name: str, command: str | None = None, leaderboard_dir=None, force: bool = False) -> Path:
    """Write :func:`make_submission`'s result to ``submissions/<slug>.json``; refuse to overwrite unless ``force``."""
    board = Path(leaderboard_dir or DEFAULT_DIR)
    data = make_submission(results, name, command, leaderboard_dir=board)
    path = board / "submissions" / f"{slugify(name)}.json"
    if path.exists() and not force:
        raise SubmissionError(f"submission $.name: {path} already exists; choose another --name or pass --force")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


# --------------------------------------------------------------------------- README

def _sort_key(sub: dict):
    o = sub["overall"]
    score = o.get("score_mean")
    return (-(score if score is not None else -math.inf), -o["success_rate"], sub["name"].lower())


def _pct(x) -> str:
    return f"{100 * x:.1f}"


def _cell(x, scale=1.0, digits=2) -> str:
    return "-" if x is None else f"{scale * x:.{digits}f}"


def find_studies(leaderboard_dir) -> list[tuple[str, str]]:
    """``(title, path)`` of every ``*/study.md`` under the leaderboard (title: its first heading), sorted by path."""
    board = Path(leaderboard_dir)
    out = []
    for path in sorted(board.glob("*/study.md")):
        first = next((ln for ln in path.read_text().splitlines() if ln.startswith("# ")), f"# {path.parent.name}")
        out.append((first[2:].strip(), path.relative_to(board).as_posix()))
    return out


def _default_decode(policy) -> str:
    """The decoding of a run that predates the setting: argmax, or n/a for a built-in (scripted, random) policy."""
    from dsd_bench.eval.policies import BUILTIN_POLICIES
    from dsd_bench.tokenizers.decoding import NOT_APPLICABLE

    return NOT_APPLICABLE if policy in BUILTIN_POLICIES else _DEFAULT_DECODE


def decode_cell(sub: dict) -> str:
    """The ``decode`` column of a submission: its decoding (with the temperature when not 1), ``-`` for n/a.

    >>> decode_cell({"policy": "runs/ckpt"}), decode_cell({"policy": "scripted"})
    ('argmax', '-')
    >>> decode_cell({"policy": "runs/ckpt", "decode": "sample", "temperature": 0.5})
    'sample T=0.5'
    """
    decode = sub.get("decode", _default_decode(sub.get("policy")))
    if decode == "n/a":
        return "-"
    t = sub.get("temperature")
    return decode if t is None or t == 1.0 else f"{decode} T={t:g}"


def render_readme(submissions, studies=()) -> str:
    """The README text for a list of (valid) submission dicts: one table per suite, best first; then links to
    the ``studies`` (``(title, relative path)`` pairs, see :func:`find_studies`)."""
    lines = ["# dsd-bench leaderboard", "",
             "Generated by `dsd-bench leaderboard build` from `submissions/*.json`; do not edit by hand.",
             "Add a run with `dsd-bench leaderboard submit RUN_DIR --name NAME --command \"<the dsd-bench run "
             "command>\"`,", "then `dsd-bench leaderboard build`; CI runs `dsd-bench leaderboard check`.",
             "Success rates are over all episodes with Wilson 95 % intervals; rows are sorted by mean Score "
             "where the suite has one, else by success rate.", ""]
    if not submissions:
        lines += ["No submissions yet.", ""]
    by_suite: dict[str, list] = {}
    for s in submissions:
        by_suite.setdefault(s["suite"], []).append(s)
    for suite, subs in sorted(by_suite.items()):
        subs = sorted(subs, key=_sort_key)
        path = any(s["overall"].get("dtw_mean") is not None or s["overall"].get("score_mean") is not None
                   for s in subs)
        head = ["#", "name", "policy", "codec", "decode", "success %", "95 % CI", "episodes"]
        if path:
            head += ["DTW x1e-2 avg ↓", "DTW best", "Score avg ↑", "Score best", "safety stops"]
        head += ["dsd-bench", "commit", "date"]
        lines += [f"## `{suite}`", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for rank, s in enumerate(subs, 1):
            o = s["overall"]
            row = [rank, s["name"], f"`{s['policy']}`", s["codec"] or "-", decode_cell(s), _pct(o["success_rate"]),
                   f"{_pct(o['wilson_low'])}-{_pct(o['wilson_high'])}", s["n_episodes"]]
            if path:
                row += [_cell(o.get("dtw_mean"), 100, 3), _cell(o.get("dtw_best"), 100, 3), _cell(o.get("score_mean")),
                        _cell(o.get("score_best")), o.get("safety_stops", "-")]
            row += [s["dsd_bench_version"], f"`{s['git_commit'][:10]}`", s["date"]]
            lines.append("| " + " | ".join(str(c) for c in row) + " |")
        lines += ["", f"![{suite} success rates](plots/{slugify(suite)}.png)", "", "Commands:", ""]
        lines += [f"- {s['name']}: `{s['command']}`" for s in subs]
        lines.append("")
    if studies:
        lines += ["## Studies", "", "Each study page holds its command, table and statistics:", ""]
        lines += [f"- [{title}]({path})" for title, path in studies]
        lines.append("")
    return "\n".join(lines).rstrip("\n") + "\n"


def _read_submissions(board: Path) -> tuple[list[dict], list[str]]:
    subs, problems, names = [], [], {}
    for path in sorted((board / "submissions").glob("*.json")):
        rel = f"submissions/{path.name}"
        try:
            data = validate_submission(json.loads(path.read_text()), board)
        except json.JSONDecodeError as exc:
            problems.append(f"{rel}: not valid JSON ({exc})")
            continue
        except SubmissionError as exc:
            problems.append(f"{rel}: {exc}")
            continue
        if path.name != f"{slugify(data['name'])}.json":
            problems.append(f"{rel}: the file for name {data['name']!r} must be {slugify(data['name'])}.json")
        if data["name"] in names:
            problems.append(f"{rel}: name {data['name']!r} is also used by {names[data['name']]}")
        names[data["name"]] = rel
        subs.append(data)
    return subs, problems


def build(leaderboard_dir=None, plots: bool = True) -> str:
    """Regenerate ``README.md`` (and ``plots/<suite>.png``) from ``submissions/*.json``; return the README text.

    Raises :class:`SubmissionError` listing the invalid submissions, writing nothing.
    """
    board = Path(leaderboard_dir or DEFAULT_DIR)
    subs, problems = _read_submissions(board)
    if problems:
        raise SubmissionError("cannot build the leaderboard: " + "; ".join(problems))
    text = render_readme(subs, find_studies(board))
    (board / "README.md").write_text(text)
    if plots:
        from dsd_bench.eval.plots import bar_chart

        plot_dir = board / "plots"
        wanted = set()
        for suite in sorted({s["suite"] for s in subs}):
            ranked = sorted((s for s in subs if s["suite"] == suite), key=_sort_key)
            out = plot_dir / f"{slugify(suite)}.png"
            wanted.add(out)
            bar_chart([s["name"] for s in ranked],
                      {suite: [(s["overall"]["success_rate"], s["overall"]["wilson_low"], s["overall"]["wilson_high"])
                               for s in ranked]}, out, title=f"{suite}: success rate, Wilson 95 % intervals")
        for stale in sorted(plot_dir.glob("*.png")) if plot_dir.is_dir() else []:
            if stale not in wanted:
                stale.unlink()
    return text


def check(leaderboard_dir=None) -> list[str]:
    """Problems with the leaderboard: invalid submissions, a README that :func:`build` would change; empty if none."""
    board = Path(leaderboard_dir or DEFAULT_DIR)
    subs, problems = _read_submissions(board)
    readme = board / "README.md"
    if not readme.is_file() or readme.read_text() != render_readme(subs, find_studies(board)):
        problems.append("README.md is not what `dsd-bench leaderboard build` generates from submissions/; "
                        "run it and commit the result")
    return problems
