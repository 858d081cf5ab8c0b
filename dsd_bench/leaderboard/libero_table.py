"""The leaderboard's ``libero-style`` table: one row per method over the four LIBERO-style suites.

A method is a submission's ``method`` (or its ``name`` when it has none), so the
submissions of one recipe on Spatial, Object, Goal and Long (each a ``dsd-bench
run`` of its own, each its own file) make one row in the paper's layout. A cell
pools the successes of the method's submissions on that suite (several training
seeds, say) with a Wilson 95 % interval; ``Average`` is the mean of the four suite
rates, as in the paper, shown only when all four are there.

>>> sub = lambda suite, k: {"suite": suite, "name": f"m ({suite})", "method": "m", "codec": "BIN",
...                         "decode": "argmax", "overall": {"n": 10, "successes": k}}
>>> [row["average"] for row in method_rows([sub(s, k) for s, k in zip(LIBERO_STYLE_SUITES, (8, 6, 7, 3))])]
[60.0]
>>> print(render_libero_style([sub("libero-spatial", 8)])[4])
| 1 | m | BIN | argmax | 80.0 [49.0, 94.3] | - | - | - | - | 10 |
"""

from __future__ import annotations

from dsd_bench.metrics.stats import wilson_interval

__all__ = ["LIBERO_STYLE_SUITES", "method_of", "method_rows", "render_libero_style"]

LIBERO_STYLE_SUITES = ("libero-spatial", "libero-object", "libero-goal", "libero-long")
_TITLES = ("Spatial", "Object", "Goal", "Long")


def method_of(sub: dict) -> str:
    """The method a submission belongs to across suites: its ``method``, else its ``name``."""
    return sub.get("method") or sub["name"]


def method_rows(submissions) -> list[dict]:
    """One dict per method with a submission on a LIBERO-style suite, best ``average`` first.

    Each has ``method``, ``codec``, ``decode`` (joined with ``/`` when its
    submissions differ), ``cells`` (suite -> ``(rate, low, high, n)``, rates in
    percent, or ``None``), ``average`` (mean of the four rates in percent, computed as
    the study's tables compute it; ``None`` unless all four are present) and
    ``trials`` (episodes over all its suites).
    """
    counts: dict[str, dict[str, list[int]]] = {}
    labels: dict[str, dict[str, set]] = {}
    for s in submissions:
        if s["suite"] not in LIBERO_STYLE_SUITES:
            continue
        m = method_of(s)
        k, n = counts.setdefault(m, {}).setdefault(s["suite"], [0, 0]), s["overall"]
        k[0] += int(n["successes"])
        k[1] += int(n["n"])
        tags = labels.setdefault(m, {"codec": set(), "decode": set()})
        tags["codec"].add(s.get("codec") or "-")
        tags["decode"].add(s.get("decode") or "argmax")
    rows = []
    for m, by_suite in counts.items():
        cells = {}
        for suite in LIBERO_STYLE_SUITES:
            if suite in by_suite:
                k, n = by_suite[suite]
                low, high = wilson_interval(k, n)
                cells[suite] = (100.0 * k / n, 100.0 * float(low), 100.0 * float(high), n)
            else:
                cells[suite] = None
        rates = [c[0] for c in cells.values() if c is not None]
        rows.append({"method": m, "codec": "/".join(sorted(labels[m]["codec"])),
                     "decode": "/".join(sorted(labels[m]["decode"])), "cells": cells,
                     "average": sum(rates) / 4 if len(rates) == 4 else None,
                     "trials": sum(c[3] for c in cells.values() if c is not None)})
    complete = [r for r in rows if r["average"] is not None]
    partial = [r for r in rows if r["average"] is None]
    complete.sort(key=lambda r: (-r["average"], r["method"].lower()))
    partial.sort(key=lambda r: (-sum(c[0] for c in r["cells"].values() if c) / 4, r["method"].lower()))
    return complete + partial


def render_libero_style(submissions) -> list[str]:
    """The table's Markdown lines (a heading, a sentence, the table), or ``[]`` with no LIBERO-style submission."""
    rows = method_rows(submissions)
    if not rows:
        return []
    head = ["#", "method", "codec", "decode", *_TITLES, "Average", "trials"]
    lines = ["## `libero-style`", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for rank, r in enumerate(rows, 1):
        cells = ["-" if c is None else f"{c[0]:.1f} [{c[1]:.1f}, {c[2]:.1f}]"
                 for c in (r["cells"][s] for s in LIBERO_STYLE_SUITES)]
        avg = "-" if r["average"] is None else f"{r['average']:.1f}"
        lines.append("| " + " | ".join(str(x) for x in (rank, r["method"], r["codec"], r["decode"], *cells, avg,
                                                          r["trials"])) + " |")
    lines += ["", "One row per method (a submission's `method`, else its name) over the four LIBERO-style suites, "
              "in the paper's layout: success % [Wilson 95 %], pooled over the method's submissions on a suite; "
              "Average is the mean of the four suite rates, shown when all four are submitted. Each suite's own "
              "table below has the rows' commands and provenance.", ""]
    return lines
