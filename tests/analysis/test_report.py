import csv
import json

import numpy as np
import pytest

from dsd_bench.cli import main
from dsd_bench.analysis import report as rep
from dsd_bench.harness.records import RecordError, RecordWriter, RunMismatchError, make_record
from dsd_bench.metrics.stats import holm, mcnemar_exact, wilson_interval
from dsd_bench.harness.summary import format_overall, summarize, summary_document


def write_run(path, successes, *, suite="simpler", policy="ref", codec="BIN", dtw=None, safety=(), seed0=0):
    """``successes[task_id]`` is a list of 0/1 per episode; ``dtw`` a flat list of per-episode distances."""
    path.parent.mkdir(parents=True, exist_ok=True)
    i = 0
    with RecordWriter(path) as w:
        for task_id, outcomes in enumerate(successes):
            for ep, ok in enumerate(outcomes):
                d = None if dtw is None else dtw[i]
                term = "safety_stop" if i in safety else ("success" if ok else "truncated")
                w.write(make_record(suite=suite, task=f"task {task_id}", task_id=task_id, episode=ep,
                                    seed=seed0 + 100 * task_id + ep, success=bool(ok), steps=10 + ep,
                                    termination=term, dtw=d, score=None if d is None else 100 * (0.05 - d) / 0.045,
                                    path=None, policy=policy, codec=codec))
                i += 1
    return path


# ----------------------------------------------------------------------------- summary


def test_summarize_blocks():
    recs = [make_record(suite="s", task="t0", task_id=0, episode=i, seed=i, success=i < 2, steps=10 * (i + 1),
                        termination="success" if i < 2 else "truncated") for i in range(4)]
    recs += [make_record(suite="s", task="t1", task_id=1, episode=0, seed=9, success=True, steps=5,
                         termination="success")]
    s = summarize(recs)
    t0, t1 = s["tasks"]
    assert (t0["task_id"], t0["task"], t0["n"], t0["successes"], t0["success_rate"]) == (0, "t0", 4, 2, 0.5)
    assert (t0["wilson_low"], t0["wilson_high"]) == pytest.approx(wilson_interval(2, 4))
    assert t0["mean_steps"] == 25.0
    assert t0["terminations"] == {"success": 2, "safety_stop": 0, "terminated": 0, "truncated": 2, "sim_unstable": 0}
    assert "dtw_mean" not in t0  # no path metric in this suite
    assert t1["n"] == 1
    o = s["overall"]
    assert (o["suite"], o["n"], o["successes"], o["success_rate"]) == ("s", 5, 3, 0.6)


def test_summarize_path_metrics():
    dtw = [0.02, 0.01, None, 0.03]
    recs = [make_record(suite="lighttrack", task="t", task_id=0, episode=i, seed=i, success=True, steps=3,
                        termination="success", dtw=d, score=0.0 if d is None else 100 - 1000 * d)
            for i, d in enumerate(dtw)]
    b = summarize(recs)["overall"]
    assert b["n_dtw"] == 3
    assert b["dtw_mean"] == pytest.approx(0.02) and b["dtw_best"] == 0.01
    assert b["dtw_std"] == pytest.approx(np.std([0.02, 0.01, 0.03], ddof=1))
    assert b["score_mean"] == pytest.approx((80 + 90 + 0 + 70) / 4) and b["score_best"] == pytest.approx(90)


def test_summary_document_and_errors():
    recs = [make_record(suite="s", task="t", task_id=0, episode=0, seed=0, success=True, steps=1,
                        termination="success", path=[[0, 0], [1, 2]])]
    doc = summary_document(recs, {"policy": "p", "git_commit": "abc"})
    assert doc["schema_version"] == 1 and doc["policy"] == "p"
    assert "path" not in doc["episodes"][0] and doc["episodes"][0]["seed"] == 0
    assert "path" in recs[0]  # the input records are left alone
    with pytest.raises(RecordError, match=r"meta may not set \['tasks'\]"):
        summary_document(recs, {"tasks": []})
    with pytest.raises(RecordError, match="no episode records"):
        summarize([])
    assert format_overall(doc).endswith("1/1 = 100.0 % success (95 % Wilson CI 20.7-100.0 %)")


# ----------------------------------------------------------------------------- loading


def test_load_run_forms_and_labels(tmp_path):
    f = write_run(tmp_path / "bin" / "episodes.jsonl", [[1, 0]])
    assert rep.load_run(tmp_path / "bin").label == "ref/BIN"
    assert rep.load_run(f).label == "ref/BIN"
    g = write_run(tmp_path / "mixed.jsonl", [[1]], policy="scripted", codec=None)
    assert rep.load_run(g).label == "scripted"
    # records of one run that disagree on the codec (one from before it was recorded): the run's label
    h = write_run(tmp_path / "codecs.jsonl", [[1]], codec=None)
    with open(h, "a") as fh:
        fh.write(json.dumps(make_record(suite="simpler", task="t", task_id=0, episode=1, seed=1, success=True,
                                        steps=1, termination="success", policy="ref", codec="BIN")) + "\n")
    assert rep.load_run(h).label == "ref/BIN"
    with open(h, "a") as fh:
        fh.write(json.dumps(make_record(suite="simpler", task="t", task_id=0, episode=2, seed=2, success=True,
                                        steps=1, termination="success", policy="ref", codec="FAST")) + "\n")
    assert rep.load_run(h).label == "codecs"
    # records that disagree on the policy are two runs' records: refused, naming the line
    with open(g, "a") as fh:
        fh.write(json.dumps(make_record(suite="simpler", task="t", task_id=0, episode=1, seed=1, success=True,
                                        steps=1, termination="success", policy="other")) + "\n")
    with pytest.raises(RunMismatchError, match=r"mixed.jsonl:2: a record of another run: policy 'other', but the "
                                               r"run it is read into \(.*mixed.jsonl:1\) has 'scripted'"):
        rep.load_run(g)
    # a directory of run directories (one per suite) is one run
    write_run(tmp_path / "all" / "a" / "episodes.jsonl", [[1]], suite="a")
    write_run(tmp_path / "all" / "b" / "episodes.jsonl", [[0]], suite="b")
    assert len(rep.load_run(tmp_path / "all").records) == 2
    runs = rep.load_runs([tmp_path / "bin", tmp_path / "all"])
    assert [r.label for r in runs] == [f"ref/BIN [{tmp_path / 'bin'}]", f"ref/BIN [{tmp_path / 'all'}]"]


def test_load_run_errors(tmp_path):
    with pytest.raises(RecordError, match="found none"):
        rep.load_run(tmp_path / "nothing-here")
    empty = tmp_path / "empty.jsonl"
    empty.write_text("\n")
    with pytest.raises(RecordError, match="no episode records"):
        rep.load_run(empty)
    bad = write_run(tmp_path / "bad" / "episodes.jsonl", [[1, 1]])
    with open(bad, "a") as fh:
        fh.write('{"suite": "simpler", "task_id": 0, "epis\n')
    with pytest.raises(RecordError, match=r"episodes.jsonl:3: not a valid JSON record"):
        rep.load_run(tmp_path / "bad")


# ----------------------------------------------------------------------------- report


def test_report_tables(tmp_path):
    dtw_a = [0.02, 0.015, 0.03, 0.01]
    a = write_run(tmp_path / "bin" / "episodes.jsonl", [[1, 1, 0, 1]], suite="lighttrack", dtw=dtw_a, safety={2})
    b = write_run(tmp_path / "dsd" / "episodes.jsonl", [[1, 1, 1, 1]], suite="lighttrack", codec="DSD-BIN",
                  dtw=[0.01, 0.012, 0.008, 0.02])
    data = rep.report(rep.load_runs([a, b]))
    blk = data["runs"][0]["suites"][0]["overall"]
    assert blk["dtw_mean"] == pytest.approx(np.mean(dtw_a)) and blk["dtw_best"] == 0.01
    text = rep.render_report(data)
    assert "## Suite `lighttrack`" in text
    assert "| ref/BIN | all | 4 | 75.0 | 30.1-95.4 | 1 |" in text
    assert "**DTW distance (x1e-2) ↓**" in text and "**Score with 0.05 cutoff ↑**" in text
    assert f"| ref/BIN | {100 * np.mean(dtw_a):.3f} | 1.000 |" in text
    assert "| ref/DSD-BIN | 1.250 | 0.800 |" in text
    rows = rep.report_rows(data)
    assert [(r["run"], r["task_id"]) for r in rows] == [("ref/BIN", 0), ("ref/BIN", "all"), ("ref/DSD-BIN", 0),
                                                       ("ref/DSD-BIN", "all")]
    assert rows[0]["safety_stops"] == 1


def test_report_without_path_metric_has_no_path_table(tmp_path):
    a = write_run(tmp_path / "r.jsonl", [[1, 0], [0, 0, 1]])
    text = rep.render_report(rep.report([rep.load_run(a)]))
    assert "| ref/BIN | 0: task 0 | 2 | 50.0 |" in text and "| ref/BIN | 1: task 1 | 3 | 33.3 |" in text
    assert "Path tracking" not in text


def test_report_cli_writes_markdown_csv_json(tmp_path, capsys):
    a = write_run(tmp_path / "bin" / "episodes.jsonl", [[1, 0, 1]])
    assert main(["report", str(tmp_path / "bin")]) == 0  # default: next to the first input
    out = capsys.readouterr().out
    assert "# dsd-bench report" in out and "written:" in out
    md = (tmp_path / "bin" / "report.md").read_text()
    assert md.strip() in out
    with open(tmp_path / "bin" / "report.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["task_id"] for r in rows] == ["0", "all"] and rows[0]["dtw_mean"] == ""
    assert json.loads((tmp_path / "bin" / "report.json").read_text())["runs"][0]["label"] == "ref/BIN"
    assert main(["report", str(a), "--out", str(tmp_path / "elsewhere"), "--plots"]) == 0
    assert (tmp_path / "elsewhere" / "report.md").exists() and (tmp_path / "elsewhere" / "success.png").exists()


def test_report_cli_error_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"task_id": 0, "episode": 0, "seed": 0, "success": true, "termination": "success"}\n{oops\n')
    assert main(["report", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "bad.jsonl:2: not a valid JSON record" in err


# ----------------------------------------------------------------------------- compare


def _two_suites(tmp_path):
    rng = np.random.default_rng(0)
    runs = {}
    for name, p in (("a", 0.3), ("b", 0.6)):
        for suite in ("carrot", "spoon"):
            outcomes = (rng.random((2, 30)) < p).astype(int).tolist()
            write_run(tmp_path / name / suite / "episodes.jsonl", outcomes, suite=suite, policy=name)
        runs[name] = rep.load_run(tmp_path / name)
    return runs["a"], runs["b"]


def test_compare_success_difference_mcnemar_holm(tmp_path):
    a, b = _two_suites(tmp_path)
    data = rep.compare(a, b, n_boot=2000, seed=1)
    assert data["difference"] == "B - A" and [s["suite"] for s in data["suites"]] == ["carrot", "spoon"]
    ps = []
    for s in data["suites"]:
        sa = np.array([r["success"] for r in sorted(a.records, key=rep._key) if r["suite"] == s["suite"]])
        sb = np.array([r["success"] for r in sorted(b.records, key=rep._key) if r["suite"] == s["suite"]])
        assert s["n_pairs"] == 60
        assert s["difference"] == pytest.approx(sb.mean() - sa.mean())
        assert s["ci_low"] <= s["difference"] <= s["ci_high"]
        assert (s["a_only"], s["b_only"]) == (int(np.sum(sa & ~sb)), int(np.sum(~sa & sb)))
        assert s["mcnemar_p"] == mcnemar_exact(sa, sb)
        ps.append(s["mcnemar_p"])
    assert [s["holm_p"] for s in data["suites"]] == pytest.approx(holm(ps).tolist())
    assert "dtw" not in data["suites"][0]
    text = rep.render_compare(data)
    assert "B - A (pp)" in text and "Holm p" in text and text.count("\n| carrot |") == 1
    assert len(rep.compare_rows(data)) == 2


def test_compare_path_metrics(tmp_path):
    a = write_run(tmp_path / "bin.jsonl", [[1, 1, 1, 1]], suite="lighttrack", dtw=[0.02, 0.03, 0.02, 0.025])
    b = write_run(tmp_path / "dsd.jsonl", [[1, 1, 1, 0]], suite="lighttrack", codec="DSD-BIN",
                  dtw=[0.01, 0.015, 0.012, 0.02])
    data = rep.compare(rep.load_run(a), rep.load_run(b), n_boot=500)
    s = data["suites"][0]
    assert s["dtw"]["difference"] == pytest.approx(np.mean([0.01, 0.015, 0.012, 0.02]) - 0.02375)
    assert s["dtw"]["ci_high"] < 0  # B is better (lower DTW) on every pair
    assert s["score"]["difference"] > 0 and s["score"]["n_pairs"] == 4
    text = rep.render_compare(data)
    assert "## Path tracking (`lighttrack`)" in text and "| DTW (x1e-2) ↓ | 4 | 2.375 | 1.425 | -0.950 |" in text
    assert [r["metric"] for r in rep.compare_rows(data)] == ["success", "dtw", "score"]


def test_compare_unmatched_pairs_are_named(tmp_path):
    a = rep.load_run(write_run(tmp_path / "a.jsonl", [[1, 0, 1]]))
    b = rep.load_run(write_run(tmp_path / "b.jsonl", [[1, 0]], seed0=7))
    with pytest.raises(rep.PairingError, match=r"3 episodes of A \(ref/BIN\) have no match in B \(ref/BIN\): "
                                               r"\[\('simpler', 0, 0, 0\).*2 episodes of B .*\('simpler', 0, 0, 7\)"):
        rep.compare(a, b)


def test_compare_repeated_keys(tmp_path):
    a = write_run(tmp_path / "a.jsonl", [[1, 0]])
    with open(a) as fh:
        first = fh.readline()
    with open(a, "a") as fh:
        fh.write(first)
    with pytest.raises(rep.PairingError, match=r"1 repeated \(suite, task_id, episode, seed\) keys.*'simpler', 0, 0"):
        rep.match_pairs(rep.load_run(a).records, rep.load_run(a).records)


def test_compare_cli(tmp_path, capsys):
    _two_suites(tmp_path)
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--n-boot", "300",
                 "--out", str(tmp_path / "cmp")]) == 0
    out = capsys.readouterr().out
    assert "# dsd-bench compare" in out and "A = `a/BIN`" in out
    data = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert data["n_boot"] == 300 and len(data["suites"]) == 2
    assert (tmp_path / "cmp" / "compare.csv").read_text().startswith("suite,metric,n_pairs")
    write_run(tmp_path / "c.jsonl", [[1]])
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "c.jsonl")]) == 2
    assert "have no match in" in capsys.readouterr().err


def test_report_cli_path_figure_with_reference_file(tmp_path, capsys):
    run = tmp_path / "lt" / "episodes.jsonl"
    run.parent.mkdir()
    t = np.linspace(0, 1, 20)
    with RecordWriter(run) as w:
        for i in range(2):
            w.write(make_record(suite="lighttrack", task="t", task_id=0, episode=i, seed=i, success=True, steps=20,
                                termination="success", dtw=0.01, score=90.0, policy="ref", codec="BIN",
                                path=np.stack([t, (1 + 0.1 * i) * t ** 2], 1).tolist()))
    ref = tmp_path / "ref.json"
    ref.write_text(json.dumps({"reference": np.stack([t, t ** 2], 1).tolist()}))
    assert main(["report", str(run.parent), "--plots", "--reference", str(ref)]) == 0
    assert (run.parent / "paths-lighttrack.png").read_bytes()[:4] == b"\x89PNG"
    assert "paths-lighttrack.png" in capsys.readouterr().out


# ----------------------------------------------------------------------------- one run's records (issue 22)


def test_report_and_compare_refuse_records_of_another_run(tmp_path):
    from dsd_bench.harness.records import settings_hash

    f = write_run(tmp_path / "a" / "episodes.jsonl", [[1, 0]], policy="ref")
    # run.json beside the records names the run they must belong to
    (tmp_path / "a" / "run.json").write_text(json.dumps({"suite": "simpler", "policy": "random", "seed": 0}))
    with pytest.raises(RunMismatchError, match=r"a/episodes.jsonl:1: a record of another run: policy 'ref', but the "
                                               r"run it is read into \(run.json\) has 'random'"):
        rep.load_run(tmp_path / "a")
    settings = {"suite": "simpler", "policy": "ref", "seed": 0}
    (tmp_path / "a" / "run.json").write_text(json.dumps(settings))
    assert len(rep.load_run(tmp_path / "a").records) == 2   # records without a hash: suite and policy match
    # records carrying another run's hash
    lines = f.read_text().splitlines()
    f.write_text("".join(json.dumps({**json.loads(line), "settings_hash": "0" * 16}) + "\n" for line in lines))
    with pytest.raises(RunMismatchError, match=rf"settings hash '0000000000000000', but the run it is read into "
                                               rf"\(run.json\) has '{settings_hash(settings)}'"):
        rep.load_run(tmp_path / "a")
    # without run.json the first record says which run the file holds
    (tmp_path / "a" / "run.json").unlink()
    assert len(rep.load_run(tmp_path / "a").records) == 2
    with open(f, "a") as fh:
        fh.write(json.dumps({**json.loads(lines[0]), "episode": 5, "settings_hash": "1" * 16}) + "\n")
    b = write_run(tmp_path / "b.jsonl", [[1, 1, 1]])
    with pytest.raises(RunMismatchError, match=r"episodes.jsonl:3: a record of another run: settings hash "
                                               r"'1111111111111111'"):
        rep.compare(rep.load_run(tmp_path / "a"), rep.load_run(b))
