"""Speed of ``DSD/Bridge-v0`` (no camera, one 128 x 128 camera) and of the oxe5 mixture's demo generation.

Run: ``MUJOCO_GL=egl python benchmarks/bench_bridge_like.py [--task 0] [--steps 600] [--image-steps 120]
[--episodes 8] [--repeats 3]``

Drives the env with the scripted policy (resets included) and reports env steps/s
(one step = 0.2 s of simulated time: 40 substeps of 5 ms) with ``obs_mode="state"``
and with the ``3rd_view`` camera; then generates the five-dataset mixture
(:func:`dsd_bench.demos.mixture.generate_mixture`, ``--episodes`` tries per dataset,
Minari writing included) and reports stored transitions/s.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.experts.bridge import BridgeScriptedPolicy  # noqa: E402
from dsd_bench.experts.protocol import TaskInfo  # noqa: E402

from _timing import best_of  # noqa: E402  (the script's folder is on sys.path)


def env_rate(task_id: int, n: int, repeats: int, **kwargs) -> float:
    env = gym.make("DSD/Bridge-v0", task_id=task_id, **kwargs)
    policy = BridgeScriptedPolicy()

    def run():
        episode = 0
        policy.reset(TaskInfo("bridge", task_id, "", seed=0))
        obs, _ = env.reset(options={"init_state": 0})
        for _ in range(n):
            obs, _, term, trunc, _ = env.step(policy.act(obs)[0])
            if term or trunc:
                episode += 1
                policy.reset(TaskInfo("bridge", task_id, "", seed=episode))
                obs, _ = env.reset(options={"init_state": episode % 25})

    env.reset(options={"init_state": 0})  # init states generated outside the timing
    rate = n / best_of(run, repeats)
    env.close()
    return rate


def mixture_rate(episodes: int) -> tuple[float, int, float]:
    import json

    from dsd_bench.demos.mixture import generate_mixture

    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        result = generate_mixture(out, episodes=episodes)
        dt = time.perf_counter() - t0
        n = sum(json.loads((p / "dataset_statistics.json").read_text())[name]["num_transitions"]
                for name, (p, _, _) in result.items())
    return n / dt, n, dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", type=int, default=0)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--image-steps", type=int, default=120)
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    state = env_rate(args.task, args.steps, args.repeats, obs_mode="state")
    image = env_rate(args.task, args.image_steps, args.repeats, width=128, height=128)
    print(f"DSD/Bridge-v0 task {args.task}: {state:,.0f} steps/s (state), {image:,.0f} steps/s (3rd_view 128x128); "
          f"x{state * 0.2:,.0f} / x{image * 0.2:,.0f} real time at 5 Hz")
    rate, n, dt = mixture_rate(args.episodes)
    print(f"oxe5 mixture ({args.episodes} episodes per dataset): {n} transitions in {dt:.1f} s = {rate:,.0f} "
          "transitions/s (rollouts + Minari writing)")


if __name__ == "__main__":
    main()
