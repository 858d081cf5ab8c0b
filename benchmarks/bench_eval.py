"""Harness throughput: episodes per minute with 1 and 2 workers, process and Ray backends, in one run.

Run: ``python benchmarks/bench_eval.py [--episodes 64] [--image-size 64] [--suite lighttrack] [--policy scripted]
[--backends process ray]``

Every run evaluates the same episodes (same seeds) and the script checks that
their records are identical; the ratios are against ``--backend process --workers 1``
(target >= 1.7x for 2 process workers on 2 cores). Ray is started once before the
timing (as a running cluster would be); each timed Ray run includes starting its
actors, as each process run includes starting its worker processes.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from dsd_bench.harness.records import episode_key, read_records
from dsd_bench.harness.runner import Execution, RunConfig, run
from dsd_bench.suites.suite import get_suite


def _comparable(out: Path) -> list[dict]:
    records = sorted(read_records(out / "episodes.jsonl"), key=episode_key)
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in records]


def timed_run(suite, policy, episodes, workers, out, backend="process", **env) -> float:
    t0 = time.perf_counter()
    run(RunConfig(suite, policy, episodes=episodes, env_options=env), out,
        execution=Execution(workers=workers, progress=False, backend=backend))
    return time.perf_counter() - t0


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=64, help="episodes per task")
    parser.add_argument("--suite", default="lighttrack")
    parser.add_argument("--policy", default="scripted")
    parser.add_argument("--image-size", type=int, default=64,
                        help="render the camera at this size every step, as an image policy needs (0: state only)")
    parser.add_argument("--backends", nargs="+", default=["process", "ray"], choices=["process", "ray"])
    args = parser.parse_args(argv)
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
            for workers in (1, 2):
                out = Path(tmp) / f"{backend}-{workers}"
                times[backend, workers] = timed_run(args.suite, args.policy, args.episodes, workers, out, backend,
                                                    **env)
        results = [_comparable(Path(tmp) / f"{b}-{w}") for b, w in times]
        same = all(r == results[0] for r in results)
    obs = f"{args.image_size}x{args.image_size} images" if args.image_size else "state only"
    n_tasks = len(get_suite(args.suite).tasks)
    print(f"suite {args.suite}, policy {args.policy}, {args.episodes} episodes x {n_tasks} task(s), "
          f"observations: {obs}")
    total = args.episodes * n_tasks
    base = next(iter(times.values()))
    for (backend, workers), t in times.items():
        print(f"{backend:7s} {workers} worker{'s' if workers > 1 else ' '}: {60 * total / t:8.1f} episodes/min "
              f"({t:6.2f} s)  {base / t:5.2f}x")
    print(f"records identical (all fields but wall_time_s): {same}")


if __name__ == "__main__":
    main()
