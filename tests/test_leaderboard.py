import copy
import json
from pathlib import Path

import pytest

from dsd_bench import leaderboard as lb
from dsd_bench.cli import main
from dsd_bench.harness.records import RecordWriter, make_record
from dsd_bench.harness.summary import summary_document
from dsd_bench.leaderboard import SubmissionError, make_submission, validate_submission

REPO_BOARD = Path(__file__).resolve().parents[1] / "leaderboard"
COMMAND = "dsd-bench run --suite lighttrack --policy ref --codec BIN --episodes 3 --seed 0"


def _run_dir(tmp_path, name="bin", codec="BIN", wins=(1, 1, 0), dtw=(0.02, 0.01, 0.04), meta=None):
    """A synthetic run directory as the harness writes it (run.json + episodes.jsonl + summary.json)."""
    out = tmp_path / "runs" / name
    recs = [make_record(suite="lighttrack", task="trace", task_id=0, episode=i, seed=10 + i, success=bool(w),
                        steps=50 + i, termination="success" if w else "safety_stop", dtw=d,
                        score=max(0.0, 100 * (0.05 - d) / (0.05 - 0.005768)), path=[[0, 0], [1, 1]],
                        policy=(meta or {}).get("policy", "ref"), codec=codec)
            for i, (w, d) in enumerate(zip(wins, dtw))]
    with RecordWriter(out / "episodes.jsonl") as w:
        for r in recs:
            w.write(r)
    meta = {"dsd_bench_version": "0.1.0", "git_commit": "0123456789abcdef0123456789abcdef01234567",
            "suite": "lighttrack", "policy": "ref", "codec": codec, "seeds": {"0": [10, 11, 12]}, **(meta or {})}
    (out / "summary.json").write_text(json.dumps(summary_document(recs, meta)))
    (out / "run.json").write_text(json.dumps(_settings(meta["policy"], codec, len(wins))))
    return out


def _settings(policy="ref", codec="BIN", n=3):
    """A run's settings (run.json) as the harness writes them."""
    return {"suite": "lighttrack", "policy": policy, "codec": codec, "seed": 0, "episodes_per_task": n,
            "env_overrides": {}, "dataset": None, "decode": "argmax", "temperature": 1.0}


@pytest.fixture
def submission(tmp_path, board):
    return make_submission(_run_dir(tmp_path), "BIN baseline", COMMAND, date="2025-01-02", leaderboard_dir=board)


# ----------------------------------------------------------------------------- the checked-in leaderboard


def test_checked_in_leaderboard_is_valid_and_up_to_date():
    assert lb.check(REPO_BOARD) == []
    for path in sorted((REPO_BOARD / "submissions").glob("*.json")):
        validate_submission(json.loads(path.read_text()), REPO_BOARD)


def test_empty_leaderboard_says_so():
    assert lb.render_readme([]).endswith("No submissions yet.\n")


def test_checked_in_board_lists_every_submission():
    names = [json.loads(p.read_text())["name"] for p in sorted((REPO_BOARD / "submissions").glob("*.json"))]
    readme = (REPO_BOARD / "README.md").read_text()
    assert all(name in readme for name in names)
    assert ("No submissions yet." in readme) == (not names)


# ----------------------------------------------------------------------------- making submissions


def test_make_submission_from_run_dir(submission):
    s = submission
    assert (s["name"], s["policy"], s["codec"], s["suite"], s["date"]) == \
        ("BIN baseline", "ref", "BIN", "lighttrack", "2025-01-02")
    assert s["command"] == COMMAND and s["n_episodes"] == 3 and s["seeds"] == {"0": [10, 11, 12]}
    o = s["overall"]
    assert (o["n"], o["successes"], o["safety_stops"]) == (3, 2, 1)
    assert o["dtw_best"] == 0.01 and o["dtw_mean"] == pytest.approx(0.07 / 3)
    assert s["tasks"][0]["task"] == "trace"


def test_make_submission_accepts_summary_file_and_dict(tmp_path, board):
    from dsd_bench.harness.records import settings_hash

    run = _run_dir(tmp_path, meta={"command": COMMAND, "settings": _settings(),
                                   "settings_hash": settings_hash(_settings())})
    a = make_submission(run / "summary.json", "x", date="2025-01-02", leaderboard_dir=board)
    b = make_submission(json.loads((run / "summary.json").read_text()), "x", date="2025-01-02", leaderboard_dir=board)
    assert a == b and a["command"] == COMMAND


def test_make_submission_errors(tmp_path, board):
    with pytest.raises(SubmissionError, match="missing not found; expected a run directory with summary.json"):
        make_submission(tmp_path / "missing", "x", COMMAND, leaderboard_dir=board)
    run = _run_dir(tmp_path)
    with pytest.raises(SubmissionError, match=r"\$.command: the run does not record its command"):
        make_submission(run, "x", leaderboard_dir=board)
    no_commit = _run_dir(tmp_path, name="nc", meta={"git_commit": None})
    with pytest.raises(SubmissionError, match=r"\$.git_commit: the run's summary lacks it"):
        make_submission(no_commit, "x", COMMAND, leaderboard_dir=board)
    doc = json.loads((run / "summary.json").read_text())
    doc["episodes"][0]["suite"] = "other"
    with pytest.raises(SubmissionError, match=r"covers one suite, the run holds \['lighttrack', 'other'\]"):
        make_submission(doc, "x", COMMAND, leaderboard_dir=board)
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(SubmissionError, match="is not valid JSON"):
        make_submission(tmp_path / "broken.json", "x", COMMAND, leaderboard_dir=board)
    with pytest.raises(SubmissionError, match=r"\$.name: '!!!' has no letters or digits"):
        lb.slugify("!!!")
    with pytest.raises(SubmissionError, match="schema: .* not found"):
        lb.load_schema(tmp_path)


# ----------------------------------------------------------------------------- schema rejections


def _set(data, path, value):
    *head, last = path
    for p in head:
        data = data[p]
    if value is KeyError:
        del data[last]
    else:
        data[last] = value


@pytest.mark.parametrize("path, value, match", [
    (("name",), KeyError, r"submission \$: 'name' is a required property"),
    (("name",), "", r"submission \$.name: '' does not match"),
    (("date",), "2 Jan 2025", r"submission \$.date: '2 Jan 2025' does not match"),
    (("git_commit",), "not-a-sha", r"submission \$.git_commit"),
    (("dsd_bench_version",), "v1", r"submission \$.dsd_bench_version"),
    (("command",), "", r"submission \$.command"),
    (("schema_version",), 3, r"submission \$.schema_version: 2 was expected"),
    (("schema_version",), 1, r"submission \$.schema_version: 1 is the format before provenance .*expected 2"),
    (("status",), "verified", r"submission \$.status: 'verified' is not one of \['reproduced', 'reported'\]"),
    (("status",), KeyError, r"submission \$: 'status' is a required property"),
    (("provenance", "settings"), KeyError, r"submission \$.provenance: 'settings' is a required property"),
    (("episodes",), KeyError, r"submission \$: 'episodes' is a required property"),
    (("episodes", "0", "success", 0), 1, r"submission \$.episodes.0.success\[0\]: 1 is not of type 'boolean'"),
    (("extra",), 1, r"submission \$: Additional properties are not allowed \('extra' was unexpected\)"),
    (("n_episodes",), 0, r"submission \$.n_episodes: 0 is less than the minimum of 1"),
    (("seeds", "0"), [], r"submission \$.seeds.0: \[\] should be non-empty"),
    (("seeds", "x"), [1], r"submission \$.seeds"),
    (("tasks",), [], r"submission \$.tasks: \[\] should be non-empty"),
    (("tasks", 0, "n"), 0, r"submission \$.tasks\[0\].n: 0 is less than the minimum of 1"),
    (("tasks", 0, "task_id"), "zero", r"submission \$.tasks\[0\].task_id: 'zero' is not of type 'integer'"),
    (("tasks", 0, "bogus"), 1, r"submission \$.tasks\[0\]: Additional properties"),
    (("overall", "success_rate"), 1.5, r"submission \$.overall.success_rate: 1.5 is greater than the maximum of 1"),
    (("overall", "score_best"), 101, r"submission \$.overall.score_best"),
    (("overall", "wilson_low"), KeyError, r"submission \$.overall: 'wilson_low' is a required property"),
    # consistency the schema cannot state
    (("overall", "wilson_low"), 0.1, r"submission \$.overall.wilson_low: 0.1 is not the Wilson 95 % bound"),
    (("overall", "success_rate"), 0.5, r"submission \$.overall.success_rate: 0.5 is not successes / n"),
    (("overall", "successes"), 4, r"submission \$.overall.successes: 4 successes out of n = 3"),
    (("tasks", 0, "dtw_best"), 0.5, r"submission \$.tasks\[0\].dtw_best: 0.5 is worse than the mean"),
    (("n_episodes",), 4, r"submission \$.n_episodes: 4 is not overall.n = 3"),
    (("seeds", "0"), [1, 2], r"submission \$.seeds.0: expected 3 seeds for task 0"),
    (("seeds", "7"), [1], r"submission \$.seeds: seeds for task ids \['7'\] that have no task block"),
    # per-episode outcomes must give the task blocks
    (("episodes", "0", "success"), [True, True], r"submission \$.episodes.0.success: 2 episodes, but the task "
                                                 r"block has n = 3"),
    (("episodes", "0", "success"), [True, False, False], r"submission \$.episodes.0.success: 1 episodes succeed, "
                                                         r"but the task block has successes = 2"),
    (("episodes", "0", "dtw"), [0.02, 0.01, 0.05], r"submission \$.episodes.0.dtw: the episodes' mean is "
                                                   r"0.02666.*but the task block has dtw_mean = 0.02333"),
    (("episodes", "0", "dtw"), [0.02, 0.01, None], r"submission \$.episodes.0.dtw: 2 episodes with a DTW, but the "
                                                   r"task block has n_dtw = 3"),
    (("episodes", "0", "dtw"), KeyError, r"submission \$.episodes.0: no per-episode dtw, but the task block has "
                                         r"n_dtw = 3"),
    (("episodes", "3"), {"success": [True]}, r"submission \$.episodes: episodes for task ids \['3'\] that have no "
                                             r"task block"),
    # provenance
    (("settings_hash",), "0123456789abcdef", r"submission \$.settings_hash: '0123456789abcdef' is not the hash of "
                                             r"provenance.settings, '[0-9a-f]{16}'"),
    (("provenance", "settings", "policy"), "random", r"submission \$.provenance.settings.policy: 'random', but the "
                                                     r"submission's policy is 'ref'"),
    (("provenance", "checkpoint"), None, r"submission \$.provenance.checkpoint: expected a checkpoint block for a "
                                         r"checkpoint policy 'ref', received null"),
    (("provenance", "checkpoint", "path"), "other", r"submission \$.provenance.checkpoint.path: 'other' is not the "
                                                    r"policy 'ref'"),
    (("provenance", "checkpoint", "sha256"), "0" * 64, r"submission \$.provenance.checkpoint.sha256: sha256 and "
                                                       r"files are given together or both null"),
    (("provenance", "checkpoint", "sha256"), "x", r"submission \$.provenance.checkpoint.sha256"),
    (("provenance", "wall_time_s"), -1, r"submission \$.provenance.wall_time_s: -1 is less than the minimum of 0"),
    (("status",), "reproduced", r"submission \$.status: 'reproduced' for a checkpoint whose weights were not "
                                r"hashed: no re-run can show"),
    (("verification",), {"date": "2025-01-02", "dsd_bench_version": "0.1.0", "git_commit": None,
                         "episodes_per_task": 3, "command": "x"},
     r"submission \$.status: 'reported' with a verification block; expected 'reproduced' with the verification"),
])
def test_schema_rejects_with_field_path(submission, board, path, value, match):
    bad = copy.deepcopy(submission)
    _set(bad, path, value)
    with pytest.raises(SubmissionError, match=match):
        validate_submission(bad, board)


def _rehash(sub):
    from dsd_bench.harness.records import settings_hash

    sub["settings_hash"] = settings_hash(sub["provenance"]["settings"])
    return sub


def test_provenance_must_describe_the_run(submission, board):
    bad = copy.deepcopy(submission)
    bad["provenance"]["settings"]["episodes_per_task"] = 4
    with pytest.raises(SubmissionError, match=r"\$.seeds.0: 3 seeds, but provenance.settings.episodes_per_task is 4"):
        validate_submission(_rehash(bad), board)
    builtin = copy.deepcopy(submission)
    builtin["policy"] = builtin["provenance"]["settings"]["policy"] = "random"
    with pytest.raises(SubmissionError, match=r"\$.provenance.checkpoint: expected null for a builtin policy "
                                              r"'random', received a checkpoint block"):
        validate_submission(_rehash(builtin), board)
    builtin["provenance"]["checkpoint"] = None
    assert validate_submission(builtin, board)["status"] == "reported"
    check = {"date": "2025-01-02", "dsd_bench_version": "0.1.0", "git_commit": None, "episodes_per_task": 2,
             "command": "dsd-bench leaderboard verify x --record"}
    with pytest.raises(SubmissionError, match=r"\$.verification.episodes_per_task: 2 episodes per task were re-run, "
                                              r"not all 3: a subset does not reproduce a row"):
        validate_submission({**builtin, "status": "reproduced", "verification": check}, board)
    with pytest.raises(SubmissionError, match=r"\$.status: 'reproduced' without a verification block"):
        validate_submission({**builtin, "status": "reproduced"}, board)
    assert validate_submission({**builtin, "status": "reproduced", "verification": {**check, "episodes_per_task": 3}},
                               board)["status"] == "reproduced"
    served = copy.deepcopy(builtin)
    served["policy"] = served["provenance"]["settings"]["policy"] = "ws://localhost:8000"
    _rehash(served)
    assert lb.policy_kind(served["policy"]) == "served"
    with pytest.raises(SubmissionError, match=r"\$.status: 'reproduced' for a served policy"):
        validate_submission({**served, "status": "reproduced", "verification": {**check, "episodes_per_task": 3}},
                            board)


def test_task_counts_must_add_up(submission, board):
    bad = copy.deepcopy(submission)
    bad["tasks"].append({**bad["tasks"][0], "task_id": 1})
    bad["seeds"]["1"] = [1, 2, 3]
    bad["episodes"]["1"] = copy.deepcopy(bad["episodes"]["0"])
    with pytest.raises(SubmissionError, match=r"\$.overall.n: 3 is not the sum over tasks, 6"):
        validate_submission(bad, board)
    bad["tasks"][1]["task_id"] = 0
    with pytest.raises(SubmissionError, match=r"\$.tasks\[0\].task_id: task_id 0 appears more than once"):
        validate_submission(bad, board)


# ----------------------------------------------------------------------------- build and check


def _two_submissions(tmp_path, board):
    lb.submit(_run_dir(tmp_path, "bin"), "BIN", COMMAND, board)
    lb.submit(_run_dir(tmp_path, "dsd", codec="DSD-BIN", wins=(1, 1, 1), dtw=(0.01, 0.012, 0.015)), "DSD-BIN",
              COMMAND.replace("BIN", "DSD-BIN"), board)


def test_build_is_deterministic_sorted_and_checked(tmp_path, board):
    _two_submissions(tmp_path, board)
    assert sorted(p.name for p in (board / "submissions").glob("*.json")) == ["bin.json", "dsd-bin.json"]
    assert "README.md is not what" in lb.check(board)[0]
    text = lb.build(board)
    assert lb.build(board) == text == (board / "README.md").read_text()
    assert lb.check(board) == []
    rows = [line for line in text.splitlines() if line.startswith("| 1 ") or line.startswith("| 2 ")]
    assert rows[0].startswith("| 1 | DSD-BIN |") and rows[1].startswith("| 2 | BIN |")  # higher mean Score first
    assert "## `lighttrack`" in text and "![lighttrack success rates](plots/lighttrack.png)" in text
    assert "| reported | `ref` | BIN | argmax |" in rows[1] and rows[1].endswith("| [command](#lighttrack-bin) |")
    assert ('- <a id="lighttrack-bin"></a>**BIN** (reported, [submissions/bin.json](submissions/bin.json)): `'
            + COMMAND + "` at `0123456789`, settings hash `") in text
    assert "weights not hashed (they were not present when it was submitted)" in text
    assert (board / "plots" / "lighttrack.png").read_bytes()[:4] == b"\x89PNG"
    # a hand edit of the README is caught
    (board / "README.md").write_text(text + "edited\n")
    assert lb.check(board) == ["README.md is not what `dsd-bench leaderboard build` generates from submissions/; "
                               "run it and commit the result"]


def test_build_links_studies_and_check_sees_a_new_one(tmp_path, board):
    _two_submissions(tmp_path, board)
    lb.build(board, plots=False)
    (board / "mix_study").mkdir()
    (board / "mix_study" / "study.md").write_text("Command: x\n\n# Co-training study\n")
    assert "README.md is not what" in lb.check(board)[0]
    text = lb.build(board, plots=False)
    assert text.endswith("## Studies\n\nEach study page holds its command, table and statistics:\n\n"
                         "- [Co-training study](mix_study/study.md)\n")
    assert lb.check(board) == []
    assert lb.render_readme([], [("T", "t/study.md")]).endswith("No submissions yet.\n\n## Studies\n\n"
                                                                "Each study page holds its command, table and "
                                                                "statistics:\n\n- [T](t/study.md)\n")


def test_build_drops_stale_plots_and_check_reports_bad_files(tmp_path, board):
    (board / "plots").mkdir()
    (board / "plots" / "old-suite.png").write_bytes(b"x")
    assert lb.build(board).endswith("No submissions yet.\n")
    assert not (board / "plots" / "old-suite.png").exists()
    (board / "submissions" / "broken.json").write_text("{")
    good = make_submission(_run_dir(tmp_path), "Good one", COMMAND, leaderboard_dir=board)
    (board / "submissions" / "wrong-name.json").write_text(json.dumps(good))
    problems = lb.check(board)
    assert problems[0].startswith("submissions/broken.json: not valid JSON")
    assert problems[1] == "submissions/wrong-name.json: the file for name 'Good one' must be good-one.json"
    with pytest.raises(SubmissionError, match="cannot build the leaderboard: submissions/broken.json"):
        lb.build(board)


def test_submit_refuses_to_overwrite(tmp_path, board):
    run = _run_dir(tmp_path)
    path = lb.submit(run, "BIN", COMMAND, board)
    with pytest.raises(SubmissionError, match=r"bin.json already exists; choose another --name or pass --force"):
        lb.submit(run, "BIN", COMMAND, board)
    assert lb.submit(run, "BIN", COMMAND, board, force=True) == path


def test_leaderboard_cli(tmp_path, board, capsys):
    run = _run_dir(tmp_path)
    assert main(["leaderboard", "submit", str(run), "--name", "BIN", "--command", COMMAND, "--dir", str(board)]) == 0
    assert "now run `dsd-bench leaderboard build`" in capsys.readouterr().out
    assert main(["leaderboard", "check", "--dir", str(board)]) == 1
    assert "README.md is not what" in capsys.readouterr().err
    assert main(["leaderboard", "build", "--dir", str(board), "--no-plots"]) == 0
    assert not (board / "plots").exists()
    assert main(["leaderboard", "check", "--dir", str(board)]) == 0
    assert "all submissions valid" in capsys.readouterr().out
    assert main(["leaderboard", "submit", str(run), "--name", "BIN", "--dir", str(board)]) == 2
    assert capsys.readouterr().err.startswith("error: submission $.command")
    assert main(["leaderboard", "submit", str(run), "--name", "BIN", "--command", "x", "--dir", str(board)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert main(["leaderboard"]) == 2
    assert main(["leaderboard", "submit", str(run), "--name", "B", "--rebuild-seed", "0", "--dir", str(board)]) == 2
    assert capsys.readouterr().err.startswith("error: --rebuild-seed/--rebuild-commit: they describe --rebuild "
                                              "COMMAND, which was not given")
    assert main(["leaderboard", "submit", str(run), "--name", "B", "--command", COMMAND, "--rebuild", "dsd-bench "
                 "train --out ck", "--rebuild-seed", "1", "--rebuild-commit", "abcdef0", "--dir", str(board)]) == 0
    rebuild = json.loads((board / "submissions" / "b.json").read_text())["provenance"]["checkpoint"]["rebuild"]
    assert rebuild == {"command": "dsd-bench train --out ck", "seed": 1, "git_commit": "abcdef0"}


# ----------------------------------------------------------------------------- decoding


def test_submission_records_the_runs_decoding_and_the_table_shows_it(tmp_path, board):
    run = _run_dir(tmp_path, "sample", meta={"decode": "sample", "temperature": 0.5})
    sub = make_submission(run, "BIN sampled", COMMAND + " --decode sample --temperature 0.5", date="2025-01-02",
                          leaderboard_dir=board)
    assert (sub["decode"], sub["temperature"]) == ("sample", 0.5)
    lb.submit(run, "BIN sampled", COMMAND + " --decode sample --temperature 0.5", board)
    lb.submit(_run_dir(tmp_path, "median", meta={"decode": "median", "temperature": 1.0}), "BIN median", COMMAND,
              board)
    text = lb.build(board, plots=False)
    assert "| codec | decode | success % |" in text
    assert "| BIN | sample T=0.5 |" in text and "| BIN | median |" in text


def test_submissions_without_a_decoding_validate_as_argmax(tmp_path, submission, board):
    assert submission["decode"] == "argmax" and "temperature" not in submission   # the run predates the setting
    legacy = {k: v for k, v in submission.items() if k != "decode"}
    assert validate_submission(legacy, board) is legacy
    assert lb.decode_cell(legacy) == "argmax"
    scripted = make_submission(_run_dir(tmp_path, "s", codec=None, meta={"policy": "scripted", "codec": None}),
                               "tracker", COMMAND, leaderboard_dir=board)
    assert scripted["decode"] == "n/a" and lb.decode_cell(scripted) == "-"
    assert lb.decode_cell({k: v for k, v in scripted.items() if k != "decode"}) == "-"


@pytest.mark.parametrize("field, value, match", [
    ("decode", "beam", r"submission \$.decode: 'beam' is not one of \['argmax', 'median', 'expectation', 'sample', "
                       r"'n/a'\]"),
    ("temperature", 0, r"submission \$.temperature: 0 is less than or equal to the minimum of 0"),
])
def test_schema_rejects_bad_decoding_fields(submission, board, field, value, match):
    with pytest.raises(SubmissionError, match=match):
        validate_submission({**submission, field: value}, board)


def test_schema_lists_every_decoding():
    from dsd_bench.tokenizers.decoding import DECODINGS, NOT_APPLICABLE

    schema = lb.load_schema(REPO_BOARD)
    assert schema["properties"]["decode"]["enum"] == [*DECODINGS, NOT_APPLICABLE]
    assert schema["properties"]["decode"]["default"] == DECODINGS[0]


# ----------------------------------------------------------------------------- one run's own results (issue 22)


def test_submit_refuses_a_summary_over_another_runs_episodes(tmp_path, board):
    run = _run_dir(tmp_path)
    doc = json.loads((run / "summary.json").read_text())
    with pytest.raises(SubmissionError, match=r"results \$.episodes\[0\]: a record of another run: policy 'ref', but "
                                              r"the run it is read into \(results\) has 'random'"):
        make_submission({**doc, "policy": "random"}, "x", COMMAND, leaderboard_dir=board)
    hashed = {**doc, "settings_hash": "0123456789abcdef",
              "episodes": [{**e, "settings_hash": "fedcba9876543210"} for e in doc["episodes"]]}
    with pytest.raises(SubmissionError, match=r"settings hash 'fedcba9876543210', but the run it is read into "
                                              r"\(results\) has '0123456789abcdef'"):
        make_submission(hashed, "x", COMMAND, leaderboard_dir=board)
    # the run.json beside the summary names the run too
    (run / "run.json").write_text(json.dumps({"suite": "lighttrack", "policy": "scripted", "seed": 0}))
    with pytest.raises(SubmissionError, match=r"results \$: a record of another run: policy 'ref', but the run it is "
                                              r"read into \(.*run.json\) has 'scripted'"):
        make_submission(run, "x", COMMAND, leaderboard_dir=board)
    (run / "run.json").write_text(json.dumps({"suite": "lighttrack", "policy": "ref", "seed": 0,
                                              "episodes_per_task": 3}))
    assert make_submission(run, "x", COMMAND, leaderboard_dir=board)["n_episodes"] == 3
    # a summary (here a dict) without its settings cannot be re-run, so it is not a submission
    doc = json.loads((run / "summary.json").read_text())
    with pytest.raises(SubmissionError, match=r"results \$.settings: the run records no settings \(run.json beside "
                                              r"summary.json, or the summary's settings\)"):
        make_submission(doc, "x", COMMAND, leaderboard_dir=board)


def test_a_real_runs_submission_carries_its_hash_and_a_copy_cannot_be_mislabelled(tmp_path, board):
    import shutil

    from dsd_bench.harness.config import Execution, RunConfig
    from dsd_bench.harness.records import RunMismatchError
    from dsd_bench.harness.runner import run

    short = {"max_steps": 12}
    summary = run(RunConfig("lighttrack", "scripted", episodes=2, env_options=short), tmp_path / "scripted",
                  execution=Execution(progress=False,
                                      command="dsd-bench run --suite lighttrack --policy scripted --episodes 2"))
    sub = make_submission(tmp_path / "scripted", "tracker", leaderboard_dir=board)
    assert sub["settings_hash"] == summary["settings_hash"]
    copy = tmp_path / "copy"
    shutil.copytree(tmp_path / "scripted", copy)
    (copy / "run.json").unlink()
    with pytest.raises(RunMismatchError, match="policy 'scripted', but the run it is read into"):
        run(RunConfig("lighttrack", "random", episodes=2, env_options=short), copy, resume=True,
            execution=Execution(progress=False))
    doc = json.loads((copy / "summary.json").read_text())
    (copy / "summary.json").write_text(json.dumps({**doc, "policy": "random"}))   # a hand-edited label
    with pytest.raises(SubmissionError, match=r"results \$.settings.policy: 'scripted' where the summary has 'random'"):
        lb.submit(copy, "random?", leaderboard_dir=board)
    del doc["settings"], doc["settings_hash"]   # a summary from before the hash: its episodes say whose they are
    (copy / "summary.json").write_text(json.dumps({**doc, "policy": "random"}))
    with pytest.raises(SubmissionError, match=r"episodes\[0\]: a record of another run: policy 'scripted', but the "
                                              r"run it is read into \(results\) has 'random'"):
        lb.submit(copy, "random?", leaderboard_dir=board)


def test_a_rebuild_command_is_for_checkpoints_only(tmp_path, board):
    run = _run_dir(tmp_path, "s", codec=None, meta={"policy": "scripted", "codec": None})
    with pytest.raises(SubmissionError, match=r"\$.provenance.checkpoint.rebuild: policy 'scripted' is not a "
                                              r"checkpoint directory; a rebuild command is for checkpoint weights"):
        make_submission(run, "x", COMMAND, leaderboard_dir=board, rebuild={"command": "dsd-bench train"})


def test_submission_codec_falls_back_to_the_records(tmp_path, board):
    run = _run_dir(tmp_path, meta={"codec": None})
    assert make_submission(run, "x", COMMAND, leaderboard_dir=board)["codec"] == "BIN"


@pytest.mark.parametrize("path, value, match", [
    (("overall", "success_rate"), float("nan"), r"submission \$.overall.success_rate: nan is not a finite number"),
    (("seeds", "0"), [2 ** 70, 1, 2], r"submission \$.seeds.0\[0\]: an integer of 71 bits is out of range"),
])
def test_non_finite_and_huge_numbers_are_refused(submission, board, path, value, match):
    bad = copy.deepcopy(submission)
    _set(bad, path, value)
    with pytest.raises(SubmissionError, match=match):
        validate_submission(bad, board)


# ----------------------------------------------------------------------------- property: the validator never crashes

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                     lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
                     max_leaves=12)


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, (*prefix, i))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_validate_submission_accepts_or_raises_submission_error(submission, board, data):
    if data.draw(st.booleans()):
        value = data.draw(_JSON)
    else:   # a valid submission with one part replaced: reaches the consistency checks
        value = copy.deepcopy(submission)
        where = data.draw(st.sampled_from([p for p in _paths(value) if p]))
        _set(value, where, data.draw(_JSON | st.integers(0, 5) | st.floats(0, 1)))
    try:
        validate_submission(value, board)
    except SubmissionError:
        pass
    try:
        make_submission(value, "x", COMMAND, leaderboard_dir=board)
    except SubmissionError:
        pass


def test_submit_refuses_a_run_with_episodes_that_failed_to_run(tmp_path, board):
    doc = json.loads((_run_dir(tmp_path) / "summary.json").read_text())
    failed = {**doc, "failed_to_run": [{"task_id": 0, "episode": 3, "seed": 13, "error": "connection lost"}]}
    with pytest.raises(SubmissionError, match=r"results \$.failed_to_run: 1 episode\(s\) of the run could not be "
                                              r"played .* --resume` first"):
        make_submission(failed, "x", COMMAND, leaderboard_dir=board)
