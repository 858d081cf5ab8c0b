"""``dsd-bench serve``: one policy behind a websocket, in the protocol of openpi's ``WebsocketClientPolicy``.

Any policy ``dsd-bench run`` accepts (``scripted``, ``random``, a checkpoint
directory, ``module:factory``) is served for one suite. The protocol:

1. on connect the server sends one msgpack map, the **metadata**: ``protocol``
   (``"dsd-bench-policy/1"``), ``policy`` (the spec), ``policy_name``, ``suite``,
   ``tasks``, ``codec``/``decode``/``temperature`` (what the records say),
   ``settings`` (the requested ones, as ``run.json`` keeps them), ``action_layout``
   (arms, rotation, gripper, ``dim``, ``low``, ``high``, units), ``chunk_len``,
   ``env_overrides`` (the observations the policy needs), ``batching``,
   ``max_message_bytes``, ``default_task``, ``suite_action_spec`` (the suite's
   :class:`~dsd_bench.actions.spec.ActionSpec` as a dict: the conventions the
   env consumes) and ``action_spec`` (the policy's own declared spec, its
   ``action_spec`` attribute, or nil: ``dsd-bench run --policy ws://...`` compares
   it with the suite's before the first episode, :mod:`dsd_bench.harness.spec_check`);
2. each request is one msgpack map, an **observation** (what the env returns;
   a non-dict one under ``"__observation__"``), optionally with ``"__task__"``: a
   map of :class:`~dsd_bench.experts.protocol.TaskInfo` fields (``task_id``,
   ``seed``, ``options``, ...; missing ones from ``default_task``) that resets this
   connection's policy before it acts. A connection whose first request carries no
   task is reset with ``default_task`` (task 0, seed 0), so openpi clients that
   only call ``infer(obs)`` work;
3. each reply is ``{"actions": float64 (k, D) raw actions, "server_timing":
   {"infer_ms", "batch_size"}}``, or, for a bad request or a policy that raised, a
   text frame ``"error: <type>: <message>"`` (openpi-client raises it as a
   ``RuntimeError``); the connection stays up. A policy that raises something else
   than a :class:`~dsd_bench.errors.DSDBenchError` is logged (logger
   ``dsd_bench.serve``) as one error line, its traceback at ``DEBUG``.

Arrays travel in openpi's msgpack-numpy format, decoded by
:mod:`dsd_bench.serving.wire` (object, void and complex dtypes refused, nothing ever
unpickled). The server binds 127.0.0.1 unless told otherwise; with ``api_key`` it
answers HTTP 401 to a connection without the header ``Authorization: Api-Key KEY``
(what openpi-client sends); a message over ``max_message_bytes`` closes that
connection with code 1009 (message too big). ``GET /healthz`` answers ``OK``.

Each connection has its own policy, reset by its own tasks. The reference VLA (any
policy with ``predict_tokens(observations)``, a ``codec`` and a ``horizon``) is a
shallow copy per connection sharing one network, and the requests of all
connections are **batched**: up to ``max_batch`` requests that arrive within
``max_wait_ms`` of the first (no longer than until every open connection has one
waiting) go through one forward pass, each row decoded as its
``act`` would (not with ``decode="sample"``, whose generator is each episode's own:
those requests go one at a time). Other policies are built once per connection (as
each harness worker builds its own) and called one request at a time. All
inference runs on one thread.

>>> server = PolicyServer("random", "lighttrack", port=0)   # built, not yet listening
>>> server.metadata["action_layout"]["dim"], server.metadata["chunk_len"], server.batched
(7, 1, False)
>>> server.metadata["suite_action_spec"]["rotation"], server.metadata["action_spec"]
('rpy', None)

Served and called from openpi-client (network, so not run here)::

    server.start()
    client = openpi_client.websocket_client_policy.WebsocketClientPolicy("127.0.0.1", server.port)
    client.infer({"state": np.zeros(7, np.float32), "instruction": "go"})["actions"].shape   # (1, 7)
    server.stop()
"""

from __future__ import annotations

import asyncio
import copy
import hmac
import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from http import HTTPStatus

import numpy as np

from dsd_bench.errors import DSDBenchError
from dsd_bench.harness.extras import require
from dsd_bench.harness.policies import TaskInfo, is_remote, load_policy
from dsd_bench.harness.spec_check import declared_spec
from dsd_bench.serving.remote import PROTOCOL
from dsd_bench.serving.wire import packb, unpackb
from dsd_bench.harness.workers import _next_chunk, check_chunk

__all__ = ["PolicyServer", "ServeError", "DEFAULT_PORT", "DEFAULT_MAX_MESSAGE_BYTES", "TASK_KEY", "OBSERVATION_KEY"]

DEFAULT_PORT = 8000
DEFAULT_MAX_MESSAGE_BYTES = 16 * 2 ** 20
TASK_KEY, OBSERVATION_KEY = "__task__", "__observation__"
_TASK_FIELDS = tuple(f.name for f in TaskInfo.__dataclass_fields__.values())
log = logging.getLogger("dsd_bench.serve")


class ServeError(DSDBenchError, ValueError):
    """A request the server refuses, or server settings that cannot be served."""


def _one_line(exc: BaseException) -> str:
    text = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return f"error: {type(exc).__name__}: {text}"


class _Connection:
    """One client's policy and whether it has been reset."""

    def __init__(self):
        self.policy, self.was_reset = None, False


class PolicyServer:
    """Serves ``policy`` (a ``--policy`` spec) for ``suite`` (see the module docstring).

    ``port=0`` picks a free port (read :attr:`port` once started). :meth:`serve_forever`
    blocks (Ctrl-C stops it); :meth:`start` serves from a background thread until
    :meth:`stop`. The policy is built here, so a bad spec fails before anything listens.
    """

    def __init__(self, policy: str, suite: str = "lighttrack", *, codec: str | None = None, decode: str = "argmax",
                 temperature: float = 1.0, dataset: str | None = None, host: str = "127.0.0.1",
                 port: int = DEFAULT_PORT, api_key: str | None = None, max_batch: int = 16, max_wait_ms: float = 2.0,
                 max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES):
        from dsd_bench.harness.run_config import recorded_codec, recorded_decoding
        from dsd_bench.suites.suite import get_suite
        from dsd_bench.tokenizers.decoding import check_decoding, check_temperature
        from dsd_bench.wrappers.adapters import adapter_for

        if is_remote(policy):
            raise ServeError(f"--policy {policy!r}: a served policy cannot be served again; expected a policy that "
                             "runs here (scripted, random, a checkpoint directory or module:factory)")
        if isinstance(port, bool) or not isinstance(port, (int, np.integer)) or not 0 <= port <= 65535:
            raise ServeError(f"port: expected an integer in [0, 65535] (0: a free one), received {port!r}")
        for name, value, low in (("max_batch", max_batch, 1), ("max_message_bytes", max_message_bytes, 1024)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ServeError(f"{name}: expected an integer >= {low}, received {value!r}")
        if not isinstance(max_wait_ms, (int, float)) or not 0 <= max_wait_ms <= 10_000:
            raise ServeError(f"max_wait_ms: expected a number of milliseconds in [0, 10000], received {max_wait_ms!r}")
        if api_key is not None and (not isinstance(api_key, str) or not api_key.strip()):
            raise ServeError("api_key: expected a non-empty string or None, received an empty one")
        if codec is not None:
            from dsd_bench.codecs import CODEC_NAMES, is_codec_name
            from dsd_bench.errors import UnknownNameError

            if not is_codec_name(codec):
                raise UnknownNameError(f"codec: expected one of {list(CODEC_NAMES)}, received {codec!r}")
        self.suite = get_suite(suite)
        temperature = check_temperature(temperature)
        decode = check_decoding(decode, temperature=temperature)
        self.spec, self.codec, self.dataset = policy, codec, dataset
        self.host, self.port, self.api_key = host, int(port), api_key
        self.max_batch, self.max_wait_ms, self.max_message_bytes = max_batch, float(max_wait_ms), max_message_bytes
        self._decoding = {"decode": decode, "temperature": temperature}
        self._proto = load_policy(policy, self.suite, codec, **self._decoding)
        self._proto_free = True
        # the reference VLA: connections share its network (shallow copies), and batch unless it samples
        self._shared = (callable(getattr(self._proto, "act_batch", None)) and hasattr(self._proto, "codec")
                        and hasattr(self._proto, "horizon"))
        self.batched = self._shared and max_batch > 1 and getattr(self._proto, "decode", "argmax") != "sample"
        env = self.suite.make_env(0)
        try:
            space, layout = env.action_space, adapter_for(env).layout
        finally:
            env.close()
        self.dim = int(np.prod(space.shape))
        low, high = np.asarray(space.low, float).tolist(), np.asarray(space.high, float).tolist()
        self.default_task = {"suite": self.suite.name, "task_id": 0, "task": self.suite.tasks[0], "seed": 0,
                             "action_dim": self.dim, "action_low": low, "action_high": high, "options": None}
        chunk = getattr(self._proto, "horizon", getattr(self._proto, "chunk_len", None))
        self.metadata = {
            "protocol": PROTOCOL, "server": "dsd-bench", "policy": policy,
            "policy_name": str(getattr(self._proto, "name", type(self._proto).__name__)),
            "suite": self.suite.name, "tasks": list(self.suite.tasks), "codec": recorded_codec(codec, self._proto),
            **recorded_decoding(self._proto, decode, temperature),
            "settings": {"policy": policy, "codec": codec, "decode": decode, "temperature": temperature,
                         "dataset": dataset},
            "action_layout": {"arms": layout.arms, "rotation": layout.rotation, "gripper": layout.gripper,
                              "dim": self.dim, "low": low, "high": high,
                              "units": layout.units},
            "chunk_len": chunk if isinstance(chunk, int) else None,
            "env_overrides": dict(getattr(self._proto, "env_overrides", {})),
            "batching": {"batched": self.batched, "max_batch": max_batch, "max_wait_ms": self.max_wait_ms},
            "max_message_bytes": max_message_bytes, "default_task": self.default_task,
            "suite_action_spec": self.suite.action_spec.to_dict(),
            "action_spec": None if (own := declared_spec(self._proto, policy)) is None else own.to_dict(),
        }
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="dsd-bench-infer")
        self._thread = self._loop = self._stop_event = None
        self._ready, self._startup_error = threading.Event(), None

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    # --- running ------------------------------------------------------------------------------------------------

    def serve_forever(self, on_ready=None) -> None:
        """Serve until interrupted; ``on_ready(server)`` is called once the socket listens."""
        asyncio.run(self._main(on_ready))

    def start(self) -> "PolicyServer":
        """Serve from a background thread; returns once the socket listens (errors raised here)."""
        def main():
            try:
                asyncio.run(self._main())
            except BaseException as exc:   # reported by start(), which is waiting for the socket
                self._startup_error = exc
                self._ready.set()

        self._thread = threading.Thread(target=main, name="dsd-bench-serve", daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._startup_error is not None:
            raise self._startup_error
        return self

    def stop(self) -> None:
        """Stop a server started by :meth:`start` (open connections are closed)."""
        if self._loop is not None and self._stop_event is not None:
            self._loop.call_soon_threadsafe(self._stop_event.set)
        if self._thread is not None:
            self._thread.join(timeout=30)
        self._executor.shutdown(wait=False)

    async def _main(self, on_ready=None) -> None:
        serve = require("websockets.asyncio.server", "serve", "dsd-bench serve").serve
        self._loop, self._stop_event, self._queue = asyncio.get_running_loop(), asyncio.Event(), asyncio.Queue()
        self._open = 0   # connections open now
        try:
            server = await serve(self._handler, self.host, self.port, compression=None,
                                 max_size=self.max_message_bytes, process_request=self._process_request)
        except OSError as exc:
            raise ServeError(f"--host {self.host} --port {self.port}: cannot listen there "
                             f"({exc.strerror or exc})") from None
        async with server:
            self.port = server.sockets[0].getsockname()[1]
            batcher = asyncio.create_task(self._batcher())
            self._ready.set()
            if on_ready is not None:
                on_ready(self)
            try:
                await self._stop_event.wait()
            finally:
                batcher.cancel()

    def _process_request(self, connection, request):
        if request.path == "/healthz":
            return connection.respond(HTTPStatus.OK, "OK\n")
        if self.api_key is not None:
            got = request.headers.get("Authorization", "")
            if not hmac.compare_digest(got.encode(), f"Api-Key {self.api_key}".encode()):
                return connection.respond(HTTPStatus.UNAUTHORIZED, "expected the header 'Authorization: Api-Key "
                                                                   "<the server's key>'\n")
        return None

    async def _handler(self, ws) -> None:
        from websockets.exceptions import ConnectionClosed

        conn = _Connection()
        self._open += 1
        try:
            await ws.send(packb(self.metadata))
            async for message in ws:
                try:
                    request = unpackb(message)
                    if not isinstance(request, dict):
                        raise ServeError(f"request: expected a map (an observation dict), received "
                                         f"{type(request).__name__}")
                except DSDBenchError as exc:
                    await ws.send(_one_line(exc))
                    continue
                future = asyncio.get_running_loop().create_future()
                self._queue.put_nowait((conn, request, future))
                await ws.send(await future)
        except ConnectionClosed:   # the client left (perhaps mid-request), or sent an oversized message
            pass
        finally:
            self._open -= 1
            self._loop.run_in_executor(self._executor, self._release, conn)

    async def _batcher(self) -> None:
        loop = asyncio.get_running_loop()
        wait = self.max_wait_ms / 1000 if self.batched else 0.0
        while True:
            batch = [await self._queue.get()]
            deadline = loop.time() + wait
            while len(batch) < self.max_batch:
                if not self._queue.empty():
                    batch.append(self._queue.get_nowait())
                    continue
                left = deadline - loop.time()
                if left <= 0 or len(batch) >= self._open:   # every client is in: none is left to wait for
                    break
                try:
                    batch.append(await asyncio.wait_for(self._queue.get(), left))
                except asyncio.TimeoutError:
                    break
            try:
                replies = await loop.run_in_executor(self._executor, self._infer, [(c, r) for c, r, _ in batch])
            except Exception as exc:   # a bug here must not stop the server: every request gets the error
                log.exception("inference failed")
                replies = [_one_line(exc)] * len(batch)
            for (_, _, future), reply in zip(batch, replies):
                if not future.done():
                    future.set_result(reply)

    # --- inference (the one inference thread) ---------------------------------------------------------------------

    def _release(self, conn: _Connection) -> None:
        close = getattr(conn.policy, "close", None)
        if conn.policy is not self._proto and not self._shared and callable(close):
            try:
                close()
            except Exception:
                log.exception("closing the policy of a connection failed")

    def _new_policy(self):
        if self._shared:
            return copy.copy(self._proto)
        if self._proto_free:
            self._proto_free = False
            return self._proto
        return load_policy(self.spec, self.suite, self.codec, **self._decoding)

    def _task(self, fields) -> TaskInfo:
        if not isinstance(fields, dict) or set(fields) - set(_TASK_FIELDS):
            got = sorted(fields) if isinstance(fields, dict) else type(fields).__name__
            raise ServeError(f"request {TASK_KEY}: expected a map with some of {list(_TASK_FIELDS)}, received {got}")
        t = {**self.default_task, **({} if "task_id" not in fields else {"task": None}), **fields}
        if t["suite"] != self.suite.name:
            raise ServeError(f"request {TASK_KEY}: suite {t['suite']!r}, but this server serves {self.suite.name!r}")
        for key in ("task_id", "seed", "action_dim"):
            if isinstance(t[key], bool) or not isinstance(t[key], (int, np.integer)) or t[key] < 0:
                raise ServeError(f"request {TASK_KEY}: {key}: expected an integer >= 0, received {t[key]!r}")
        self.suite.check_task(int(t["task_id"]))
        if t["task"] is None:
            t["task"] = self.suite.tasks[int(t["task_id"])]
        if t["options"] is not None and not isinstance(t["options"], dict):
            raise ServeError(f"request {TASK_KEY}: options: expected a map or nil, received {t['options']!r:.60}")
        bounds = {k: None if t[k] is None else tuple(float(x) for x in np.asarray(t[k], float).ravel())
                  for k in ("action_low", "action_high")}
        return TaskInfo(str(t["suite"]), int(t["task_id"]), str(t["task"]), int(t["seed"]), int(t["action_dim"]),
                        options=t["options"], **bounds)

    def _prepare(self, conn: _Connection, request: dict):
        task = request.pop(TASK_KEY, None)
        observation = request.pop(OBSERVATION_KEY) if OBSERVATION_KEY in request else request
        task = None if task is None and conn.was_reset else self._task(self.default_task if task is None else task)
        if conn.policy is None:
            conn.policy = self._new_policy()
        if task is not None:
            conn.policy.reset(task)
            conn.was_reset = True
        return observation

    def _one(self, conn: _Connection, observation):
        return _next_chunk(conn.policy, observation, self.codec, self.dataset, self.dim, self.spec)

    def _token_batch(self, observations: list) -> list:
        """The reference VLA's ``act_batch``: one forward pass for the batch, each row's chunk as its ``act``."""
        return [check_chunk(c, self.dim, self.spec) for c in self._proto.act_batch(observations)]

    def _infer(self, batch: list) -> list:
        t0 = time.perf_counter()
        out, ready = [None] * len(batch), []
        for i, (conn, request) in enumerate(batch):
            try:
                ready.append((i, conn, self._prepare(conn, request)))
            except Exception as exc:
                out[i] = exc
        chunks = None
        if self.batched and len(ready) > 1:
            try:
                chunks = self._token_batch([obs for _, _, obs in ready])
            except Exception:   # one bad observation: each request on its own, so that only it gets the error
                chunks = None
        for j, (i, conn, obs) in enumerate(ready):
            try:
                out[i] = chunks[j] if chunks is not None else self._one(conn, obs)
            except Exception as exc:
                out[i] = exc
        timing = {"infer_ms": 1000 * (time.perf_counter() - t0), "batch_size": len(batch)}
        replies = []
        for result in out:
            if isinstance(result, BaseException):
                if not isinstance(result, DSDBenchError):   # one line; the traceback at DEBUG (serve --debug)
                    log.error("policy %r raised on a request, answered %r", self.spec, _one_line(result))
                    log.debug("the traceback of policy %r", self.spec, exc_info=result)
                replies.append(_one_line(result))
            else:
                replies.append(packb({"actions": result, "server_timing": timing}))
        return replies
