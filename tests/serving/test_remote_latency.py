"""--latency measured against a served policy whose round trip is known to be at least SLEEP_S: the resolved K,
what run.json and every record keep, a rerun at that K, and --resume, which keeps the K and measures nothing."""

import json
import sys
import time
import types

import pytest

pytest.importorskip("websockets")
pytest.importorskip("msgpack")

from dsd_bench.experts.lighttrack import LightTrackScriptedPolicy  # noqa: E402
from dsd_bench.harness import measured_latency  # noqa: E402
from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.measured_latency import RULE, TIMED_CALLS, WARMUP_CALLS, steps_of  # noqa: E402
from dsd_bench.harness.records import episode_key, read_records, settings_hash  # noqa: E402
from dsd_bench.harness.run_config import RunConfigError  # noqa: E402
from dsd_bench.harness.runner import run  # noqa: E402
from dsd_bench.serving.serve import PolicyServer  # noqa: E402

SLEEP_S = 0.06   # at LightTrack's 20 Hz: a round trip over 1.2 steps, so K >= 2 whatever the machine's load
SPEC = "dsd_measured_test_policies:sleeper"
STEPS = {"max_steps": 8}


class Sleeper(LightTrackScriptedPolicy):
    """The scripted expert, answering each call after SLEEP_S seconds."""

    def act(self, observation):
        time.sleep(SLEEP_S)
        return super().act(observation)


@pytest.fixture(autouse=True)
def sleeper_module(monkeypatch):   # what `module:factory` imports, in this process and the server's thread
    monkeypatch.setitem(sys.modules, SPEC.split(":")[0], types.SimpleNamespace(sleeper=lambda suite, codec: Sleeper()))


@pytest.fixture
def server():
    srv = PolicyServer(SPEC, "lighttrack", port=0).start()
    yield srv
    srv.stop()


def _run(url, out, lines=None, resume=False, **kwargs):
    config = RunConfig("lighttrack", url, episodes=2, env_options=STEPS, **{"latency": "measured", **kwargs})
    log = ([] if lines is None else lines).append
    return run(config, out, resume=resume, execution=Execution(progress=False, log=log))


def _outcomes(out):
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "settings_hash")}
            for r in sorted(read_records(out / "episodes.jsonl"), key=episode_key)]


def test_the_measured_round_trip_becomes_k_in_run_json_and_every_record(server, tmp_path):
    lines = []
    summary = _run(server.url, tmp_path / "measured", lines)
    settings = json.loads((tmp_path / "measured/run.json").read_text())
    k, measured = settings["latency"], settings["latency_measured"]
    assert measured["calls"] == TIMED_CALLS == len(measured["round_trips_s"])
    assert measured["warmup_calls"] == WARMUP_CALLS
    assert measured["control_hz"] == 20.0 and measured["rule"] == RULE
    assert min(measured["round_trips_s"]) >= SLEEP_S and k == steps_of(measured["round_trip_s"], 20.0) >= 2
    assert summary["settings"] == settings and summary["command"].endswith(f"--latency measured --max-steps 8 --out "
                                                                            f"{tmp_path / 'measured'}")
    records = read_records(tmp_path / "measured/episodes.jsonl")
    assert len(records) == 2 and {r["latency"] for r in records} == {k}
    assert {r["settings_hash"] for r in records} == {settings_hash(settings)}
    assert any(f"-> K = {k} control steps at 20 Hz" in line and f"--latency {k} plays the same K" in line
               for line in lines)
    # the recorded K played again in process, with no server: the same actions, the same outcomes
    run(RunConfig("lighttrack", SPEC, episodes=2, env_options=STEPS, latency=k), tmp_path / "again",
        execution=Execution(progress=False))
    assert _outcomes(tmp_path / "again") == _outcomes(tmp_path / "measured")


def test_resume_keeps_the_recorded_k_and_measures_nothing(server, tmp_path, monkeypatch):
    out = tmp_path / "run"
    _run(server.url, out)
    before = (out / "run.json").read_text()
    lines = (out / "episodes.jsonl").read_text().splitlines()
    (out / "episodes.jsonl").write_text(lines[0] + "\n")

    def no_timing(*args, **kwargs):
        raise AssertionError("--resume measured the round trip again")

    monkeypatch.setattr(measured_latency, "time_round_trips", no_timing)
    said = []
    summary = _run(server.url, out, said, resume=True)
    k = json.loads(before)["latency"]
    assert (out / "run.json").read_text() == before and summary["overall"]["n"] == 2
    assert {r["latency"] for r in read_records(out / "episodes.jsonl")} == {k}
    assert any(f"--resume keeps the measured latency K = {k}" in line for line in said)
    with pytest.raises(RunConfigError, match=rf"--resume with --latency {k} of a run whose latency was measured "
                                             rf"\(K = {k}\): expected --latency measured, which keeps that K"):
        _run(server.url, out, resume=True, latency=k)


def test_resume_measured_of_a_run_at_a_given_k_and_a_sharded_measurement_are_refused(tmp_path):
    srv = PolicyServer("scripted", "lighttrack", port=0).start()
    try:
        _run(srv.url, tmp_path / "fixed", latency=2)
        with pytest.raises(RunConfigError, match=r"--resume with --latency measured of a run whose latency was not "
                                                 r"measured \(run.json's latency 2\): expected the --latency K it was "
                                                 r"played with"):
            _run(srv.url, tmp_path / "fixed", resume=True)
        with pytest.raises(RunConfigError, match=r"--latency measured with --shard 0/2: each shard would measure its "
                                                 r"own K; expected one measurement"):
            _run(srv.url, tmp_path / "shard", shard="0/2")
        assert not (tmp_path / "shard").exists()
    finally:
        srv.stop()
