"""--latency measured without a server: the rule, the timing of calls, the recorded measurement and what is refused."""

import dataclasses
import re

import pytest

from dsd_bench.errors import OutOfRangeError
from dsd_bench.harness.config import Execution, RunConfig
from dsd_bench.harness.measured_latency import (RULE, check_measurement, measurement, steps_of, suite_control_hz,
                                                time_round_trips)
from dsd_bench.harness.run_config import RunConfigError
from dsd_bench.harness.runner import run

QUIET = Execution(progress=False)


def _measured(rtt, hz=20.0, calls=3):
    return {"round_trip_s": rtt, "round_trips_s": [rtt] * calls, "warmup_calls": 2, "calls": calls,
            "control_hz": hz, "rule": RULE}


@pytest.mark.parametrize("rtt, hz, k", [(0.0, 20, 0), (0.001, 20, 1), (0.05, 20, 1), (0.050001, 20, 2),
                                        (0.149, 20, 3), (0.2, 5, 1), (0.21, 5, 2)])
def test_the_round_trip_is_rounded_up_to_whole_control_steps(rtt, hz, k):
    assert steps_of(rtt, hz) == k


def test_warm_up_calls_are_not_timed_and_the_median_ignores_one_slow_call():
    durations = iter([5.0, 3.0, 0.06, 0.07, 0.9, 0.06, 0.07])   # two warm-ups (building the policy), one slow call
    now = [0.0]

    def act(obs):
        now[0] += next(durations)
        return obs + 1

    seen = []

    def step(reply):
        seen.append(reply)
        return reply

    times = time_round_trips(act, 0, step, calls=5, warmup=2, clock=lambda: now[0])
    assert [round(t, 6) for t in times] == [0.06, 0.07, 0.9, 0.06, 0.07] and seen == [1, 2, 3, 4, 5, 6, 7]
    record = measurement(times, 20.0, warmup=2)
    assert record == {"round_trip_s": 0.07, "round_trips_s": [0.06, 0.07, 0.9, 0.06, 0.07], "warmup_calls": 2,
                      "calls": 5, "control_hz": 20.0, "rule": RULE}
    assert steps_of(record["round_trip_s"], record["control_hz"]) == 2


def test_a_resolved_config_records_its_measurement_and_reads_back_but_has_no_command_line():
    config = RunConfig("lighttrack", "scripted", episodes=1, latency=3, latency_measured=_measured(0.12))
    settings = config.to_dict()
    assert settings["latency"] == 3 and settings["latency_measured"] == _measured(0.12)
    assert RunConfig.from_dict(settings) == config
    assert config.settings_hash() != RunConfig("lighttrack", "scripted", episodes=1, latency=3).settings_hash()
    with pytest.raises(RunConfigError, match=r"latency_measured: no flag sets a recorded measurement; expected "
                                             r"--latency 3 \(the same K\) or --latency measured"):
        config.to_command()
    assert "--latency measured" in RunConfig("lighttrack", "ws://h:1", latency="measured").to_command()


@pytest.mark.parametrize("kwargs, err, match", [
    (dict(latency="soon"), OutOfRangeError, r"latency: expected a whole number of control steps >= 0, received "
                                            r"'soon', or 'measured'"),
    (dict(latency=-2), OutOfRangeError, r"received -2, or 'measured'"),
    (dict(latency=2, latency_measured=_measured(0.12)), RunConfigError,
     r"a round trip of 0.12 s at 20.0 Hz is 3 control steps, received latency 2"),
    (dict(latency="measured", latency_measured=_measured(0.12)), RunConfigError, r"received latency 'measured'"),
    (dict(latency=1, latency_measured=_measured(0.12, hz=5.0)), RunConfigError,
     r"expected the suite's control rate 20.0 Hz and rule .*, received 5.0 Hz"),
    (dict(latency=3, latency_measured={"round_trip_s": 0.12}), RunConfigError,
     r"latency_measured \(the round trip that chose the latency\): expected keys \['round_trip_s', 'round_trips_s'"),
    (dict(latency=0, latency_measured=_measured(-1.0)), RunConfigError,
     r"round_trip_s: expected seconds >= 0, received -1.0"),
])
def test_a_bad_latency_or_measurement_is_refused_when_the_config_is_made(kwargs, err, match):
    with pytest.raises(err, match=match):
        RunConfig("lighttrack", "scripted", **kwargs)


def test_measured_refuses_a_policy_that_runs_in_this_process_before_anything_is_written(tmp_path):
    with pytest.raises(RunConfigError, match=r"^--latency measured: expected a served policy \(--policy "
                                             r"ws://HOST:PORT\), whose round trip is timed; received --policy "
                                             r"'scripted', which runs in this process"):
        run(RunConfig("lighttrack", "scripted", episodes=1, latency="measured"), tmp_path / "out", execution=QUIET)
    assert not (tmp_path / "out").exists()


def test_a_suite_without_a_control_rate_cannot_convert_a_round_trip():
    from dsd_bench.suites.suite import get_suite

    suite = get_suite("lighttrack")
    assert suite_control_hz(suite) == 20.0
    bare = dataclasses.replace(suite, action_spec=dataclasses.replace(suite.action_spec, control_hz=None))
    with pytest.raises(RunConfigError, match=re.escape("suite 'lighttrack' declares no control rate")):
        suite_control_hz(bare)


def test_check_measurement_passes_none_and_a_consistent_record():
    assert check_measurement(None, 4, 20.0) is None
    assert check_measurement(_measured(0.2), 4, 20.0) == _measured(0.2)


def test_the_command_line_takes_measured_or_a_count(capsys):
    from dsd_bench.cli import build_parser
    from dsd_bench.cli.run import config_from_args

    base = ["run", "--suite", "lighttrack", "--policy", "ws://127.0.0.1:1"]
    assert config_from_args(build_parser().parse_args([*base, "--latency", "measured"])).latency == "measured"
    assert config_from_args(build_parser().parse_args([*base, "--latency", "3"])).latency == 3
    with pytest.raises(SystemExit):
        build_parser().parse_args([*base, "--latency", "soon"])
    assert "--latency: expected an integer >= 0 or 'measured', received 'soon'" in capsys.readouterr().err
