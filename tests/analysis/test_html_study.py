"""Study pages (dsd_bench.analysis.html_study) and the Markdown they are made from (html_markdown)."""

import json
import re
from pathlib import Path

import pytest

from dsd_bench.analysis.html_markdown import inline_html, markdown_html, markdown_tables
from dsd_bench.analysis.html_study import filmed_trials, is_study_dir, study_page, study_title
from dsd_bench.errors import UsageError

BOARD = Path(__file__).resolve().parents[2] / "leaderboard"
PNG = bytes.fromhex("89504e470d0a1a0a0000000d4948445200000001000000010806000000"
                    "1f15c4890000000d49444154789c6360000002000154a24f5d0000000049454e44ae426082")


def test_markdown_tables_are_sortable_with_numeric_columns_right_aligned():
    md = "| method | success % | CI | note |\n|---|---|---|---|\n| BIN | 74.7 | +1.0 [-2.0, 3.0] | a `b` |\n" \
         "| DSD | - | -0.5 [-1, 0] | 36 / 17 |\n"
    html = markdown_html(md)
    heads = re.findall(r"<th scope=\"col\"( class=\"num\")?>", html)
    assert heads == ["", ' class="num"', ' class="num"', ""]
    assert 'data-v="-0.5"' in html and "<code>b</code>" in html and "36 / 17" in html
    assert markdown_tables(md) == [(["method", "success %", "CI", "note"],
                                    [["BIN", "74.7", "+1.0 [-2.0, 3.0]", "a `b`"], ["DSD", "-", "-0.5 [-1, 0]",
                                                                                    "36 / 17"]])]


def test_markdown_headings_lists_and_inline_syntax(tmp_path):
    (tmp_path / "fig.png").write_bytes(PNG)
    html = markdown_html("# T\n\n## Part\ntext **bold** *em* [a](x.md) <b>\n\n- one\n- `two`\n\n![f](fig.png) "
                         "![g](gone.png)", tmp_path)
    assert "<h2>T</h2><h3>Part</h3>" in html and "<strong>bold</strong> <em>em</em>" in html
    assert '<a href="x.md">a</a> &lt;b&gt;' in html and "<ul><li>one</li><li><code>two</code></li></ul>" in html
    assert "data:image/png;base64," in html and "[figure gone.png not found]" in html
    assert inline_html("**Reduced run:** x") == "<strong>Reduced run:</strong> x"


def _toy_study(d, runs=()):
    d.mkdir(parents=True)
    (d / "study.json").write_text(json.dumps({"command": "dsd-bench study toy"}))
    (d / "study.md").write_text("# Toy study\n\nCommand: `dsd-bench study toy`\n\n## Table\n\n| a | b |\n|---|---|\n"
                                "| 1 | 2 |\n\n![fig](success.png)\n")
    (d / "success.png").write_bytes(PNG)
    (d / "curves.png").write_bytes(PNG)
    for name, episodes in runs:
        run = d / "runs" / name
        (run / "videos").mkdir(parents=True)
        lines = []
        for ep in episodes:
            rec = {"suite": "lighttrack", "task_id": 0, "episode": ep, "seed": 10 + ep, "success": ep % 2 == 0,
                   "termination": "success" if ep % 2 == 0 else "truncated", "steps": 9,
                   "video": f"videos/task000-episode{ep:04d}.mp4"}
            (run / rec["video"]).write_bytes(b"mp4")
            lines.append(json.dumps(rec))
        (run / "episodes.jsonl").write_text("\n".join(lines) + "\n")
    return d


def test_a_study_page_has_its_parts_figures_and_the_same_trial_side_by_side(tmp_path):
    study = _toy_study(tmp_path / "study", [("BIN/seed0", [0, 1]), ("DSD-BIN/seed0", [1, 2]), ("BEAST/seed0", [5])])
    assert is_study_dir(study) and study_title(study) == "Toy study"
    trials = filmed_trials(study)
    assert sorted(len(v) for v in trials.values()) == [1, 1, 1, 2]
    html = study_page(study, study / "study.html")
    assert re.findall(r'<h2 id="[^"]+">(.*?)</h2>', html) == ["Setup", "Table", "More figures",
                                                             "Rollout videos: the same trial, side by side"]
    assert html.count('<div class="pair">') == 1 and html.count("<video") == 2
    assert 'src="runs/BIN/seed0/videos/task000-episode0001.mp4"' in html and "DSD-BIN/seed0" in html
    assert html.count("data:image/png") == 2 and "<code>dsd-bench study toy</code>" in html


def test_a_study_without_filmed_pairs_says_how_to_film_and_a_non_study_is_refused(tmp_path):
    study = _toy_study(tmp_path / "study", [("BIN/seed0", [0])])
    assert "No trial of this study is filmed in two of its runs" in study_page(study, study / "s.html")
    with pytest.raises(UsageError, match=r"expected a study folder holding \['study.json', 'study.md'\]"):
        study_page(tmp_path, tmp_path / "s.html")
    assert not is_study_dir(tmp_path / "nothing")


def test_every_committed_study_renders_every_table_of_its_study_md(tmp_path):
    for md in sorted(BOARD.glob("*/study.md")):
        html = study_page(md.parent, tmp_path / "s.html")
        tables = markdown_tables(md.read_text())
        assert html.count('<table class="data sortable"') == len(tables), md
        assert html.count("<tr>") == sum(1 + len(rows) for _, rows in tables), md
