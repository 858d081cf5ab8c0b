"""Every page type in a real headless Chromium, loaded from disk: its tables and their rows, its figures, its
``<video>`` elements with a source that decodes, no console error, no request outside the folder it lives in,
sortable tables and the j/k keys, no sideways scrolling at a phone's width; one screenshot per page type and width.

The pages are made end to end: ``dsd-bench run --video`` (a scripted and a random LightTrack run on the same
seeds), ``report --html``, ``compare --html``, ``report STUDY --html`` and ``leaderboard build --html``.
"""

import json
import shutil
from pathlib import Path

import pytest
from chromium_pages import PLAY_FIRST, ROOT, VIDEO_STATE, WIDTHS, chromium, load, screenshot  # noqa: F401 (chromium: the fixture)

from dsd_bench.analysis.html_markdown import markdown_tables
from dsd_bench.analysis.html_report import paired_rows
from dsd_bench.analysis.report import compare, load_runs, report
from dsd_bench.cli import main
from dsd_bench.leaderboard import find_studies, read_robustness, read_submissions, render_readme

pytest.importorskip("imageio_ffmpeg")
SIZE = 128


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The four page types, built by the CLI under one folder (the only place a page may read from)."""
    root = tmp_path_factory.mktemp("site")
    for policy, steps in (("scripted", 400), ("random", 40)):
        assert main(["run", "--suite", "lighttrack", "--policy", policy, "--episodes", "3", "--max-steps", str(steps),
                     "--video", "2", "--video-size", str(SIZE), "--out", str(root / "runs" / policy), "--quiet"]) == 0
    a, b = root / "runs" / "scripted", root / "runs" / "random"
    assert main(["report", str(a), str(b), "--html", "--out", str(root / "report.html")]) == 0
    assert main(["compare", str(a), str(b), "--html", "--n-boot", "500", "--out", str(root / "compare.html")]) == 0
    study = root / "study"
    study.mkdir()
    for name in ("study.md", "study.json"):
        shutil.copy(ROOT / "leaderboard" / "lighttrack_study_v2" / name, study / name)
    for run in (a, b):
        shutil.copytree(run, study / "runs" / run.name)
    assert main(["report", str(study), "--html"]) == 0
    board = root / "leaderboard"
    shutil.copytree(ROOT / "leaderboard", board, ignore=shutil.ignore_patterns("runs", "checkpoints", "*.html"))
    assert main(["leaderboard", "build", "--html", "--no-plots", "--dir", str(board)]) == 0
    return root


def _rows(driver) -> list[int]:
    return driver.execute_script(
        "return Array.from(document.querySelectorAll('table.data')).map(t => t.tBodies[0].rows.length)")


def _check_page(driver, page: Path, root: Path, name: str) -> dict:
    """Load ``page``: no console error, nothing requested outside ``root``, figures drawn, every video decodes,
    nothing wider than a phone; screenshots at both widths. Returns the video states."""
    for label, width in WIDTHS.items():
        loaded = load(driver, page, width)
        assert loaded.errors() == [], f"{name} ({label}): console errors {loaded.errors()}"
        assert loaded.outside(root) == [], f"{name}: requests outside its folder {loaded.outside(root)}"
        images = driver.execute_script("return Array.from(document.images).map(i => [i.complete, i.naturalWidth])")
        assert all(done and w > 0 for done, w in images), f"{name}: an image did not load: {images}"
        overflow = driver.execute_script("return document.documentElement.scrollWidth - window.innerWidth")
        assert overflow <= 1, f"{name} ({label}): the page scrolls sideways by {overflow} px"
        screenshot(driver, name, width)
    load(driver, page)
    states = driver.execute_async_script(VIDEO_STATE)
    for s in states:
        assert s["error"] is None and s["ready"] >= 2, f"{name}: a video does not decode: {s}"
        assert (s["width"], s["height"]) == (SIZE, SIZE + 54) and s["duration"] > 1, s
    assert driver.execute_script("return performance.getEntriesByType('resource')"
                                 ".filter(e => !e.name.startsWith('file:') && !e.name.startsWith('data:')).length") == 0
    return states


def test_the_report_page_has_its_tables_plot_and_playable_videos(chromium, site):
    states = _check_page(chromium, site / "report.html", site, "report")
    runs = load_runs([site / "runs" / "scripted", site / "runs" / "random"])
    data = report(runs)
    paired = paired_rows(compare(runs[0], runs[1], n_boot=50))
    tasks = sum(len(s["tasks"]) + 1 for r in data["runs"] for s in r["suites"])
    assert _rows(chromium) == [2, tasks, 2, len(paired)]   # runs, tasks, path metrics, paired
    assert chromium.execute_script("return document.querySelectorAll('img[src^=\"data:image/png\"]').length") == 2
    assert len(states) == 4 and all("/runs/" in s["src"] and s["src"].endswith(".mp4") for s in states)
    groups = chromium.execute_script("return Array.from(document.querySelectorAll('#videos p.note'))"
                                     ".map(p => p.textContent)")
    assert groups == ["success: 2", "failure: 2"]   # grouped by task and outcome
    assert isinstance(chromium.execute_async_script(PLAY_FIRST), float)   # it plays


def test_the_report_page_sorts_and_moves_by_keyboard(chromium, site):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    load(chromium, site / "report.html")
    button = chromium.find_elements(By.CSS_SELECTOR, "#tasks th button.sort")[6]   # success %
    first = "return Array.from(document.querySelectorAll('#tasks tbody tr')).map(r => r.cells[6].dataset.v)"
    before = chromium.execute_script(first)
    button.send_keys(Keys.ENTER)
    after = chromium.execute_script(first)
    assert after == sorted(before, key=float) and chromium.execute_script(
        "return document.querySelectorAll('#tasks th')[6].getAttribute('aria-sort')") == "ascending"
    button.send_keys(Keys.ENTER)
    assert chromium.execute_script(first) == sorted(before, key=float, reverse=True)
    chromium.execute_script("window.scrollTo(0, 0); document.activeElement.blur()")
    chromium.find_element(By.TAG_NAME, "body").send_keys("j")
    assert chromium.execute_script("return document.activeElement.id") == "summary"
    chromium.find_element(By.TAG_NAME, "body").send_keys("j")
    assert chromium.execute_script("return document.activeElement.id") == "tasks"


def test_the_compare_page_has_the_paired_table_and_the_trials_side_by_side(chromium, site):
    states = _check_page(chromium, site / "compare.html", site, "compare")
    runs = load_runs([site / "runs" / "scripted", site / "runs" / "random"])
    assert _rows(chromium)[1] == len(paired_rows(compare(runs[0], runs[1], n_boot=50)))
    assert chromium.execute_script("return document.querySelectorAll('.pair').length") == 2
    assert len(states) == 4


def test_the_study_page_has_every_table_of_its_study_md_and_the_same_trial_side_by_side(chromium, site):
    states = _check_page(chromium, site / "study" / "study.html", site, "study")
    tables = markdown_tables((site / "study" / "study.md").read_text())
    assert _rows(chromium) == [len(rows) for _, rows in tables]
    pairs = chromium.execute_script("return Array.from(document.querySelectorAll('.pair'))"
                                    ".map(p => p.querySelectorAll('video').length)")
    assert pairs == [2, 2] and len(states) == 4


def test_the_leaderboard_page_has_every_table_of_the_readme_and_expands_provenance(chromium, site):
    from selenium.webdriver.common.by import By

    board = site / "leaderboard"
    _check_page(chromium, board / "index.html", site, "leaderboard")
    subs, _ = read_submissions(board)
    tables = markdown_tables(render_readme(subs, find_studies(board), read_robustness(board)))
    assert _rows(chromium) == [len(rows) for _, rows in tables]
    badges = chromium.execute_script("return Array.from(document.querySelectorAll('td .badge'))"
                                     ".map(b => b.textContent)")
    assert sorted(set(badges)) == ["reported", "reproduced"] and len(badges) == len(subs)
    summary = chromium.find_element(By.CSS_SELECTOR, "details summary")
    summary.click()
    assert chromium.execute_script("return document.querySelector('details').open") is True
    links = chromium.execute_script("return Array.from(document.querySelectorAll('#studies a'))"
                                    ".map(a => a.getAttribute('href')).filter(h => h.endsWith('study.html'))")
    assert len(links) == len(find_studies(board)) and all((board / link).is_file() for link in links)
    assert json.loads((board / "schema.json").read_text())   # the copy is a leaderboard folder
