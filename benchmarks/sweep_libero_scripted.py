"""Scripted-policy sweep over the LIBERO-style suites: success per task over its fixed initial states.

    MUJOCO_GL=egl python benchmarks/sweep_libero_scripted.py [--suites spatial object goal long]
        [--tasks 0 1 ...] [--states 50] [--json out.json]

Runs :mod:`dsd_bench.experts.libero` in ``obs_mode="state"`` on init states
``0 .. states-1`` of every task and prints success %, mean steps of the successes, and
the failed init states. The bar: every task >= 90 % of its 50 initial states. ``long`` is
``DSD/LIBERO-Long-v1`` (LIBERO-10); ``long-v0`` the deprecated Long-v0 suite.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import dsd_bench  # noqa: F401
from dsd_bench.envs.libero_tasks import N_INIT_STATES, SUITE_ENV_IDS as IDS
from dsd_bench.experts.libero import ScriptedLiberoPolicy
from dsd_bench.experts.protocol import TaskInfo

DEFAULT_SUITES = ["spatial", "object", "goal", "long"]


def run_task(suite: str, task_id: int, states) -> list[tuple[int, bool, int]]:
    env = gym.make(IDS[suite], task_id=task_id, obs_mode="state")
    policy = ScriptedLiberoPolicy(suite)
    out = []
    for i in states:
        policy.reset(TaskInfo(f"libero-{suite}", task_id, "", seed=i))
        obs, info = env.reset(options={"init_state": i})
        for t in range(10_000):
            obs, _, terminated, truncated, info = env.step(policy.act(obs)[0])
            if terminated or truncated:
                break
        out.append((i, bool(info["is_success"]), t + 1))
    env.close()
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suites", nargs="+", default=DEFAULT_SUITES, choices=list(IDS))
    ap.add_argument("--tasks", nargs="+", type=int, default=list(range(10)))
    ap.add_argument("--states", type=int, default=N_INIT_STATES)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    results = {}
    print(f"{'suite':8s} {'task':>4s} {'success':>8s} {'steps':>6s}  failed init states   (env ids: "
          f"{', '.join(IDS[s] for s in args.suites)})")
    for suite in args.suites:
        rates = []
        for task_id in args.tasks:
            t0 = time.perf_counter()
            rows = run_task(suite, task_id, range(args.states))
            ok = [r for r in rows if r[1]]
            rate = 100 * len(ok) / len(rows)
            rates.append(rate)
            steps = np.mean([r[2] for r in ok]) if ok else float("nan")
            failed = [r[0] for r in rows if not r[1]]
            results[f"{suite}/{task_id}"] = {"success": rate, "mean_steps": steps, "failed": failed}
            print(f"{suite:8s} {task_id:4d} {rate:7.1f}% {steps:6.0f}  {failed}  ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
        print(f"{suite:8s} mean {np.mean(rates):7.1f}%  min {min(rates):.1f}%", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return results


if __name__ == "__main__":
    main()
