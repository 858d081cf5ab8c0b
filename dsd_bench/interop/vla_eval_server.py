"""The bridge from vla-eval's model-server protocol to a dsd-bench policy (``dsd-bench serve --protocol vla-eval``).

**Why a bridge.** vla-eval's runner and ``dsd-bench serve`` both speak msgpack over a websocket, but not the same
protocol. vla-eval's ``Connection`` sends typed messages ``{"type", "payload", "seq", "timestamp"}`` (``hello``,
``episode_start`` with the task, ``observation``, ``episode_end``) and expects an ``action`` message echoing the
observation's ``seq``, one action per observation. ``dsd-bench serve`` speaks openpi's protocol: a metadata map
on connect, then bare observation maps each answered with ``{"actions": (k, D)}`` chunk, the task travelling in
the first observation under ``"__task__"``. So neither can call the other: :class:`DSDBenchModelServer` is a
model server on vla-eval's own ``ModelServer`` ABC, served by vla-eval's own ``serve_async``, that holds a
dsd-bench policy: any ``--policy`` of ``dsd-bench run``, including ``ws://HOST:PORT``, a policy served by
``dsd-bench serve`` (then it is a :class:`~dsd_bench.serving.remote.RemotePolicy`, and the chain is vla-eval's
runner -> this bridge (vla-eval protocol) -> ``dsd-bench serve`` (openpi protocol)).

Per vla-eval session (one websocket connection) it keeps its own policy, reset at each ``episode_start`` from the
task that :class:`~dsd_bench.interop.vla_eval.SuiteBenchmark` filled in (task id, seed, initial state, action
bounds), and a queue of the current chunk: each observation pops one action (float64, as the harness plays
it), asking the policy for a new chunk when the queue is empty, exactly as ``dsd-bench run`` consumes chunks.
Inference runs on worker threads, one call at a time. The HELLO reply carries the policy's action conventions as
vla-eval ``DimSpec``s (its declared :class:`~dsd_bench.actions.spec.ActionSpec` over the suite's), which
vla-eval's orchestrator compares with the benchmark's, and the policy's ``env_overrides`` as
``observation_params`` (``env_options`` of the benchmark: e.g. images for an image policy).

>>> server = DSDBenchModelServer("scripted", "bridge")
>>> sorted(server.get_action_spec()), server.get_observation_params()
(['gripper', 'position', 'rotation'], {})

Served and run with vla-eval's own API (network, so not run here)::

    from vla_eval.api import run, serve_background
    with serve_background(server) as handle:
        run("examples/vla-eval/bridge.yaml", server_url=handle.url, docker=False)
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np

from dsd_bench.errors import DSDBenchError, MissingDependencyError

try:
    import anyio
    from vla_eval.model_servers.base import ModelServer, SessionContext
    from vla_eval.specs import LANGUAGE, DimSpec
except ImportError as _exc:
    raise MissingDependencyError.needs("dsd_bench.interop.vla_eval_server", "vla-eval", "vla-eval",
                                       detail=str(_exc)) from None

from dsd_bench.interop.vla_eval import OBSERVATION_KEY, dimspecs

__all__ = ["DSDBenchModelServer", "BridgeError", "serve"]


class BridgeError(DSDBenchError, ValueError):
    """A vla-eval message the bridge cannot turn into a dsd-bench policy call."""


class DSDBenchModelServer(ModelServer):
    """A dsd-bench policy as a vla-eval model server (see the module docstring).

    ``policy``, ``suite``, ``codec``, ``decode``, ``temperature``, ``dataset``: as ``dsd-bench run``. The policy is
    built here, so a bad spec (or an unreachable ``ws://`` server) fails before anything listens.
    """

    def __init__(self, policy: str, suite: str = "lighttrack", codec: str | None = None, decode: str = "argmax",
                 temperature: float = 1.0, dataset: str | None = None) -> None:
        from dsd_bench.harness.config import RunConfig
        from dsd_bench.harness.spec_check import declared_spec

        # the same checks as `dsd-bench run` (suite, codec, decoding), then the policy itself
        self.config = RunConfig(suite, policy, codec=codec, decode=decode, temperature=temperature, dataset=dataset)
        self.suite = self.config.suite
        self._proto = self.config.load_policy()
        self._proto_free = True
        own = declared_spec(self._proto, policy)
        from dsd_bench.suites.suite import get_suite

        suite_spec = get_suite(self.suite).action_spec
        self.action_spec = suite_spec if own is None else own.filled(suite_spec)
        self._sessions: dict[str, tuple] = {}   # session id -> (policy, queued actions, TaskInfo)
        self._limiter = None

    async def on_serve_start(self, tg) -> None:
        self._limiter = anyio.CapacityLimiter(1)   # one policy call at a time, as `dsd-bench serve` does

    def _new_policy(self):
        if self._proto_free:
            self._proto_free = False
            return self._proto
        return self.config.load_policy()

    def _task(self, task: dict):
        from dsd_bench.harness.policies import TaskInfo
        from dsd_bench.suites.suite import get_suite

        suite = get_suite(self.suite)
        if task.get("suite", suite.name) != suite.name or "task_id" not in task or "seed" not in task:
            raise BridgeError(f"episode_start: expected the task of a dsd-bench benchmark of suite {suite.name!r} "
                              f"(suite, task_id, seed: dsd_bench.interop.vla_eval), received keys {sorted(task)}")
        task_id = int(task["task_id"])
        suite.check_task(task_id)
        options = {"init_state": int(task["init_state"])} if "init_state" in task else None
        bounds = {k: None if task.get(k) is None else tuple(float(x) for x in task[k])
                  for k in ("action_low", "action_high")}
        dim = int(task.get("action_dim") or len(bounds["action_low"] or ()) or suite.layout.raw_dim)
        return TaskInfo(suite.name, task_id, str(task.get("name", suite.tasks[task_id])), int(task["seed"]), dim,
                        options=options, **bounds)

    async def _call(self, fn, *args):
        return await anyio.to_thread.run_sync(fn, *args, limiter=self._limiter)

    async def on_episode_start(self, config: dict[str, Any], ctx: SessionContext) -> None:
        task = self._task(dict(config.get("task") or {}))
        policy = self._sessions[ctx.session_id][0] if ctx.session_id in self._sessions else self._new_policy()
        self._sessions[ctx.session_id] = (policy, collections.deque(), task)
        await self._call(policy.reset, task)

    async def on_observation(self, obs: dict[str, Any], ctx: SessionContext) -> None:
        from dsd_bench.harness.workers import _next_chunk

        if ctx.session_id not in self._sessions:
            raise BridgeError("observation before episode_start: expected vla-eval's runner to start the episode "
                              "first (its task resets the policy)")
        policy, queue, task = self._sessions[ctx.session_id]
        if not queue:
            observation = self._observation(obs)
            queue.extend(await self._call(_next_chunk, policy, observation, self.config.codec, self.config.dataset,
                                          task.action_dim, self.config.policy))
        await ctx.send_action({"actions": np.asarray(queue.popleft(), dtype=np.float64)})

    @staticmethod
    def _observation(obs: dict):
        own = obs.get(OBSERVATION_KEY) if isinstance(obs, dict) else None
        if not isinstance(own, dict):
            raise BridgeError(f"observation: expected a dsd-bench benchmark's observation with key "
                              f"{OBSERVATION_KEY!r} (dsd_bench.interop.vla_eval), received keys "
                              f"{sorted(obs) if isinstance(obs, dict) else type(obs).__name__}")
        if "__observation__" in own:
            return own["__observation__"]
        return {**own, **(obs.get("images") or {})}

    async def on_episode_end(self, result: dict[str, Any], ctx: SessionContext) -> None:
        if ctx.session_id in self._sessions:
            self._sessions[ctx.session_id][1].clear()

    def get_action_spec(self) -> dict[str, DimSpec]:
        return dimspecs(self.action_spec)

    def get_observation_spec(self) -> dict[str, DimSpec]:
        return {"language": LANGUAGE}

    def get_observation_params(self) -> dict[str, Any]:
        overrides = dict(getattr(self._proto, "env_overrides", {}) or {})
        return {"env_options": overrides} if overrides else {}

    def close(self) -> None:
        """Close every session's policy (a served one's connection)."""
        for policy, *_ in self._sessions.values():
            if callable(getattr(policy, "close", None)):
                policy.close()
        if self._proto_free and callable(getattr(self._proto, "close", None)):
            self._proto.close()


def serve(server: DSDBenchModelServer, host: str = "127.0.0.1", port: int = 8000, on_ready=None) -> None:
    """Serve ``server`` with vla-eval's own websocket server until interrupted; ``on_ready(port)`` once it listens."""
    from vla_eval.model_servers.serve import serve_async

    async def main():
        async with anyio.create_task_group() as tg:
            bound = await tg.start(serve_async, server, host, port)
            if on_ready is not None:
                on_ready(bound)

    try:
        anyio.run(main)
    finally:
        server.close()
