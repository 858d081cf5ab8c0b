"""The leaderboard page (dsd_bench.leaderboard.html): every table of the Markdown leaderboard, row for row."""

import json
import re
import shutil
from pathlib import Path

import pytest

from dsd_bench.analysis.html_markdown import markdown_tables
from dsd_bench.cli import main
from dsd_bench.leaderboard import (SubmissionError, find_studies, read_robustness, read_submissions, render_readme,
                                   slugify)
from dsd_bench.leaderboard.html import build_html, render_html

BOARD = Path(__file__).resolve().parents[2] / "leaderboard"


def _body_rows(html: str) -> list[int]:
    return [len(re.findall(r"<tr>", body)) for body in re.findall(r"<tbody>(.*?)</tbody>", html, re.S)]


def test_the_page_has_every_table_of_the_markdown_leaderboard_row_for_row():
    subs, problems = read_submissions(BOARD)
    assert not problems
    studies = find_studies(BOARD)
    robustness = read_robustness(BOARD)   # the robustness table, when its study is committed
    md_tables = markdown_tables(render_readme(subs, studies, robustness))
    html = render_html(subs, studies, BOARD, robustness)
    assert _body_rows(html) == [len(rows) for _, rows in md_tables]
    names = re.findall(r'<span id="[^"]+">(.*?)</span>', html)
    md_names = [row[1] for head, rows in md_tables if head[1] == "name" for row in rows]
    assert names == md_names   # the same rows in the same order
    assert html.count('class="badge ok">reproduced') + html.count('class="badge warn">reported') == len(subs)
    assert html.count("<details><summary>provenance</summary>") == len(subs)
    assert all(f'href="{Path(p).parent.as_posix()}/study.html"' in html for _, p in studies)
    assert html.count("data:image/png;base64,") == len({s["suite"] for s in subs})


def test_a_row_shows_its_command_on_hover_and_its_provenance_expanded():
    subs, _ = read_submissions(BOARD)
    sub = next(s for s in subs if s["provenance"]["checkpoint"] is not None)
    html = render_html([sub])
    assert f'title="{sub["command"][:30]}' in html and sub["provenance"]["checkpoint"]["sha256"] in html
    assert f'<a href="submissions/{slugify(sub["name"])}.json">' in html


def test_build_html_writes_the_index_and_every_study_page(tmp_path, capsys):
    board = tmp_path / "leaderboard"
    shutil.copytree(BOARD, board, ignore=shutil.ignore_patterns("runs", "checkpoints", "*.html"))
    written = build_html(board)
    assert written[0] == board / "index.html" and len(written) == 1 + len(find_studies(board))
    assert all(p.is_file() and p.read_text().startswith("<!DOCTYPE html>") for p in written)
    assert main(["leaderboard", "build", "--html", "--no-plots", "--dir", str(board)]) == 0
    assert "study pages" in capsys.readouterr().out


def test_build_html_refuses_an_invalid_submission_and_writes_nothing(tmp_path, board):
    (board / "submissions" / "bad.json").write_text(json.dumps({"schema_version": 2}))
    with pytest.raises(SubmissionError, match=r"cannot build the leaderboard page: submissions/bad.json"):
        build_html(board)
    assert not (board / "index.html").exists()


def test_the_pages_workflow_builds_the_page_and_publishes_the_folder_as_a_pages_artifact():
    workflow = (BOARD.parent / ".github" / "workflows" / "pages.yml").read_text()
    assert "dsd-bench leaderboard build --html" in workflow
    assert "actions/upload-pages-artifact@v3" in workflow and "path: leaderboard" in workflow
    assert "actions/deploy-pages@v4" in workflow and "pages: write" in workflow
