"""A run records its environment beside (not in) its hashed settings; the env id is a setting, and runs from
before it still resume under their old hash."""

import hashlib
import json

import pytest

from dsd_bench.harness.config import Execution, RunConfig
from dsd_bench.harness.records import read_records, settings_hash
from dsd_bench.harness.run_config import RunConfigError, record_environment, resumed_settings
from dsd_bench.harness.runner import run

STEPS = {"max_steps": 12}
QUIET = Execution(progress=False)


def old_hash(settings: dict) -> str:
    """settings_hash as dsd-bench computed it before the env id was a setting (written out here on purpose)."""
    full = {"decode": "argmax", "temperature": 1.0, **settings}
    text = json.dumps(full, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def test_a_run_records_its_env_id_and_environment_outside_the_hash(tmp_path):
    summary = run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path, execution=QUIET)
    settings = json.loads((tmp_path / "run.json").read_text())
    assert settings["env_id"] == "DSD/LightTrack-v0" and "environment" not in settings
    env = json.loads((tmp_path / "environment.json").read_text())
    assert summary["environment"]["packages"]["numpy"] == env["packages"]["numpy"]
    assert summary["environment_changes"] == [] and summary["settings_hash"] == settings_hash(settings)


def test_resume_on_other_versions_is_allowed_and_says_what_differs(tmp_path):
    run(RunConfig("lighttrack", "random", episodes=2, env_options=STEPS), tmp_path, execution=QUIET)
    first = (tmp_path / "episodes.jsonl").read_text().splitlines()[0]
    (tmp_path / "episodes.jsonl").write_text(first + "\n")   # the second episode is played on the new numpy
    env = json.loads((tmp_path / "environment.json").read_text())
    numpy_now = env["packages"]["numpy"]
    env["packages"]["numpy"], env["cpu"] = "1.0.0", "Other CPU"
    (tmp_path / "environment.json").write_text(json.dumps(env))
    said = []
    summary = run(RunConfig("lighttrack", "random", episodes=2, env_options=STEPS), tmp_path, resume=True,
                  execution=Execution(progress=False, log=said.append))
    assert said == [f"{tmp_path / 'environment.json'}: --resume under another environment: numpy 1.0.0 (recorded) "
                    f"!= {numpy_now} (now)",
                    f"{tmp_path / 'environment.json'}: --resume under another environment: CPU Other CPU (recorded) "
                    f"!= {summary['environment']['cpu']} (now)"]
    assert summary["overall"]["n"] == 2 and len(summary["environment_changes"]) == 2
    assert json.loads((tmp_path / "environment.json").read_text())["packages"]["numpy"] == "1.0.0"   # kept


def test_resume_prints_the_differences_on_stderr_by_default(tmp_path, capsys):
    run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path, execution=QUIET)
    env = json.loads((tmp_path / "environment.json").read_text())
    (tmp_path / "environment.json").write_text(json.dumps({**env, "python": "3.0.0"}))
    capsys.readouterr()
    run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path, resume=True, execution=QUIET)
    assert capsys.readouterr().err.strip().endswith(f"python 3.0.0 (recorded) != {env['python']} (now)")


def _old_style_run(out, n_recorded: int):
    """A run directory as dsd-bench wrote it before the env id was a setting: run.json without env_id, records
    and summary with the old hash, no environment.json."""
    run(RunConfig("lighttrack", "random", episodes=3, env_options=STEPS), out, execution=QUIET)
    settings = json.loads((out / "run.json").read_text())
    del settings["env_id"]
    h = old_hash(settings)
    records = [{**r, "settings_hash": h} for r in read_records(out / "episodes.jsonl")][:n_recorded]
    (out / "run.json").write_text(json.dumps(settings))
    (out / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    summary = json.loads((out / "summary.json").read_text())
    for key in ("environment", "environment_changes"):
        del summary[key]
    (out / "summary.json").write_text(json.dumps({**summary, "settings": settings, "settings_hash": h}))
    (out / "environment.json").unlink()
    return settings, h


def test_an_old_run_without_env_id_resumes_under_its_old_hash(tmp_path):
    settings, h = _old_style_run(tmp_path, 1)
    assert settings_hash(settings) == h   # the hash of settings without env_id did not change
    summary = run(RunConfig("lighttrack", "random", episodes=3, env_options=STEPS), tmp_path, resume=True,
                  execution=QUIET)
    records = read_records(tmp_path / "episodes.jsonl", settings=settings)
    assert len(records) == 3 and {r["settings_hash"] for r in records} == {h}
    assert json.loads((tmp_path / "run.json").read_text()) == settings and summary["settings_hash"] == h
    assert summary["env_id"] == "DSD/LightTrack-v0" and (tmp_path / "environment.json").is_file()


def test_an_old_run_without_run_json_resumes_by_its_records_hash(tmp_path):
    _, h = _old_style_run(tmp_path, 2)
    (tmp_path / "run.json").unlink()
    summary = run(RunConfig("lighttrack", "random", episodes=3, env_options=STEPS), tmp_path, resume=True,
                  execution=QUIET)
    assert summary["overall"]["n"] == 3 and {r["settings_hash"] for r in summary["episodes"]} == {h}


def test_an_old_run_played_on_another_env_is_not_resumed(tmp_path):
    _old_style_run(tmp_path, 1)
    summary = json.loads((tmp_path / "summary.json").read_text())
    (tmp_path / "summary.json").write_text(json.dumps({**summary, "env_id": "DSD/LightTrack-v9"}))
    with pytest.raises(RunConfigError, match=r"summary.json: --resume of a run played on env 'DSD/LightTrack-v9', "
                                             r"but suite 'lighttrack' now makes 'DSD/LightTrack-v0'"):
        run(RunConfig("lighttrack", "random", episodes=3, env_options=STEPS), tmp_path, resume=True, execution=QUIET)


def test_resumed_settings_keeps_new_runs_and_fresh_directories(tmp_path):
    config = {"suite": "lighttrack", "env_id": "DSD/LightTrack-v0", "policy": "random"}
    assert resumed_settings(tmp_path, config, False) is config
    (tmp_path / "run.json").write_text(json.dumps(config))
    assert resumed_settings(tmp_path, config, True) is config


def test_a_damaged_environment_json_is_recorded_again(tmp_path):
    (tmp_path / "environment.json").write_text("{not json")
    assert record_environment(tmp_path, True, print) == []
    assert "packages" in json.loads((tmp_path / "environment.json").read_text())


def test_a_run_that_cannot_start_leaves_no_environment_behind(tmp_path):
    from dsd_bench.errors import DSDBenchError

    with pytest.raises(DSDBenchError):
        run(RunConfig("lighttrack", "no_such_module:factory", episodes=1, env_options=STEPS), tmp_path, execution=QUIET)
    assert not (tmp_path / "environment.json").exists() and not (tmp_path / "run.json").exists()


def test_a_summary_whose_environment_is_not_an_object_is_refused(tmp_path):
    from dsd_bench.harness.records import RecordError
    from dsd_bench.harness.summary import read_summary

    run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path, execution=QUIET)
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert read_summary(doc)["environment"] == doc["environment"]
    with pytest.raises(RecordError, match=r"summary \$.environment: expected a JSON object "
                                          r"\(dsd_bench.provenance.environment\(\)\) or null, received \['numpy'\]"):
        read_summary({**doc, "environment": ["numpy"]})
