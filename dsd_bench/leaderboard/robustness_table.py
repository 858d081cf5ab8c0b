"""The leaderboard's robustness table, read from a committed ``dsd-bench study robustness`` folder.

One row per method (codec and decoding, ``DSD-BIN [argmax]``; the scripted expert last, the reference), one
column per perturbation axis at the **strongest level the study played**, and in each cell the drop against the
control arm on the same trials: perturbed minus control success, in percentage points, with the study's own 95 %
interval (two-level bootstrap over training seeds, then trials; the trial bootstrap with one seed) and ``*`` where
the study's Holm-adjusted exact McNemar p is under 0.05. The cells are the study's ``table.drops`` rows of
``study.json`` as written (:mod:`dsd_bench.studies.robustness_tables`), pooled over its suites (scope ``all``)
when it has several: nothing is recomputed here. The study folder is ``leaderboard/robustness_study/``; without
its ``study.json`` the leaderboard has no robustness section, and a malformed one raises
:class:`StudyFileError` naming the file and what was expected.

>>> row = {"method": "BIN [argmax]", "arm": "layout:2", "scope": "goal", "difference": -25.0, "low": -50.0,
...        "high": 0.0, "p_holm": 0.5, "n_pairs": 4, "interval": "trials"}
>>> doc = {"format": FORMAT, "command": "dsd-bench study robustness", "seeds": [0], "states": 2, "tasks": [7],
...        "suites": ["goal"], "axes": ["layout"], "levels": [1, 2], "table": {"drops": [row]}}
>>> table = robustness_rows(check_study(doc, "robustness_study/study.json"))
>>> table["columns"], table["rows"][0]["cells"]["layout"]
(['layout:2'], '-25.0 [-50.0, +0.0]')
>>> render_robustness(None)
[]
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from dsd_bench.leaderboard.schema import SubmissionError

__all__ = ["ROBUSTNESS_DIR", "FORMAT", "ALPHA", "REFERENCE", "StudyFileError", "read_robustness", "check_study",
           "robustness_rows", "render_robustness", "robustness_html"]

ROBUSTNESS_DIR = "robustness_study"
FORMAT = "dsd-bench-robustness-study"
#: A cell is marked significant where the study's Holm-adjusted p is under this.
ALPHA = 0.05
#: The study's label of the scripted expert's runs, the reference row.
REFERENCE = "scripted"
POOLED = "all"


class StudyFileError(SubmissionError):
    """A committed study file the leaderboard reads is malformed; the message starts with the file's path."""


def _expect(ok: bool, where: str, what: str, value) -> None:
    if not ok:
        raise StudyFileError(f"{where}: expected {what}, received {value!r}")


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def check_study(doc, rel: str) -> dict:
    """``doc`` (a robustness ``study.json``, read from ``rel``) if it holds what the table needs, else
    :class:`StudyFileError` naming ``rel``, the field and what was expected."""
    _expect(isinstance(doc, dict), rel, "a JSON object", type(doc).__name__)
    _expect(doc.get("format") == FORMAT, f"{rel}: format", repr(FORMAT), doc.get("format"))
    for key, what, ok in (("command", "a string", lambda v: isinstance(v, str) and v),
                          ("seeds", "a list of training seeds (integers)",
                           lambda v: isinstance(v, list) and v and all(isinstance(s, int) for s in v)),
                          ("states", "a positive integer", lambda v: isinstance(v, int) and v > 0),
                          ("tasks", "null or a list of task ids", lambda v: v is None or isinstance(v, list)),
                          ("suites", "a non-empty list of suite names",
                           lambda v: isinstance(v, list) and v and all(isinstance(s, str) for s in v)),
                          ("axes", "a non-empty list of axis names",
                           lambda v: isinstance(v, list) and v and all(isinstance(s, str) for s in v)),
                          ("levels", "a non-empty list of levels 1..3",
                           lambda v: isinstance(v, list) and v and all(x in (1, 2, 3) for x in v)),
                          ("table", "an object with a list 'drops'",
                           lambda v: isinstance(v, dict) and isinstance(v.get("drops"), list))):
        _expect(key in doc and ok(doc[key]), f"{rel}: {key}", what, doc.get(key, "<missing>"))
    for i, row in enumerate(doc["table"]["drops"]):
        where = f"{rel}: table.drops[{i}]"
        _expect(isinstance(row, dict), where, "an object", type(row).__name__)
        for key in ("method", "arm", "scope", "interval"):
            _expect(isinstance(row.get(key), str), f"{where}.{key}", "a string", row.get(key, "<missing>"))
        for key in ("difference", "low", "high", "p_holm"):
            _expect(_number(row.get(key)), f"{where}.{key}", "a finite number", row.get(key, "<missing>"))
        _expect(row["low"] <= row["difference"] <= row["high"], f"{where}.low/high",
                "an interval around the difference", [row["low"], row["difference"], row["high"]])
        _expect(0 <= row["p_holm"] <= 1, f"{where}.p_holm", "a probability in [0, 1]", row["p_holm"])
        _expect(isinstance(row.get("n_pairs"), int) and row["n_pairs"] > 0, f"{where}.n_pairs",
                "a positive integer", row.get("n_pairs", "<missing>"))
    scopes = {r["scope"] for r in doc["table"]["drops"]}
    _expect(POOLED in scopes or len(scopes) <= 1, f"{rel}: table.drops", f"a pooled scope {POOLED!r} where the "
            "drops cover several suites", sorted(scopes))
    return doc


def read_robustness(leaderboard_dir) -> dict | None:
    """The committed robustness study's ``study.json`` (checked by :func:`check_study`), ``None`` without one."""
    path = Path(leaderboard_dir) / ROBUSTNESS_DIR / "study.json"
    if not path.is_file():
        return None
    rel = f"{ROBUSTNESS_DIR}/study.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise StudyFileError(f"{rel}: expected valid JSON, received a file that is not ({exc})") from None
    return check_study(doc, rel)


def _cell(row: dict) -> str:
    mark = " *" if row["p_holm"] < ALPHA else ""
    return f"{row['difference']:+.1f} [{row['low']:+.1f}, {row['high']:+.1f}]{mark}"


def _joined(values) -> str:
    return "/".join(str(v) for v in dict.fromkeys(values)) or "-"


def robustness_rows(doc: dict) -> dict:
    """The table of a checked study document: ``columns`` (the arms shown, ``"layout:2"``), ``axes``, ``level``,
    ``scope`` and ``rows``: one dict per method, the study's order with the reference last, each with ``method``,
    ``reference`` (bool), ``cells`` (axis -> text, ``-`` where the study has no drop), ``drops`` (axis -> the
    study's row or ``None``), ``intervals`` and ``pairs`` (the kinds of interval and paired-trial counts)."""
    level = max(doc["levels"])
    columns = [f"{axis}:{level}" for axis in doc["axes"]]
    drops = doc["table"]["drops"]
    scope = POOLED if any(r["scope"] == POOLED for r in drops) else (drops[0]["scope"] if drops else None)
    keyed = {(r["method"], r["arm"]): r for r in drops if r["scope"] == scope}
    methods = list(dict.fromkeys(r["method"] for r in drops if r["scope"] == scope))
    methods = [m for m in methods if m != REFERENCE] + [m for m in methods if m == REFERENCE]
    rows = []
    for m in methods:
        found = {axis: keyed.get((m, arm)) for axis, arm in zip(doc["axes"], columns)}
        shown = [r for r in found.values() if r is not None]
        rows.append({"method": m, "reference": m == REFERENCE, "drops": found,
                     "cells": {axis: "-" if r is None else _cell(r) for axis, r in found.items()},
                     "intervals": _joined(r["interval"] for r in shown), "pairs": _joined(r["n_pairs"] for r in shown)})
    return {"columns": columns, "axes": list(doc["axes"]), "level": level, "scope": scope, "rows": rows}


def _method_name(row: dict) -> str:
    return "scripted expert (reference)" if row["reference"] else row["method"]


def _about(doc: dict, table: dict) -> str:
    """The sentences under the table: what a cell is, which level and scope, the command, seeds and trials."""
    tasks = "every task" if doc["tasks"] is None else f"{len(doc['tasks'])} task(s)"
    scope = (f"pooled over its suites ({', '.join(doc['suites'])})" if table["scope"] == POOLED
             else f"on suite {table['scope'] or doc['suites'][0]}")
    return (f"One row per method, the scripted expert last as the reference; one column per axis at the strongest "
            f"level the study played (level {table['level']} of {', '.join(map(str, doc['levels']))}; every level "
            f"is on the study page). A cell: success in the perturbed arm minus the control arm on the same trials, "
            f"percentage points, {scope}, with the study's 95 % interval (column interval: `two-level`, the bootstrap "
            f"over training seeds, then trials; `trials`, with one training seed, the paired bootstrap over trials); "
            f"`*`: Holm-"
            f"adjusted exact McNemar p < {ALPHA:g} over every drop of the study. Negative: the perturbation costs "
            f"success. Study: `{doc['command']}`; training seeds {', '.join(map(str, doc['seeds']))} (the scripted "
            f"expert: one run); trials: {doc['states']} fixed initial state(s) x {tasks} per suite and arm, the same "
            f"in every arm. Cells are the study's own numbers (`{ROBUSTNESS_DIR}/study.json`); its page, "
            f"[{ROBUSTNESS_DIR}/study.md]({ROBUSTNESS_DIR}/study.md), has every level, suite and the DSD-minus-raw "
            f"differences.")


HEADING = "Robustness: drop against the control"


def render_robustness(doc: dict | None) -> list[str]:
    """The section's Markdown lines (a heading, the table, what it shows), ``[]`` without a study."""
    if doc is None:
        return []
    table = robustness_rows(doc)
    head = ["method", *table["columns"], "interval", "paired trials"]
    lines = [f"## {HEADING}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table["rows"]:
        lines.append("| " + " | ".join([_method_name(r), *(r["cells"][a] for a in table["axes"]), r["intervals"],
                                         r["pairs"]]) + " |")
    if not table["rows"]:
        lines.append("| (no finished drop yet) |" + " - |" * (len(head) - 1))
    return lines + ["", _about(doc, table), ""]


def robustness_html(doc: dict | None) -> str | None:
    """The section's HTML body (the same rows and text as :func:`render_robustness`), ``None`` without a study."""
    if doc is None:
        return None
    from dsd_bench.analysis.html_page import Cell, esc, table as html_table

    table = robustness_rows(doc)
    head = ["method", *[(c, "num") for c in table["columns"]], "interval", ("paired trials", "num")]
    body = [[Cell(_method_name(r), cls="wide"),
             *[Cell(r["cells"][a], None if r["drops"][a] is None else r["drops"][a]["difference"])
               for a in table["axes"]], r["intervals"], r["pairs"]] for r in table["rows"]]
    if not body:
        body = [["(no finished drop yet)", *["-"] * (len(head) - 1)]]
    about = esc(_about(doc, table)).replace(f"[{ROBUSTNESS_DIR}/study.md]({ROBUSTNESS_DIR}/study.md)",
                                            f'<a href="{ROBUSTNESS_DIR}/study.html">{ROBUSTNESS_DIR}/study.html</a>')
    about = re.sub(r"`([^`]*)`", r"<code>\1</code>", about)
    return html_table(head, body) + f'<p class="note">{about}</p>'
