"""Speed of the LIBERO-style envs (no camera, one and two 128 x 128 cameras) against bare physics and LIBERO.

Run: ``MUJOCO_GL=egl python benchmarks/bench_libero_style.py [--suite spatial] [--task 0]
[--steps 3000] [--image-steps 300] [--repeats 3] [--one-core]``

Drives the suite's env (``DSD/LIBERO-{Spatial,Object,Goal}-v0``, ``--suite long``:
``DSD/LIBERO-Long-v1``, ``long-v0``: the deprecated Long-v0) with the scripted policy
(resetting at each episode end; resets are included) and reports env steps per second
with ``obs_mode="state"`` (target >= 1,000 on one core), with the ``agentview`` camera
(target >= 200) and with
``agentview`` + ``wrist`` (target >= 100), each at 128 x 128, shadows off. Baselines in
the same run: the bare physics of the same model (``mj_step`` x 10 substeps, no
controller, no observation); and LIBERO's figures measured on this kind of machine
(``reference/anchors.md``: 65 steps/s without cameras, 5-10 with two), as ratios.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
if "--one-core" in sys.argv:  # one core, one BLAS thread: two would take turns spinning on it (set before numpy)
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402

import dsd_bench  # noqa: E402,F401
from _timing import best_of  # noqa: E402  (the script's folder is on sys.path)
from dsd_bench.envs.libero_tasks import SUITE_ENV_IDS  # noqa: E402
from dsd_bench.experts.libero import ScriptedLiberoPolicy  # noqa: E402
from dsd_bench.experts.protocol import TaskInfo  # noqa: E402

LIBERO_STATE, LIBERO_TWO_CAMERAS = 65.0, 7.5  # steps/s, anchors.md (two cameras: 5-10, midpoint)



def env_steps(suite: str, task_id: int, n: int, **kwargs):
    env = gym.make(SUITE_ENV_IDS[suite], task_id=task_id, **kwargs)
    policy = ScriptedLiberoPolicy(suite)

    def run():
        episode = 0
        policy.reset(TaskInfo(suite, task_id, "", seed=episode))
        obs, _ = env.reset(options={"init_state": 0})
        for _ in range(n):
            obs, _, term, trunc, _ = env.step(policy.act(obs)[0])
            if term or trunc:
                episode += 1
                policy.reset(TaskInfo(suite, task_id, "", seed=episode))
                obs, _ = env.reset(options={"init_state": episode % 50})

    return env, run


def physics_only(suite: str, task_id: int, n: int):
    env = gym.make(SUITE_ENV_IDS[suite], task_id=task_id, obs_mode="state").unwrapped
    env.reset(options={"init_state": 0})

    def run():
        mujoco.mj_step(env.model, env.data, nstep=10 * n)

    return run


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="spatial", choices=list(SUITE_ENV_IDS))
    parser.add_argument("--task", type=int, default=0)
    parser.add_argument("--steps", type=int, default=3000, help="env steps for the no-camera timing")
    parser.add_argument("--image-steps", type=int, default=300, help="env steps for each camera timing")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--one-core", action="store_true",
                        help="pin the process to one CPU (Linux) and use one BLAS thread")
    args = parser.parse_args(argv)
    if args.one_core and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    print(f"suite {args.suite} ({SUITE_ENV_IDS[args.suite]}), task {args.task}; CPUs available to this process: {cpus}")
    print("\n| what | steps/s | target | vs bare physics | vs LIBERO |")
    print("|---|---|---|---|---|")
    t_phys = best_of(physics_only(args.suite, args.task, args.steps), args.repeats) / args.steps
    print(f"| bare physics (mj_step x 10 substeps) | {1 / t_phys:,.0f} | - | 1.00 | - |")
    rows = [("env, obs_mode='state'", args.steps, dict(obs_mode="state"), 1000, LIBERO_STATE),
            ("env, agentview 128x128", args.image_steps, dict(cameras=("agentview",)), 200, None),
            ("env, agentview + wrist 128x128", args.image_steps, dict(cameras=("agentview", "wrist")), 100,
             LIBERO_TWO_CAMERAS)]
    for label, n, kwargs, target, libero in rows:
        env, run = env_steps(args.suite, args.task, n, **kwargs)
        t = best_of(run, args.repeats) / n
        env.close()
        vs = f"{(1 / t) / libero:.0f}x" if libero else "-"
        print(f"| {label} | {1 / t:,.0f} | >= {target:,} | {t_phys / t:.2f} | {vs} |", flush=True)


if __name__ == "__main__":
    main()
