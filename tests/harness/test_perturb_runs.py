"""--perturb AXIS:LEVEL: a setting of RunConfig (run.json and the hash only when set; the command parses back), in
every record of a perturbed run, episode for episode paired with its control; errors are one line."""

from __future__ import annotations

import json
import shlex

import pytest

from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, UnknownNameError
from dsd_bench.harness.config import Execution, RunConfig
from dsd_bench.harness.records import episode_key, read_records, settings_hash
from dsd_bench.harness.run_config import RunConfigError
from dsd_bench.harness.runner import run

QUIET = Execution(progress=False, log=lambda *a: None)


def test_an_unperturbed_config_writes_no_perturb_and_keeps_its_hash():
    plain = RunConfig("libero-object", "scripted", episodes=2, tasks=[3])
    zero = RunConfig("libero-object", "scripted", episodes=2, tasks=[3], perturb={"layout": 0})
    assert "perturb" not in plain.to_dict() and zero == plain and zero.settings_hash() == plain.settings_hash()
    old = {k: v for k, v in plain.to_dict().items()}
    assert plain.settings_hash() == settings_hash(old)


def test_a_perturbed_config_is_canonical_recorded_hashed_and_parses_back(tmp_path):
    from dsd_bench.cli import build_parser
    from dsd_bench.cli.run import config_from_args

    config = RunConfig("libero-goal", "scripted", episodes=1, tasks=[7], perturb=["dynamics:2", "layout:1"])
    assert config.perturb == {"layout": 1, "dynamics": 2} and config.to_dict()["perturb"] == config.perturb
    assert config.settings_hash() != RunConfig("libero-goal", "scripted", episodes=1, tasks=[7]).settings_hash()
    assert config.settings_hash() != RunConfig("libero-goal", "scripted", episodes=1, tasks=[7],
                                               perturb={"layout": 2, "dynamics": 2}).settings_hash()
    assert RunConfig.from_dict(config.to_dict()) == config
    command = config.to_command(out=tmp_path / "o")
    assert "--perturb layout:1 --perturb dynamics:2" in command
    assert config_from_args(build_parser().parse_args(shlex.split(command)[1:])) == config


@pytest.mark.parametrize("kwargs, error, match", [
    ({"perturb": ["layot:1"]}, UnknownNameError, r"^perturb: unknown axis 'layot'; expected one of \["),
    ({"perturb": ["layout:7"]}, OutOfRangeError, r"^perturb: layout: expected a level in 0\.\.3, received 7$"),
    ({"perturb": ["layout"]}, ArgumentTypeError, r"^perturb: expected AXIS:LEVEL"),
    ({"perturb": {"distractor": 1}, "suite": "bridge"}, UnknownNameError, r"DSD/Bridge-v0 has no axis 'distractor'"),
    ({"perturb": {"layout": 1}, "suite": "lighttrack"}, UnknownNameError, r"DSD/LightTrack-v0 takes no perturbation"),
    ({"env_options": {"perturb": {"layout": 1}}}, RunConfigError, r"^env_options: 'perturb' is a setting of its own"),
])
def test_bad_perturbations_are_refused_by_the_config(kwargs, error, match):
    suite = kwargs.pop("suite", "libero-spatial")
    with pytest.raises(error, match=match):
        RunConfig(suite, "scripted", episodes=1, **kwargs)


@pytest.mark.parametrize("flag, match", [
    ("layot:1", r"^error: perturb: unknown axis 'layot'; expected one of \['layout', "),
    ("camera:4", r"^error: perturb: camera: expected a level in 0\.\.3, received 4$"),
])
def test_the_cli_reports_an_unknown_axis_or_level_in_one_line(flag, match, capsys, tmp_path):
    from dsd_bench.cli import main

    code = main(["run", "--suite", "libero-spatial", "--policy", "scripted", "--episodes", "1", "--perturb", flag,
                 "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert __import__("re").match(match, err), err
    assert not (tmp_path / "o" / "run.json").exists()


def _records(out, **kwargs):
    config = RunConfig("libero-object", "scripted", episodes=3, tasks=[3], env_options={"max_steps": 6}, **kwargs)
    run(config, out, execution=QUIET)
    return sorted(read_records(out / "episodes.jsonl"), key=episode_key), config


def test_every_record_of_a_perturbed_run_names_its_axes_and_pairs_with_the_control(tmp_path):
    control, _ = _records(tmp_path / "control")
    shaken, config = _records(tmp_path / "shaken", perturb={"layout": 2, "action-noise": 1})
    assert json.loads((tmp_path / "shaken" / "run.json").read_text())["perturb"] == {"layout": 2, "action-noise": 1}
    assert "perturb" not in json.loads((tmp_path / "control" / "run.json").read_text())
    assert all(r["perturb"] == {"layout": 2, "action-noise": 1} for r in shaken)
    assert all("perturb" not in r for r in control)
    pair = lambda r: (r["task_id"], r["episode"], r["seed"], r["init_state"])  # noqa: E731
    assert [pair(r) for r in shaken] == [pair(r) for r in control]
    assert {r["settings_hash"] for r in shaken} == {config.settings_hash()}
    summary = json.loads((tmp_path / "shaken" / "summary.json").read_text())
    assert summary["settings"]["perturb"] == config.perturb and "--perturb layout:2" in summary["command"]


def test_a_perturbed_run_records_the_same_with_two_workers(tmp_path):
    config = RunConfig("libero-object", "scripted", episodes=3, tasks=[3], env_options={"max_steps": 6},
                       perturb={"dynamics": 2, "obs-noise": 1})
    out = {}
    for workers in (1, 2):
        run(config, tmp_path / str(workers), execution=Execution(workers=workers, progress=False, log=lambda *a: None))
        out[workers] = [{k: v for k, v in r.items() if k != "wall_time_s"}
                        for r in sorted(read_records(tmp_path / str(workers) / "episodes.jsonl"), key=episode_key)]
    assert out[1] == out[2] and len(out[1]) == 3


def test_resume_refuses_a_run_of_another_perturbation(tmp_path):
    _records(tmp_path / "r", perturb={"layout": 1})
    with pytest.raises(RunConfigError, match="settings"):
        config = RunConfig("libero-object", "scripted", episodes=3, tasks=[3], env_options={"max_steps": 6},
                           perturb={"layout": 2})
        run(config, tmp_path / "r", resume=True, execution=QUIET)
