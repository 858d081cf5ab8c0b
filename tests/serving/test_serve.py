"""``dsd-bench serve``: openpi-client round trips, error replies, size limit, API key, per-connection policies."""

import re
import signal
import subprocess
import sys
import time
import types
import urllib.request

import gymnasium as gym
import numpy as np
import pytest

openpi = pytest.importorskip("openpi_client.websocket_client_policy")

from websockets.exceptions import ConnectionClosed, InvalidStatus  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

from dsd_bench.errors import ShapeError, UnknownNameError  # noqa: E402
from dsd_bench.harness.policies import TaskInfo  # noqa: E402
from dsd_bench.serving.remote import RemotePolicy, RemotePolicyError  # noqa: E402
from dsd_bench.serving.serve import PolicyServer, ServeError  # noqa: E402
from dsd_bench.serving.wire import packb, unpackb  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:connect\\(\\) must be used as a context manager")  # openpi-client's

SPEC = "dsd_serve_test_policies:make"
SEEN, RESETS = [], []


class Recorder:
    """Keeps what the server hands it; answers a (k, 7) chunk of its episode seed (k from the observation)."""

    name = "recorder"

    def reset(self, task):
        self.task = task
        RESETS.append(task)

    def act(self, observation):
        SEEN.append(observation)
        if "boom" in observation:
            raise ShapeError("boom: the policy refused this observation")
        if "slow" in observation:
            time.sleep(float(observation["slow"]))
        k = int(observation.get("k", 2))
        return np.full((k, 7), float(self.task.seed)) + 1e-3 * np.arange(k)[:, None]


def make(suite, codec):
    return Recorder()


@pytest.fixture(scope="module", autouse=True)
def policies_module():
    mod = types.ModuleType("dsd_serve_test_policies")
    mod.make = make
    sys.modules[mod.__name__] = mod
    yield
    del sys.modules[mod.__name__]


@pytest.fixture(scope="module")
def server(policies_module):
    srv = PolicyServer(SPEC, "lighttrack", port=0).start()
    yield srv
    srv.stop()


def _raw(server):
    ws = connect(server.url, compression=None, legacy=True)
    return ws, unpackb(ws.recv())


def test_openpi_client_receives_the_metadata(server):
    meta = openpi.WebsocketClientPolicy("127.0.0.1", server.port).get_server_metadata()
    assert meta["protocol"] == "dsd-bench-policy/1" and meta["server"] == "dsd-bench"
    assert (meta["policy"], meta["policy_name"], meta["suite"]) == (SPEC, "recorder", "lighttrack")
    assert (meta["codec"], meta["decode"], meta["temperature"]) == (None, "n/a", None)
    assert meta["settings"] == {"policy": SPEC, "codec": None, "decode": "argmax", "temperature": 1.0,
                                "dataset": None}
    layout = meta["action_layout"]
    assert (layout["arms"], layout["rotation"], layout["gripper"], layout["dim"]) == (1, "rpy", True, 7)
    assert layout["units"] == "m, rad (roll, pitch, yaw: R = Rz Ry Rx), gripper -1 open / +1 close"
    assert layout["low"] == [-0.05] * 3 + [-0.5] * 3 + [-1.0] and layout["high"][-1] == 1.0
    assert meta["batching"] == {"batched": False, "max_batch": 16, "max_wait_ms": 2.0}
    assert meta["default_task"]["seed"] == 0 and meta["tasks"] == list(meta["tasks"]) and meta["env_overrides"] == {}


def test_every_dtype_the_harness_sends_arrives_unchanged(server):
    client = openpi.WebsocketClientPolicy("127.0.0.1", server.port)
    env = gym.make("DSD/LightTrack-v0", obs_mode="image", width=64, height=64)
    obs, _ = env.reset(seed=3)
    env.close()
    extra = {"objects": np.linspace(0, 1, 60, dtype=np.float32), "flags": np.array([True, False]),
             "ids": np.arange(3, dtype=np.int64), "half": np.ones(2, np.float16), "k": np.int64(4)}
    task = {"suite": "lighttrack", "task_id": 0, "seed": 11, "action_dim": 7, "action_low": [-0.05] * 3 + [-0.5] * 4,
            "action_high": [0.05] * 3 + [0.5] * 3 + [1.0], "options": {"init_state": 3}}
    reply = client.infer({**obs, **extra, "__task__": task})
    got = SEEN[-1]
    assert set(got) == set(obs) | set(extra)
    for key, value in {**obs, **extra}.items():
        if isinstance(value, str):
            assert got[key] == value
        else:
            assert got[key].dtype == value.dtype and np.array_equal(got[key], value)
    assert RESETS[-1] == TaskInfo("lighttrack", 0, "trace the triangle with the light and return to the start", 11, 7,
                                  tuple(task["action_low"]), tuple(task["action_high"]), {"init_state": 3})
    assert reply["actions"].dtype == np.float64 and reply["actions"].shape == (4, 7)
    np.testing.assert_array_equal(reply["actions"][:, 0], 11 + 1e-3 * np.arange(4))
    assert reply["server_timing"]["batch_size"] == 1


def test_an_error_reply_keeps_the_connection_up(server):
    client = openpi.WebsocketClientPolicy("127.0.0.1", server.port)
    with pytest.raises(RuntimeError, match=r"Error in inference server:\nerror: ShapeError: boom: the policy refused"):
        client.infer({"boom": 1})
    assert client.infer({"k": 3})["actions"].shape == (3, 7)
    ws, _ = _raw(server)
    unsafe = {"x": {b"__ndarray__": True, b"data": b"\x00" * 8, b"dtype": "|O", b"shape": [1]}}
    import msgpack

    cases = [
        (msgpack.packb(unsafe, use_bin_type=True), r"^error: WireError: array dtype 'object': expected a boolean"),
        (b"\xc1not msgpack", r"^error: WireError: message: not a valid msgpack message"),
        ("a text frame", r"^error: WireError: message: expected a binary msgpack frame, received str"),
        (packb([1, 2]), r"^error: ServeError: request: expected a map \(an observation dict\), received list"),
        (packb({"__task__": {"colour": 1}}), r"__task__: expected a map with some of \['suite', 'task_id', .*"
                                             r"received \['colour'\]"),
        (packb({"__task__": {"suite": "bridge"}}), r"__task__: suite 'bridge', but this server serves 'lighttrack'"),
        (packb({"__task__": {"task_id": 4}}), r"UnknownNameError: task_id: expected 0..0 for suite 'lighttrack', "
                                              r"received 4"),
        (packb({"__task__": {"seed": -1}}), r"__task__: seed: expected an integer >= 0, received -1"),
        (packb({"__task__": {"options": [1]}}), r"__task__: options: expected a map or nil, received \[1\]"),
    ]
    for message, match in cases:
        ws.send(message)
        reply = ws.recv()
        assert isinstance(reply, str) and re.search(match, reply), (match, reply)
    ws.send(packb({"k": 1}))
    assert unpackb(ws.recv())["actions"].shape == (1, 7)
    ws.close()


def test_each_connection_has_its_own_policy_reset_by_its_own_tasks(server):
    a = openpi.WebsocketClientPolicy("127.0.0.1", server.port)
    b = openpi.WebsocketClientPolicy("127.0.0.1", server.port)
    assert a.infer({"__task__": {"seed": 5}})["actions"][0, 0] == 5
    assert b.infer({})["actions"][0, 0] == 0            # no task: the default task, seed 0
    assert a.infer({})["actions"][0, 0] == 5            # a keeps its episode
    assert b.infer({"__task__": {"seed": 9}})["actions"][0, 0] == 9


def test_an_oversized_message_closes_only_its_connection(policies_module):
    srv = PolicyServer(SPEC, port=0, max_message_bytes=4096).start()
    try:
        ws, meta = _raw(srv)
        assert meta["max_message_bytes"] == 4096
        ws.send(packb({"image": np.zeros(8192, np.uint8)}))
        with pytest.raises(ConnectionClosed) as closed:
            ws.recv()
        assert closed.value.rcvd.code == 1009
        remote = RemotePolicy(srv.url)
        remote.reset(TaskInfo("lighttrack", 0, "t", seed=1))
        with pytest.raises(RemotePolicyError, match=r"refused a request of \d+ bytes as too big .*--max-message-mb"):
            remote.act({"image": np.zeros(8192, np.uint8)})
        client = openpi.WebsocketClientPolicy("127.0.0.1", srv.port)
        assert client.infer({"k": 1})["actions"].shape == (1, 7)
    finally:
        srv.stop()


def test_a_client_that_leaves_mid_request_does_not_hurt_the_server(server):
    ws, _ = _raw(server)
    before = len(SEEN)
    ws.send(packb({"slow": 0.3, "k": 1}))
    ws.close()   # gone before the reply
    client = openpi.WebsocketClientPolicy("127.0.0.1", server.port)
    assert client.infer({"k": 2})["actions"].shape == (2, 7)
    assert any("slow" in o for o in SEEN[before:])


def test_an_api_key_is_required_when_set(policies_module, monkeypatch):
    srv = PolicyServer(SPEC, port=0, api_key="s3cret").start()
    try:
        for key in (None, "wrong"):
            with pytest.raises(InvalidStatus, match=r"HTTP 401"):
                openpi.WebsocketClientPolicy("127.0.0.1", srv.port, api_key=key)
        client = openpi.WebsocketClientPolicy("127.0.0.1", srv.port, api_key="s3cret")
        assert client.infer({"k": 1})["actions"].shape == (1, 7)
        monkeypatch.delenv("DSD_BENCH_API_KEY", raising=False)
        with pytest.raises(RemotePolicyError, match=r"refused the connection \(HTTP 401: expected the header "
                                                    r"'Authorization: Api-Key .*set \$DSD_BENCH_API_KEY"):
            RemotePolicy(srv.url)
        monkeypatch.setenv("DSD_BENCH_API_KEY", "s3cret")
        assert RemotePolicy(srv.url).name == "recorder"
        with urllib.request.urlopen(f"http://127.0.0.1:{srv.port}/healthz", timeout=10) as r:
            assert r.read() == b"OK\n"
    finally:
        srv.stop()


@pytest.mark.parametrize("kwargs, err, match", [
    (dict(max_batch=0), ServeError, r"max_batch: expected an integer >= 1, received 0"),
    (dict(port=99999), ServeError, r"port: expected an integer in \[0, 65535\] \(0: a free one\), received 99999"),
    (dict(port=-1), ServeError, r"port: expected an integer in \[0, 65535\] \(0: a free one\), received -1"),
    (dict(max_wait_ms=-1), ServeError, r"max_wait_ms: expected a number of milliseconds in \[0, 10000\], received -1"),
    (dict(max_message_bytes=10), ServeError, r"max_message_bytes: expected an integer >= 1024, received 10"),
    (dict(api_key=" "), ServeError, r"api_key: expected a non-empty string or None"),
    (dict(policy="ws://127.0.0.1:9"), ServeError, r"'ws://127.0.0.1:9': a served policy cannot be served again"),
    (dict(suite="nowhere"), UnknownNameError, r"suite: expected one of .*received 'nowhere'"),
    (dict(codec="ZIP"), UnknownNameError, r"codec: expected one of .*received 'ZIP'"),
    (dict(policy="telepathy"), UnknownNameError, r"policy: expected one of .*received 'telepathy'"),
])
def test_bad_server_settings_are_refused_before_anything_listens(policies_module, kwargs, err, match):
    with pytest.raises(err, match=match):
        PolicyServer(**{"policy": SPEC, "port": 0, **kwargs})


def test_a_port_in_use_is_reported(server):
    with pytest.raises(ServeError, match=rf"--host 127.0.0.1 --port {server.port}: cannot listen there"):
        PolicyServer(SPEC, port=server.port).start()


def test_the_serve_command_serves_until_ctrl_c():
    proc = subprocess.Popen([sys.executable, "-m", "dsd_bench.cli", "serve", "--policy", "random", "--host", "0.0.0.0",
                             "--port", "0", "--max-batch", "4"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        line = proc.stdout.readline()
        match = re.search(r"serving 'random' \(random, suite lighttrack\) at ws://0\.0\.0\.0:(\d+), one request at a "
                          r"time per connection; Ctrl-C stops", line)
        assert match, line
        client = openpi.WebsocketClientPolicy("127.0.0.1", int(match.group(1)))
        assert client.infer({"state": np.zeros(7, np.float32)})["actions"].shape == (1, 7)
        client._ws.close()   # the client leaves first: the server's shutdown then waits on no open connection
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out, err = proc.communicate(timeout=180)   # generous: CI machines may be loaded
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
            raise AssertionError(f"dsd-bench serve did not stop on Ctrl-C; stderr: {err[-2000:]}")
    assert proc.returncode == 130
    assert err.splitlines()[0].startswith("warning: serving on 0.0.0.0 without an API key")
    assert err.splitlines()[-1] == "server stopped"


def test_a_policy_that_raises_is_logged_in_one_line_and_answered_with_an_error(caplog):
    """An empty request to the scripted expert (it needs a 'state'): one log line, no traceback; the client gets the
    error as a text frame (openpi's protocol) and the connection stays up."""
    import logging

    srv = PolicyServer("scripted", "lighttrack", port=0).start()
    try:
        ws, _ = _raw(srv)
        with caplog.at_level(logging.ERROR, logger="dsd_bench.serve"):
            ws.send(packb({}))
            reply = ws.recv()
        assert reply == "error: KeyError: 'state'"
        records = [r for r in caplog.records if r.name == "dsd_bench.serve"]
        assert [r.getMessage() for r in records] == ["policy 'scripted' raised on a request, answered \"error: "
                                                     "KeyError: 'state'\""]
        assert records[0].exc_info is None
        ws.send(packb({"state": np.zeros(7), "instruction": "go"}))
        assert unpackb(ws.recv())["actions"].shape[1] == 7
        ws.close()
    finally:
        srv.stop()


def test_a_server_that_cannot_listen_says_only_why(capsys, monkeypatch):
    """No warning about the missing API key first: the server never listened."""
    import socket

    from dsd_bench.cli import main

    monkeypatch.delenv("DSD_BENCH_API_KEY", raising=False)
    monkeypatch.delenv("DSD_BENCH_DEBUG", raising=False)
    with socket.socket() as taken:
        taken.bind(("0.0.0.0", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["serve", "--policy", "random", "--host", "0.0.0.0", "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: --host 0.0.0.0 --port {port}: cannot listen there") and err.count("\n") == 1, err
