"""RunConfig is run.json (key for key, the same settings hash) and the `dsd-bench run` command that plays it;
Execution is how it runs; run() takes the two."""

import json
import re
import shlex

import pytest

from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, UnknownNameError
from dsd_bench.harness.config import ENV_OPTION_FLAGS, Execution, RunConfig
from dsd_bench.harness.records import settings_hash
from dsd_bench.harness.run_config import RunConfigError
from dsd_bench.harness.runner import run
from dsd_bench.harness.shards import MergeError
from dsd_bench.tokenizers.decoding import DecodingError

QUIET = Execution(progress=False)


def _old_settings(suite, env_id, policy, *, codec=None, seed=0, n, env=None, dataset=None, decode="argmax",
                  temperature=1.0, tasks=None):
    """The dict the harness wrote to run.json before RunConfig, built as it built it."""
    config = {"suite": suite, "env_id": env_id, "policy": policy, "codec": codec, "seed": seed,
              "episodes_per_task": n, "env_overrides": env or {}, "dataset": dataset, "decode": decode,
              "temperature": temperature}
    if tasks is not None:
        config["tasks"] = tasks
    return config


@pytest.mark.parametrize("config, old", [
    (RunConfig("lighttrack", "scripted"), _old_settings("lighttrack", "DSD/LightTrack-v0", "scripted", n=10)),
    (RunConfig("LightTrack", "ck/dir", codec="DSD-BIN", seed=4, episodes=3, decode="sample", temperature=0.5,
               env_options={"max_steps": 12, "termination": "paper"}),
     _old_settings("lighttrack", "DSD/LightTrack-v0", "ck/dir", codec="DSD-BIN", seed=4, n=3, decode="sample",
                   temperature=0.5, env={"max_steps": 12, "termination": "paper"})),
    (RunConfig("libero-spatial", "random", episodes=1, tasks=[5, 0]),
     _old_settings("libero-spatial", "DSD/LIBERO-Spatial-v0", "random", n=1, tasks=[0, 5])),
    (RunConfig("libero-spatial", "random", episodes=1, tasks=range(10)),   # every task: not written
     _old_settings("libero-spatial", "DSD/LIBERO-Spatial-v0", "random", n=1)),
])
def test_to_dict_is_the_run_json_of_before_key_for_key(config, old):
    assert list(config.to_dict().items()) == list(old.items())
    assert config.settings_hash() == settings_hash(old)
    assert RunConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize("name, config", [
    ("lighttrack-scripted", RunConfig("lighttrack", "scripted", episodes=2, seed=3)),
    ("libero-spatial-scripted", RunConfig("libero-spatial", "scripted", episodes=1, tasks=[0, 5])),
    ("bridge-random", RunConfig("bridge", "random", episodes=1, tasks=[1], env_options={"max_steps": 20})),
])
def test_the_settings_hash_is_the_one_the_golden_records_carry(name, config):
    from pathlib import Path

    records = Path(__file__).resolve().parents[1] / "golden" / "records" / f"{name}.jsonl"
    assert {json.loads(line)["settings_hash"] for line in records.read_text().splitlines()} == \
        {config.settings_hash()}


def test_a_run_writes_to_dict_as_run_json(tmp_path):
    config = RunConfig("lighttrack", "random", episodes=2, seed=1, env_options={"max_steps": 3})
    summary = run(config, tmp_path, execution=QUIET)
    assert json.loads((tmp_path / "run.json").read_text()) == config.to_dict() == summary["settings"]
    assert summary["settings_hash"] == config.settings_hash()
    assert summary["command"] == config.to_command(out=tmp_path)


def test_from_dict_reads_a_run_json_from_before_the_env_id_and_decoding_were_settings():
    old = {"suite": "lighttrack", "policy": "random", "codec": None, "seed": 2, "episodes_per_task": 4,
           "env_overrides": {"max_steps": 5}, "dataset": None}
    assert RunConfig.from_dict(old) == RunConfig("lighttrack", "random", seed=2, episodes=4,
                                                 env_options={"max_steps": 5})


@pytest.mark.parametrize("settings, err, match", [
    ([], ArgumentTypeError, r"run settings: expected a dict \(run.json\), received list"),
    ({"suite": "lighttrack", "policy": "random", "workers": 2}, RunConfigError,
     r"received unknown \['workers'\], missing \[\]"),
    ({"policy": "random"}, RunConfigError, r"missing \['suite'\]"),
    ({"suite": "lighttrack", "policy": "random", "env_id": "DSD/LightTrack-v9"}, RunConfigError,
     r"played on env 'DSD/LightTrack-v9', but suite 'lighttrack' now makes 'DSD/LightTrack-v0'"),
])
def test_from_dict_refuses_what_is_not_a_run_json(settings, err, match):
    with pytest.raises(err, match=match):
        RunConfig.from_dict(settings)


@pytest.mark.parametrize("config", [
    RunConfig("lighttrack", "scripted"),
    RunConfig("libero-goal", "my pkg:make", codec="BIN[minmax]", decode="median", temperature=0.25, seed=7,
              episodes=3, tasks=[2, 9], env_options={"max_steps": 40}, shard="1/3"),
    RunConfig("bridge", "ws://localhost:8765", episodes=1),
])
def test_to_command_parses_back_to_the_same_config(config, tmp_path):
    from dsd_bench.cli import build_parser
    from dsd_bench.cli.run import config_from_args

    command = config.to_command(out=tmp_path / "a run")
    argv = shlex.split(command)
    assert argv[:2] == ["dsd-bench", "run"]
    args = build_parser().parse_args(argv[1:])
    assert config_from_args(args) == config and args.out == str(tmp_path / "a run")


def test_env_option_values_survive_the_command_line(tmp_path):
    from dsd_bench.cli import build_parser
    from dsd_bench.cli.run import config_from_args

    options = {"termination": "coverage", "noise": 0.5, "tag": "1", "flags": [1, "a"], "on": True, "none": None}
    config = RunConfig("lighttrack", "random", env_options=options, dataset="oxe")
    args = build_parser().parse_args(shlex.split(config.to_command())[1:])
    assert config_from_args(args) == config and config_from_args(args).env_options == options
    assert set(ENV_OPTION_FLAGS) == {"max_steps"}


@pytest.mark.parametrize("argv, match", [
    (["--env-option", "termination"], r"--env-option: expected KEY=VALUE \(e.g. termination=coverage\), "
                                      r"received 'termination'"),
    (["--env-option", "1x=2"], r"expected KEY=VALUE .* received '1x=2'"),
])
def test_a_malformed_env_option_is_a_usage_error(argv, match, capsys):
    from dsd_bench.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--suite", "lighttrack", "--policy", "random", *argv])
    assert re.search(match, capsys.readouterr().err)


@pytest.mark.parametrize("argv, match", [
    (["--env-option", "max_steps=5"], r"--env-option max_steps: .*; use --max-steps"),
    (["--env-option", "a=1", "--env-option", "a=2"], r"--env-option a: .*; give each key once"),
])
def test_an_env_option_given_twice_is_refused(argv, match):
    from dsd_bench.cli import build_parser
    from dsd_bench.cli.run import config_from_args

    args = build_parser().parse_args(["run", "--suite", "lighttrack", "--policy", "random", *argv])
    with pytest.raises(RunConfigError, match=match):
        config_from_args(args)


def test_env_options_may_be_named_like_a_setting(tmp_path):
    """The old run(**env_overrides) could not pass an env option called seed or shard; env_options can."""
    config = RunConfig("lighttrack", "random", episodes=1, env_options={"seed": 3, "max_steps": 2})
    assert config.to_dict()["env_overrides"] == {"seed": 3, "max_steps": 2} and config.seed == 0
    with pytest.raises(TypeError, match="seed"):   # the env itself has no such keyword: gym.make says so
        run(config, tmp_path, execution=QUIET)


def test_the_config_is_frozen_and_owns_its_env_options():
    options = {"max_steps": 3}
    config = RunConfig("lighttrack", "random", env_options=options)
    options["max_steps"] = 99
    assert config.env_options == {"max_steps": 3}
    with pytest.raises(AttributeError):
        config.seed = 1


@pytest.mark.parametrize("kwargs, err, match", [
    (dict(suite="nowhere"), UnknownNameError, r"suite: expected one of \[.*'lighttrack'.*received 'nowhere'"),
    (dict(suite=3), ArgumentTypeError, r"suite: expected a non-empty string, received 3"),
    (dict(policy=""), ArgumentTypeError, r"policy: expected a non-empty string, received ''"),
    (dict(episodes=0), RunConfigError, r"episodes: expected >= 1, received episodes=0"),
    (dict(episodes=2.5), ArgumentTypeError, r"episodes: expected an integer, received 2.5"),
    (dict(seed=-1), RunConfigError, r"seed: expected >= 0, received seed=-1"),
    (dict(seed=True), ArgumentTypeError, r"seed: expected an integer, received True"),
    (dict(tasks=[0, 0]), RunConfigError, r"tasks: expected distinct task ids in 0..0 for suite 'lighttrack'"),
    (dict(codec="ZIP"), UnknownNameError, r"codec: expected one of \['BIN', .*received 'ZIP'"),
    (dict(dataset=""), ArgumentTypeError, r"dataset: expected a non-empty string or None, received ''"),
    (dict(decode="greedy"), UnknownNameError, r"decode: expected one of .*received 'greedy'"),
    (dict(temperature=0), OutOfRangeError, r"temperature: expected a finite number > 0, received 0"),
    (dict(temperature=2.0), DecodingError, r"temperature: argmax does not depend on it"),
    (dict(env_options=[("max_steps", 3)]), ArgumentTypeError, r"env_options: expected a dict of option name"),
    (dict(env_options={"max_steps": object()}), ArgumentTypeError, r"env_options: expected JSON values"),
    (dict(shard="3/3"), MergeError, r"--shard '3/3': expected I/N with integers 0 <= I < N"),
])
def test_a_bad_setting_is_refused_when_the_config_is_made(kwargs, err, match):
    with pytest.raises(err, match=match):
        RunConfig(**{"suite": "lighttrack", "policy": "random", **kwargs})


@pytest.mark.parametrize("kwargs, err, match", [
    (dict(workers=0), RunConfigError, r"workers: expected >= 1, received workers=0"),
    (dict(backend="dask"), RunConfigError, r"backend: expected one of \['process', 'ray'\].*backend='dask'"),
    (dict(ray_address="auto"), RunConfigError, r"ray_address only with 'ray'.*ray_address='auto'"),
    (dict(log="stderr"), ArgumentTypeError, r"log: expected a callable taking one line, or None, received"),
])
def test_a_bad_execution_is_refused(kwargs, err, match):
    with pytest.raises(err, match=match):
        Execution(**kwargs)


def test_execution_says_through_its_log():
    lines = []
    Execution(log=lines.append).say("one line")
    assert lines == ["one line"]


@pytest.mark.parametrize("args, kwargs, match", [
    (({"suite": "lighttrack"}, "out"), {}, r"expected run\(RunConfig, out, .*received a dict"),
    ((RunConfig("lighttrack", "random"),), {}, r"received a RunConfig, out=None"),
    ((RunConfig("lighttrack", "random"), "out"), {"max_steps": 3}, r"keywords \['max_steps'\] \(env options go "),
    ((RunConfig("lighttrack", "random"), "out"), {"execution": {"workers": 2}}, r"execution: expected an Execution"),
])
def test_run_refuses_arguments_of_the_wrong_kind(args, kwargs, match):
    with pytest.raises(ArgumentTypeError, match=match):
        run(*args, **kwargs)


def test_run_takes_out_as_a_keyword_too(tmp_path):
    config = RunConfig("lighttrack", "random", episodes=1, env_options={"max_steps": 2})
    assert run(config, out=tmp_path, execution=QUIET)["overall"]["n"] == 1


def test_the_keyword_form_of_before_still_runs_with_a_deprecation_warning(tmp_path):
    config = RunConfig("lighttrack", "random", episodes=2, seed=4, env_options={"max_steps": 3})
    new = run(config, tmp_path / "new", execution=QUIET)
    with pytest.warns(DeprecationWarning, match=r"run\(suite, policy, \*\*keywords\) is deprecated and removed in "
                                                r"dsd-bench 0.2.0"):
        old = run("lighttrack", "random", episodes=2, seed=4, max_steps=3, out=tmp_path / "old", progress=False)
    assert old["settings"] == new["settings"] and old["settings_hash"] == new["settings_hash"]
    assert [r["return"] for r in old["episodes"]] == [r["return"] for r in new["episodes"]]


def test_every_field_has_a_docstring_for_its_help():
    from dsd_bench.baselines.vla.config import field_docs
    from dataclasses import fields

    for cls in (RunConfig, Execution):
        docs = field_docs(cls)
        assert sorted(docs) == sorted(f.name for f in fields(cls)) and all(docs.values())
