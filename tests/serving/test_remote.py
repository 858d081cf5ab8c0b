"""``dsd-bench run --policy ws://...``: served runs record what in-process runs record; lost servers; mismatches."""

import asyncio
import json
import re
import sys
import threading
import time
import types

import numpy as np
import pytest

pytest.importorskip("websockets")
pytest.importorskip("msgpack")

from dsd_bench.serving import remote  # noqa: E402
from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.policies import PolicyCallError  # noqa: E402
from dsd_bench.harness.records import episode_key, read_records  # noqa: E402
from dsd_bench.serving.remote import RemotePolicy, RemotePolicyError  # noqa: E402
from dsd_bench.harness.runner import RunConfigError, episode_seeds, run  # noqa: E402
from dsd_bench.serving.serve import PolicyServer  # noqa: E402
from dsd_bench.experts.lighttrack import LightTrackScriptedPolicy  # noqa: E402

STEPS = {"max_steps": 12}
QUIET = Execution(progress=False)
SPEC = "dsd_remote_test_policies:stopper"
TRIGGER: dict = {}   # {"seed": s, "server": srv}: the server stops while it plays the episode of seed s


class Stopper(LightTrackScriptedPolicy):
    """The scripted policy; while it plays the episode of ``TRIGGER["seed"]`` its server goes away (once)."""

    def reset(self, task):
        super().reset(task)
        self.stop_now = TRIGGER.get("seed") == task.seed

    def act(self, observation):
        if self.stop_now:
            self.stop_now = False
            TRIGGER.pop("seed")
            threading.Thread(target=TRIGGER.pop("server").stop).start()
            time.sleep(0.5)   # the server closes the connection before this reply could go out
        return super().act(observation)


@pytest.fixture(autouse=True)
def policies(monkeypatch):
    mod = types.ModuleType("dsd_remote_test_policies")
    mod.stopper = lambda suite, codec: Stopper()
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    monkeypatch.setattr(remote, "RETRY_DELAYS", (0.01, 0.01))
    TRIGGER.clear()


def comparable(out):
    return [{k: v for k, v in r.items() if k != "wall_time_s"}
            for r in sorted(read_records(out / "episodes.jsonl"), key=episode_key)]


def test_a_served_run_records_what_the_in_process_run_records(tmp_path):
    srv = PolicyServer("scripted", "lighttrack", port=0).start()
    try:
        served = run(RunConfig("lighttrack", srv.url, episodes=3, env_options=STEPS), tmp_path / "served",
                     execution=QUIET)
    finally:
        srv.stop()
    local = run(RunConfig("lighttrack", "scripted", episodes=3, env_options=STEPS), tmp_path / "local", execution=QUIET)
    assert comparable(tmp_path / "served") == comparable(tmp_path / "local")
    assert (tmp_path / "served/run.json").read_text() == (tmp_path / "local/run.json").read_text()
    assert served["policy"] == "scripted" and served["policy_server"] == srv.url and "policy_server" not in local
    assert served["settings_hash"] == local["settings_hash"] and served["failed_to_run"] == []
    # an in-process run resumed against another address that serves the same policy: the same run
    lines = (tmp_path / "local/episodes.jsonl").read_text().splitlines()
    (tmp_path / "local/episodes.jsonl").write_text("\n".join(lines[:2]) + "\n")
    other = PolicyServer("scripted", "lighttrack", port=0).start()
    try:
        run(RunConfig("lighttrack", other.url, episodes=3, env_options=STEPS), tmp_path / "local", resume=True,
            execution=QUIET)
    finally:
        other.stop()
    assert comparable(tmp_path / "served") == comparable(tmp_path / "local")
    random_srv = PolicyServer("random", "lighttrack", port=0).start()
    try:
        with pytest.raises(RunConfigError, match=r"--resume with different settings \['policy'\]"):
            run(RunConfig("lighttrack", random_srv.url, episodes=3, env_options=STEPS), tmp_path / "local", resume=True,
                execution=QUIET)
    finally:
        random_srv.stop()


def test_a_lost_server_fails_episodes_to_run_and_resume_plays_them(tmp_path, capsys):
    from dsd_bench.cli import main

    seeds = episode_seeds(0, 0, 3)
    srv = PolicyServer(SPEC, "lighttrack", port=0).start()
    port = srv.port
    TRIGGER.update(seed=seeds[1], server=srv)
    out = tmp_path / "run"
    argv = ["run", "--suite", "lighttrack", "--policy", srv.url, "--episodes", "3", "--max-steps", "12", "--out",
            str(out), "--quiet"]
    assert main(argv) == 1   # episodes 1 and 2 could not be played: neither is a failure of the policy
    assert "2 episodes failed to run (the policy could not be called; first: policy server ws://127.0.0.1:" in \
        capsys.readouterr().err
    assert [r["seed"] for r in read_records(out / "episodes.jsonl")] == [seeds[0]]
    failed = [json.loads(line) for line in (out / "failed.jsonl").read_text().splitlines()]
    assert [f["seed"] for f in failed] == seeds[1:] and all("cannot connect after 3 attempts" in f["error"]
                                                           for f in failed)
    summary = json.loads((out / "summary.json").read_text())
    assert [f["seed"] for f in summary["failed_to_run"]] == seeds[1:] and summary["overall"]["n"] == 1
    back = PolicyServer(SPEC, "lighttrack", port=port).start()   # the server is back, at the same address
    try:
        assert main(argv + ["--resume"]) == 0, capsys.readouterr().err
    finally:
        back.stop()
    assert not (out / "failed.jsonl").exists()
    assert json.loads((out / "summary.json").read_text())["failed_to_run"] == []
    run(RunConfig("lighttrack", SPEC, episodes=3, env_options=STEPS), tmp_path / "local", execution=QUIET)
    assert comparable(out) == comparable(tmp_path / "local")


def test_a_server_that_stays_away_stops_the_run_after_three_episodes(tmp_path):
    srv = PolicyServer(SPEC, "lighttrack", port=0).start()
    TRIGGER.update(seed=episode_seeds(0, 0, 5)[0], server=srv)
    with pytest.raises(PolicyCallError, match=r"3 episodes in a row failed to run \(last: policy server .* cannot "
                                              r"connect after 3 attempts.*\); 0 episodes recorded in this call; "
                                              r"rerun with --resume"):
        run(RunConfig("lighttrack", srv.url, episodes=5, env_options=STEPS), tmp_path, execution=QUIET)
    assert list(tmp_path.iterdir()) == []   # nothing was recorded: nothing is left


def test_an_unreachable_or_wrong_server_is_refused_before_anything_is_written(tmp_path):
    srv = PolicyServer("scripted", "lighttrack", port=0).start()
    url = srv.url
    try:
        with pytest.raises(RemotePolicyError, match=r"serves 'scripted' on suite 'lighttrack'; the run is on 'bridge' "
                                                    r"\(start the server with --suite bridge\)"):
            run(RunConfig("bridge", url, episodes=1, env_options=STEPS), tmp_path / "a", execution=QUIET)
        with pytest.raises(RemotePolicyError, match=r"serves 'scripted' with codec None; the run asks for --codec "
                                                    r"'BIN'"):
            run(RunConfig("lighttrack", url, episodes=1, codec="BIN", env_options=STEPS), tmp_path / "b",
                execution=QUIET)
        with pytest.raises(RemotePolicyError, match=r"with decode='argmax'; the run asks for decode='median'"):
            run(RunConfig("lighttrack", url, episodes=1, decode="median", env_options=STEPS), tmp_path / "c",
                execution=QUIET)
        with pytest.raises(RemotePolicyError, match=r"with temperature=1.0; the run asks for temperature=0.5"):
            RemotePolicy(url, temperature=0.5)
        with pytest.raises(RunConfigError, match=r"dataset: the policy server .* decodes with None, received 'oxe'"):
            run(RunConfig("lighttrack", url, episodes=1, dataset="oxe", env_options=STEPS), tmp_path / "d",
                execution=QUIET)
    finally:
        srv.stop()
    with pytest.raises(PolicyCallError, match=r"policy server ws://127.0.0.1:\d+: cannot connect after 3 attempts "
                                              r"over 0.0 s \(last: .*\); is `dsd-bench serve` running there\?"):
        run(RunConfig("lighttrack", url, episodes=1, env_options=STEPS), tmp_path / "e", execution=QUIET)
    with pytest.raises(RemotePolicyError, match=r"--policy 'ws://': not a websocket address"):
        RemotePolicy("ws://")
    assert list(tmp_path.iterdir()) == []


def test_a_server_that_is_not_dsd_bench_is_refused():
    from websockets.asyncio.server import serve

    from dsd_bench.serving.wire import packb

    ready, box = threading.Event(), {}

    async def main():
        async def handler(ws):
            await ws.send(packb({"model": "pi0"}))   # an openpi server's metadata
            await ws.wait_closed()

        async with serve(handler, "127.0.0.1", 0) as server:
            box["port"], box["stop"] = server.sockets[0].getsockname()[1], asyncio.Event()
            box["loop"] = asyncio.get_running_loop()
            ready.set()
            await box["stop"].wait()

    thread = threading.Thread(target=asyncio.run, args=(main(),))
    thread.start()
    ready.wait()
    try:
        with pytest.raises(RemotePolicyError, match=r"expected the metadata of `dsd-bench serve` \(protocol "
                                                    r"'dsd-bench-policy/1', .*received \['model'\]"):
            RemotePolicy(f"ws://127.0.0.1:{box['port']}")
    finally:
        box["loop"].call_soon_threadsafe(box["stop"].set)
        thread.join()


def test_a_server_error_stops_the_run_like_the_same_error_in_process(tmp_path, monkeypatch):
    from dsd_bench.errors import ShapeError

    class SixDims(LightTrackScriptedPolicy):
        def act(self, observation):
            return np.zeros((2, 6))

    monkeypatch.setattr(sys.modules["dsd_remote_test_policies"], "stopper", lambda suite, codec: SixDims(),
                        raising=True)
    srv = PolicyServer(SPEC, "lighttrack", port=0).start()
    try:
        with pytest.raises(RemotePolicyError, match=r"answered: error: ShapeError: policy 'dsd_remote_test_policies:"
                                                    r"stopper': act\(\) returned a chunk of shape \(2, 6\)"):
            run(RunConfig("lighttrack", srv.url, episodes=1, env_options=STEPS), tmp_path / "served", execution=QUIET)
    finally:
        srv.stop()
    with pytest.raises(ShapeError, match=r"returned a chunk of shape \(2, 6\)"):
        run(RunConfig("lighttrack", SPEC, episodes=1, env_options=STEPS), tmp_path / "local", execution=QUIET)


def test_a_lost_server_is_waited_for_once_within_the_retry_budget_then_the_run_stops(tmp_path, capsys,
                                                                                      monkeypatch):
    """The budget bounds the whole outage, not each call: 200 delays of 0.05 s per call would take 10 s per call
    (50 s over the five calls of three failed episodes); a 1 s budget stops the run after one of them."""
    from dsd_bench.cli import main

    monkeypatch.setattr(remote, "RETRY_DELAYS", (0.05,) * 200)
    monkeypatch.setattr(remote, "RETRY_BUDGET_S", 1.0)
    seeds = episode_seeds(0, 0, 6)
    srv = PolicyServer(SPEC, "lighttrack", port=0).start()
    TRIGGER.update(seed=seeds[1], server=srv)
    out = tmp_path / "run"
    argv = ["run", "--suite", "lighttrack", "--policy", srv.url, "--episodes", "6", "--max-steps", "12", "--out",
            str(out), "--quiet"]
    monkeypatch.delenv("DSD_BENCH_DEBUG", raising=False)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: 3 episodes in a row failed to run (last: policy server "), err
    assert "past its 1 s retry budget: no further attempt" in err and "1 episodes recorded in this call" in err
    assert "rerun with --resume" in err and "Traceback" not in err
    assert [r["seed"] for r in read_records(out / "episodes.jsonl")] == seeds[:1]
    failed = [json.loads(line)["error"] for line in (out / "failed.jsonl").read_text().splitlines()]
    assert len(failed) == 3 and re.search(r"cannot connect after \d+ attempts over .*\(1 s retry budget\)", failed[0])
    assert all("no further attempt" in f for f in failed[1:]), failed
    assert not (out / "summary.json").exists()   # the run stopped: --resume plays the rest and writes it
    back = PolicyServer(SPEC, "lighttrack", port=srv.port).start()
    try:
        assert main(argv + ["--resume"]) == 0, capsys.readouterr().err
    finally:
        back.stop()
    assert json.loads((out / "summary.json").read_text())["overall"]["n"] == 6


def test_a_spent_retry_budget_makes_no_further_attempt_and_a_connection_made_renews_it(monkeypatch):
    monkeypatch.setattr(remote, "RETRY_DELAYS", (0.05,) * 100)
    srv = PolicyServer("scripted", "lighttrack", port=0).start()
    policy = RemotePolicy(srv.url, retry_budget_s=0.5)
    assert policy.retry_budget_s == 0.5 and policy._outage_since is None
    policy.close()
    policy._outage_since = time.monotonic()   # as act() marks a lost connection
    policy._reconnect()   # within the budget: connected, and the next outage has a whole budget again
    assert policy._conn is not None and policy._outage_since is None
    policy.close()
    srv.stop()
    with pytest.raises(PolicyCallError, match=r"cannot connect after \d+ attempts over 0\.\d s .*\(0.5 s retry "
                                              r"budget\)"):
        policy._reconnect()
    back = PolicyServer("scripted", "lighttrack", port=srv.port).start()
    try:   # the budget is spent: the server is not tried again, even once it is back
        with pytest.raises(PolicyCallError, match=r"unreachable for [\d.]+ s, past its 0.5 s retry budget: no "
                                                  r"further attempt; is `dsd-bench serve` running there\?"):
            policy.reset(None)
    finally:
        back.stop()


# --- declared action conventions over the wire ----------------------------------------------------------------

class Flipped(LightTrackScriptedPolicy):
    """The scripted expert with its gripper read the other way round, and saying so."""

    def __init__(self, spec):
        super().__init__()
        from dsd_bench.actions.spec import ActionSpec

        self.action_spec = ActionSpec.from_dict(spec)

    def act(self, observation):
        out = np.array(super().act(observation), dtype=np.float64)
        out[:, 6] = -out[:, 6]
        return out


@pytest.fixture
def declaring(monkeypatch):
    mod = types.ModuleType("dsd_remote_declaring")
    mod.flipped = lambda suite, codec: Flipped({"gripper": [1, -1]})
    mod.rotvec = lambda suite, codec: Flipped({"rotation": "rotvec", "gripper": [1, -1]})
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    return mod.__name__


def test_a_served_policy_declaring_a_wrong_gripper_sign_is_refused_or_converted_as_the_flags_say(tmp_path, declaring):
    from dsd_bench.harness.spec_check import ActionSpecError

    srv = PolicyServer(f"{declaring}:flipped", "lighttrack", port=0).start()
    try:
        assert srv.metadata["action_spec"]["gripper"] == [1.0, -1.0]
        assert srv.metadata["suite_action_spec"]["gripper"] == [-1.0, 1.0]
        with pytest.raises(ActionSpecError, match=rf"^action spec: policy '{re.escape(srv.url)}' declares gripper="
                                                  r"\(1.0, -1.0\) \(suite: \(-1.0, 1.0\)\) for suite 'lighttrack'; "
                                                  r"convertible: pass --convert-actions"):
            run(RunConfig("lighttrack", srv.url, episodes=2, env_options=STEPS), tmp_path / "refused", execution=QUIET)
        assert not (tmp_path / "refused" / "run.json").exists()
        summary = run(RunConfig("lighttrack", srv.url, episodes=2, env_options=STEPS, convert_actions=True),
                      tmp_path / "served", execution=QUIET)
    finally:
        srv.stop()
    run(RunConfig("lighttrack", "scripted", episodes=2, env_options=STEPS), tmp_path / "local", execution=QUIET)
    strip = ("policy", "settings_hash")
    assert [{k: v for k, v in r.items() if k not in strip} for r in comparable(tmp_path / "served")] == \
        [{k: v for k, v in r.items() if k not in strip} for r in comparable(tmp_path / "local")]
    assert summary["action_spec"]["outcome"] == "converted"
    assert json.loads((tmp_path / "served/run.json").read_text())["convert_actions"] is True


def test_a_served_rotation_format_is_refused_and_a_server_whose_suite_declares_otherwise_too(tmp_path, declaring,
                                                                                              monkeypatch):
    from dsd_bench.actions.spec import ActionSpec
    from dsd_bench.harness.spec_check import ActionSpecError
    from dsd_bench.suites.suite import get_suite

    srv = PolicyServer(f"{declaring}:rotvec", "lighttrack", port=0).start()
    try:
        with pytest.raises(ActionSpecError, match=r"declares rotation='rotvec' \(suite: 'rpy'\), gripper="):
            run(RunConfig("lighttrack", srv.url, episodes=1, env_options=STEPS), tmp_path / "r", execution=QUIET)
        ignored = run(RunConfig("lighttrack", srv.url, episodes=1, env_options=STEPS, ignore_spec=True),
                      tmp_path / "i", execution=QUIET)
        assert ignored["action_spec"]["outcome"] == "ignored"
        monkeypatch.setitem(srv.metadata, "suite_action_spec", ActionSpec(rotation="rotvec").to_dict())
        with pytest.raises(RemotePolicyError, match=r"its suite 'lighttrack' declares other action conventions than "
                                                    r"this one's \(\['arms', 'control_hz', .*'rotation'"):
            RemotePolicy(srv.url, suite=get_suite("lighttrack"))
        monkeypatch.setitem(srv.metadata, "action_spec", {"rotation": "quaternion"})
        with pytest.raises(RemotePolicyError, match=r"its metadata's action spec is malformed \(action spec: rotation"):
            RemotePolicy(srv.url)
    finally:
        srv.stop()
