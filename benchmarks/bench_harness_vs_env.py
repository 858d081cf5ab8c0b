"""The harness loop against the env's own rate: of a run's wall time, how much is spent inside the env.

Run: ``MUJOCO_GL=egl python benchmarks/bench_harness_vs_env.py --policy CKPT_DIR [--suite libero-spatial]
[--episodes 48] [--tasks 0]``

One run of the harness (``dsd_bench.harness.runner.run``, one worker, in this process) plays the episodes while
every env it makes is wrapped in a timer of ``reset`` and ``step``; the ratio is the time inside the env over the
run's wall time, i.e. the harness's steps/s over the env's own steps/s on the very same states (issue 30's target:
>= 0.8 with the reference policy). Everything else the run does - loading the policy, its forward passes (one per
step at which the side-by-side episodes need chunks, :data:`dsd_bench.harness.workers.EPISODE_SLOTS`), decoding,
clipping, records, scoring - is the harness's overhead. ``--repeats`` runs it again and prints each.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402

from dsd_bench.harness import workers  # noqa: E402
from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.runner import run  # noqa: E402


class _Timed(gym.Wrapper):
    spent = 0.0
    steps = 0

    def reset(self, **kw):
        t0 = time.perf_counter()
        try:
            return self.env.reset(**kw)
        finally:
            _Timed.spent += time.perf_counter() - t0

    def step(self, action):
        t0 = time.perf_counter()
        try:
            return self.env.step(action)
        finally:
            _Timed.spent += time.perf_counter() - t0
            _Timed.steps += 1


def timed_run(config: RunConfig, out: Path) -> tuple[float, float, int]:
    """``(wall s, s inside the env, env steps)`` of one harness run of ``config``."""
    make_env = workers.EpisodeSpec.make_env
    workers.EpisodeSpec.make_env = lambda self, task_id: _Timed(make_env(self, task_id))
    _Timed.spent, _Timed.steps = 0.0, 0
    try:
        t0 = time.perf_counter()
        run(config, out, execution=Execution(progress=False, log=lambda *a: None))
        return time.perf_counter() - t0, _Timed.spent, _Timed.steps
    finally:
        workers.EpisodeSpec.make_env = make_env


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="a checkpoint directory (dsd-bench train), or scripted")
    parser.add_argument("--suite", default="libero-spatial")
    parser.add_argument("--episodes", type=int, default=48, help="episodes per task")
    parser.add_argument("--tasks", type=int, nargs="+", default=[0])
    parser.add_argument("--decode", default="argmax")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    config = RunConfig(args.suite, args.policy, episodes=args.episodes, tasks=args.tasks, decode=args.decode)
    with tempfile.TemporaryDirectory() as tmp:
        run(RunConfig(args.suite, args.policy, episodes=1, tasks=args.tasks[:1], decode=args.decode),
            Path(tmp) / "warm-up", execution=Execution(progress=False, log=lambda *a: None))
        print(f"suite {args.suite}, policy {args.policy}, {args.episodes} episodes x tasks {args.tasks}, "
              f"decode {args.decode}, one worker in this process")
        for i in range(args.repeats):
            wall, inside, steps = timed_run(config, Path(tmp) / f"run-{i}")
            print(f"run {i + 1}: {steps} env steps in {wall:6.2f} s; inside the "
                  f"env {inside:6.2f} s: harness {steps / wall:7.1f} steps/s vs env {steps / inside:7.1f} steps/s, "
                  f"ratio {inside / wall:.2f} (target 0.80)")


if __name__ == "__main__":
    main()
