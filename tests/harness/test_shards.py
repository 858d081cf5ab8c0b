"""``--shard I/N`` and ``dsd-bench merge``: shards cover the run once; the merge equals the unsharded run."""

import dataclasses
import json
import shutil

import pytest

from dsd_bench.harness.config import Execution, RunConfig
from dsd_bench.harness.records import RunMismatchError, episode_key, read_records
from dsd_bench.harness.runner import run
from dsd_bench.harness.shards import MergeError, merge_runs, parse_shard, shard_items

STEPS = {"max_steps": 12}
QUIET = Execution(progress=False)


@pytest.fixture(scope="module")
def shards(tmp_path_factory):
    """A 5-episode random run, unsharded and as shards 0/3, 1/3, 2/3."""
    root = tmp_path_factory.mktemp("shards")
    run(RunConfig("lighttrack", "random", episodes=5, env_options=STEPS), root / "whole", execution=QUIET)
    for i in range(3):
        run(RunConfig("lighttrack", "random", episodes=5, shard=f"{i}/3", env_options=STEPS), root / f"s{i}",
            execution=Execution(progress=False, command=f"shard {i}"))
    return root


def _strip(summary):
    drop = {"command", "merged_from", "git_commit"}
    doc = {k: v for k, v in summary.items() if k not in drop}
    doc["episodes"] = [{k: v for k, v in e.items() if k != "wall_time_s"} for e in doc["episodes"]]
    return doc


def test_shards_cover_every_episode_once_and_merge_into_the_unsharded_run(shards, tmp_path):
    keys = [{episode_key(r) for r in read_records(shards / f"s{i}/episodes.jsonl")} for i in range(3)]
    assert [len(k) for k in keys] == [2, 2, 1] and set.union(*keys) == {
        episode_key(r) for r in read_records(shards / "whole/episodes.jsonl")}
    assert json.loads((shards / "s1/summary.json").read_text())["shard"] == "1/3"
    merged = merge_runs([shards / "s2", shards / "s0", shards / "s1"], tmp_path / "m", command="dsd-bench merge ...")
    whole = json.loads((shards / "whole/summary.json").read_text())
    assert _strip(merged) == _strip(whole) == _strip(json.loads((tmp_path / "m/summary.json").read_text()))
    assert "shard" not in merged and merged["command"] == "dsd-bench merge ..."
    assert [(m["shard"], m["command"]) for m in merged["merged_from"]] == [("2/3", "shard 2"), ("0/3", "shard 0"),
                                                                          ("1/3", "shard 1")]
    assert (tmp_path / "m/run.json").read_text() == (shards / "whole/run.json").read_text()
    strip = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_records(tmp_path / "m/episodes.jsonl")]
    assert strip == [{k: v for k, v in r.items() if k != "wall_time_s"}
                     for r in sorted(read_records(shards / "whole/episodes.jsonl"), key=episode_key)]


def test_merge_refuses_overlaps_mismatches_gaps_and_unfinished_shards(shards, tmp_path):
    with pytest.raises(MergeError, match=r"episode \(task_id, episode, seed\) = \(0, 0, \d+\) is recorded in both "
                                         r".*s0 and .*whole: overlapping shards"):
        merge_runs([shards / "s0", shards / "whole"], tmp_path / "a")
    with pytest.raises(MergeError, match=r"merge: 3 of the run's 5 episodes are in none of the shards \(first: "
                                         r"\(task_id, episode, seed\) = \(0, 1, \d+\); shards given: \['0/3'\]\)"):
        merge_runs([shards / "s0"], tmp_path / "b")
    run(RunConfig("lighttrack", "random", episodes=5, seed=1, shard="1/3", env_options=STEPS), tmp_path / "seed1",
        execution=QUIET)
    with pytest.raises(MergeError, match=r"seed1: settings differ from .*s0's in \['seed'\] \(\{'seed': 1\} vs "
                                         r"\{'seed': 0\}\)"):
        merge_runs([shards / "s0", tmp_path / "seed1"], tmp_path / "c")
    other = tmp_path / "other-commit"
    shutil.copytree(shards / "s1", other)
    doc = json.loads((other / "summary.json").read_text())
    (other / "summary.json").write_text(json.dumps({**doc, "git_commit": "0" * 40}))
    with pytest.raises(MergeError, match=r"other-commit: summary fields \['git_commit'\] differ from .*s0's"):
        merge_runs([shards / "s0", other, shards / "s2"], tmp_path / "d")
    unfinished = tmp_path / "unfinished"
    shutil.copytree(shards / "s1", unfinished)
    (unfinished / "episodes.jsonl").write_text((unfinished / "episodes.jsonl").read_text().splitlines()[0] + "\n")
    with pytest.raises(MergeError, match=r"unfinished: summary.json does not describe episodes.jsonl .*--resume"):
        merge_runs([shards / "s0", unfinished, shards / "s2"], tmp_path / "e")
    failed = tmp_path / "failed"
    shutil.copytree(shards / "s1", failed)
    (failed / "summary.json").write_text(json.dumps({**doc, "failed_to_run": [{"task_id": 0}]}))
    with pytest.raises(MergeError, match=r"failed: 1 episodes failed to run \(see its failed.jsonl\)"):
        merge_runs([shards / "s0", failed, shards / "s2"], tmp_path / "f")
    with pytest.raises(MergeError, match=r"expected a run directory written by `dsd-bench run`"):
        merge_runs([tmp_path / "nowhere"], tmp_path / "g")
    with pytest.raises(MergeError, match=r"a run directory is given twice"):
        merge_runs([shards / "s0", shards / "s0"], tmp_path / "h")
    with pytest.raises(MergeError, match=r"--out '.*s0' is one of the shards"):
        merge_runs([shards / "s0"], shards / "s0")
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy/x").write_text("x")
    with pytest.raises(MergeError, match=r"--out '.*busy': expected a new or empty directory"):
        merge_runs([shards / "s0"], tmp_path / "busy")
    with pytest.raises(MergeError, match=r"expected one or more run directories"):
        merge_runs([], tmp_path / "i")


def test_a_shard_resumed_as_another_shard_is_refused(shards, tmp_path):
    shutil.copytree(shards / "s0", tmp_path / "s0")
    with pytest.raises(RunMismatchError, match=r"episode \(task_id, episode, seed\) = \(0, 0, \d+\) is not one of "
                                               r"this run's episodes"):
        run(RunConfig("lighttrack", "random", episodes=5, shard="1/3", env_options=STEPS), tmp_path / "s0", resume=True,
            execution=QUIET)


def test_an_empty_shard_is_refused(tmp_path):
    from dsd_bench.harness.runner import RunConfigError

    with pytest.raises(RunConfigError, match=r"--shard 5/6: the run has 5 episodes, so this shard has none; expected "
                                             r"at most 5 shards"):
        run(RunConfig("lighttrack", "random", episodes=5, shard="5/6", env_options=STEPS), tmp_path, execution=QUIET)
    assert not tmp_path.joinpath("run.json").exists()


@pytest.mark.parametrize("text", ["3/3", "-1/2", "1/0", "a/b", "3", "1/2/3", None])
def test_a_shard_is_i_of_n(text):
    with pytest.raises(MergeError, match=r"--shard .*: expected I/N with integers 0 <= I < N"):
        parse_shard(text)
    assert parse_shard((2, 3)) == (2, 3) and shard_items(list(range(7)), 2, 3) == [2, 5]


def test_the_merge_command(shards, tmp_path, capsys):
    from dsd_bench.cli import main

    argv = ["merge", str(shards / "s0"), str(shards / "s1"), str(shards / "s2"), "--out", str(tmp_path / "m")]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "overall: " in out and f"merged 3 runs (5 episodes): {tmp_path / 'm'}/episodes.jsonl" in out
    assert json.loads((tmp_path / "m/summary.json").read_text())["command"].startswith("dsd-bench ")


def test_the_shards_of_a_run_of_some_tasks_merge_into_it(tmp_path):
    """``run --tasks``: the manifest is the run's tasks (run.json's ``tasks``), not every task of the suite."""
    config = RunConfig("bridge", "random", episodes=2, tasks=[1, 3], env_options=STEPS)
    whole = run(config, tmp_path / "whole", execution=QUIET)
    for i in range(2):
        run(dataclasses.replace(config, shard=f"{i}/2"), tmp_path / f"s{i}", execution=QUIET)
    merged = merge_runs([tmp_path / "s0", tmp_path / "s1"], tmp_path / "m")
    assert _strip(merged) == _strip(whole) and merged["overall"]["n"] == 4
    assert json.loads((tmp_path / "m/run.json").read_text())["tasks"] == [1, 3]
    with pytest.raises(MergeError, match=r"merge: 2 of the run's 4 episodes are in none of the shards"):
        merge_runs([tmp_path / "s0"], tmp_path / "m0")


def test_shards_from_other_machines_merge_and_keep_each_environment(shards, tmp_path):
    for i in range(3):
        shutil.copytree(shards / f"s{i}", tmp_path / f"s{i}")
    summary = json.loads((tmp_path / "s1/summary.json").read_text())
    env = summary["environment"]
    summary["environment"] = {**env, "cpu": "Other CPU", "packages": {**env["packages"], "numpy": "1.26.0"}}
    (tmp_path / "s1/summary.json").write_text(json.dumps(summary))
    merged = merge_runs([tmp_path / f"s{i}" for i in range(3)], tmp_path / "m")
    assert merged["environment"] == env
    assert [m["environment"]["cpu"] for m in merged["merged_from"]] == [env["cpu"], "Other CPU", env["cpu"]]
    assert merged["environment_changes"] == [f"{tmp_path / 's1'}: numpy {env['packages']['numpy']} (recorded) != "
                                             f"1.26.0 (now)", f"{tmp_path / 's1'}: CPU {env['cpu']} (recorded) != "
                                             "Other CPU (now)"]
