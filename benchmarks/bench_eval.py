"""Harness speed, in one run: the harness loop against the env's own rate, and throughput per backend and workers.

Run:

* ``MUJOCO_GL=egl python benchmarks/bench_eval.py --vs-env --policy CKPT_DIR [--suite libero-spatial]
  [--episodes 48] [--tasks 0] [--decode argmax] [--repeats 1]``: one run of the harness
  (``dsd_bench.harness.runner.run``, one worker, in this process) plays the episodes while every env it
  makes is wrapped in a timer of ``reset`` and ``step``. The ratio is the time inside the env over the run's
  wall time, i.e. the harness's steps/s over the env's own steps/s on the very same states (issue 30's
  target: >= 0.8 with the reference policy). Everything else the run does - loading the policy, its forward
  passes (one per step at which the side-by-side episodes need chunks,
  :data:`dsd_bench.harness.workers.EPISODE_SLOTS`), decoding, clipping, records, scoring - is the harness's
  overhead.
* ``python benchmarks/bench_eval.py [--episodes 64] [--image-size 64] [--suite lighttrack] [--policy scripted]
  [--backends process ray]``: episodes per minute with 1 and 2 workers, process and Ray backends. Every run
  evaluates the same episodes (same seeds) and the script checks that their records are identical; the
  ratios are against ``--backend process --workers 1`` (target >= 1.7x for 2 process workers on 2 cores).
  A policy with ``act_batch`` plays its episodes side by side on both backends (a Ray call carries a batch of
  up to ``EPISODE_SLOTS`` episodes, :mod:`dsd_bench.harness.ray_backend`); the scripted default has none.
  Ray is started once before the timing (as a running cluster would be); each timed Ray run includes
  starting its actors, as each process run includes starting its worker processes.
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
from dsd_bench.harness.records import episode_key, read_records  # noqa: E402
from dsd_bench.harness.runner import Execution, RunConfig, run  # noqa: E402
from dsd_bench.suites.suite import get_suite  # noqa: E402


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


def run_inside_env(config: RunConfig, out: Path) -> tuple[float, float, int]:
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


def vs_env(args) -> None:
    config = RunConfig(args.suite, args.policy, episodes=args.episodes, tasks=args.tasks, decode=args.decode)
    with tempfile.TemporaryDirectory() as tmp:
        run(RunConfig(args.suite, args.policy, episodes=1, tasks=args.tasks[:1], decode=args.decode),
            Path(tmp) / "warm-up", execution=Execution(progress=False, log=lambda *a: None))
        print(f"suite {args.suite}, policy {args.policy}, {args.episodes} episodes x tasks {args.tasks}, "
              f"decode {args.decode}, one worker in this process")
        for i in range(args.repeats):
            wall, inside, steps = run_inside_env(config, Path(tmp) / f"run-{i}")
            print(f"run {i + 1}: {steps} env steps in {wall:6.2f} s; inside the "
                  f"env {inside:6.2f} s: harness {steps / wall:7.1f} steps/s vs env {steps / inside:7.1f} steps/s, "
                  f"ratio {inside / wall:.2f} (target 0.80)")


def _comparable(out: Path) -> list[dict]:
    records = sorted(read_records(out / "episodes.jsonl"), key=episode_key)
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in records]


def timed_run(suite, policy, episodes, workers, out, backend="process", **env) -> float:
    t0 = time.perf_counter()
    run(RunConfig(suite, policy, episodes=episodes, env_options=env), out,
        execution=Execution(workers=workers, progress=False, backend=backend))
    return time.perf_counter() - t0


def backends(args) -> None:
    env = {"obs_mode": "image", "width": args.image_size, "height": args.image_size} if args.image_size else {}
    scorer = get_suite(args.suite).make_scorer(0)
    if scorer is not None:
        scorer.reference  # build the cached reference outside the timing
    if "ray" in args.backends:
        import ray

        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend in args.backends:
            timed_run(args.suite, args.policy, 2, 1, Path(tmp) / f"warmup-{backend}", backend, **env)
            for n in (1, 2):
                out = Path(tmp) / f"{backend}-{n}"
                times[backend, n] = timed_run(args.suite, args.policy, args.episodes, n, out, backend, **env)
        results = [_comparable(Path(tmp) / f"{b}-{w}") for b, w in times]
        same = all(r == results[0] for r in results)
    obs = f"{args.image_size}x{args.image_size} images" if args.image_size else "state only"
    n_tasks = len(get_suite(args.suite).tasks)
    print(f"suite {args.suite}, policy {args.policy}, {args.episodes} episodes x {n_tasks} task(s), "
          f"observations: {obs}")
    total = args.episodes * n_tasks
    base = next(iter(times.values()))
    for (backend, n), t in times.items():
        print(f"{backend:7s} {n} worker{'s' if n > 1 else ' '}: {60 * total / t:8.1f} episodes/min "
              f"({t:6.2f} s)  {base / t:5.2f}x")
    print(f"records identical (all fields but wall_time_s): {same}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vs-env", action="store_true",
                        help="the harness loop against the env's own rate (one worker; default suite libero-spatial)")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per task (64; --vs-env: 48)")
    parser.add_argument("--suite", default=None, help="lighttrack (--vs-env: libero-spatial)")
    parser.add_argument("--policy", default="scripted", help="a checkpoint directory (dsd-bench train), or scripted")
    parser.add_argument("--tasks", type=int, nargs="+", default=[0], help="--vs-env: the tasks played")
    parser.add_argument("--decode", default="argmax", help="--vs-env: the decoding")
    parser.add_argument("--repeats", type=int, default=1, help="--vs-env: timed runs, each printed")
    parser.add_argument("--image-size", type=int, default=64,
                        help="render the camera at this size every step, as an image policy needs (0: state only)")
    parser.add_argument("--backends", nargs="+", default=["process", "ray"], choices=["process", "ray"])
    args = parser.parse_args(argv)
    if args.vs_env:
        args.suite, args.episodes = args.suite or "libero-spatial", args.episodes or 48
        vs_env(args)
    else:
        args.suite, args.episodes = args.suite or "lighttrack", args.episodes or 64
        backends(args)


if __name__ == "__main__":
    main()
