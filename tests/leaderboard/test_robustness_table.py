"""The leaderboard's robustness table (dsd_bench.leaderboard.robustness_table): read from a committed robustness
study folder, checked cell by cell against the study's study.json and against the records themselves; no study,
no section; a malformed study.json is named with what was expected."""

import json
import re
import shutil

import numpy as np
import pytest

from dsd_bench import leaderboard as lb
from dsd_bench.analysis.html_markdown import markdown_tables
from dsd_bench.leaderboard.html import build_html, render_html
from dsd_bench.leaderboard.robustness_table import HEADING, StudyFileError, read_robustness

CELL = re.compile(r"^([+-]\d+\.\d) \[([+-]\d+\.\d), ([+-]\d+\.\d)\]( \*)?$")


def _section(readme: str):
    """``(header, rows)`` of the robustness table in a README (the first table after its heading)."""
    part = readme.split(f"## {HEADING}", 1)[1].split("\n## ", 1)[0]
    (table,) = markdown_tables(part)
    return table, part


def _commit(board, doc) -> None:
    (board / "robustness_study").mkdir(exist_ok=True)
    (board / "robustness_study" / "study.json").write_text(json.dumps(doc))
    (board / "robustness_study" / "study.md").write_text("# Robustness study: toy\n")


def _check_against_json(board, doc) -> dict:
    """Build the board; every cell of the README's table is the study.json row it stands for. Returns the rows."""
    head, rows = _section(lb.build(board, plots=False))[0]
    level = max(doc["levels"])
    assert head == ["method", *[f"{a}:{level}" for a in doc["axes"]], "interval", "paired trials"]
    scopes = {r["scope"] for r in doc["table"]["drops"]}
    scope = "all" if "all" in scopes else scopes.pop()
    methods = list(dict.fromkeys(r["method"] for r in doc["table"]["drops"] if r["scope"] == scope))
    expected = [m for m in methods if m != "scripted"] + ["scripted expert (reference)"]
    assert [r[0] for r in rows] == expected
    parsed = {}
    for row in rows:
        method = "scripted" if row[0].startswith("scripted expert") else row[0]
        for axis, text in zip(doc["axes"], row[1:]):
            (want,) = [r for r in doc["table"]["drops"] if (r["method"], r["arm"], r["scope"]) ==
                       (method, f"{axis}:{level}", scope)]
            d, low, high, star = CELL.match(text).groups()
            assert (float(d), float(low), float(high)) == pytest.approx(
                (want["difference"], want["low"], want["high"]), abs=0.051)
            assert bool(star) == (want["p_holm"] < 0.05)
            parsed[(method, axis)] = (float(d), bool(star))
        assert row[-1] == "/".join(dict.fromkeys(str(r["n_pairs"]) for r in doc["table"]["drops"]
                                                 if r["method"] == method and r["scope"] == scope
                                                 and r["arm"].endswith(f":{level}")))
    return parsed


def test_a_real_toy_study_gives_one_row_per_method_and_its_drops(robustness_smoke, board):
    _, root, _ = robustness_smoke
    shutil.copytree(root / "out", board / "robustness_study")
    doc = json.loads((board / "robustness_study" / "study.json").read_text())
    parsed = _check_against_json(board, doc)
    assert {m for m, _ in parsed} == {"BIN [argmax]", "DSD-BIN [argmax]", "BIN [argmax, state clipped]",
                                      "DSD-BIN [argmax, state clipped]", "scripted"}
    readme = (board / "README.md").read_text()
    _, text = _section(readme)
    assert f"Study: `{doc['command']}`; training seeds 0" in text and "2 fixed initial state(s) x 1 task(s)" in text
    assert "(level 1 of 1;" in text and "on suite goal" in text
    assert lb.check(board) == [] and lb.build(board, plots=False) == readme   # deterministic
    assert "- [Robustness study: action representations under perturbation](robustness_study/study.md)" in readme


# -- synthetic records through the study's own table code: pooled scope, two levels, Holm marks -------------------
def _synthetic_doc():
    from dsd_bench.studies.robustness_tables import robustness_table

    rng = np.random.default_rng(3)
    arms = {"control": 0.9, "layout:1": 0.85, "layout:2": 0.2, "dynamics:1": 0.9, "dynamics:2": 0.8}
    records = {}
    for suite in ("spatial", "goal"):
        for name, seeds in (("scripted", (0,)), ("BIN [argmax]", (0, 1)), ("DSD-BIN [argmax]", (0, 1))):
            for arm, p in arms.items():
                p = 0.9 if name != "BIN [argmax]" and arm == "layout:2" else p
                for s in seeds:
                    records.setdefault(suite, {}).setdefault(name, {}).setdefault(arm, {})[s] = [
                        {"task_id": t, "episode": e, "success": bool(rng.random() < p)} for t in range(3)
                        for e in range(8)]
    doc = {"format": "dsd-bench-robustness-study", "version": 1, "command": "dsd-bench study robustness --seeds 2",
           "suites": ["spatial", "goal"], "seeds": [0, 1], "axes": ["layout", "dynamics"], "levels": [1, 2],
           "states": 8, "tasks": [0, 1, 2], "table": robustness_table(records, n_boot=200)}
    return doc, records


def test_cells_are_the_pooled_drops_at_the_strongest_level_with_holm_marks(board):
    doc, records = _synthetic_doc()
    _commit(board, doc)
    parsed = _check_against_json(board, doc)
    for (method, axis), (d, _) in parsed.items():   # brute force from the records: perturbed minus control
        flags = {arm: np.array([r["success"] for suite in ("spatial", "goal")
                                for s in sorted(records[suite][method][arm]) for r in records[suite][method][arm][s]],
                               float) for arm in ("control", f"{axis}:2")}
        assert d == pytest.approx(100 * (flags[f"{axis}:2"] - flags["control"]).mean(), abs=0.051)
    assert parsed[("BIN [argmax]", "layout")][1] and not parsed[("scripted", "dynamics")][1]
    head, rows = _section((board / "README.md").read_text())[0]
    intervals = {r[0]: r[-2] for r in rows}
    assert intervals == {"BIN [argmax]": "two-level", "DSD-BIN [argmax]": "two-level",
                         "scripted expert (reference)": "trials"}
    text = _section((board / "README.md").read_text())[1]
    assert "pooled over its suites (spatial, goal)" in text and "(level 2 of 1, 2;" in text


def test_the_html_page_has_the_same_table(board):
    doc, _ = _synthetic_doc()
    _commit(board, doc)
    robust = read_robustness(board)
    md = markdown_tables(lb.render_readme([], [], robust))
    html = render_html([], [], board, robust)
    bodies = re.findall(r"<tbody>(.*?)</tbody>", html, re.S)
    assert [b.count("<tr>") for b in bodies] == [len(rows) for _, rows in md] == [3]
    assert 'id="robustness"' in html and bodies[0].count(" *</td>") == sum(
        r[i].endswith(" *") for r in md[0][1] for i in (1, 2))
    assert '<a href="robustness_study/study.html">' in html
    pages = build_html(board)
    assert (board / "robustness_study" / "study.html") in pages
    assert "Robustness: drop against the control" in (board / "index.html").read_text()


def test_no_study_folder_no_section(board):
    assert read_robustness(board) is None and HEADING not in lb.build(board, plots=False)
    (board / "robustness_study").mkdir()   # a folder without its study.json: still none
    assert read_robustness(board) is None and HEADING not in lb.build(board, plots=False)
    assert lb.check(board) == []


def test_a_study_with_no_finished_drop_says_so(board):
    doc, _ = _synthetic_doc()
    doc["table"] = {"cells": {}, "drops": [], "dsd_vs_raw": []}
    _commit(board, doc)
    head, rows = _section(lb.build(board, plots=False))[0]
    assert rows == [["(no finished drop yet)", "-", "-", "-", "-"]]


def _broken(path, value):
    doc, _ = _synthetic_doc()
    target, *keys = path
    obj = doc if target == "doc" else doc["table"]["drops"][0]
    for k in keys[:-1]:
        obj = obj[k]
    if value is KeyError:
        del obj[keys[-1]]
    else:
        obj[keys[-1]] = value
    return doc


@pytest.mark.parametrize("path, value, match", [
    (("doc", "format"), "dsd-bench-libero-study", r"format: expected 'dsd-bench-robustness-study', received "
                                                  r"'dsd-bench-libero-study'$"),
    (("doc", "seeds"), KeyError, r"seeds: expected a list of training seeds \(integers\), received '<missing>'$"),
    (("doc", "levels"), [0, 2], r"levels: expected a non-empty list of levels 1\.\.3, received \[0, 2\]$"),
    (("doc", "table"), {"cells": {}}, r"table: expected an object with a list 'drops', received \{'cells': \{\}\}$"),
    (("row", "difference"), "big", r"table\.drops\[0\]\.difference: expected a finite number, received 'big'$"),
    (("row", "p_holm"), 1.5, r"table\.drops\[0\]\.p_holm: expected a probability in \[0, 1\], received 1\.5$"),
    (("row", "high"), -1000.0, r"table\.drops\[0\]\.low/high: expected an interval around the difference"),
    (("row", "method"), KeyError, r"table\.drops\[0\]\.method: expected a string, received '<missing>'$"),
    (("row", "scope"), "spatial-only", None),
])
def test_a_malformed_study_json_is_named_with_what_was_expected(board, path, value, match):
    doc = _broken(path, value)
    if match is None:   # a drop in a third scope: several suites' drops, so the pooled one must be there
        for r in doc["table"]["drops"]:
            r["scope"] = "spatial" if r["scope"] == "all" else r["scope"]
        match = r"table\.drops: expected a pooled scope 'all' where the drops cover several suites"
    _commit(board, doc)
    with pytest.raises(StudyFileError, match=r"^robustness_study/study\.json: " + match):
        lb.build(board, plots=False)
    assert not (board / "README.md").exists()
    (problem,) = lb.check(board)
    assert problem.startswith("robustness_study/study.json: ")


def test_a_study_json_that_is_not_json_or_not_an_object(board):
    (board / "robustness_study").mkdir()
    (board / "robustness_study" / "study.json").write_text("{not json")
    with pytest.raises(StudyFileError, match=r"^robustness_study/study\.json: expected valid JSON, received a file "
                                             r"that is not \(Expecting property name"):
        lb.build(board, plots=False)
    (board / "robustness_study" / "study.json").write_text("[1, 2]")
    with pytest.raises(lb.SubmissionError, match=r"^robustness_study/study\.json: expected a JSON object, received "
                                                 r"'list'$"):
        read_robustness(board)
