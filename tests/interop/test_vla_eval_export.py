"""`dsd-bench export RUN --format vla-eval`: vla-eval's own exporter reads the files back to the same results, which
hold the run's episodes and fit vla-eval's result types."""

import json
import types
import typing

import pytest

pytest.importorskip("vla_eval")

from vla_eval.results.collector import BenchmarkResult, EpisodeResult, TaskResult  # noqa: E402
from vla_eval.results.export import export_db  # noqa: E402

from dsd_bench.cli import main  # noqa: E402
from dsd_bench.errors import UsageError  # noqa: E402
from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.records import read_records  # noqa: E402
from dsd_bench.harness.runner import run  # noqa: E402
from dsd_bench.interop.vla_eval_export import export_run, vla_eval_entry  # noqa: E402
from dsd_bench.suites.suite import get_suite  # noqa: E402

QUIET = Execution(progress=False)


@pytest.fixture(scope="module")
def lighttrack_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "lighttrack"
    run(RunConfig("lighttrack", "scripted", episodes=3, env_options={"max_steps": 15}), out, execution=QUIET)
    return out


def _without_time(aggregate):
    return {k: v for k, v in aggregate.items() if k != "created_at"}


def _check_typed(obj: dict, typed_dict) -> None:
    """``obj`` has every key ``typed_dict`` requires, each of its annotated (outer) type."""
    hints = typing.get_type_hints(typed_dict)   # NotRequired[...] stripped
    extras = typing.get_type_hints(typed_dict, include_extras=True)
    # read from the annotations (vla-eval's module postpones them, which hides NotRequired from __required_keys__)
    required = {k for k, a in extras.items() if typing.get_origin(a) is not typing.NotRequired}
    assert required <= set(obj), sorted(required - set(obj))
    for key in set(hints) & set(obj):
        ann = hints[key]
        union = isinstance(ann, types.UnionType) or typing.get_origin(ann) is typing.Union
        kinds = tuple(typing.get_origin(a) or a for a in (typing.get_args(ann) if union else (ann,)))
        assert isinstance(obj[key], kinds), (key, obj[key], kinds)


def test_vla_evals_own_exporter_reads_the_recording_back_to_the_written_results(lighttrack_run, tmp_path):
    assert main(["export", str(lighttrack_run), "--format", "vla-eval", "--out", str(tmp_path / "x")]) == 0
    written = json.loads((tmp_path / "x" / "dsd-bench-lighttrack_aggregate.json").read_text())
    (db,) = (tmp_path / "x").glob("recording-*.sqlite")
    (again,) = export_db(db, tmp_path / "again")   # vla-eval's reader of its own recording
    assert _without_time(again) == _without_time(written)
    steps = sorted((tmp_path / "again" / "dsd-bench-lighttrack").glob("*.jsonl"))
    assert len(steps) == 3 and [json.loads(line)["step"] for line in steps[0].read_text().splitlines()][:2] == [0, 1]


def test_the_results_hold_the_runs_episodes_and_fit_vla_evals_result_types(lighttrack_run, tmp_path):
    (aggregate,) = export_run(lighttrack_run, tmp_path / "x")
    records = read_records(lighttrack_run / "episodes.jsonl")
    summary = json.loads((lighttrack_run / "summary.json").read_text())
    _check_typed(aggregate, BenchmarkResult)
    (task,) = aggregate["tasks"]
    _check_typed(task, TaskResult)
    for episode in task["episodes"]:
        _check_typed(episode, EpisodeResult)
    by_episode = {e["episode_id"]: e for e in task["episodes"]}
    for rec in records:
        got = by_episode[rec["episode"]]
        assert (got["metrics"]["success"], got["steps"], got["metrics"]["dtw"], got["seed"]) == \
            (rec["success"], rec["steps"], rec["dtw"], rec["seed"])
    assert aggregate["mean_success"] == summary["overall"]["success_rate"]
    assert aggregate["mean_dtw"] == round(sum(r["dtw"] for r in records) / 3, 4)
    assert aggregate["num_episodes_total"] == 3 and aggregate["num_errors"] == 0 and aggregate["seed"] == 0
    assert aggregate["config"]["benchmark"] == "dsd_bench.interop.vla_eval:LightTrackBenchmark"
    assert aggregate["config"]["params"] == {"seed": 0, "env_options": {"max_steps": 15}}
    assert aggregate["server_info"]["settings_hash"] == summary["settings_hash"]
    # the same run exports to the same files (its earlier export replaced, the eval id its settings hash)
    (second,) = export_run(lighttrack_run, tmp_path / "x")
    assert _without_time(second) == _without_time(aggregate) and aggregate["eval_id"].startswith("dsd-bench-")


def test_a_libero_style_run_names_its_suite_and_a_task_subset_filters_by_instruction():
    entry = vla_eval_entry({"suite": "libero-object", "seed": 1, "episodes_per_task": 2, "env_overrides": {},
                            "tasks": [3]})
    assert entry["benchmark"].endswith(":LIBEROStyleBenchmark") and entry["params"]["suite"] == "object"
    assert entry["tasks"] == [get_suite("libero-object").tasks[3]]
    assert vla_eval_entry({"suite": "oxe5", "episodes_per_task": 1})["params"]["suite"] == "oxe5"


def test_export_refuses_what_is_not_a_run_and_an_out_with_other_files(lighttrack_run, tmp_path, capsys):
    with pytest.raises(UsageError, match=r"expected a dsd-bench run directory \(run.json and episodes.jsonl"):
        export_run(tmp_path, tmp_path / "x")
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match=r"--out '.*busy' holds other files \(\['notes.txt'\]\); expected a new or "
                                         r"empty directory"):
        export_run(lighttrack_run, tmp_path / "busy")
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "run.json").write_text(json.dumps({"suite": "lighttrack", "policy": "random", "episodes_per_task": 1}))
    (empty / "episodes.jsonl").write_text("")
    with pytest.raises(UsageError, match=r"episodes.jsonl holds no episode"):
        export_run(empty, tmp_path / "y")
    with pytest.raises(SystemExit):
        main(["export", str(lighttrack_run), "--format", "csv", "--out", str(tmp_path / "z")])
    assert "invalid choice: 'csv'" in capsys.readouterr().err
