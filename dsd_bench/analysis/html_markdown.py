"""The Markdown that dsd-bench writes (study pages, the leaderboard README), as HTML.

Only what the generated pages use: ``#``-headings, paragraphs, ``- `` lists, pipe tables (their numeric columns
right-aligned and every table sortable), and inline ``code``, ``**bold**``, ``*emphasis*``, links and images.
Everything else is text, escaped. An image whose target is a file beside the Markdown (``![a](success.png)``) is
inlined as a ``data:`` URI, so the page needs nothing else.

>>> html = markdown_html("## Results\\n\\n| codec | success |\\n|---|---|\\n| BIN | 74.7 |\\n\\nSee `study.json`.")
>>> html.startswith("<h3>Results</h3>"), '<td class="num" data-v="74.7">74.7</td>' in html
(True, True)
>>> html.endswith("<p>See <code>study.json</code>.</p>"), html.count('<button class="sort"')
(True, 2)
"""

from __future__ import annotations

import re
from pathlib import Path

from dsd_bench.analysis.html_page import Cell, esc, image, table

__all__ = ["markdown_html", "inline_html", "markdown_tables"]

_NUMBER = re.compile(r"^[-+]?\d[\d,]*(\.\d+)?(\s*%)?(\s*\(.*\))?(\s*\[.*\])?$")
_BULLET = re.compile(r"^\s*[-*]\s+")
_LEADING = re.compile(r"^[-+]?\d+(\.\d+)?")
_INLINE = re.compile(r"`([^`]+)`|\*\*(.+?)\*\*|!\[([^\]]*)\]\(([^)\s]+)\)|\[([^\]]+)\]\(([^)\s]+)\)|\*([^*\s][^*]*)\*")


def inline_html(text: str, base: Path | None = None) -> str:
    """One line of Markdown inline syntax as HTML (see the module docstring); ``base``: where images are."""
    out, pos = [], 0
    for m in _INLINE.finditer(text):
        out.append(esc(text[pos:m.start()]))
        code, bold, alt, src, label, href, em = m.groups()
        if code is not None:
            out.append(f"<code>{esc(code)}</code>")
        elif bold is not None:
            out.append(f"<strong>{inline_html(bold, base)}</strong>")
        elif src is not None:
            out.append(_image(alt, src, base))
        elif label is not None:
            out.append(f'<a href="{esc(href)}">{inline_html(label, base)}</a>')
        else:
            out.append(f"<em>{esc(em)}</em>")
        pos = m.end()
    return "".join(out) + esc(text[pos:])


def _image(alt: str, src: str, base: Path | None) -> str:
    path = (base / src) if base is not None and "://" not in src else None
    if path is not None and path.is_file() and path.suffix.lower() in (".png", ".svg", ".jpg", ".jpeg"):
        mime = {".png": "image/png", ".svg": "image/svg+xml"}.get(path.suffix.lower(), "image/jpeg")
        return image(path.read_bytes(), alt, mime=mime)
    return f'<span class="note">[figure {esc(src)} not found]</span>'


def _row(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _is_rule(line: str) -> bool:
    cells = _row(line)
    return bool(cells) and all(re.fullmatch(r":?-{3,}:?", c) for c in cells)


def _table(lines: list[str], base) -> str:
    head, body = _row(lines[0]), [_row(ln) for ln in lines[2:]]
    numeric = [bool(body) and all(_NUMBER.match(r[i]) or r[i] in ("-", "") for r in body if i < len(r))
               and any(_NUMBER.match(r[i]) for r in body if i < len(r)) for i in range(len(head))]
    rows = []
    for r in body:
        cells = []
        for i, text in enumerate(r):
            lead = _LEADING.match(text.replace(",", "")) if i < len(numeric) and numeric[i] else None
            label = i == 0 and not numeric[0]   # the row's label: wide enough that a phone scrolls the table
            cells.append(Cell(inline_html(text, base), float(lead.group()) if lead else None, raw=True,
                              cls="wide" if label else None))
        rows.append(cells)
    names = [re.sub(r"[`*]", "", h) for h in head]   # header names are plain text
    return table([(h, "num") if numeric[i] else h for i, h in enumerate(names)], rows)


def markdown_tables(text: str) -> list[tuple[list[str], list[list[str]]]]:
    """``(header, rows)`` of every pipe table in ``text``, cells as written (for tests that count rows)."""
    lines, out, i = text.splitlines(), [], 0
    while i < len(lines):
        if lines[i].startswith("|") and i + 1 < len(lines) and _is_rule(lines[i + 1]):
            j = i + 2
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            out.append((_row(lines[i]), [_row(ln) for ln in lines[i + 2:j]]))
            i = j
        else:
            i += 1
    return out


def markdown_html(text: str, base=None, *, shift: int = 1) -> str:
    """``text`` as HTML; headings go ``shift`` levels down (a page's own ``<h1>`` and ``<h2>`` come first)."""
    base = None if base is None else Path(base)
    lines, out, para, i = text.splitlines(), [], [], 0

    def flush():
        if para:
            out.append(f"<p>{inline_html(' '.join(para), base)}</p>")
            para.clear()

    while i < len(lines):
        line = lines[i]
        heading = re.match(r"^(#{1,6})\s+(.*)$", line)
        if heading:
            flush()
            level = min(6, len(heading.group(1)) + shift)
            out.append(f"<h{level}>{inline_html(heading.group(2), base)}</h{level}>")
        elif line.startswith("|") and i + 1 < len(lines) and _is_rule(lines[i + 1]):
            flush()
            j = i + 2
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            out.append(_table(lines[i:j], base))
            i = j
            continue
        elif _BULLET.match(line):
            flush()
            items = []
            while i < len(lines) and _BULLET.match(lines[i]):
                items.append("<li>" + inline_html(_BULLET.sub("", lines[i]), base) + "</li>")
                i += 1
            out.append(f"<ul>{''.join(items)}</ul>")
            continue
        elif not line.strip():
            flush()
        else:
            para.append(line.strip())
        i += 1
    flush()
    return "".join(out)
