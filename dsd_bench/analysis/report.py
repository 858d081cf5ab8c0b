"""Tables over finished runs: ``dsd-bench report`` (one or more runs) and ``dsd-bench compare`` (two runs).

A *run* is a directory holding ``episodes.jsonl`` (what ``dsd-bench run`` writes), an
``episodes.jsonl``-style file, or a directory whose sub-directories each hold one
(e.g. one per suite), read together; each file must hold the records of one run (the
settings hash of its ``run.json``, or of its first record, and their suite and policy):
a record of another run is refused. Its label is ``policy/codec`` when all its
records agree on them, else the directory name.

* :func:`report`: per suite, the success rate of every task and of the pooled suite
  with Wilson 95 % intervals; for suites with a path metric (LightTrack) also the
  paper's table: DTW (x1e-2) average and best (minimum), Score average and best
  (maximum), one row per run.
* :func:`compare`: episodes matched by ``(suite, task_id, episode, seed)``; per suite
  the success-rate difference **B - A** with a paired, task-stratified bootstrap
  interval and the exact McNemar p-value, Holm-adjusted across the suites compared;
  for path suites also the DTW and Score differences (B - A) with bootstrap intervals.

Each renders as markdown, CSV rows and a JSON-able dict; :func:`write_outputs` writes
``<stem>.md``, ``<stem>.csv`` and ``<stem>.json``.

>>> import tempfile, pathlib
>>> from dsd_bench.harness.records import RecordWriter, make_record
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> for name, wins in (("a", 2), ("b", 4)):
...     with RecordWriter(d / name / "episodes.jsonl") as w:
...         for i in range(5):
...             w.write(make_record(suite="s", task="t", task_id=0, episode=i, seed=i, success=i < wins,
...                                 steps=9, termination="success" if i < wins else "truncated", policy=name))
>>> res = compare(load_run(d / "a"), load_run(d / "b"), n_boot=1000)
>>> s = res["suites"][0]
>>> s["n_pairs"], s["difference"], s["a_only"], s["b_only"], s["mcnemar_p"]
(5, 0.4, 0, 2, 0.5)
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsd_bench._io import write_json_atomic
from dsd_bench.errors import DSDBenchError
from dsd_bench.harness.records import RecordError, read_records, read_settings
from dsd_bench.metrics.stats import holm, mcnemar_exact, paired_bootstrap
from dsd_bench.harness.summary import summarize

__all__ = ["PairingError", "Run", "load_run", "load_runs", "report", "compare", "match_pairs", "write_outputs",
           "default_out_dir"]

EPISODES_FILE, RUN_FILE = "episodes.jsonl", "run.json"
_SHOW_KEYS = 10


class PairingError(DSDBenchError, ValueError):
    """Two runs cannot be compared episode by episode: keys unmatched or repeated."""


@dataclass
class Run:
    """The records of one run, with the label its rows carry and where they came from."""

    label: str
    source: Path
    records: list
    homes: list = field(default_factory=list)
    """the directory of each record's file (what a record's relative ``video`` path starts from)"""


def _episode_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    if (path / EPISODES_FILE).is_file():
        return [path / EPISODES_FILE]
    nested = sorted(path.glob(f"*/{EPISODES_FILE}")) if path.is_dir() else []
    if not nested:
        raise RecordError(f"{path}: expected a run directory with {EPISODES_FILE}, such a file, or a directory of "
                          "run directories; found none")
    return nested


def _read_run_file(f: Path) -> list[dict]:
    """One run's records, refused if any belongs to another run: the ``run.json`` beside an ``episodes.jsonl``,
    else the file's first record, says which run (:func:`~dsd_bench.harness.records.check_same_run`)."""
    settings_file = f.parent / RUN_FILE
    if f.name == EPISODES_FILE and settings_file.is_file():
        return read_records(f, settings=read_settings(settings_file))
    return read_records(f, same_run=True)


def load_run(path) -> Run:
    """Read one run (see the module docstring for what ``path`` may be).

    Each ``episodes.jsonl`` must hold the records of one run only (the run of the
    ``run.json`` beside it, if there is one): its settings hash, suite and policy;
    else :class:`~dsd_bench.harness.records.RunMismatchError`.
    """
    path = Path(path)
    located = [(r, f.parent) for f in _episode_files(path) for r in _read_run_file(f)]
    records = [r for r, _ in located]
    if not records:
        raise RecordError(f"{path}: no episode records")
    name = path.parent.name if path.is_file() and path.name == EPISODES_FILE else (path.stem or str(path))
    policies = {r.get("policy") for r in records}
    # records from before a checkpoint's codec was recorded say null: the others name it
    codecs = {r.get("codec") for r in records} - ({None} if len({r.get("codec") for r in records}) > 1 else set())
    label = name
    if len(policies) == 1 and len(codecs) == 1 and None not in policies:
        (policy,), (codec,) = policies, codecs
        label = policy if codec is None else f"{policy}/{codec}"
    return Run(label, path, records, [home for _, home in located])


def load_runs(paths) -> list[Run]:
    """Read several runs; labels that would repeat get their source's name appended."""
    runs = [load_run(p) for p in paths]
    labels = [r.label for r in runs]
    for r in runs:
        if labels.count(r.label) > 1:
            r.label = f"{r.label} [{r.source}]"
    return runs


def default_out_dir(first_input) -> Path:
    """Where outputs go without ``--out``: the first input's run directory (a file's own directory)."""
    p = Path(first_input)
    return p.parent if p.is_file() else p


def _by_suite(records) -> dict:
    out: dict = {}
    for r in records:
        out.setdefault(str(r.get("suite")), []).append(r)
    return dict(sorted(out.items()))


# --------------------------------------------------------------------------- report

def report(runs) -> dict:
    """``{"runs": [{"label", "source", "suites": [{"suite", "tasks", "overall"}]}]}`` for a list of :class:`Run`."""
    return {"runs": [{"label": run.label, "source": str(run.source),
                      "suites": [{"suite": s, **summarize(recs)} for s, recs in _by_suite(run.records).items()]}
                     for run in runs]}


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def _num(x, scale=1.0, digits=3) -> str:
    return "-" if x is None else f"{scale * x:.{digits}f}"


def _md_table(headers, rows) -> list[str]:
    lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
    return lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]


def _has_path(block) -> bool:
    return "dtw_mean" in block


def report_rows(data) -> list[dict]:
    """Long-form CSV rows of :func:`report`'s data: per run, suite and task, plus the pooled suite (task ``all``)."""
    rows = []
    for run in data["runs"]:
        for s in run["suites"]:
            for t in [*s["tasks"], {**s["overall"], "task_id": "all", "task": "all tasks"}]:
                rows.append({"run": run["label"], "suite": s["suite"], "task_id": t["task_id"], "task": t["task"],
                             "n": t["n"], "successes": t["successes"], "success_rate": t["success_rate"],
                             "wilson_low": t["wilson_low"], "wilson_high": t["wilson_high"],
                             "mean_steps": t["mean_steps"], "safety_stops": t["terminations"]["safety_stop"],
                             **{k: t.get(k) for k in ("dtw_mean", "dtw_best", "score_mean", "score_best")}})
    return rows


def render_report(data) -> str:
    """Markdown of :func:`report`'s data."""
    suites = sorted({s["suite"] for run in data["runs"] for s in run["suites"]})
    lines = ["# dsd-bench report", "",
             "Success rate (%) per task with Wilson 95 % intervals; `all` pools the suite's episodes."]
    for suite in suites:
        blocks = [(run["label"], s) for run in data["runs"] for s in run["suites"] if s["suite"] == suite]
        rows = []
        for label, s in blocks:
            for t in [*s["tasks"], {**s["overall"], "task_id": "all", "task": None}]:
                task = "all" if t["task"] is None else f"{t['task_id']}: {t['task']}"
                rows.append([label, task, t["n"], _pct(t["success_rate"]),
                             f"{_pct(t['wilson_low'])}-{_pct(t['wilson_high'])}", t["terminations"]["safety_stop"]])
        lines += ["", f"## Suite `{suite}`", ""]
        lines += _md_table(["run", "task", "n", "success %", "95 % CI", "safety stops"], rows)
        path_blocks = [(label, s["overall"]) for label, s in blocks if _has_path(s["overall"])]
        if path_blocks:
            table = [["**DTW distance (x1e-2) ↓**", "", ""]]
            table += [[label, _num(b["dtw_mean"], 100), _num(b["dtw_best"], 100)] for label, b in path_blocks]
            table += [["**Score with 0.05 cutoff ↑**", "", ""]]
            table += [[label, _num(b["score_mean"], digits=2), _num(b["score_best"], digits=2)]
                      for label, b in path_blocks]
            lines += ["", f"### Path tracking (`{suite}`): average and best over all rollouts "
                          "(best = minimum DTW, maximum Score)", ""]
            lines += _md_table(["Method", "Average", "Best"], table)
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- compare

def _key(r) -> tuple:
    return (str(r.get("suite")), r["task_id"], r["episode"], r["seed"])


def _keyed(records, label) -> dict:
    out: dict = {}
    repeated = []
    for r in records:
        k = _key(r)
        if k in out:
            repeated.append(k)
        out[k] = r
    if repeated:
        raise PairingError(f"{label}: {len(repeated)} repeated (suite, task_id, episode, seed) keys, e.g. "
                           f"{repeated[:_SHOW_KEYS]}; each episode must appear once")
    return out


def match_pairs(records_a, records_b, label_a="A", label_b="B") -> list[tuple[dict, dict]]:
    """Pairs ``(a, b)`` of records with one ``(suite, task_id, episode, seed)``, sorted by that key.

    Raises :class:`PairingError` naming the unmatched (or repeated) keys.
    """
    a, b = _keyed(records_a, label_a), _keyed(records_b, label_b)
    only_a, only_b = sorted(set(a) - set(b)), sorted(set(b) - set(a))
    if only_a or only_b:
        parts = [f"{len(keys)} episodes of {lab} have no match in {other}: {keys[:_SHOW_KEYS]}"
                 + (" ..." if len(keys) > _SHOW_KEYS else "")
                 for keys, lab, other in ((only_a, label_a, label_b), (only_b, label_b, label_a)) if keys]
        raise PairingError("unmatched (suite, task_id, episode, seed) keys: " + "; ".join(parts)
                           + ". Compare runs made with the same suite, --seed and --episodes")
    return [(a[k], b[k]) for k in sorted(a)]


def _difference(a, b, strata, n_boot, seed, confidence) -> dict:
    res = paired_bootstrap(a, b, strata, n_boot=n_boot, seed=seed, confidence=confidence)
    return {"n_pairs": res.n_pairs, "a_mean": float(np.mean(a)), "b_mean": float(np.mean(b)),
            "difference": res.difference, "ci_low": res.low, "ci_high": res.high}


def compare(run_a: Run, run_b: Run, n_boot: int = 10000, seed: int = 0, confidence: float = 0.95) -> dict:
    """Paired comparison of two runs, **B - A**, per suite (see the module docstring)."""
    pairs = match_pairs(run_a.records, run_b.records, f"A ({run_a.label})", f"B ({run_b.label})")
    suites = []
    for suite in sorted({_key(a)[0] for a, _ in pairs}):
        sp = [(a, b) for a, b in pairs if _key(a)[0] == suite]
        sa = np.array([bool(a["success"]) for a, _ in sp])
        sb = np.array([bool(b["success"]) for _, b in sp])
        diff = _difference(sa.astype(float), sb.astype(float), [a["task_id"] for a, _ in sp], n_boot, seed, confidence)
        entry = {"suite": suite, "n_pairs": len(sp), "a_success_rate": diff["a_mean"],
                 "b_success_rate": diff["b_mean"], "difference": diff["difference"], "ci_low": diff["ci_low"],
                 "ci_high": diff["ci_high"], "a_only": int(np.count_nonzero(sa & ~sb)),
                 "b_only": int(np.count_nonzero(~sa & sb)), "mcnemar_p": mcnemar_exact(sa, sb)}
        for field in ("dtw", "score"):  # pairs where both episodes have the metric (a path with a shape)
            fp = [(a, b) for a, b in sp if a.get(field) is not None and b.get(field) is not None]
            if fp:
                entry[field] = _difference([float(a[field]) for a, _ in fp], [float(b[field]) for _, b in fp],
                                           [a["task_id"] for a, _ in fp], n_boot, seed, confidence)
        suites.append(entry)
    for entry, p in zip(suites, holm([s["mcnemar_p"] for s in suites])):
        entry["holm_p"] = float(p)
    return {"a": {"label": run_a.label, "source": str(run_a.source)},
            "b": {"label": run_b.label, "source": str(run_b.source)},
            "difference": "B - A", "n_boot": n_boot, "seed": seed, "confidence": confidence, "suites": suites}


def compare_rows(data) -> list[dict]:
    """CSV rows of :func:`compare`'s data: one per suite and metric (``success``, ``dtw``, ``score``)."""
    rows = []
    for s in data["suites"]:
        rows.append({"suite": s["suite"], "metric": "success", "n_pairs": s["n_pairs"], "a_mean": s["a_success_rate"],
                     "b_mean": s["b_success_rate"], "difference": s["difference"], "ci_low": s["ci_low"],
                     "ci_high": s["ci_high"], "a_only": s["a_only"], "b_only": s["b_only"],
                     "mcnemar_p": s["mcnemar_p"], "holm_p": s["holm_p"]})
        for field in ("dtw", "score"):
            if field in s:
                rows.append({"suite": s["suite"], "metric": field, **s[field]})
    return rows


def render_compare(data) -> str:
    """Markdown of :func:`compare`'s data."""
    conf = round(100 * data["confidence"])
    a, b = data["a"]["label"], data["b"]["label"]
    lines = ["# dsd-bench compare", "", f"A = `{a}` ({data['a']['source']}), B = `{b}` ({data['b']['source']}).",
             f"Differences are B - A over matched (task, episode, seed) pairs; {conf} % intervals from a paired, "
             f"task-stratified bootstrap ({data['n_boot']} resamples, seed {data['seed']}); exact McNemar p-values, "
             "Holm-adjusted across suites.", ""]
    rows = [[s["suite"], s["n_pairs"], _pct(s["a_success_rate"]), _pct(s["b_success_rate"]),
             f"{100 * s['difference']:+.1f}", f"{100 * s['ci_low']:+.1f} to {100 * s['ci_high']:+.1f}",
             s["a_only"], s["b_only"], f"{s['mcnemar_p']:.3g}", f"{s['holm_p']:.3g}"] for s in data["suites"]]
    lines += _md_table(["suite", "pairs", "A success %", "B success %", "B - A (pp)", f"{conf} % CI (pp)",
                        "A only", "B only", "McNemar p", "Holm p"], rows)
    for s in data["suites"]:
        metrics = [(name, s[f], scale, digits) for f, name, scale, digits in
                   (("dtw", "DTW (x1e-2) ↓", 100, 3), ("score", "Score ↑", 1, 2)) if f in s]
        if metrics:
            lines += ["", f"## Path tracking (`{s['suite']}`)", ""]
            lines += _md_table(["metric", "pairs", "A mean", "B mean", "B - A", f"{conf} % CI"], [
                [name, m["n_pairs"], _num(m["a_mean"], scale, digits), _num(m["b_mean"], scale, digits),
                 f"{scale * m['difference']:+.{digits}f}",
                 f"{scale * m['ci_low']:+.{digits}f} to {scale * m['ci_high']:+.{digits}f}"]
                for name, m, scale, digits in metrics])
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- output

def write_outputs(out_dir, stem: str, markdown: str, rows: list[dict], data: dict) -> list[Path]:
    """Write ``<stem>.md``, ``<stem>.csv`` (empty cells for undefined values) and ``<stem>.json``; return the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md, csv_path, js = out_dir / f"{stem}.md", out_dir / f"{stem}.csv", out_dir / f"{stem}.json"
    md.write_text(markdown)
    fields = list(dict.fromkeys(k for row in rows for k in row))
    with open(csv_path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, restval="")
        writer.writeheader()
        writer.writerows([{k: "" if v is None else v for k, v in row.items()} for row in rows])
    write_json_atomic(js, data)
    return [md, csv_path, js]
