"""``dsd-bench run --policy ws://HOST:PORT``: play episodes against a policy served by ``dsd-bench serve``.

:class:`RemotePolicy` follows the harness's policy protocol over the wire protocol
of :mod:`dsd_bench.serving.serve` (openpi's ``WebsocketClientPolicy``: a metadata
dict on connect, then one msgpack observation per request, one ``{"actions": (k, D)}``
reply). ``reset(task)`` sends nothing by itself: the episode's task (suite, task,
seed, action bounds, reset options) travels with its first observation under
``"__task__"``, and the server resets this connection's own copy of the policy with
it, so a deterministic policy plays exactly the episodes it plays in process.

The run's settings are the server's: the served policy's spec, requested codec and
decoding (metadata ``"settings"``) go into ``run.json`` and every record, so a served
run's records equal the in-process run's and a run can be resumed against another
address serving the same policy. A server that serves another suite, codec or
decoding than the run asks for is refused (:class:`RemotePolicyError`), and so is a
server that comes back after a lost connection serving another policy.

The served policy's own action conventions (metadata ``action_spec``, an
:class:`~dsd_bench.actions.spec.ActionSpec` dict or nil) become this client's
``action_spec`` attribute, which the harness compares with the suite's before the
first episode (:mod:`dsd_bench.harness.spec_check`); a server whose suite declares
other conventions (``suite_action_spec``) than this process's suite of the same name
is refused.

Failures: connecting retries with backoff (:data:`RETRY_DELAYS`), within one
budget per outage (:data:`RETRY_BUDGET_S`, 30 s): from the first failed attempt
(or the call that lost the connection) until a connection is made again, every
attempt, its timeout and the waits between attempts count against it, across
calls; once it is spent, a call fails at once without trying. A connection that
cannot be made or is lost during a call raises
:class:`~dsd_bench.harness.policies.PolicyCallError` (the episode is replayed from
its start on a new connection, then recorded as failed to run: see
:mod:`dsd_bench.harness.workers`). So a server that goes away for good stops a run
about 30 s later: the harness stops after three episodes in a row fail to run
(:data:`~dsd_bench.harness.runner.MAX_FAILED_IN_A_ROW`). An error reply of the server (the policy raised,
the request was refused) raises :class:`RemotePolicyError` and stops the run, as
the same error would in process. The API key is read from ``$DSD_BENCH_API_KEY``
(never from the command line, which the summary records).
"""

from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from dsd_bench.errors import DSDBenchError
from dsd_bench.harness.extras import require
from dsd_bench.harness.policies import PolicyCallError
from dsd_bench.serving.wire import packb, unpackb

__all__ = ["RemotePolicy", "RemotePolicyError", "API_KEY_ENV", "PROTOCOL", "RETRY_DELAYS", "RETRY_BUDGET_S",
           "CALL_TIMEOUT_S"]

API_KEY_ENV = "DSD_BENCH_API_KEY"
PROTOCOL = "dsd-bench-policy/1"
RETRY_DELAYS = (0.5, 1.0, 2.0, 4.0, 8.0, 8.0)
"""seconds to wait before each further connection attempt of a call (23.5 s in all: a server restart)"""
RETRY_BUDGET_S = 30.0
"""the longest an outage (a server lost, or not reached yet) is retried, over all calls, before calls fail at once"""
_OPEN_TIMEOUT_S = 30.0
CALL_TIMEOUT_S = 300.0
"""how long one call (or the metadata on connect) may take before the connection counts as lost"""
_META_KEYS = ("protocol", "policy", "policy_name", "suite", "codec", "decode", "temperature", "settings",
              "env_overrides")


class RemotePolicyError(DSDBenchError, RuntimeError):
    """A policy server answered with an error, refused the connection, or serves another policy than the run asks."""


def _ws():
    return require("websockets.sync.client", "serve", "--policy ws://... (a served policy)")


class RemotePolicy:
    """The harness policy of a served policy at ``url`` (see the module docstring).

    ``suite``, ``codec``, ``decode``, ``temperature``: what the run asks for, checked
    against the server's metadata (``None``: anything). ``api_key``: default
    ``$DSD_BENCH_API_KEY``. ``retry_delays``, ``retry_budget_s``: default
    :data:`RETRY_DELAYS`, :data:`RETRY_BUDGET_S`. Attributes ``name``, ``codec``, ``decode``,
    ``temperature``, ``env_overrides``, ``settings`` and ``action_spec`` (the served policy's declared
    :class:`~dsd_bench.actions.spec.ActionSpec`, or ``None``) come from the metadata.
    """

    outputs = "actions"

    def __init__(self, url: str, suite=None, codec=None, decode: str | None = None, temperature: float | None = None,
                 api_key: str | None = None, retry_delays=None, retry_budget_s: float | None = None):
        self.url = url
        self.api_key = os.environ.get(API_KEY_ENV) if api_key is None else api_key
        self.retry_delays = RETRY_DELAYS if retry_delays is None else tuple(retry_delays)
        self.retry_budget_s = float(RETRY_BUDGET_S if retry_budget_s is None else retry_budget_s)
        self._conn, self._task, self._task_pending = None, None, False
        self._outage_since = None   # time.monotonic() of the first failure since the last connection made
        self._gave_up = False       # the outage's budget is spent: no further attempt
        meta = self.metadata = self._connect()
        self._check(getattr(suite, "name", suite), getattr(codec, "name", codec), decode, temperature)
        self.action_spec = self._check_specs(getattr(suite, "action_spec", None))
        self.name, self.codec = str(meta["policy_name"]), meta["codec"]
        self.decode, self.temperature = meta["decode"], meta["temperature"]
        self.env_overrides, self.settings = dict(meta["env_overrides"]), dict(meta["settings"])

    # --- the connection --------------------------------------------------------------------------------------

    def _connect(self) -> dict:
        ws = _ws()
        from websockets.exceptions import InvalidStatus, InvalidURI, WebSocketException

        headers = {"Authorization": f"Api-Key {self.api_key}"} if self.api_key else None
        if self._outage_since is None:
            self._outage_since = time.monotonic()
        deadline = self._outage_since + self.retry_budget_s
        attempts, waited, last = 0, 0.0, None
        for delay in (() if self._gave_up else (0.0, *self.retry_delays)):
            if time.monotonic() + delay >= deadline:   # the outage's budget is spent: no further attempt
                self._gave_up = True
                break
            time.sleep(delay)
            attempts, waited = attempts + 1, waited + delay
            timeout = max(1.0, min(_OPEN_TIMEOUT_S, CALL_TIMEOUT_S, deadline - time.monotonic()))
            try:
                conn = ws.connect(self.url, compression=None, max_size=None, additional_headers=headers,
                                  open_timeout=timeout, legacy=True)
            except InvalidURI as exc:
                raise RemotePolicyError(f"--policy {self.url!r}: not a websocket address ({exc}); expected "
                                        "ws://HOST:PORT") from None
            except InvalidStatus as exc:
                status = exc.response.status_code
                if status in (401, 403):
                    raise RemotePolicyError(
                        f"policy server {self.url} refused the connection (HTTP {status}: "
                        f"{exc.response.body.decode(errors='replace').strip()}); set ${API_KEY_ENV} to the key the "
                        "server was started with (--api-key)") from None
                last = exc
                continue
            except (OSError, TimeoutError, WebSocketException) as exc:
                last = exc
                continue
            try:
                meta = unpackb(conn.recv(timeout=timeout))
            except (OSError, TimeoutError, WebSocketException) as exc:
                conn.close()
                last = exc
                continue
            except DSDBenchError:
                conn.close()
                raise
            self._conn, self._outage_since = conn, None
            return self._checked_metadata(meta)
        down, budget = time.monotonic() - self._outage_since, f"{self.retry_budget_s:g} s retry budget"
        why = (f"cannot connect after {attempts} attempts over {waited:.1f} s (last: {type(last).__name__}: {last}); "
               f"unreachable for {down:.1f} s ({budget})" if attempts else
               f"unreachable for {down:.1f} s, past its {budget}: no further attempt")
        raise PolicyCallError(f"policy server {self.url}: {why}; is `dsd-bench serve` running there?")

    def _checked_metadata(self, meta) -> dict:
        if not isinstance(meta, dict) or meta.get("protocol") != PROTOCOL or not all(k in meta for k in _META_KEYS):
            got = sorted(meta) if isinstance(meta, dict) else type(meta).__name__
            raise RemotePolicyError(f"policy server {self.url}: expected the metadata of `dsd-bench serve` "
                                    f"(protocol {PROTOCOL!r}, keys {list(_META_KEYS)}), received {got}")
        return meta

    def _check(self, suite, codec, decode, temperature) -> None:
        meta, settings = self.metadata, self.metadata["settings"]
        served = f"policy server {self.url} serves {meta['policy']!r}"
        if suite is not None and suite != meta["suite"]:
            raise RemotePolicyError(f"{served} on suite {meta['suite']!r}; the run is on {suite!r} (start the server "
                                    f"with --suite {suite})")
        if codec is not None and codec not in (settings.get("codec"), meta["codec"]):
            raise RemotePolicyError(f"{served} with codec {meta['codec']!r}; the run asks for --codec {codec!r} "
                                    "(drop --codec, or start the server with it)")
        if decode not in (None, "argmax", settings.get("decode")):
            raise RemotePolicyError(f"{served} with decode={settings.get('decode')!r}; the run asks for "
                                    f"decode={decode!r} (drop --decode, or start the server with it)")
        if temperature not in (None, 1.0, settings.get("temperature")):
            raise RemotePolicyError(f"{served} with temperature={settings.get('temperature')!r}; the run asks for "
                                    f"temperature={temperature!r} (drop --temperature, or start the server with it)")

    def _check_specs(self, suite_spec):
        """The served policy's declared spec (``None``: none), after checking the server's suite declares what
        this process's suite does."""
        from dsd_bench.actions.spec import ActionSpec

        meta = self.metadata
        try:
            served_suite = None if meta.get("suite_action_spec") is None else ActionSpec.from_dict(
                meta["suite_action_spec"])
            own = None if meta.get("action_spec") is None else ActionSpec.from_dict(meta["action_spec"])
        except DSDBenchError as exc:
            raise RemotePolicyError(f"policy server {self.url}: its metadata's action spec is malformed ({exc})") \
                from None
        if suite_spec is not None and served_suite is not None and served_suite != suite_spec:
            diff = sorted(k for k, v in served_suite.to_dict().items() if suite_spec.to_dict()[k] != v)
            raise RemotePolicyError(f"policy server {self.url}: its suite {meta['suite']!r} declares other action "
                                    f"conventions than this one's ({diff}); expected the same dsd-bench suite on "
                                    "both sides")
        return own

    def _reconnect(self) -> None:
        before = self.metadata
        meta = self._connect()
        if meta["settings"] != before["settings"] or meta["suite"] != before["suite"]:
            self.close()
            raise RemotePolicyError(f"policy server {self.url} came back serving {meta['settings']} on suite "
                                    f"{meta['suite']!r}, not {before['settings']} on {before['suite']!r}: this run's "
                                    "records would mix two policies")

    def close(self) -> None:
        conn, self._conn = self._conn, None
        if conn is not None:
            conn.close()

    # --- the policy protocol ---------------------------------------------------------------------------------

    def reset(self, task) -> None:
        """Remember ``task`` for the next call; reconnect (with backoff) if the connection was lost."""
        self._task, self._task_pending = task, True
        if self._conn is None:
            self._reconnect()

    def act(self, observation) -> np.ndarray:
        """One ``(k, D)`` raw action chunk for ``observation``, computed by the server."""
        from websockets.exceptions import ConnectionClosed, WebSocketException

        if self._conn is None:
            raise PolicyCallError(f"policy server {self.url}: not connected (the connection was lost)")
        request = dict(observation) if isinstance(observation, dict) else {"__observation__": observation}
        if self._task_pending and self._task is not None:
            request["__task__"] = dataclasses.asdict(self._task)
        data = packb(request)
        try:
            self._conn.send(data)
            reply = self._conn.recv(timeout=CALL_TIMEOUT_S)
        except (OSError, TimeoutError, WebSocketException) as exc:
            self.close()
            self._outage_since = time.monotonic()
            rcvd = getattr(exc, "rcvd", None) if isinstance(exc, ConnectionClosed) else None
            if rcvd is not None and rcvd.code == 1009:
                raise RemotePolicyError(f"policy server {self.url} refused a request of {len(data)} bytes as too "
                                        f"big ({rcvd.reason}); start it with a larger --max-message-mb") from None
            raise PolicyCallError(f"policy server {self.url}: connection lost during a call "
                                  f"({type(exc).__name__}: {exc})") from None
        self._task_pending = False
        if isinstance(reply, str):
            raise RemotePolicyError(f"policy server {self.url} answered: {reply}")
        out = unpackb(reply)
        actions = out.get("actions") if isinstance(out, dict) else None
        if not isinstance(actions, np.ndarray):
            raise RemotePolicyError(f"policy server {self.url}: expected a reply {{'actions': array (k, D)}}, "
                                    f"received {sorted(out) if isinstance(out, dict) else type(out).__name__}")
        return actions
