"""``--latency measured``: a served policy's round trip, timed before the first episode, as control steps.

``dsd-bench run --policy ws://HOST:PORT --latency measured`` times the served policy before anything is written:
on the connection that told the run its settings (so the connect and its metadata are not counted), it asks for
:data:`WARMUP_CALLS` chunks untimed (the server builds and resets this connection's policy on the first), then
:data:`TIMED_CALLS` timed ones. Each call sends a real observation: the first planned episode's env (the run's env
options, the policy's own overrides) is reset with that episode's seed and stepped with the first action of each
returned chunk, so the observations are those the policy sees at the start of an episode. A round trip is the
wall time of one ``act`` call in this process: encoding, the network both ways, the server's inference, decoding.

The latency is ``K = ceil(median round trip s * control_hz)`` (:func:`steps_of`), at the suite's control rate
(its :class:`~dsd_bench.actions.spec.ActionSpec`'s ``control_hz``). The median, so that one call slowed by the
machine does not move K; rounded **up**, because the env takes one action per control tick: a chunk ready a
fraction of a step after the tick at which it was asked first acts at the next tick. Rounding down or to the
nearest would credit the policy with time it did not have; a round trip of exactly ``K`` steps gives ``K``.
So a served policy is never at ``K = 0``, the synchronous protocol, which stops the env's clock while the
policy thinks.

The run records the resolved K as its ``latency`` (``run.json``, the settings hash, every record) and the
measurement as ``latency_measured`` in ``run.json``: ``round_trip_s`` (the median, in microseconds' precision, what
K is computed from), ``round_trips_s`` (every timed call), ``warmup_calls``, ``calls``, ``control_hz`` and
``rule``. ``dsd-bench run --latency K`` plays the same K again (a run of its own: its ``run.json`` has no
measurement); ``--resume`` with ``--latency measured`` keeps the recorded K and measures nothing; ``leaderboard
verify`` replays the recorded K.

What ``measured`` does not cover, each refused in one line naming what was received and what is expected: a policy
that runs in this process (``scripted``, a checkpoint, ``module:factory``): its call time depends on where the
workers run (this machine's processes, Ray actors elsewhere) and on what shares their CPU, so the probe in this
process would time another call than the episodes make; time it there and give ``--latency K``. A ``--shard``:
each shard would measure its own K; measure once (an unsharded run) and give every shard that ``--latency K``.
The round trip is that of one client alone, before the workers connect (a server that batches several workers'
requests may answer them later).

>>> steps_of(0.0, 20), steps_of(0.05, 20), steps_of(0.0501, 20), steps_of(0.26, 5.0)
(0, 1, 2, 2)
>>> from itertools import count
>>> ticks = count()
>>> clock = lambda: next(ticks) * 0.03   # every call takes 0.03 s
>>> times = time_round_trips(lambda obs: obs, 0.0, lambda reply: reply, calls=3, warmup=1, clock=clock)
>>> measurement(times, 20.0, warmup=1)
{'round_trip_s': 0.03, 'round_trips_s': [0.03, 0.03, 0.03], 'warmup_calls': 1, 'calls': 3, 'control_hz': 20.0, \
'rule': 'ceil(round_trip_s * control_hz)'}
"""

from __future__ import annotations

import math
import time

import numpy as np

from dsd_bench.harness.run_config import RUN_FILE, EPISODES_FILE, RunConfigError
from dsd_bench.harness.timing import check_latency

__all__ = ["MEASURED", "WARMUP_CALLS", "TIMED_CALLS", "RULE", "steps_of", "check_run_latency", "check_measurement",
           "time_round_trips", "measurement", "resolve_latency", "suite_control_hz"]

MEASURED = "measured"
WARMUP_CALLS = 2
"""untimed calls before the timed ones: the first builds and resets the connection's policy on the server"""
TIMED_CALLS = 9
"""timed calls; their median is the round trip (odd: the median is one measured call)"""
RULE = "ceil(round_trip_s * control_hz)"
_KEYS = ("round_trip_s", "round_trips_s", "warmup_calls", "calls", "control_hz", "rule")


def steps_of(round_trip_s: float, control_hz: float) -> int:
    """Control steps a chunk that takes ``round_trip_s`` seconds arrives late: ``ceil(round_trip_s * control_hz)``
    (see the module docstring for why up)."""
    return int(math.ceil(round_trip_s * control_hz))


def check_run_latency(latency):
    """A run's ``latency``: :data:`MEASURED`, or a whole number of control steps >= 0."""
    if latency == MEASURED:
        return MEASURED
    try:
        return check_latency(latency)
    except ValueError as exc:
        raise type(exc)(f"{exc.args[0]}, or {MEASURED!r} (a served policy's round trip)") from None


def check_measurement(measured, latency, control_hz) -> dict | None:
    """``latency_measured`` as recorded (``None``: the latency was given), checked against the ``latency`` it chose
    and the suite's ``control_hz``."""
    if measured is None:
        return None
    where = "latency_measured (the round trip that chose the latency)"
    if not isinstance(measured, dict) or sorted(measured) != sorted(_KEYS):
        got = sorted(measured) if isinstance(measured, dict) else type(measured).__name__
        raise RunConfigError(f"{where}: expected keys {list(_KEYS)}, received {got}")
    rtt, hz = measured["round_trip_s"], measured["control_hz"]
    if isinstance(rtt, bool) or not isinstance(rtt, (int, float)) or not math.isfinite(rtt) or rtt < 0:
        raise RunConfigError(f"{where}: round_trip_s: expected seconds >= 0, received {rtt!r}")
    if hz != control_hz or measured["rule"] != RULE:
        raise RunConfigError(f"{where}: expected the suite's control rate {control_hz} Hz and rule {RULE!r}, received "
                             f"{hz!r} Hz and {measured['rule']!r}")
    if latency != steps_of(rtt, hz):
        raise RunConfigError(f"{where}: a round trip of {rtt} s at {hz} Hz is {steps_of(rtt, hz)} control steps, "
                             f"received latency {latency!r}")
    return dict(measured)


def time_round_trips(act, observation, step, *, calls: int = TIMED_CALLS, warmup: int = WARMUP_CALLS,
                     clock=time.perf_counter) -> list[float]:
    """The wall times (``clock`` seconds) of the ``calls`` calls ``act(observation)`` that follow ``warmup`` untimed
    ones; each call's observation after the first is ``step(reply)`` of the one before."""
    times = []
    for i in range(warmup + calls):
        start = clock()
        reply = act(observation)
        elapsed = clock() - start
        if i >= warmup:
            times.append(elapsed)
        observation = step(reply)
    return times


def measurement(times: list, control_hz: float, *, warmup: int = WARMUP_CALLS) -> dict:
    """The ``latency_measured`` record of the timed round trips ``times`` (seconds, rounded to microseconds; the
    median is what K is computed from)."""
    rounded = [round(float(t), 6) for t in times]
    return {"round_trip_s": round(float(np.median(rounded)), 6), "round_trips_s": rounded, "warmup_calls": warmup,
            "calls": len(rounded), "control_hz": float(control_hz), "rule": RULE}


def _stepper(env, task):
    """``step(reply)`` of :func:`time_round_trips` for the episode ``task``: ``env`` stepped with the first action of
    the chunk sent back (reset again where the episode ends)."""
    space = env.action_space

    def step(reply):
        action = np.asarray(reply, np.float64).reshape(-1, *space.shape)[0]
        obs, _, terminated, truncated, _ = env.step(np.clip(action, space.low, space.high))
        return env.reset(seed=task.seed, options=task.options)[0] if terminated or truncated else obs

    return step


def _recorded(out) -> dict | None:
    from dsd_bench.harness.records import read_settings

    return read_settings(out / RUN_FILE) if (out / RUN_FILE).exists() else None


def suite_control_hz(suite) -> float:
    """The control steps per second of ``suite`` (its action spec's ``control_hz``), else :class:`RunConfigError`."""
    hz = getattr(getattr(suite, "action_spec", None), "control_hz", None)
    if hz is None:
        raise RunConfigError(f"--latency measured: suite {suite.name!r} declares no control rate (its ActionSpec's "
                             "control_hz); expected one to convert the round trip to control steps: give --latency K")
    return float(hz)


def resolve_latency(config, out, resume: bool, *, probe, first, env_options: dict, log):
    """The config a run plays under: ``config`` itself, or, for ``latency="measured"``, with the K measured of the
    served ``probe`` (``None``: the policy runs in this process) on the episode ``first = (task_id, episode,
    seed)``, or on ``--resume`` the K ``run.json`` recorded; refuses what the module docstring lists."""
    import dataclasses

    from dsd_bench.harness.workers import task_info
    from dsd_bench.suites.suite import get_suite

    recorded = _recorded(out) if resume else None
    measured_before = recorded is not None and "latency_measured" in recorded
    if config.latency != MEASURED:
        if measured_before and config.latency_measured is None:
            raise RunConfigError(f"{out / RUN_FILE}: --resume with --latency {config.latency} of a run whose latency "
                                 f"was measured (K = {recorded.get('latency')}): expected --latency measured, which "
                                 "keeps that K")
        return config
    if probe is None:
        raise RunConfigError(f"--latency measured: expected a served policy (--policy ws://HOST:PORT), whose round "
                             f"trip is timed; received --policy {config.policy!r}, which runs in this process: time "
                             "it there and give --latency K")
    if config.shard is not None:
        raise RunConfigError(f"--latency measured with --shard {config.shard}: each shard would measure its own K; "
                             "expected one measurement: an unsharded run with --latency measured (--episodes 1 will "
                             "do), then every shard with the --latency K its run.json records")
    episodes = out / EPISODES_FILE
    if recorded is not None or (resume and episodes.exists() and episodes.stat().st_size > 0):
        if not measured_before:
            given = "no run.json" if recorded is None else f"run.json's latency {recorded.get('latency', 0)}"
            raise RunConfigError(f"{out}: --resume with --latency measured of a run whose latency was not measured "
                                 f"({given}): expected the --latency K it was played with")
        log(f"{out / RUN_FILE}: --resume keeps the measured latency K = {recorded['latency']} (round trip "
            f"{recorded['latency_measured']['round_trip_s']} s); nothing is measured again")
        return dataclasses.replace(config, latency=recorded["latency"], latency_measured=recorded["latency_measured"])
    suite = get_suite(config.suite)
    hz = suite_control_hz(suite)
    env = suite.make_env(first[0], **env_options)
    try:
        task = task_info(suite, first, env.action_space)
        probe.reset(task)
        observation = env.reset(seed=task.seed, options=task.options)[0]
        measured = measurement(time_round_trips(probe.act, observation, _stepper(env, task)), hz)
    finally:
        env.close()
    k = steps_of(measured["round_trip_s"], hz)
    log(f"--latency measured: the policy server answers in {measured['round_trip_s'] * 1e3:.1f} ms (median of "
        f"{measured['calls']} calls after {measured['warmup_calls']} untimed) -> K = {k} control steps at {hz:g} Hz "
        f"({RULE}); --latency {k} plays the same K")
    return dataclasses.replace(config, latency=k, latency_measured=measured)
