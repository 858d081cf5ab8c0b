"""``dsd-bench report --html`` and ``dsd-bench compare --html``: the runs' tables, plots and videos on one page.

:func:`report_page` is the page of one or more runs (:class:`~dsd_bench.analysis.report.Run`): the summary (one
card per run and suite: success rate, its Wilson 95 % interval, episodes), success per task and overall with
Wilson intervals, LightTrack's path metrics (DTW and Score, whole rollout and first lap), the figures (success
rates; the executed paths against the reference where one is given), for several runs the paired table of each
against the first (:func:`~dsd_bench.analysis.report.compare`), and the rollout videos (``dsd-bench run --video``)
grouped by task and outcome. :func:`compare_page` is the page of ``compare A B``: the paired table, the two runs'
success per task side by side and the trials filmed in both, side by side. Videos are linked relative to the
page, so the page goes with its run directories; everything else is inline (:mod:`~dsd_bench.analysis.html_page`).

>>> import tempfile, pathlib
>>> from dsd_bench.harness.records import RecordWriter, make_record
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> with RecordWriter(d / "run" / "episodes.jsonl") as w:
...     for i in range(4):
...         w.write(make_record(suite="s", task="t", task_id=0, episode=i, seed=i, success=i < 3, steps=9,
...                             termination="success" if i < 3 else "truncated", policy="p"))
>>> from dsd_bench.analysis.report import load_runs
>>> html = report_page(load_runs([d / "run"]), d / "report.html", plots=False)
>>> html.count("<table"), "75.0" in html
(2, True)
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from dsd_bench.analysis.html_page import Cell, ci_bar, esc, image, page, relative_src, table, video
from dsd_bench.analysis.report import PairingError, compare, report

__all__ = ["report_page", "compare_page", "write_page", "paired_rows", "PAIRED_HEADERS"]

PAIRED_HEADERS = ["B vs. A", "suite", "metric", ("pairs", "num"), ("A", "num"), ("B", "num"), ("B - A", "num"),
                  ("95 % CI", "num"), ("A only", "num"), ("B only", "num"), ("McNemar p", "num"), ("Holm p", "num")]


def write_page(text: str, out_file) -> Path:
    """Write the page ``text`` to ``out_file`` (its directory made); return the path."""
    out_file = Path(out_file)
    out_file.parent.mkdir(parents=True, exist_ok=True)
    out_file.write_text(text, encoding="utf-8")
    return out_file


def _pct(x) -> Cell:
    return Cell("-" if x is None else f"{100 * x:.1f}", None if x is None else round(100 * x, 6))


def _num(x, scale=1.0, digits=3) -> Cell:
    return Cell("-" if x is None else f"{scale * x:.{digits}f}", None if x is None else scale * x)


def _interval(block) -> Cell:
    lo, hi = block["wilson_low"], block["wilson_high"]
    return Cell(f"{100 * lo:.1f}-{100 * hi:.1f}{ci_bar(block['success_rate'], lo, hi)}", round(100 * lo, 6), raw=True)


def _summary_of(run) -> dict:
    """The run's ``summary.json`` where its source is a run directory (for its command and settings), else ``{}``."""
    path = Path(run.source)
    path = path.parent if path.is_file() else path
    try:
        data = json.loads((path / "summary.json").read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _summary_section(data, runs) -> str:
    cards = []
    for run in data["runs"]:
        for s in run["suites"]:
            o = s["overall"]
            cards.append(f'<div class="card"><div class="label">{esc(run["label"])} · {esc(s["suite"])}</div>'
                         f'<div class="big">{100 * o["success_rate"]:.1f} %</div><div class="sub">Wilson 95 %: '
                         f'{100 * o["wilson_low"]:.1f}-{100 * o["wilson_high"]:.1f} · {o["successes"]}/{o["n"]} '
                         "episodes</div></div>")
    rows = []
    for run in runs:
        meta = _summary_of(run)
        rec = run.records[0]
        rows.append([run.label, Cell(str(run.source), cls="wide"), meta.get("suite", rec.get("suite")),
                     meta.get("policy", rec.get("policy")), meta.get("codec", rec.get("codec")) or "-",
                     meta.get("decode", rec.get("decode")) or "-", len(run.records),
                     Cell(f"<code>{esc(meta['command'])}</code>" if meta.get("command") else "-", raw=True,
                          cls="wide")])
    runs_table = table(["run", "source", "suite", "policy", "codec", "decode", ("episodes", "num"), "command"], rows,
                       caption="the runs on this page")
    return f'<div class="cards">{"".join(cards)}</div>{runs_table}'


def _task_rows(data) -> list:
    rows = []
    for run in data["runs"]:
        for s in run["suites"]:
            for t in [*s["tasks"], {**s["overall"], "task_id": "all", "task": "all tasks (pooled)"}]:
                terms = t["terminations"]
                task_id = Cell(t["task_id"], -1 if t["task_id"] == "all" else t["task_id"])
                rows.append([run["label"], s["suite"], task_id, Cell(t["task"], cls="wide"), t["n"], t["successes"],
                             _pct(t["success_rate"]), _interval(t), _num(t["mean_steps"], digits=1),
                             terms["safety_stop"], terms["truncated"]])
    return rows


_TASK_HEADERS = ["run", "suite", ("task", "num"), "instruction", ("n", "num"), ("successes", "num"),
                 ("success %", "num"), ("Wilson 95 % (%)", "num"), ("mean steps", "num"), ("safety stops", "num"),
                 ("truncated", "num")]


def _path_section(data) -> str | None:
    rows = []
    for run in data["runs"]:
        for s in run["suites"]:
            o = s["overall"]
            if "dtw_mean" not in o:
                continue
            rows.append([run["label"], s["suite"], o.get("n_dtw"), _num(o["dtw_mean"], 100), _num(o["dtw_best"], 100),
                         _num(o.get("score_mean"), digits=2), _num(o.get("score_best"), digits=2),
                         _num(o.get("first_lap_dtw_mean"), 100), _num(o.get("first_lap_score_mean"), digits=2)])
    if not rows:
        return None
    return table(["run", "suite", ("rollouts", "num"), ("DTW x1e-2 avg ↓", "num"), ("DTW best", "num"),
                  ("Score avg ↑", "num"), ("Score best", "num"), ("first-lap DTW avg", "num"),
                  ("first-lap Score avg", "num")], rows,
                 caption="average and best over all rollouts (best = minimum DTW, maximum Score); DTW x1e-2")


def _figures(runs, reference) -> str:
    from dsd_bench.analysis.plots import plot_paths, plot_success_rates

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        png = plot_success_rates(runs, Path(tmp) / "success.png")
        out.append(image(png.read_bytes(), "success rate per task and run with Wilson 95 % intervals",
                         "success rate per task and run, Wilson 95 % intervals"))
        suites = sorted({r["suite"] for run in runs for r in run.records if r.get("path")})
        for suite in suites if reference is not None else []:
            per_run = [(run.label, [r for r in run.records if r.get("suite") == suite]) for run in runs]
            png = plot_paths(per_run, reference, Path(tmp) / f"paths-{suite}.png", title=suite)
            out.append(image(png.read_bytes(), f"{suite}: executed paths against the reference",
                             f"{suite}: executed image-plane paths (normalized) against the reference, dashed"))
    return f'<div class="figs">{"".join(out)}</div>'


def paired_rows(data) -> list:
    """Table rows of :func:`~dsd_bench.analysis.report.compare`'s data (:data:`PAIRED_HEADERS`): success, DTW,
    Score per suite."""
    label = f"{data['b']['label']} vs. {data['a']['label']}"
    rows = []
    for s in data["suites"]:
        rows.append([label, s["suite"], "success %", s["n_pairs"], _pct(s["a_success_rate"]), _pct(s["b_success_rate"]),
                     Cell(f"{100 * s['difference']:+.1f}", 100 * s["difference"]),
                     Cell(f"{100 * s['ci_low']:+.1f} to {100 * s['ci_high']:+.1f}", 100 * s["ci_low"]),
                     s["a_only"], s["b_only"], Cell(f"{s['mcnemar_p']:.3g}", s["mcnemar_p"]),
                     Cell(f"{s['holm_p']:.3g}", s["holm_p"])])
        for field, name, scale, digits in (("dtw", "DTW x1e-2", 100, 3), ("score", "Score", 1, 2)):
            m = s.get(field)
            if m is not None:
                rows.append([label, s["suite"], name, m["n_pairs"], _num(m["a_mean"], scale, digits),
                             _num(m["b_mean"], scale, digits),
                             Cell(f"{scale * m['difference']:+.{digits}f}", scale * m["difference"]),
                             Cell(f"{scale * m['ci_low']:+.{digits}f} to {scale * m['ci_high']:+.{digits}f}",
                                  scale * m["ci_low"]), None, None, None, None])
    return rows


def _paired_note(data) -> str:
    conf = round(100 * data["confidence"])
    return (f'<p class="note">B - A over matched (suite, task, episode, seed) pairs; {conf} % interval from a paired, '
            f"task-stratified bootstrap ({data['n_boot']} resamples, seed {data['seed']}); exact McNemar p-values, "
            "Holm-adjusted across suites. Success in percentage points.</p>")


def _paired_section(runs, n_boot: int, seed: int) -> str:
    rows, notes, last = [], [], None
    for run in runs[1:]:
        try:
            last = compare(runs[0], run, n_boot=n_boot, seed=seed)
        except PairingError as exc:
            notes.append(f'<p class="note">{esc(run.label)} vs. {esc(runs[0].label)}: not paired ({esc(exc)})</p>')
            continue
        rows += paired_rows(last)
    body = (_paired_note(last) + table(PAIRED_HEADERS, rows)) if rows else ""
    return body + "".join(notes)


def _caption(rec, run_label: str | None = None) -> str:
    outcome = ('<span class="badge ok">success</span>' if rec["success"]
               else f'<span class="badge bad">{esc(rec["termination"])}</span>')
    bits = [f"episode {rec['episode']}", f"seed {rec['seed']}", f"{rec.get('steps')} steps"]
    if rec.get("dtw") is not None:
        bits.append(f"DTW {100 * rec['dtw']:.2f}e-2")
    head = f"<strong>{esc(run_label)}</strong> " if run_label else ""
    return f"{head}{outcome} {esc(' · '.join(bits))}"


def _filmed(run, page_path):
    """``(record, src)`` of the run's filmed episodes whose file is there; and how many files are missing."""
    out, missing = [], 0
    homes = run.homes or [Path(run.source)] * len(run.records)
    for rec, home in zip(run.records, homes):
        if rec.get("video"):
            path = Path(home) / rec["video"]
            if path.is_file():
                out.append((rec, relative_src(path, page_path)))
            else:
                missing += 1
    return out, missing


def _videos_section(runs, page_path) -> str:
    parts = []
    for run in runs:
        filmed, missing = _filmed(run, page_path)
        if missing:
            parts.append(f'<p class="note">{esc(run.label)}: {missing} recorded videos are not beside the page\'s '
                         "runs (moved or deleted)</p>")
        by_task: dict = {}
        for rec, src in filmed:
            by_task.setdefault((str(rec.get("suite")), rec["task_id"], str(rec.get("task"))), []).append((rec, src))
        for (suite, task_id, task), items in sorted(by_task.items(), key=lambda kv: kv[0][:2]):
            parts.append(f"<h3>{esc(run.label)} · {esc(suite)} task {task_id}: {esc(task)}</h3>")
            for name, keep in (("success", True), ("failure", False)):
                group = [(r, s) for r, s in sorted(items, key=lambda x: x[0]["episode"]) if bool(r["success"]) is keep]
                if group:
                    figs = "".join(video(s, _caption(r), f"{run.label}, task {task_id}, episode {r['episode']}")
                                   for r, s in group)
                    parts.append(f'<p class="note">{name}: {len(group)}</p><div class="videos">{figs}</div>')
    if not any("<video" in p for p in parts):
        parts.append('<p class="note">No rollout videos in these runs: play them with <code>dsd-bench run ... '
                     "--video N</code> to film the first N episodes of every task.</p>")
    return "".join(parts)


def _subtitle(runs) -> str:
    return "<p>" + esc(", ".join(f"{r.label} ({r.source})" for r in runs)) + "</p>"


def report_page(runs, page_path, *, reference=None, plots: bool = True, n_boot: int = 2000, seed: int = 0) -> str:
    """The HTML page of ``runs`` (see the module docstring) to be written at ``page_path`` (its videos are linked
    relative to it); ``reference``: the reference path of the path figure (``None``: no path figure)."""
    runs = list(runs)
    data = report(runs)
    sections = [("summary", "Summary", _summary_section(data, runs)),
                ("tasks", "Success per task", '<p class="note">Success rate (%) with Wilson 95 % intervals; '
                 "<em>all</em> pools a suite's episodes.</p>" + table(_TASK_HEADERS, _task_rows(data)))]
    path = _path_section(data)
    if path is not None:
        sections.append(("lighttrack", "Path tracking (LightTrack)", path))
    if plots:
        sections.append(("plots", "Figures", _figures(runs, reference)))
    if len(runs) > 1:
        sections.append(("paired", "Paired comparisons", _paired_section(runs, n_boot, seed)))
    sections.append(("videos", "Rollout videos", _videos_section(runs, page_path)))
    return page("dsd-bench report", sections, subtitle_html=_subtitle(runs),
                footer_html="Generated by <code>dsd-bench report --html</code>.")


def _pair_videos(run_a, run_b, page_path, limit: int = 6) -> str:
    a = {(str(r.get("suite")), r["task_id"], r["episode"], r["seed"]): (r, s) for r, s in _filmed(run_a, page_path)[0]}
    b = {(str(r.get("suite")), r["task_id"], r["episode"], r["seed"]): (r, s) for r, s in _filmed(run_b, page_path)[0]}
    keys = sorted(set(a) & set(b))
    if not keys:
        return ('<p class="note">No trial is filmed in both runs: play both with <code>--video N</code> (the same '
                "seeds) to see them side by side.</p>")
    out = []
    for key in keys[:limit]:
        (ra, sa), (rb, sb) = a[key], b[key]
        out.append(f"<h3>{esc(key[0])} task {key[1]}, episode {key[2]} (seed {key[3]})</h3><div class=\"pair\">"
                   + video(sa, _caption(ra, run_a.label), f"A, episode {key[2]}")
                   + video(sb, _caption(rb, run_b.label), f"B, episode {key[2]}") + "</div>")
    if len(keys) > limit:
        out.append(f'<p class="note">{len(keys) - limit} more trials are filmed in both runs.</p>')
    return "".join(out)


def compare_page(run_a, run_b, data: dict, page_path) -> str:
    """The HTML page of ``dsd-bench compare A B``: ``data`` is :func:`~dsd_bench.analysis.report.compare`'s."""
    both = report([run_a, run_b])
    sections = [("summary", "Summary", _summary_section(both, [run_a, run_b])),
                ("paired", "Paired comparison (B - A)", _paired_note(data) + table(PAIRED_HEADERS, paired_rows(data))),
                ("tasks", "Success per task", table(_TASK_HEADERS, _task_rows(both)))]
    path = _path_section(both)
    if path is not None:
        sections.append(("lighttrack", "Path tracking (LightTrack)", path))
    sections.append(("videos", "The same trials, side by side", _pair_videos(run_a, run_b, page_path)))
    sub = f"<p>A = {esc(run_a.label)} ({esc(run_a.source)}), B = {esc(run_b.label)} ({esc(run_b.source)})</p>"
    return page("dsd-bench compare", sections, subtitle_html=sub,
                footer_html="Generated by <code>dsd-bench compare --html</code>.")

