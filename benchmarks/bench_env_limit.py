"""Env step against its physics limit: LIBERO-Spatial task 0 and LightTrack, state observations, in one run.

Run: ``MUJOCO_GL=egl python benchmarks/bench_env_limit.py [--steps 2000] [--repeats 5] [--envs libero lighttrack]``

For each env (made as the harness makes it, ``get_suite(name).make_env(0)``, whose
``env_kwargs`` give ``obs_mode="state"``) the script first records a fixed action
sequence: the suite's scripted expert played closed-loop for ``--steps`` env steps
(resetting at each episode end with the harness's seeds / ``init_state``). The timed
runs then replay that sequence open-loop, reset excluded from the timing, so every
repeat steps the same trajectory and no policy time is counted. Per repeat, interleaved:

* ``env``: ``env.step`` through ``gym.make``'s wrappers (as the harness calls it);
* ``unwrapped``: ``env.unwrapped.step`` (the env's own overhead, without Gymnasium's
  ``OrderEnforcing`` / ``PassiveEnvChecker``);
* ``physics (free)``: ``mujoco.mj_step(model, data, nstep=S * steps)`` on the env's own
  ``model``/``data`` from the first episode's reset state (the issue's definition), in
  mj_step/s divided by ``S``, the env's substeps per control step;
* ``physics (replay)``: the same states the env visited (``mj_getState``
  ``mjSTATE_INTEGRATION`` before each env step, with the ctrl that step's action set,
  read after it), each restored with ``mj_setState`` and stepped ``S`` substeps: the
  physics of the trajectory itself, contacts and moving arm included (what the env's
  own ``mj_step`` calls cost; until 2026-12-23 the states kept the previous step's
  ctrl, a slightly cheaper trajectory).

``S`` = 10 for both (20 Hz control, 5 ms timestep: ``dsd_bench.envs.libero_scene._SUBSTEPS``,
``dsd_bench.envs.light_track._SUBSTEPS``). Printed: medians over repeats of each rate,
and the median of the per-repeat ratio ``env / physics (free)`` beside the issue-30
target (>= 0.8 LIBERO-style, >= 0.5 LightTrack), then, from an untimed pass, the mean
contacts (``data.ncon``) and solver iterations (``data.solver_niter[0]``) per substep of
the free run and of the replay, which say why the two physics rates differ. A noisy
machine moves the rates, less so the ratios; never use these timings in a test.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.envs import libero_scene, light_track  # noqa: E402
from dsd_bench.harness.runner import episode_seeds  # noqa: E402
from dsd_bench.suites.suite import get_suite  # noqa: E402
from dsd_bench.harness.workers import task_info  # noqa: E402

#: name -> (suite, substeps per control step, issue-30 target of env / physics)
ENVS = {
    "libero": ("libero-spatial", libero_scene._SUBSTEPS, 0.8),
    "lighttrack": ("lighttrack", light_track._SUBSTEPS, 0.5),
}
_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
_BEFORE_CTRL = (mujoco.mjtState.mjSTATE_TIME | mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL
                | mujoco.mjtState.mjSTATE_ACT | mujoco.mjtState.mjSTATE_WARMSTART)


def record(suite, env, n_steps: int):
    """Play the scripted expert for ``n_steps`` env steps: ``[(reset kwargs, actions)]`` and the visited states."""
    policy = suite.make_scripted_policy()
    space = env.action_space
    m, d = env.unwrapped.model, env.unwrapped.data
    seeds = episode_seeds(0, 0, 10_000)
    episodes, states = [], []
    # mj_getState writes its elements in mjtState bit order: time, qpos, qvel, act, warm start, then ctrl
    ctrl_at = mujoco.mj_stateSize(m, _BEFORE_CTRL)
    episode, steps = 0, 0
    while steps < n_steps:
        task = task_info(suite, (0, episode, seeds[episode]), space)
        policy.reset(task)
        kw = {"seed": task.seed, "options": task.options}
        obs, _ = env.reset(**kw)
        actions, queue, done = [], [], False
        while not done and steps < n_steps:
            if not queue:
                queue = list(np.asarray(policy.act(obs), np.float64).reshape(-1, space.shape[0]))
            a = np.clip(queue.pop(0), space.low, space.high)
            state = np.empty(mujoco.mj_stateSize(m, _SPEC))
            mujoco.mj_getState(m, d, state, _SPEC)
            states.append(state)
            obs, _, term, trunc, _ = env.step(a)
            state[ctrl_at:ctrl_at + m.nu] = d.ctrl  # the ctrl this step's physics ran with
            actions.append(a)
            steps += 1
            done = term or trunc
        episodes.append((kw, actions))
        episode += 1
    return episodes, states


def time_env(env, episodes) -> float:
    """Env steps/s replaying ``episodes`` (reset excluded)."""
    total, n = 0.0, 0
    for kw, actions in episodes:
        env.reset(**kw)
        step = env.step
        t0 = time.perf_counter()
        for a in actions:
            step(a)
        total += time.perf_counter() - t0
        n += len(actions)
    return n / total


def time_physics_free(env, kw, n_steps: int, substeps: int) -> float:
    """Control steps/s of bare physics: mj_step/s on the env's model/data (from ``reset(**kw)``) / ``substeps``."""
    env.reset(**kw)
    m, d = env.unwrapped.model, env.unwrapped.data
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=substeps * n_steps)
    return n_steps / (time.perf_counter() - t0)


def time_physics_replay(env, states, substeps: int) -> float:
    """Control steps/s of bare physics on the visited states (mj_setState + ``substeps`` mj_steps each)."""
    m, d = env.unwrapped.model, env.unwrapped.data
    set_state, step = mujoco.mj_setState, mujoco.mj_step
    t0 = time.perf_counter()
    for s in states:
        set_state(m, d, s, _SPEC)
        step(m, d, nstep=substeps)
    return len(states) / (time.perf_counter() - t0)


def physics_load(env, kw, states, substeps: int) -> dict:
    """Mean contacts and constraint-solver iterations per substep, free run vs replay (untimed pass).

    Explains the gap between the two physics rates: the scripted trajectory grasps and carries
    objects, so its substeps hold more contacts and need more solver iterations than the resting
    scene that ``physics (free)`` steps.
    """
    m, d = env.unwrapped.model, env.unwrapped.data
    out = {}
    env.reset(**kw)
    ncon, niter = [], []
    for _ in range(substeps * len(states)):
        mujoco.mj_step(m, d)
        ncon.append(d.ncon)
        niter.append(d.solver_niter[0])
    out["free"] = (float(np.mean(ncon)), float(np.mean(niter)))
    ncon, niter = [], []
    for s in states:
        mujoco.mj_setState(m, d, s, _SPEC)
        for _ in range(substeps):
            mujoco.mj_step(m, d)
            ncon.append(d.ncon)
            niter.append(d.solver_niter[0])
    out["replay"] = (float(np.mean(ncon)), float(np.mean(niter)))
    return out


def bench(name: str, n_steps: int, repeats: int) -> dict:
    suite_name, substeps, target = ENVS[name]
    suite = get_suite(suite_name)
    env = suite.make_env(0)
    u = env.unwrapped
    assert abs(u.model.opt.timestep * substeps - 0.05) < 1e-12, "expected 20 Hz control"
    episodes, states = record(suite, env, n_steps)
    mujoco.mj_setState(u.model, u.data, states[-1], _SPEC)
    assert np.array_equal(u.data.ctrl, states[-1][mujoco.mj_stateSize(u.model, _BEFORE_CTRL):][:u.model.nu])
    time_env(env, episodes[:1])  # warm-up
    rates = {"env": [], "unwrapped": [], "physics (free)": [], "physics (replay)": []}
    ratios, ratios_replay = [], []
    for _ in range(repeats):
        rates["env"].append(time_env(env, episodes))
        rates["unwrapped"].append(time_env(u, episodes))
        rates["physics (free)"].append(time_physics_free(env, episodes[0][0], n_steps, substeps))
        rates["physics (replay)"].append(time_physics_replay(env, states, substeps))
        ratios.append(rates["env"][-1] / rates["physics (free)"][-1])
        ratios_replay.append(rates["env"][-1] / rates["physics (replay)"][-1])
    load = physics_load(env, episodes[0][0], states, substeps)
    env.close()
    return {"load": load, "name": f"{suite_name} task 0, obs_mode={u.obs_mode}", "substeps": substeps, "target": target,
            "episodes": len(episodes), "nv": u.model.nv, "ngeom": u.model.ngeom,
            "rates": {k: statistics.median(v) for k, v in rates.items()},
            "ratio": statistics.median(ratios), "ratio_replay": statistics.median(ratios_replay),
            "ratio_range": (min(ratios), max(ratios))}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="env steps per timing (scripted, open-loop replay)")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved repeats; medians are printed")
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=list(ENVS))
    args = parser.parse_args(argv)
    print(f"{time.strftime('%Y-%m-%d')}, {platform.machine()} {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f}, mujoco {mujoco.__version__}; {args.steps} steps x {args.repeats} repeats "
          "(medians)")
    rows = [bench(name, args.steps, args.repeats) for name in args.envs]
    head = (f"{'env':38s} {'S':>2s} {'env st/s':>9s} {'unwrapped':>9s} {'phys free':>9s} {'phys replay':>11s} "
            f"{'ratio':>6s} {'target':>6s} {'(replay)':>8s}")
    print(head)
    for r in rows:
        q = r["rates"]
        print(f"{r['name']:38s} {r['substeps']:2d} {q['env']:9.0f} {q['unwrapped']:9.0f} {q['physics (free)']:9.0f} "
              f"{q['physics (replay)']:11.0f} {r['ratio']:6.2f} {'>=' + str(r['target']):>6s} "
              f"{r['ratio_replay']:8.2f}")
    for r in rows:
        (fc, fi), (rc, ri) = r["load"]["free"], r["load"]["replay"]
        print(f"{r['name']}: per substep, free {fc:.1f} contacts / {fi:.1f} solver iterations; "
              f"replay {rc:.1f} / {ri:.1f}")
    print("physics = mj_step/s on the env's own model/data / S; ratio = env / physics (free), median of per-repeat "
          "ratios (range: " + ", ".join(f"{lo:.2f}-{hi:.2f}" for lo, hi in (r["ratio_range"] for r in rows)) + ")")


if __name__ == "__main__":
    main()
