"""The building blocks of dsd-bench's HTML pages: one self-contained file that makes no network request.

A page (:func:`page`) carries its CSS and JavaScript inline, its figures as ``data:`` URIs (:func:`image`) and its
videos as paths relative to the page (:func:`video`), so it opens from disk, from a CI artifact or from GitHub
Pages alike. Tables (:func:`table`) sort by any column (a button in each header: click, or Tab to it and press
Enter); the page has a table of contents, a skip link, and ``j`` / ``k`` move to the next / previous section.
The layout reads at 1280 px and at a phone's width: wide tables scroll inside their own box, videos flow in a grid.

>>> html = page("demo", [("summary", "Summary", table(["task", ("success %", "num")], [["a", Cell("75.0", 75.0)]]))])
>>> html.startswith("<!DOCTYPE html>"), "http" in html, html.count("<table")
(True, False, 1)
>>> esc('<a href="x">'), ci_bar(0.5, 0.3, 0.7).count('class="ci')
('&lt;a href=&quot;x&quot;&gt;', 3)
"""

from __future__ import annotations

import base64
import html as _html
import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Cell", "esc", "table", "ci_bar", "image", "video", "page", "relative_src", "details"]

CSS = """
:root{--fg:#1d2330;--dim:#5b6475;--bg:#fff;--panel:#f5f7fa;--line:#dde2ea;--accent:#2456c9;--ok:#1f8a4c;
--bad:#c0392b;--warn:#b7791f;font-family:system-ui,-apple-system,"Segoe UI",Roboto,"Helvetica Neue",Arial,sans-serif}
*{box-sizing:border-box}body{margin:0;color:var(--fg);background:var(--bg);line-height:1.45;font-size:15px}
a{color:var(--accent)}a:focus-visible,button:focus-visible,video:focus-visible,summary:focus-visible,
[tabindex]:focus-visible{outline:3px solid var(--accent);outline-offset:2px}
.skip{position:absolute;left:-999px}.skip:focus{left:8px;top:8px;background:#fff;padding:6px 10px;z-index:9}
header.top{background:#17202e;color:#eef2f8;padding:18px 24px}header.top h1{margin:0 0 4px;font-size:22px}
header.top p{margin:2px 0;color:#b8c2d3;font-size:13px}header.top code{color:#eef2f8;background:#2b3648}
nav.toc{position:sticky;top:0;z-index:5;background:var(--panel);border-bottom:1px solid var(--line);
padding:6px 24px;display:flex;flex-wrap:wrap;gap:4px 16px;font-size:14px}nav.toc a{text-decoration:none}
main{max-width:1240px;margin:0 auto;padding:8px 24px 40px}section{margin-top:26px}
section>h2{font-size:19px;margin:0 0 10px;padding-bottom:4px;border-bottom:2px solid var(--line)}
h3{font-size:16px;margin:18px 0 8px}p.note{color:var(--dim);font-size:13px;margin:6px 0}
.cards{display:grid;grid-template-columns:repeat(auto-fill,minmax(210px,1fr));gap:12px}
.card{background:var(--panel);border:1px solid var(--line);border-radius:8px;padding:10px 14px}
.card .label{font-size:13px;color:var(--dim);overflow-wrap:anywhere}.card .big{font-size:26px;font-weight:600}
.card .sub{font-size:13px;color:var(--dim)}
.table-wrap{overflow-x:auto;border:1px solid var(--line);border-radius:8px;margin:8px 0}
table.data{border-collapse:collapse;width:100%;font-size:14px}
table.data th,table.data td{padding:6px 8px;border-bottom:1px solid var(--line);text-align:left;vertical-align:top}
table.data thead th{background:var(--panel);position:sticky;top:0;white-space:nowrap}
table.data tbody tr:nth-child(even){background:#fafbfd}table.data tbody tr:hover{background:#eef3fd}
table.data td.num,table.data th.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
table.data td.nowrap{white-space:nowrap}table.data td.wide{min-width:12em}
table.data caption{caption-side:top;text-align:left;padding:6px 10px;color:var(--dim);font-size:13px}
th button.sort{all:unset;cursor:pointer;font-weight:600}th button.sort::after{content:" \\2195";color:#9aa3b2}
th[aria-sort=ascending] button.sort::after{content:" \\2191";color:var(--fg)}
th[aria-sort=descending] button.sort::after{content:" \\2193";color:var(--fg)}
.ci{position:relative;display:inline-block;width:64px;height:10px;background:#e8ebf0;border-radius:5px;
vertical-align:middle;margin-left:6px}.ci-range{position:absolute;top:2px;height:6px;background:#8fb0ee;
border-radius:3px}.ci-point{position:absolute;top:0;width:3px;height:10px;background:var(--accent)}
.badge{display:inline-block;padding:1px 8px;border-radius:10px;font-size:12px;font-weight:600;background:#e8ebf0}
.badge.ok{background:#dcf3e5;color:var(--ok)}.badge.bad{background:#fbe2df;color:var(--bad)}
.badge.warn{background:#fdf0d8;color:var(--warn)}
.figs{display:flex;flex-wrap:wrap;gap:8px 20px;align-items:flex-start}figure{margin:10px 0;max-width:100%}figure img{max-width:100%;height:auto;border:1px solid var(--line);border-radius:6px}
figcaption{font-size:13px;color:var(--dim)}
.videos{display:grid;grid-template-columns:repeat(auto-fill,minmax(230px,1fr));gap:14px}
.videos figure,.pair figure{margin:0;background:var(--panel);border:1px solid var(--line);border-radius:8px;
padding:8px}.videos video,.pair video{width:100%;height:auto;border-radius:4px;background:#111;display:block}
.pair{display:grid;grid-template-columns:repeat(auto-fit,minmax(230px,1fr));gap:12px;margin-bottom:16px;
max-width:760px}
details{background:var(--panel);border:1px solid var(--line);border-radius:6px;padding:4px 10px;margin:4px 0}
details summary{cursor:pointer}code{font-size:13px;background:#eef1f5;padding:0 3px;border-radius:3px;
overflow-wrap:anywhere}footer{color:var(--dim);font-size:12px;margin-top:30px}
@media (max-width:640px){main{padding:6px 12px 30px}header.top{padding:14px 12px}header.top h1{font-size:19px}
nav.toc{position:static;padding:6px 12px;flex-wrap:nowrap;overflow-x:auto;white-space:nowrap}
table.data{font-size:13px}table.data th,table.data td{padding:5px 7px}.card .big{font-size:22px}}
"""

JS = """
(function(){
function key(td){var v=td.getAttribute('data-v');if(v===null){v=td.textContent.trim();}
var n=parseFloat(v);return isNaN(n)||!/^[-+]?[0-9.]/.test(v)?[1,v.toLowerCase()]:[0,n];}
document.querySelectorAll('table.data.sortable').forEach(function(t){
t.querySelectorAll('thead th').forEach(function(th,i){var b=th.querySelector('button.sort');if(!b)return;
b.addEventListener('click',function(){var asc=th.getAttribute('aria-sort')!=='ascending';
t.querySelectorAll('thead th').forEach(function(o){o.removeAttribute('aria-sort');});
th.setAttribute('aria-sort',asc?'ascending':'descending');var body=t.tBodies[0];
var rows=Array.prototype.slice.call(body.rows);rows.sort(function(a,b){var x=key(a.cells[i]),y=key(b.cells[i]);
if(x[0]!==y[0])return x[0]-y[0];var c=x[1]<y[1]?-1:x[1]>y[1]?1:0;return asc?c:-c;});
rows.forEach(function(r){body.appendChild(r);});});});});
var secs=Array.prototype.slice.call(document.querySelectorAll('main section[id]'));
document.addEventListener('keydown',function(e){if(e.altKey||e.ctrlKey||e.metaKey)return;
var tag=(e.target.tagName||'').toLowerCase();if(tag==='input'||tag==='textarea'||tag==='select')return;
if(e.key!=='j'&&e.key!=='k')return;var y=window.scrollY+5,i;
if(e.key==='j'){for(i=0;i<secs.length;i++){if(secs[i].offsetTop>y+40)break;}}
else{for(i=secs.length-1;i>=0;i--){if(secs[i].offsetTop<y-40)break;}}
if(i>=0&&i<secs.length){secs[i].focus();secs[i].scrollIntoView();}});
})();
"""


def esc(value) -> str:
    """``value`` as HTML text (quotes escaped too, so it may stand in an attribute)."""
    return _html.escape(str(value), quote=True)


@dataclass(frozen=True)
class Cell:
    """A table cell: ``text`` shown (escaped unless ``raw``), ``sort`` its sort key (default: the text)."""

    text: object
    sort: object = None
    raw: bool = False
    title: str | None = None
    cls: str | None = None
    """extra CSS classes: ``nowrap`` (one line), ``wide`` (at least 12em: names)"""


_NUM = ' class="num"'
def _cell(value, numeric: bool) -> str:
    c = value if isinstance(value, Cell) else Cell("-" if value is None else value,
                                                    value if isinstance(value, (int, float)) else None)
    classes = " ".join(x for x in ("num" if numeric else None, c.cls) if x)
    attrs = f' class="{classes}"' if classes else ""
    if c.sort is not None:
        attrs += f' data-v="{esc(c.sort)}"'
    if c.title:
        attrs += f' title="{esc(c.title)}"'
    return f"<td{attrs}>{c.text if c.raw else esc(c.text)}</td>"


def table(headers, rows, *, caption: str | None = None, sortable: bool = True, table_id: str | None = None) -> str:
    """An HTML table: ``headers`` are names or ``(name, "num")`` for right-aligned numeric columns; each row a list
    of values (``None`` shows ``-``) or :class:`Cell`; with ``sortable`` every header is a sort button."""
    heads = [(h, False) if isinstance(h, str) else (h[0], h[1] == "num") for h in headers]
    cls = "data sortable" if sortable else "data"
    th = "".join(f'<th scope="col"{_NUM if num else ""}>'
                 + (f'<button class="sort" type="button">{esc(name)}</button>' if sortable else esc(name)) + "</th>"
                 for name, num in heads)
    body = "".join("<tr>" + "".join(_cell(v, heads[i][1] if i < len(heads) else False) for i, v in enumerate(row))
                   + "</tr>" for row in rows)
    ident = f' id="{esc(table_id)}"' if table_id else ""
    cap = f"<caption>{esc(caption)}</caption>" if caption else ""
    return f'<div class="table-wrap"><table class="{cls}"{ident}>{cap}<thead><tr>{th}</tr></thead>' \
           f"<tbody>{body}</tbody></table></div>"


def ci_bar(rate, low, high) -> str:
    """A small bar: the interval ``[low, high]`` and the point ``rate`` (fractions in [0, 1])."""
    if rate is None or low is None or high is None:
        return ""
    lo, hi, p = (max(0.0, min(1.0, float(x))) * 100 for x in (low, high, rate))
    return (f'<span class="ci" aria-hidden="true"><span class="ci-range" style="left:{lo:.1f}%;width:{hi - lo:.1f}%">'
            f'</span><span class="ci-point" style="left:calc({p:.1f}% - 1px)"></span></span>')


def image(data: bytes, alt: str, caption: str | None = None, mime: str = "image/png") -> str:
    """A figure whose image is inline (a ``data:`` URI of ``data``)."""
    uri = f"data:{mime};base64,{base64.b64encode(data).decode()}"
    cap = f"<figcaption>{esc(caption)}</figcaption>" if caption else ""
    return f'<figure><img src="{uri}" alt="{esc(alt)}">{cap}</figure>'


def relative_src(target, page_path) -> str:
    """``target``'s path relative to the directory of the page at ``page_path``, with ``/`` separators."""
    rel = os.path.relpath(Path(target).resolve(), Path(page_path).resolve().parent)
    return Path(rel).as_posix()


def video(src: str, caption_html: str, label: str) -> str:
    """A playable ``<video>`` (MP4, controls, muted so it may autoplay nowhere but play on a click) in a figure."""
    return (f'<figure><video controls muted playsinline preload="metadata" aria-label="{esc(label)}">'
            f'<source src="{esc(src)}" type="video/mp4"></video><figcaption>{caption_html}</figcaption></figure>')


def details(summary: str, body_html: str) -> str:
    """A collapsed block that expands on a click or Enter."""
    return f"<details><summary>{esc(summary)}</summary>{body_html}</details>"


def page(title: str, sections, *, subtitle_html: str = "", footer_html: str = "") -> str:
    """The whole HTML document: a header, a table of contents and one ``<section>`` per ``(id, heading, html)``."""
    toc = "".join(f'<a href="#{esc(i)}">{esc(h)}</a>' for i, h, _ in sections)
    body = "".join(f'<section id="{esc(i)}" tabindex="-1" aria-labelledby="{esc(i)}-h"><h2 id="{esc(i)}-h">'
                   f"{esc(h)}</h2>{content}</section>" for i, h, content in sections)
    foot = (footer_html + " " if footer_html else "") + "Keys: <kbd>j</kbd> / <kbd>k</kbd> next / previous " \
        "section; Tab to a column header and Enter sorts the table."
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{esc(title)}</title><style>{CSS}</style></head><body>"
            "<a class=\"skip\" href=\"#content\">Skip to content</a>"
            f"<header class=\"top\"><h1>{esc(title)}</h1>{subtitle_html}</header>"
            f"<nav class=\"toc\" aria-label=\"sections\">{toc}</nav>"
            f"<main id=\"content\">{body}<footer>{foot}</footer></main><script>{JS}</script></body></html>\n")
