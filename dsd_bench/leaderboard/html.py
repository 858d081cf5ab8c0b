"""``dsd-bench leaderboard build --html``: the leaderboard as one page, ``leaderboard/index.html``, and its studies'.

The page has every table of the Markdown leaderboard (:func:`~dsd_bench.leaderboard.readme.render_readme`): the
``libero-style`` table across suites, the robustness table when ``robustness_study/study.json`` is committed
(:mod:`~dsd_bench.leaderboard.robustness_table`), then one table per suite with the same rows in the same order, each row's
status (``reproduced`` / ``reported``) as a badge, its command on hover of its name and its whole provenance
(command, commit, settings hash, weights and their rebuild command, verification, the submission file) in a
collapsed block that a click or Enter expands; each suite's figure inline; and links to the studies' pages,
which :func:`build_html` writes beside their ``study.md`` as ``study.html``
(:func:`~dsd_bench.analysis.html_study.study_page`). The GitHub workflow ``pages.yml`` builds them and publishes
the leaderboard folder as a Pages artifact.

>>> html = render_html([], [])
>>> html.count("<table"), "No submissions yet" in html
(0, True)
"""

from __future__ import annotations

from pathlib import Path

from dsd_bench.analysis.html_page import Cell, ci_bar, details, esc, image, page, table
from dsd_bench.leaderboard.libero_table import LIBERO_STYLE_SUITES, _TITLES, method_rows
from dsd_bench.leaderboard.readme import (_sort_key, decode_cell, find_studies, read_submissions, rebuild_text,
                                          row_anchor)
from dsd_bench.leaderboard.robustness_table import HEADING, read_robustness, robustness_html
from dsd_bench.leaderboard.schema import DEFAULT_DIR, SubmissionError, slugify

__all__ = ["render_html", "build_html", "STUDY_PAGE", "INDEX"]

INDEX, STUDY_PAGE = "index.html", "study.html"


def _status(sub: dict) -> Cell:
    ok = sub["status"] == "reproduced"
    return Cell(f'<span class="badge {"ok" if ok else "warn"}">{esc(sub["status"])}</span>', sub["status"], raw=True)


def _pct(x) -> Cell:
    return Cell(f"{100 * x:.1f}", 100 * x)


def _num(x, scale=1.0, digits=2) -> Cell:
    return Cell("-" if x is None else f"{scale * x:.{digits}f}", None if x is None else scale * x)


def _policy(policy: str) -> Cell:
    """A policy's cell: a checkpoint path as its last two parts (the whole path on hover)."""
    parts = Path(policy).parts
    shown = policy if len(parts) <= 2 else "…/" + "/".join(parts[-2:])
    return Cell(f"<code>{esc(shown)}</code>", policy, raw=True, title=policy, cls="nowrap")


def _provenance(sub: dict) -> str:
    """The expandable block of a row: what produced it and how it was checked."""
    file = f"submissions/{slugify(sub['name'])}.json"
    items = [f"command: <code>{esc(sub['command'])}</code>", f"git commit <code>{esc(sub['git_commit'])}</code>, "
             f"dsd-bench {esc(sub['dsd_bench_version'])}, {esc(sub['date'])}",
             f"settings hash <code>{esc(sub['settings_hash'])}</code>"]
    ck = sub["provenance"]["checkpoint"]
    if ck is not None:
        items.append(f"weights SHA-256 <code>{esc(ck['sha256'])}</code>" if ck["sha256"] else
                     "weights not hashed (they were not present when it was submitted)")
        if ck["rebuild"] is not None:
            text = rebuild_text(ck["rebuild"])
            items.append("rebuilt by " + esc(text).replace("`", ""))
    check = sub.get("verification")
    if check is not None:
        items.append(f"re-run with <code>{esc(check['command'])}</code> on {esc(check['date'])} at "
                     f"<code>{esc((check['git_commit'] or 'no commit')[:10])}</code>: every episode matched")
    items.append(f'submission: <a href="{esc(file)}">{esc(file)}</a>')
    return details("provenance", "<ul>" + "".join(f"<li>{i}</li>" for i in items) + "</ul>")


def _suite_table(subs: list) -> str:
    path = any(s["overall"].get("dtw_mean") is not None or s["overall"].get("score_mean") is not None for s in subs)
    head = [("#", "num"), "name", "status", "policy", "codec", "decode", ("success %", "num"),
            ("95 % CI (%)", "num"), ("episodes", "num")]
    if path:
        head += [("DTW x1e-2 avg ↓", "num"), ("DTW best", "num"), ("Score avg ↑", "num"), ("Score best", "num"),
                 ("safety stops", "num")]
    head += ["commit", "date", "provenance"]
    rows = []
    for rank, s in enumerate(subs, 1):
        o = s["overall"]
        name = Cell(f'<span id="{esc(row_anchor(s))}">{esc(s["name"])}</span>', s["name"], raw=True,
                    title=f"{s['command']} (commit {s['git_commit'][:10]})", cls="wide")
        row = [rank, name, _status(s), _policy(s["policy"]),
               s["codec"] or "-", decode_cell(s), _pct(o["success_rate"]),
               Cell(f"{100 * o['wilson_low']:.1f}-{100 * o['wilson_high']:.1f}"
                    f"{ci_bar(o['success_rate'], o['wilson_low'], o['wilson_high'])}", 100 * o["wilson_low"], raw=True),
               s["n_episodes"]]
        if path:
            row += [_num(o.get("dtw_mean"), 100, 3), _num(o.get("dtw_best"), 100, 3), _num(o.get("score_mean")),
                    _num(o.get("score_best")), o.get("safety_stops")]
        row += [Cell(f"<code>{esc(s['git_commit'][:10])}</code>", s["git_commit"], raw=True, cls="nowrap"),
                Cell(s["date"], cls="nowrap"), Cell(_provenance(s), raw=True, cls="nowrap")]
        rows.append(row)
    return table(head, rows)


def _libero_section(submissions) -> str | None:
    rows = method_rows(submissions)
    if not rows:
        return None
    body = []
    for rank, r in enumerate(rows, 1):
        cells = [Cell("-") if c is None else Cell(f"{c[0]:.1f} [{c[1]:.1f}, {c[2]:.1f}]", c[0])
                 for c in (r["cells"][s] for s in LIBERO_STYLE_SUITES)]
        avg = Cell("-") if r["average"] is None else Cell(f"{r['average']:.1f}", r["average"])
        body.append([rank, Cell(r["method"], cls="wide"), r["codec"], r["decode"], *cells, avg, r["trials"]])
    head = [("#", "num"), "method", "codec", "decode", *[(t, "num") for t in _TITLES], ("Average", "num"),
            ("trials", "num")]
    return ('<p class="note">One row per method (a submission\'s <code>method</code>, else its name) over the four '
            "LIBERO-style suites, in the paper's layout: success % [Wilson 95 %], pooled over the method's "
            "submissions on a suite; Average is the mean of the four suite rates, shown when all four are "
            "submitted.</p>" + table(head, body))


def render_html(submissions, studies=(), board=None, robustness=None) -> str:
    """The page for a list of (valid) submission dicts and ``studies`` (``(title, study.md path relative to the
    board)``); ``board``: the leaderboard folder, for its figures (``plots/<suite>.png``, inlined); ``robustness``:
    the robustness study document (:func:`~dsd_bench.leaderboard.robustness_table.read_robustness`), its table
    after the ``libero-style`` one."""
    board = None if board is None else Path(board)
    intro = ('<p class="note">Success rates are over all episodes with Wilson 95 % intervals; rows are sorted by '
             "mean Score where the suite has one, else by success rate. <strong>reproduced</strong> rows were re-run "
             "by <code>dsd-bench leaderboard verify --record</code> and every episode's success (and LightTrack DTW, "
             "to 1e-6) matched; <strong>reported</strong> rows are the submitter's numbers. Hover a name for its "
             "command; expand <em>provenance</em> for the rest.</p>")
    sections = [("about", "About", intro + ("<p>No submissions yet.</p>" if not submissions else ""))]
    libero = _libero_section(submissions)
    if libero is not None:
        sections.append(("libero-style", "libero-style", libero))
    robust = robustness_html(robustness)
    if robust is not None:
        sections.append(("robustness", HEADING, robust))
    by_suite: dict = {}
    for s in submissions:
        by_suite.setdefault(s["suite"], []).append(s)
    for suite, subs in sorted(by_suite.items()):
        body = _suite_table(sorted(subs, key=_sort_key))
        plot = board / "plots" / f"{slugify(suite)}.png" if board is not None else None
        if plot is not None and plot.is_file():
            body += image(plot.read_bytes(), f"{suite}: success rate per submission, Wilson 95 % intervals")
        sections.append((f"suite-{slugify(suite)}", suite, body))
    if studies:
        links = "".join(f'<li><a href="{esc(Path(p).parent.as_posix())}/{STUDY_PAGE}">{esc(t)}</a> '
                        f'(<a href="{esc(p)}">study.md</a>)</li>' for t, p in studies)
        sections.append(("studies", "Studies", f"<p>Each study page holds its command, table and statistics:</p>"
                                               f"<ul>{links}</ul>"))
    return page("dsd-bench leaderboard", sections,
                subtitle_html="<p>Generated by <code>dsd-bench leaderboard build --html</code> from "
                              "<code>submissions/*.json</code>; do not edit by hand.</p>")


def build_html(leaderboard_dir=None) -> list[Path]:
    """Write ``index.html`` and every study's ``study.html`` in the leaderboard folder; return their paths.

    Raises :class:`~dsd_bench.leaderboard.schema.SubmissionError` listing the invalid submissions, writing nothing.
    """
    from dsd_bench.analysis.html_report import write_page
    from dsd_bench.analysis.html_study import is_study_dir, study_page

    board = Path(leaderboard_dir or DEFAULT_DIR)
    subs, problems = read_submissions(board)
    if problems:
        raise SubmissionError("cannot build the leaderboard page: " + "; ".join(problems))
    studies = [(t, p) for t, p in find_studies(board) if is_study_dir(board / Path(p).parent)]
    written = [write_page(render_html(subs, studies, board, read_robustness(board)), board / INDEX)]
    for _, rel in studies:
        folder = board / Path(rel).parent
        written.append(write_page(study_page(folder, folder / STUDY_PAGE), folder / STUDY_PAGE))
    return written
