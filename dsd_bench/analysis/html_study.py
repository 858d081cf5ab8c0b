"""``dsd-bench report STUDY_DIR --html``: a study's page (its ``study.md`` as HTML) with its filmed trials.

A study folder holds ``study.json`` and ``study.md`` (what ``dsd-bench study ...`` writes: the command and setup,
the study table, the paired comparisons with their intervals, the figures) and its runs. :func:`study_page` turns
each ``##`` part of ``study.md`` into a section of the page (tables sortable, figures inline,
:mod:`~dsd_bench.analysis.html_markdown`) and adds the rollout videos: trials filmed in several of the study's runs
(``dsd-bench run --video``; the same task, episode and seed), shown side by side, a few of them.

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "study.json").write_text("{}")
>>> _ = (d / "study.md").write_text("# Toy\\n\\nCommand: `x`\\n\\n## Table\\n\\n| a | b |\\n|---|---|\\n| 1 | 2 |\\n")
>>> is_study_dir(d), study_page(d, d / "study.html").count("<section")
(True, 3)
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from dsd_bench.analysis.html_markdown import inline_html, markdown_html
from dsd_bench.analysis.html_page import esc, image, page, relative_src, video
from dsd_bench.errors import UsageError

__all__ = ["is_study_dir", "study_page", "study_title", "filmed_trials", "STUDY_FILES"]

STUDY_FILES = ("study.json", "study.md")
_PER_ROW = 4


def is_study_dir(path) -> bool:
    """Whether ``path`` is a study folder (it holds ``study.json`` and ``study.md``)."""
    path = Path(path)
    return path.is_dir() and all((path / name).is_file() for name in STUDY_FILES)


def study_title(study_dir) -> str:
    """The first ``#`` heading of the study's ``study.md`` (else the folder's name)."""
    text = (Path(study_dir) / "study.md").read_text(encoding="utf-8")
    first = next((ln[2:].strip() for ln in text.splitlines() if ln.startswith("# ")), None)
    return first or Path(study_dir).name


def _slug(text: str, taken: set) -> str:
    base = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:40] or "part"
    slug, n = base, 2
    while slug in taken:
        slug, n = f"{base}-{n}", n + 1
    taken.add(slug)
    return slug


def _parts(text: str) -> list[tuple[str, str]]:
    """``(heading, markdown)`` of the text before the first ``##`` (heading ``Setup``) and of each ``##`` part."""
    parts, head, body = [], "Setup", []
    for line in text.splitlines():
        if line.startswith("# "):
            continue
        if line.startswith("## "):
            parts.append((head, "\n".join(body)))
            head, body = line[3:].strip(), []
        else:
            body.append(line)
    parts.append((head, "\n".join(body)))
    return [(h, b) for h, b in parts if b.strip() or h != "Setup"]


def filmed_trials(study_dir) -> dict:
    """``{(suite, task_id, episode, seed): [(run label, record, video path), ...]}`` over the study's runs (every
    ``episodes.jsonl`` under it; the label is the run's folder relative to the study's ``runs/``)."""
    study_dir = Path(study_dir)
    root = study_dir / "runs" if (study_dir / "runs").is_dir() else study_dir
    trials: dict = {}
    for f in sorted(study_dir.rglob("episodes.jsonl")):
        text = f.read_text(encoding="utf-8", errors="replace")
        if '"video"' not in text:
            continue
        label = f.parent.relative_to(root).as_posix() if f.parent.is_relative_to(root) else f.parent.name
        for line in text.splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if isinstance(rec, dict) and isinstance(rec.get("video"), str) and (f.parent / rec["video"]).is_file():
                key = (str(rec.get("suite")), rec.get("task_id"), rec.get("episode"), rec.get("seed"))
                trials.setdefault(key, []).append((label, rec, f.parent / rec["video"]))
    return trials


def _caption(label: str, rec: dict) -> str:
    outcome = ('<span class="badge ok">success</span>' if rec.get("success")
               else f'<span class="badge bad">{esc(rec.get("termination"))}</span>')
    extra = f" · DTW {100 * rec['dtw']:.2f}e-2" if rec.get("dtw") is not None else ""
    return f"<strong>{esc(label)}</strong> {outcome} {esc(rec.get('steps'))} steps{extra}"


def _videos(study_dir, page_path, limit: int) -> str:
    trials = {k: v for k, v in filmed_trials(study_dir).items() if len(v) > 1}
    if not trials:
        return ('<p class="note">No trial of this study is filmed in two of its runs. A study films nothing itself: '
                "play a run of it again with <code>dsd-bench run ... --video N</code> (its command, a new "
                "<code>--out</code> under the study folder) for two codecs to see their trials side by side.</p>")
    out = []
    for key in sorted(trials, key=lambda k: tuple(str(x) for x in k))[:limit]:
        suite, task_id, episode, seed = key
        runs = sorted(trials[key], key=lambda x: x[0])[:_PER_ROW]
        out.append(f"<h3>{esc(suite)} task {esc(task_id)}, episode {esc(episode)} (seed {esc(seed)})</h3>"
                   '<div class="pair">' + "".join(
                       video(relative_src(path, page_path), _caption(label, rec), f"{label}, episode {episode}")
                       for label, rec, path in runs) + "</div>")
    if len(trials) > limit:
        out.append(f'<p class="note">{len(trials) - limit} more trials are filmed in several runs.</p>')
    return "".join(out)


def study_page(study_dir, page_path, *, videos: int = 4) -> str:
    """The HTML page of the study in ``study_dir`` to be written at ``page_path`` (see the module docstring);
    ``videos``: how many filmed trials to show side by side."""
    study_dir = Path(study_dir)
    if not is_study_dir(study_dir):
        raise UsageError(f"{str(study_dir)!r}: expected a study folder holding {list(STUDY_FILES)} (what "
                         "`dsd-bench study ... --out DIR` writes)")
    text = (study_dir / "study.md").read_text(encoding="utf-8")
    taken: set = set()
    sections = [(_slug(head, taken), head, markdown_html(body, study_dir, shift=1)) for head, body in _parts(text)]
    shown = set(re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", text))
    extra = [f for f in sorted(study_dir.glob("*.png")) if f.name not in shown]
    if extra:   # figures the study writes but study.md only names (the RL study's curves)
        sections.append((_slug("figures", taken), "More figures", "".join(
            image(f.read_bytes(), f.name, f.name) for f in extra)))
    sections.append((_slug("videos", taken), "Rollout videos: the same trial, side by side",
                     _videos(study_dir, page_path, videos)))
    try:
        command = json.loads((study_dir / "study.json").read_text()).get("command")
    except (ValueError, AttributeError):
        command = None
    sub = f"<p>{esc(study_dir)}</p>" + (f"<p>{inline_html(f'`{command}`')}</p>" if command else "")
    return page(study_title(study_dir), sections, subtitle_html=sub,
                footer_html="Generated by <code>dsd-bench report STUDY_DIR --html</code> from study.md.")
