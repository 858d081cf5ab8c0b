"""The bridge model server: vla-eval's protocol on one side, a dsd-bench policy on the other; `dsd-bench serve
--protocol vla-eval` serves it."""

import socket
import subprocess
import sys
from pathlib import Path

import anyio
import numpy as np
import pytest

pytest.importorskip("vla_eval")

from vla_eval import api  # noqa: E402
from vla_eval.model_servers.base import SessionContext  # noqa: E402

from dsd_bench.actions.spec import ActionSpec  # noqa: E402
from dsd_bench.errors import UnknownNameError, UsageError  # noqa: E402
from dsd_bench.interop.vla_eval_server import BridgeError, DSDBenchModelServer  # noqa: E402

CONFIGS = Path(__file__).resolve().parents[2] / "examples" / "vla-eval"


class _Ctx(SessionContext):
    def __init__(self):
        super().__init__("s", "e")
        self.sent = []

        async def send(action):
            self.sent.append(action)
        self._send_action_fn = send


class _Chunky:
    """Four-step chunks of a counter, declaring a rotation vector and a flipped gripper."""

    action_spec = ActionSpec(rotation="rotvec", gripper=(1.0, -1.0))
    env_overrides = {"obs_mode": "image"}

    def reset(self, task):
        self.task, self.calls = task, 0

    def act(self, observation):
        self.calls += 1
        self.seen = observation
        return np.arange(4 * 7, dtype=np.float64).reshape(4, 7) * self.calls


def _task():
    return {"task": {"name": "trace", "suite": "lighttrack", "task_id": 0, "episode_idx": 2, "seed": 11,
                     "action_dim": 7, "action_low": [-1.0] * 7, "action_high": [1.0] * 7}}


def test_the_bridge_resets_with_the_task_and_serves_a_chunk_one_action_per_observation(monkeypatch):
    import types

    mod = types.ModuleType("bridge_policies")
    mod.chunky = lambda suite, codec: _Chunky()
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    server = DSDBenchModelServer("bridge_policies:chunky", "lighttrack")
    ctx = _Ctx()

    async def episode():
        await server.on_episode_start(_task(), ctx)
        for _ in range(5):
            await server.on_observation({"task_description": "trace", "images": {"front": np.zeros((2, 2, 3), "u1")},
                                         "dsd_bench": {"state": np.ones(7, np.float32)}}, ctx)
        await server.on_episode_end({}, ctx)

    anyio.run(episode)
    policy = server._sessions["s"][0]
    assert policy.task.seed == 11 and policy.task.options is None and policy.task.action_low == (-1.0,) * 7
    assert [a["actions"].tolist() for a in ctx.sent[:4]] == (np.arange(28.0).reshape(4, 7)).tolist()
    assert policy.calls == 2 and sorted(policy.seen) == ["front", "state"]   # images put back beside the rest
    assert server.get_action_spec()["rotation"].format == "axis_angle"
    assert server.get_action_spec()["gripper"].format == "binary_close_negative"
    assert server.get_observation_params() == {"env_options": {"obs_mode": "image"}}


def test_the_bridge_refuses_what_is_not_a_dsd_bench_episode():
    server = DSDBenchModelServer("scripted", "lighttrack")
    ctx = _Ctx()
    with pytest.raises(BridgeError, match=r"^observation before episode_start"):
        anyio.run(server.on_observation, {"dsd_bench": {}}, ctx)
    with pytest.raises(BridgeError, match=r"expected the task of a dsd-bench benchmark of suite 'lighttrack' "
                                          r"\(suite, task_id, seed"):
        anyio.run(server.on_episode_start, {"task": {"name": "pick", "suite": "libero_spatial", "task_id": 0}}, ctx)
    anyio.run(server.on_episode_start, _task(), ctx)
    with pytest.raises(BridgeError, match=r"expected a dsd-bench benchmark's observation with key 'dsd_bench'"):
        anyio.run(server.on_observation, {"images": {}, "task_description": "x"}, ctx)
    with pytest.raises(UnknownNameError, match=r"^suite: expected one of"):
        DSDBenchModelServer("scripted", "no-such-suite")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_dsd_bench_serve_protocol_vla_eval_serves_vla_evals_runner(tmp_path):
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "dsd_bench.cli", "serve", "--protocol", "vla-eval", "--suite",
                             "lighttrack", "--policy", "scripted", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"serving 'scripted' (suite lighttrack) to vla-eval at ws://127.0.0.1:{port}"), line
        (result,) = api.run(CONFIGS / "lighttrack.yaml", server_url=f"ws://127.0.0.1:{port}", output_dir=tmp_path,
                            docker=False, benchmark_overrides={"episodes_per_task": 1,
                                                               "params": {"env_options": {"max_steps": 10}}})
        assert result["num_episodes_total"] == 1 and result["num_errors"] == 0
        assert result["tasks"][0]["episodes"][0]["steps"] == 10
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_serve_protocol_vla_eval_refuses_the_openpi_only_flags(capsys):
    from dsd_bench.cli import main

    assert main(["serve", "--protocol", "vla-eval", "--policy", "scripted", "--api-key", "k"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("error: --protocol vla-eval: --api-key do not apply (vla-eval's protocol has no API key and this "
                   "bridge answers one observation at a time); expected them only with --protocol openpi")
    with pytest.raises(UsageError, match=r"--max-batch, --max-wait-ms do not apply"):
        from dsd_bench.cli.main import build_parser

        args = build_parser().parse_args(["serve", "--protocol", "vla-eval", "--policy", "scripted", "--max-batch",
                                          "4", "--max-wait-ms", "1"])
        args.func(args)
