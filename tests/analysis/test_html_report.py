"""The report and compare pages (dsd_bench.analysis.html_report) and their CLI (report --html, compare --html)."""

import re

import numpy as np
import pytest

from dsd_bench.analysis.html_page import Cell, ci_bar, esc, relative_src, table
from dsd_bench.analysis.html_report import compare_page, report_page
from dsd_bench.analysis.report import compare, load_runs
from dsd_bench.cli import main
from dsd_bench.cli.main import build_parser
from dsd_bench.errors import UsageError
from dsd_bench.harness.records import RecordWriter, make_record


def write_run(d, wins, *, policy="p", codec="BIN", videos=(), dtw=False):
    """A LightTrack-shaped run in ``d``: ``wins[task][episode]`` 0/1; ``videos``: episodes given a video record
    (the file made only for those also in ``videos`` and not negative)."""
    t = np.linspace(0, 1, 20)[:, None]
    with RecordWriter(d / "episodes.jsonl") as w:
        for task, outcomes in enumerate(wins):
            for ep, ok in enumerate(outcomes):
                rec = make_record(suite="lighttrack" if dtw else "s", task=f"task {task}", task_id=task, episode=ep,
                                  seed=100 * task + ep, success=bool(ok), steps=10 + ep,
                                  termination="success" if ok else "truncated", policy=policy, codec=codec,
                                  dtw=0.01 * (ep + 1) if dtw else None, score=50.0 + ep if dtw else None,
                                  path=np.hstack([t, (1 + ep) * t ** 2]).tolist() if dtw else None)
                if ep in videos:
                    rec["video"] = f"videos/task{task:03d}-episode{ep:04d}.mp4"
                    (d / "videos").mkdir(parents=True, exist_ok=True)
                    (d / rec["video"]).write_bytes(b"\0\0\0\x18ftypisom")
                w.write(rec)
    return d


def test_a_run_page_has_its_summary_tasks_path_metrics_figures_and_videos_by_task_and_outcome(tmp_path):
    run = write_run(tmp_path / "run", [[1, 0, 1], [0, 0, 1]], videos=(0, 1), dtw=True)
    page = tmp_path / "pages" / "report.html"
    html = report_page(load_runs([run]), page, reference=np.hstack([np.linspace(0, 1, 9)[:, None]] * 2))
    assert html.count('<table class="data sortable"') == 3   # runs, tasks, path metrics
    assert len(re.findall(r"<tbody>(.*?)</tbody>", html)[1].split("<tr>")) - 1 == 2 + 1   # 2 tasks + all
    assert "50.0 %" in html and "Wilson 95 %" in html and "DTW x1e-2 avg" in html
    assert html.count("data:image/png;base64,") == 2   # success bars and the path figure
    assert html.count("<video") == 4 and 'src="../run/videos/task000-episode0000.mp4"' in html
    sections = re.findall(r"<h3>(.*?)</h3>", html)
    assert sections == ["p/BIN · lighttrack task 0: task 0", "p/BIN · lighttrack task 1: task 1"]
    videos = html[html.index('id="videos"'):]
    assert videos.index("success: 1") < videos.index("failure: 1") < videos.index("task 1: task 1")
    assert "http://" not in html and "https://" not in html


def test_a_page_says_when_no_episode_is_filmed_or_a_video_file_is_gone(tmp_path):
    run = write_run(tmp_path / "run", [[1, 0]], videos=(0,))
    (run / "videos" / "task000-episode0000.mp4").unlink()
    html = report_page(load_runs([run]), run / "report.html", plots=False)
    assert "1 recorded videos are not beside" in html and "--video N" in html and "<video" not in html


def test_several_runs_get_the_paired_table_against_the_first(tmp_path):
    a = write_run(tmp_path / "a", [[1, 0, 0, 1]], policy="a")
    b = write_run(tmp_path / "b", [[1, 1, 1, 1]], policy="b")
    other = write_run(tmp_path / "c", [[1]], policy="c")
    html = report_page(load_runs([a, b, other]), tmp_path / "r.html", plots=False, n_boot=200)
    paired = html[html.index('id="paired"'):html.index('id="videos"')]
    assert "b/BIN vs. a/BIN" in paired and "+50.0" in paired
    assert "c/BIN vs. a/BIN: not paired" in paired and "unmatched" in paired


def test_the_compare_page_puts_the_trials_filmed_in_both_runs_side_by_side(tmp_path):
    a = write_run(tmp_path / "a", [[1, 0, 1]], policy="a", videos=(0, 1))
    b = write_run(tmp_path / "b", [[0, 1, 1]], policy="b", videos=(1, 2))
    ra, rb = load_runs([a, b])
    html = compare_page(ra, rb, compare(ra, rb, n_boot=200), tmp_path / "compare.html")
    assert html.count('<div class="pair">') == 1 and html.count("<video") == 2   # only episode 1 is in both
    assert "episode 1 (seed 1)" in html and "McNemar p" in html
    none = compare_page(ra, ra, compare(ra, ra, n_boot=50), tmp_path / "c.html")
    assert "<video" in none   # the same run twice: its own filmed trials pair up
    c = write_run(tmp_path / "c", [[1, 0, 1]], policy="c")
    rc = load_runs([c])[0]
    assert "No trial is filmed in both runs" in compare_page(ra, rc, compare(ra, rc, n_boot=50), tmp_path / "d.html")


def test_the_cli_writes_the_page_beside_the_tables_or_where_out_names_it(tmp_path, capsys):
    run = write_run(tmp_path / "run", [[1, 0]])
    assert main(["report", str(run), "--html"]) == 0
    assert (run / "report.html").is_file() and (run / "report.md").is_file()
    assert main(["report", str(run), "--html", "--out", str(tmp_path / "site" / "page.html")]) == 0
    assert (tmp_path / "site" / "page.html").is_file() and (tmp_path / "site" / "report.csv").is_file()
    other = write_run(tmp_path / "other", [[1, 1]], policy="q")
    assert main(["compare", str(run), str(other), "--html", "--n-boot", "100"]) == 0
    assert "compare.html" in capsys.readouterr().out and (run / "compare.html").is_file()


def _command(argv):
    args = build_parser().parse_args(argv)
    return lambda: args.func(args)


def test_the_cli_refuses_a_page_file_without_html_and_a_study_folder_without_it(tmp_path, capsys):
    run = write_run(tmp_path / "run", [[1]])
    with pytest.raises(UsageError, match=r"--out .*page.html.*: a page file needs --html"):
        _command(["report", str(run), "--out", str(tmp_path / "page.html")])()
    assert main(["report", str(run), "--out", str(tmp_path / "page.html")]) == 2
    study = tmp_path / "study"
    study.mkdir()
    (study / "study.json").write_text("{}")
    (study / "study.md").write_text("# s\n")
    with pytest.raises(UsageError, match=r"is a study folder: its tables are its study.md; pass --html"):
        _command(["report", str(study)])()
    (tmp_path / "dir.html").mkdir()
    with pytest.raises(SystemExit):
        main(["report", str(run), "--html", "--out", str(tmp_path / "dir.html")])
    assert "expected a page file FILE.html, received the directory" in capsys.readouterr().err


def test_table_cells_escape_sort_and_align():
    html = table(["name", ("rate", "num")], [["<b>", Cell("7.5 %", 7.5, title="x")], [None, 2]])
    assert "&lt;b&gt;" in html and 'class="num" data-v="7.5" title="x"' in html and "<td>-</td>" in html
    assert 'data-v="2"' in html and html.count('<button class="sort"') == 2
    assert "button" not in table(["a"], [[1]], sortable=False)
    assert ci_bar(None, 0, 1) == "" and "left:0.0%;width:100.0%" in ci_bar(0.5, -1, 2)
    assert esc("'") == "&#x27;"


def test_relative_sources_start_from_the_page(tmp_path):
    assert relative_src(tmp_path / "a" / "v.mp4", tmp_path / "b" / "p.html") == "../a/v.mp4"
    assert relative_src(tmp_path / "v.mp4", tmp_path / "p.html") == "v.mp4"
