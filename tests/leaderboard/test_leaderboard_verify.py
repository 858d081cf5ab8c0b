"""``dsd-bench leaderboard verify``: re-running submissions here, episode by episode (issue 19)."""

import copy
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from dsd_bench import leaderboard as lb
from dsd_bench.cli import main
from dsd_bench.harness import policies
from dsd_bench.harness.config import Execution, RunConfig
from dsd_bench.harness.records import settings_hash
from dsd_bench.harness.runner import run
from dsd_bench.metrics.stats import wilson_interval
from dsd_bench.leaderboard import SubmissionError, validate_submission, verify_submission
from dsd_bench.leaderboard.submit import checkpoint_block

ROOT = Path(__file__).resolve().parents[2]
REPO_BOARD = ROOT / "leaderboard"


def _submit(tmp_path, board, policy="scripted", name="tracker", episodes=2, max_steps=80, rebuild=None):
    """A real run of ``policy`` on LightTrack, submitted to ``board``; returns the submission's file."""
    out = tmp_path / "runs" / lb.slugify(name)
    command = f"dsd-bench run --suite lighttrack --policy {policy} --episodes {episodes} --max-steps {max_steps}"
    run(RunConfig("lighttrack", policy, episodes=episodes, env_options={"max_steps": max_steps}), out,
        execution=Execution(progress=False, command=command))
    return lb.submit(out, name, leaderboard_dir=board, rebuild=rebuild)


def _load(path) -> dict:
    return json.loads(Path(path).read_text())


def _write(path, data) -> Path:
    Path(path).write_text(json.dumps(data, indent=2) + "\n")
    return Path(path)


def _flip_success(sub, task="0", episode=1):
    """A careful forgery: one episode's success flipped, and the counts and intervals made to agree with it."""
    bad = copy.deepcopy(sub)
    outcome = bad["episodes"][task]["success"]
    outcome[episode] = not outcome[episode]
    for block in (next(t for t in bad["tasks"] if str(t["task_id"]) == task), bad["overall"]):
        block["successes"] += 1 if outcome[episode] else -1
        block["success_rate"] = block["successes"] / block["n"]
        block["wilson_low"], block["wilson_high"] = wilson_interval(block["successes"], block["n"])
    return bad


def _with_policy(sub, policy, checkpoint=None):
    """``sub`` as if run with another ``policy`` (its settings and their hash follow)."""
    other = copy.deepcopy(sub)
    other["policy"] = other["provenance"]["settings"]["policy"] = policy
    other["provenance"]["checkpoint"] = checkpoint
    other["settings_hash"] = settings_hash(other["provenance"]["settings"])
    return other


# ----------------------------------------------------------------------------- the doctored-submission test


def test_an_honest_submission_reproduces_and_a_flipped_success_is_named(tmp_path, board):
    path = _submit(tmp_path, board)
    sub = _load(path)
    assert sub["status"] == "reported" and sub["episodes"]["0"]["success"] == [True, True]
    ok = verify_submission(path, leaderboard_dir=board)
    assert (ok.outcome, ok.episodes, ok.full, ok.failed) == ("matched", 2, True, False)
    assert ok.message == "all 2 re-run episodes match (2 of 2 episodes per task; success and DTW to 1e-6)"

    forged = _flip_success(sub)
    assert validate_submission(forged, board) is forged   # the numbers agree with each other: only a re-run shows it
    bad = verify_submission(_write(tmp_path / "forged.json", forged), leaderboard_dir=board)
    seed = sub["seeds"]["0"][1]
    assert (bad.outcome, bad.failed) == ("mismatch", True)
    assert bad.message == (f"1 of 2 re-run episodes differ (2 of 2 episodes per task); first: task 0 episode 1 "
                           f"(seed {seed}): success true in the re-run, false in the submission; the same "
                           "versions as the submission records")
    assert bad.line().startswith(f"{tmp_path / 'forged.json'}: MISMATCH: 1 of 2")


def test_a_flip_that_leaves_the_counts_is_refused_before_any_rerun(tmp_path, board):
    sub = _load(_submit(tmp_path, board))
    sub["episodes"]["0"]["success"][1] = False
    with pytest.raises(SubmissionError, match=r"submission \$.episodes.0.success: 1 episodes succeed, but the task "
                                              r"block has successes = 2"):
        verify_submission(sub, leaderboard_dir=board)


def test_dtw_must_match_to_1e_6(tmp_path, board):
    sub = _load(_submit(tmp_path, board))
    close = copy.deepcopy(sub)
    close["episodes"]["0"]["dtw"][0] += 1e-9   # the task block still agrees within its tolerance
    assert verify_submission(close, leaderboard_dir=board).outcome == "matched"
    far = copy.deepcopy(sub)
    far["episodes"]["0"]["dtw"][0] += 4e-6
    task = far["tasks"][0]
    for block in (task, far["overall"]):
        block["dtw_mean"] = sum(far["episodes"]["0"]["dtw"]) / 2
    result = verify_submission(far, leaderboard_dir=board)
    assert result.outcome == "mismatch"
    assert f"first: task 0 episode 0 (seed {sub['seeds']['0'][0]}): DTW " in result.message
    assert result.message.endswith("in the submission (|difference| 4e-06 > 1e-6); the same versions as the "
                                   "submission records")


def test_a_subset_replays_the_first_episodes_of_each_task(tmp_path, board):
    sub = _load(_submit(tmp_path, board))
    forged = _flip_success(sub, episode=1)
    first = verify_submission(forged, episodes=1, leaderboard_dir=board)
    assert (first.outcome, first.episodes, first.full) == ("matched", 1, False)   # episode 1 was not re-run
    assert first.message.startswith("all 1 re-run episodes match (1 of 2 episodes per task")
    assert verify_submission(forged, episodes=2, leaderboard_dir=board).outcome == "mismatch"
    assert verify_submission(sub, episodes=5, leaderboard_dir=board).episodes == 2   # at most all of them
    for k in (0, 1.5, True):
        with pytest.raises(SubmissionError, match=rf"verify --episodes: expected an integer >= 1 \(episodes per task "
                                                  rf"to re-run\), received {k}"):
            verify_submission(sub, episodes=k, leaderboard_dir=board)


def test_a_time_limit_reruns_what_fits(tmp_path, board):
    sub = _load(_submit(tmp_path, board))
    sub["provenance"]["wall_time_s"] = 1000.0   # 500 s per episode of every task
    cut = verify_submission(sub, time_limit=600, leaderboard_dir=board)
    assert (cut.outcome, cut.episodes, cut.timed_out) == ("matched", 1, True)
    assert "1 of 2 episodes per task (what fits 600 s)" in cut.message
    skipped = verify_submission({**sub, "status": "reproduced", "verification": {
        "date": "2025-01-02", "dsd_bench_version": "0.1.0", "git_commit": None, "episodes_per_task": 2,
        "command": "x"}}, time_limit=100, leaderboard_dir=board)
    assert (skipped.outcome, skipped.timed_out, skipped.failed) == ("not run", True, False)
    assert skipped.message == "one episode per task takes ~500 s, over the 100 s limit"


# ----------------------------------------------------------------------------- status


def test_record_makes_a_full_match_reproduced_and_a_mismatch_reported(tmp_path, board):
    path = _submit(tmp_path, board)
    assert not lb.record_verification(path, verify_submission(path, episodes=1, leaderboard_dir=board), "x")
    assert lb.record_verification(path, verify_submission(path, leaderboard_dir=board),
                                  "dsd-bench leaderboard verify tracker --record")
    sub = validate_submission(_load(path), board)
    assert sub["status"] == "reproduced"
    assert list(sub)[list(sub).index("provenance") + 1] == "verification"
    assert sub["verification"]["episodes_per_task"] == 2
    assert sub["verification"]["command"] == "dsd-bench leaderboard verify tracker --record"
    text = lb.build(board, plots=False)
    assert "| 1 | tracker | reproduced | `scripted` |" in text
    assert "; re-run with `dsd-bench leaderboard verify tracker --record` on " in text
    _write(path, _flip_success(sub))   # a reproduced row edited afterwards
    bad = verify_submission(path, leaderboard_dir=board)
    assert bad.failed and lb.record_verification(path, bad, "x")
    sub = validate_submission(_load(path), board)
    assert sub["status"] == "reported" and "verification" not in sub


# ----------------------------------------------------------------------------- what verify re-runs


def test_checkpoint_policies_rerun_only_with_the_submitted_weights(tmp_path, board, request):
    policies.register_checkpoint_format("lb-test", lambda path, **kw: policies.RandomPolicy())
    request.addfinalizer(lambda: policies.CHECKPOINT_FORMATS.unregister("lb-test"))
    ck = tmp_path / "ck"
    ck.mkdir()
    (ck / "config.json").write_text(json.dumps({"format": "lb-test"}))
    (ck / "weights.bin").write_bytes(b"\x00" * 16)
    (ck / ".hidden").write_text("not loaded")
    rebuild = {"command": "dsd-bench train --suite lighttrack --out ck", "seed": 0}
    path = _submit(tmp_path, board, policy=str(ck), name="ck", max_steps=12, rebuild=rebuild)
    block = _load(path)["provenance"]["checkpoint"]
    assert sorted(block["files"]) == ["config.json", "weights.bin"] and block["format"] == "lb-test"
    assert block["sha256"] == lb.files_digest(block["files"]) and block["rebuild"] == {**rebuild, "git_commit": None}
    assert verify_submission(path, leaderboard_dir=board).outcome == "matched"
    assert lb.required_extras([_load(path)]) == []

    (ck / "weights.bin").write_bytes(b"\x01" * 16)
    changed = verify_submission(path, leaderboard_dir=board)
    assert changed.outcome == "mismatch"
    assert changed.message.startswith(f"the checkpoint {ck} is not the submitted one: weights.bin has SHA-256 ")
    shutil.rmtree(ck)
    absent = verify_submission(path, leaderboard_dir=board)
    assert (absent.outcome, absent.failed) == ("not run", False)
    assert absent.message == (f"the weights {ck} are not present here; rebuild them with "
                              "`dsd-bench train --suite lighttrack --out ck` (training seed 0)")
    claimed = {**_load(path), "status": "reproduced", "verification": {
        "date": "2025-01-02", "dsd_bench_version": "0.1.0", "git_commit": None, "episodes_per_task": 2,
        "command": "x"}}
    assert verify_submission(claimed, leaderboard_dir=board).failed   # 'reproduced' must be re-runnable here
    unhashed = copy.deepcopy(_load(path))
    unhashed["provenance"]["checkpoint"].update(sha256=None, files=None)
    assert verify_submission(unhashed, leaderboard_dir=board).message.startswith(
        f"the submission records no SHA-256 of the weights of {ck}, so no re-run could show they are the same")


def test_a_present_reference_vla_checkpoint_needs_the_torch_extra(tmp_path, board):
    sub = _load(_submit(tmp_path, board, policy="random", name="r", max_steps=12))
    ck = tmp_path / "vla"
    ck.mkdir()
    (ck / "config.json").write_text(json.dumps({"format": "dsd-bench-vla"}))
    vla = _with_policy(sub, str(ck), checkpoint_block(str(ck)))
    assert validate_submission(vla, board) and lb.required_extras([sub, vla]) == ["torch"]
    shutil.rmtree(ck)
    assert lb.required_extras([vla]) == []   # absent weights are not re-run, so need nothing


def test_a_checkpoint_that_cannot_be_built_here_is_not_rerun(tmp_path, board):
    sub = _load(_submit(tmp_path, board, policy="random", name="r", max_steps=12))
    ck = tmp_path / "odd"
    ck.mkdir()
    (ck / "config.json").write_text(json.dumps({"format": "lb-unknown-format"}))
    result = verify_submission(_with_policy(sub, str(ck), checkpoint_block(str(ck))), leaderboard_dir=board)
    assert (result.outcome, result.failed) == ("not run", False)
    assert result.message.startswith(f"cannot build policy '{ck}' here (CheckpointFormatError: checkpoint '{ck}': "
                                     "format 'lb-unknown-format' is unknown")


def test_checkpoint_files_errors(tmp_path):
    with pytest.raises(SubmissionError, match=r"checkpoint '.*nowhere': expected a checkpoint directory, found none"):
        lb.checkpoint_files(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SubmissionError, match=r"checkpoint '.*empty': expected the files it loads, found none"):
        lb.checkpoint_files(tmp_path / "empty")
    (tmp_path / "listed").mkdir()
    (tmp_path / "listed" / "config.json").write_text(json.dumps({"sha256": {"model.safetensors": "0" * 64,
                                                                           "config.json": "1" * 64}}))
    with pytest.raises(SubmissionError, match=r"expected the files it loads, missing \['model.safetensors'\]"):
        lb.checkpoint_files(tmp_path / "listed")
    (tmp_path / "listed" / "model.safetensors").write_bytes(b"w")
    (tmp_path / "listed" / "metrics.jsonl").write_text("{}\n")   # not one it loads
    assert sorted(lb.checkpoint_files(tmp_path / "listed")) == ["config.json", "model.safetensors"]


def test_submissions_are_found_by_path_name_or_slug(tmp_path, board):
    path = _submit(tmp_path, board, policy="random", name="My Random", max_steps=12)
    assert lb.resolve_submission(path, board) == path
    assert lb.resolve_submission("My Random", board) == lb.resolve_submission("my-random.json", board) == path
    with pytest.raises(SubmissionError, match=r"verify: '!!' is neither a submission file nor the name of one in "
                                              r".*submissions; expected a path or one of \['my-random'\]"):
        lb.resolve_submission("!!", board)
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(SubmissionError, match=r"verify: .*broken.json: not a readable JSON file"):
        verify_submission(tmp_path / "broken.json", leaderboard_dir=board)


def test_factory_policies_rerun_when_importable(tmp_path, board, monkeypatch):
    (tmp_path / "lb_verify_factory.py").write_text(textwrap.dedent("""
        from dsd_bench.harness.policies import RandomPolicy

        def make(suite, codec=None):
            return RandomPolicy(chunk_len=2)
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    path = _submit(tmp_path, board, policy="lb_verify_factory:make", name="factory", max_steps=12)
    assert _load(path)["provenance"]["checkpoint"] is None
    assert verify_submission(path, leaderboard_dir=board).outcome == "matched"
    gone = _with_policy(_load(path), "lb_no_such_module_here:make")
    result = verify_submission(gone, leaderboard_dir=board)
    assert (result.outcome, result.failed) == ("not run", False)
    assert result.message == ("module 'lb_no_such_module_here' of policy 'lb_no_such_module_here:make' is not "
                              "importable here (install its package or put it on PYTHONPATH)")


def test_served_policies_and_unknown_settings_are_not_rerun(tmp_path, board):
    sub = _load(_submit(tmp_path, board, policy="random", name="r", max_steps=12))
    served = verify_submission(_with_policy(sub, "ws://localhost:8000"), leaderboard_dir=board)
    assert (served.outcome, served.message) == ("not run", "ws://localhost:8000 is a served policy; its weights are "
                                                           "the server's, not the submission's")
    future = copy.deepcopy(sub)
    future["provenance"]["settings"]["backend"] = "ray"
    future["settings_hash"] = settings_hash(future["provenance"]["settings"])
    assert verify_submission(future, leaderboard_dir=board).message.startswith(
        "its settings hold ['backend'], which this dsd-bench cannot re-run")


# ----------------------------------------------------------------------------- the command line


def test_verify_cli(tmp_path, board, capsys):
    path = _submit(tmp_path, board)
    forged = board / "submissions" / "forged.json"
    _write(forged, {**_flip_success(_load(path)), "name": "forged"})
    assert main(["leaderboard", "verify", "tracker", "--dir", str(board)]) == 0
    assert ": matched: all 2 re-run episodes match" in capsys.readouterr().out
    assert main(["leaderboard", "verify", "--dir", str(board)]) == 1
    out, err = capsys.readouterr()
    assert "forged.json: MISMATCH: 1 of 2 re-run episodes differ" in out and "task 0 episode 1 (seed " in out
    assert "leaderboard verify: 1 of 2 submissions failed" in err
    assert main(["leaderboard", "verify", str(path), "--record", "--dir", str(board)]) == 0
    assert "status is now reproduced; run `dsd-bench leaderboard build`" in capsys.readouterr().out
    assert _load(path)["status"] == "reproduced"
    assert main(["leaderboard", "verify", "--print-extras", "--dir", str(board)]) == 0
    assert capsys.readouterr().out == ""
    assert main(["leaderboard", "verify", "tracker", "--record", "--episodes", "1", "--dir", str(board)]) == 2
    assert capsys.readouterr().err.startswith("error: --record with --episodes/--time-limit: only a re-run of every")
    assert main(["leaderboard", "verify", "nobody", "--dir", str(board)]) == 2
    assert "error: verify: 'nobody' is neither a submission file nor the name of one in" in capsys.readouterr().err


def test_verify_and_the_harness_import_no_torch(tmp_path, board):
    """A torch-free install (pip install -e ".[dev]") verifies scripted and random submissions."""
    path = _submit(tmp_path, board, max_steps=12)
    script = textwrap.dedent(f"""
        import sys

        tried = []

        class NoTorch:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("torch", "safetensors"):
                    tried.append(name)
                    raise ImportError(f"{{name}} is not installed")

        sys.meta_path.insert(0, NoTorch())
        import dsd_bench.cli, dsd_bench.leaderboard, dsd_bench.harness.runner, dsd_bench.harness.summary
        rc = dsd_bench.cli.main(["leaderboard", "verify", {str(path)!r}, "--dir", {str(board)!r}])
        print("tried:", tried)
        sys.exit(rc)
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, env=env,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert ": matched: all 2 re-run episodes match" in done.stdout and "tried: []" in done.stdout


# ----------------------------------------------------------------------------- the checked-in leaderboard


def test_checked_in_scripted_and_random_rows_are_reproduced_and_rerun_on_a_subset(monkeypatch):
    subs = {p.name: json.loads(p.read_text()) for p in sorted((REPO_BOARD / "submissions").glob("*.json"))}
    for name in ("scripted-tracker-raw-actions.json", "uniform-random-actions.json", "scripted-pick-place-bridge.json",
                 "uniform-random-actions-bridge.json"):
        assert subs[name]["status"] == "reproduced" and subs[name]["verification"]["episodes_per_task"] > 1
    for name, s in subs.items():
        if name.startswith("reference-vla-"):   # weights git-ignored: reported, with how to rebuild them
            assert s["status"] == "reported" and s["provenance"]["checkpoint"]["rebuild"]["command"]
    monkeypatch.chdir(ROOT)   # a submission's policy path is relative to the checkout, as its command was run
    claimed = [name for name, s in subs.items() if s["status"] == "reproduced"]
    for name in claimed:   # every 'reproduced' claim still holds, on its first 2 episodes per task
        result = verify_submission(REPO_BOARD / "submissions" / name, episodes=2, leaderboard_dir=REPO_BOARD)
        assert result.outcome == "matched", result.line()


def test_the_leaderboard_workflow_verifies_changed_submissions_without_torch():
    steps = (ROOT / ".github" / "workflows" / "leaderboard.yml").read_text().split("- name: ")
    install = next(s for s in steps if s.startswith("Install dsd-bench"))
    assert 'pip install -c requirements/lock-py311.txt -e ".[dev]"' in install and "install torch" not in install
    torch = [s for s in steps if "install torch" in s]   # only when --print-extras asks for it
    assert len(torch) == 1 and "dsd-bench leaderboard verify --print-extras" in torch[0] and "*,torch,*)" in torch[0]
    rerun = next(s for s in steps if s.startswith("Re-run the changed submissions"))
    assert "dsd-bench leaderboard verify --time-limit 480 ${{ steps.changed.outputs.files }}" in rerun


# ----------------------------------------------------------------------------- the recorded environment


def test_a_submission_records_its_runs_environment_and_env_id(tmp_path, board):
    sub = _load(_submit(tmp_path, board))
    summary = _load(tmp_path / "runs" / "tracker" / "summary.json")
    assert sub["provenance"]["environment"] == summary["environment"]
    assert sub["provenance"]["settings"]["env_id"] == "DSD/LightTrack-v0"


def test_a_mismatch_names_the_versions_that_differ(tmp_path, board):
    sub = _flip_success(_load(_submit(tmp_path, board)))
    env = sub["provenance"]["environment"]
    numpy_now = env["packages"]["numpy"]
    env["packages"]["numpy"], env["cpu"] = "1.0.0", "Other CPU"
    bad = verify_submission(validate_submission(sub, board), leaderboard_dir=board)
    assert bad.outcome == "mismatch"
    assert bad.environment_differences[0] == f"numpy 1.0.0 (recorded) != {numpy_now} (now)"
    assert bad.message.endswith(f"; 2 differ from the submission's: numpy 1.0.0 (recorded) != {numpy_now} (now); "
                                f"CPU Other CPU (recorded) != {bad.environment_differences[1].split(' != ')[1]}")


def test_a_submission_without_an_environment_is_valid_and_says_so(tmp_path, board):
    sub = _flip_success(_load(_submit(tmp_path, board)))
    del sub["provenance"]["environment"]
    bad = verify_submission(validate_submission(sub, board), leaderboard_dir=board)
    assert bad.message.endswith("; the submission records no environment to compare")
    assert bad.environment_differences == []


def test_a_submission_played_on_an_env_its_suite_no_longer_makes_is_not_run(tmp_path, board):
    sub = _load(_submit(tmp_path, board))
    sub["provenance"]["settings"]["env_id"] = "DSD/LightTrack-v9"
    sub["settings_hash"] = settings_hash(sub["provenance"]["settings"])
    result = verify_submission(sub, leaderboard_dir=board)
    assert (result.outcome, result.message) == ("not run", "it was played on env 'DSD/LightTrack-v9', but suite "
                                                "'lighttrack' now makes 'DSD/LightTrack-v0': a re-run would play "
                                                "another env")


def test_the_committed_submissions_stay_valid_without_an_environment():
    for path in sorted((REPO_BOARD / "submissions").glob("*.json")):
        data = _load(path)
        assert "environment" not in data["provenance"]
        validate_submission(data, REPO_BOARD)


def test_a_late_run_is_rerun_with_its_latency(tmp_path, board):
    """Every run.json key RunConfig writes (here latency and transition) is one verify re-runs."""
    out = tmp_path / "runs" / "late"
    config = RunConfig("lighttrack", "scripted", episodes=2, env_options={"max_steps": 30}, latency=2)
    run(config, out, execution=Execution(progress=False, command=config.to_command(out=out)))
    sub = _load(lb.submit(out, "late", leaderboard_dir=board))
    assert sub["provenance"]["settings"]["latency"] == 2
    assert verify_submission(sub, leaderboard_dir=board).outcome == "matched"
