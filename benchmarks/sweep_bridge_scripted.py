"""Success of the Bridge-like scripted policy over each task's 25 initial configurations.

    MUJOCO_GL=egl .venv/bin/python benchmarks/sweep_bridge_scripted.py [--speed 0.04]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym

import dsd_bench  # noqa: F401
from dsd_bench.experts.bridge import BridgeScriptedPolicy
from dsd_bench.envs.bridge_tasks import BRIDGE_TASKS, N_INIT_STATES
from dsd_bench.experts.protocol import TaskInfo


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--speed", type=float, default=0.04)
    ap.add_argument("--tasks", type=int, nargs="*", default=list(range(len(BRIDGE_TASKS))))
    args = ap.parse_args()
    for task_id in args.tasks:
        t0 = time.time()
        env = gym.make("DSD/Bridge-v0", task_id=task_id, obs_mode="state")
        policy = BridgeScriptedPolicy(args.speed)
        fails = []
        for i in range(N_INIT_STATES):
            policy.reset(TaskInfo("bridge", task_id, BRIDGE_TASKS[task_id].instruction, seed=i))
            obs, info = env.reset(options={"init_state": i})
            truncated = False
            while not truncated:
                obs, _, _, truncated, info = env.step(policy.act(obs)[0])
            if not info["is_success"]:
                fails.append((i, info["checks"]))
        env.close()
        ok = N_INIT_STATES - len(fails)
        print(f"task {task_id} {BRIDGE_TASKS[task_id].name:9s} {ok}/{N_INIT_STATES} = {ok / N_INIT_STATES:.0%} "
              f"({time.time() - t0:.1f} s) failures: {fails}", flush=True)


if __name__ == "__main__":
    main()
