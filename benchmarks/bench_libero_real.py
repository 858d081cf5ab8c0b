"""Steps/s of the real LIBERO against dsd-bench's LIBERO-style suite on the same task, without and with cameras.

Run (in the LIBERO environment, which has both: see the README's "The real LIBERO benchmark"):
``MUJOCO_GL=egl python benchmarks/bench_libero_real.py [--suite spatial] [--task 0] [--steps 200]
[--image-steps 40] [--repeats 2] [--style-factor 20] [--size 128] [--one-core]``

Both envs play the same physical commands: a fixed stream of small random deltas
(seed 0), given to ``DSD/LIBERO-Real-v0`` as LIBERO's native action and to
``DSD/LIBERO-<Suite>-v0`` as the raw action it stands for (through the real env's
``action_adapter``: 0.05 m and 0.5 rad per unit; LIBERO's rotation vector read as
roll-pitch-yaw, the same at these small angles), from initial state 0, with the
gripper open; the LIBERO-style env plays ``--style-factor`` times as many (the first
of them the real env's), since one of its steps takes a fraction of a millisecond.
Steps are timed without the resets; each reset is timed on its own (the real env's
includes LIBERO's hard reset, which rebuilds its model, and its 10 settle steps).
Rows: no camera (``obs_mode="state"``), the agentview camera, agentview + wrist, at
``--size`` x ``--size``. The ratio is the LIBERO-style suite's steps/s over the real
LIBERO's, measured in the same run (the LIBERO-style rows first, before LIBERO is
imported: see the comment in :func:`main`).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.wrappers.libero_real import libero_adapter  # noqa: E402  (no LIBERO import)

STYLE_IDS = {"spatial": "DSD/LIBERO-Spatial-v0", "object": "DSD/LIBERO-Object-v0", "goal": "DSD/LIBERO-Goal-v0",
             "10": "DSD/LIBERO-Long-v1"}


def commands(n: int) -> np.ndarray:
    """``n`` native LIBERO actions: small random deltas (+-0.2 of the box: 1 cm, 0.1 rad), gripper open."""
    a = np.random.default_rng(0).uniform(-0.2, 0.2, (n, 7))
    a[:, 6] = -1.0
    return a


def timed_env(env_id: str, actions: np.ndarray, **kwargs):
    """``(reset seconds, run)``: ``run()`` plays ``actions`` from a fresh reset that it does not time."""
    env = gym.make(env_id, **kwargs)
    t0 = time.perf_counter()
    env.reset(seed=0, options={"init_state": 0})
    reset_s = time.perf_counter() - t0

    def run():
        t0 = time.perf_counter()
        env.reset(seed=0, options={"init_state": 0})
        paused = time.perf_counter() - t0
        for a in actions:
            env.step(a)
        return paused

    return env, reset_s, run


def steps_per_s(run, n: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        reset = run()
        best = min(best, time.perf_counter() - t0 - reset)
    return n / best


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="spatial", choices=list(STYLE_IDS))
    parser.add_argument("--task", type=int, default=0)
    parser.add_argument("--steps", type=int, default=200, help="env steps for the no-camera timing")
    parser.add_argument("--image-steps", type=int, default=40, help="env steps for each camera timing")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--style-factor", type=int, default=20,
                        help="the LIBERO-style env plays this many times the steps (it is that much faster: its "
                             "timing would otherwise be a few ms); the first steps are the real env's commands")
    parser.add_argument("--size", type=int, default=128, help="image height and width (LIBERO 128, OpenVLA 256)")
    parser.add_argument("--one-core", action="store_true", help="pin the process to one CPU (Linux)")
    args = parser.parse_args(argv)
    if args.one_core and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"suite {args.suite}, task {args.task}; CPUs available to this process: {cpus}; load average {load:.1f}")
    print("\n| what | real LIBERO steps/s | LIBERO-style steps/s | style / real | reset s (real / style) |")
    print("|---|---|---|---|---|")
    size = dict(width=args.size, height=args.size)
    rows = [("no camera", args.steps, dict(obs_mode="state")),
            (f"agentview {args.size}x{args.size}", args.image_steps, dict(obs_mode="image", cameras=("agentview",),
                                                                         **size)),
            (f"agentview + wrist {args.size}x{args.size}", args.image_steps, dict(obs_mode="image", **size))]
    # the LIBERO-style rows first: once robosuite has made its EGL context in a process, the LIBERO-style
    # renderer of the same process runs several times faster (seen here), which is no figure of either alone
    style = {}
    for label, n, kwargs in rows:
        raw = libero_adapter().to_raw(commands(n * args.style_factor))
        env, reset_s, run = timed_env(STYLE_IDS[args.suite], raw, task_id=args.task, max_steps=len(raw), **kwargs)
        style[label] = steps_per_s(run, len(raw), args.repeats), reset_s
        env.close()
    for label, n, kwargs in rows:
        env, reset_s, run = timed_env("DSD/LIBERO-Real-v0", commands(n * args.style_factor)[:n], suite=args.suite,
                                      task_id=args.task, max_steps=n, **kwargs)
        r, (s, style_reset) = steps_per_s(run, n, args.repeats), style[label]
        print(f"| {label} | {r:,.1f} | {s:,.0f} | {s / r:,.0f}x | {reset_s:.1f} / {style_reset:.3f} |")
        env.close()


if __name__ == "__main__":
    main()
