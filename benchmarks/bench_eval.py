"""Harness throughput: episodes per minute with 1 and 2 workers, in one run.

Run: ``python benchmarks/bench_eval.py [--episodes 64] [--image-size 64] [--suite lighttrack] [--policy scripted]``

Both runs evaluate the same episodes (same seeds) and the script checks that
their records are identical; the ratio is the speed-up of ``--workers 2``
(target >= 1.7x on 2 cores).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from dsd_bench.eval.records import episode_key, read_records
from dsd_bench.eval.runner import run
from dsd_bench.eval.suites import get_suite


def _comparable(out: Path) -> list[dict]:
    records = sorted(read_records(out / "episodes.jsonl"), key=episode_key)
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in records]


def timed_run(suite, policy, episodes, workers, out, **env) -> float:
    t0 = time.perf_counter()
    run(suite, policy, episodes=episodes, workers=workers, out=out, progress=False, **env)
    return time.perf_counter() - t0


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=64, help="episodes per task")
    parser.add_argument("--suite", default="lighttrack")
    parser.add_argument("--policy", default="scripted")
    parser.add_argument("--image-size", type=int, default=64,
                        help="render the camera at this size every step, as an image policy needs (0: state only)")
    args = parser.parse_args(argv)
    env = {"obs_mode": "image", "width": args.image_size, "height": args.image_size} if args.image_size else {}
    scorer = get_suite(args.suite).make_scorer(0)
    if scorer is not None:
        scorer.reference  # build the cached reference outside the timing
    with tempfile.TemporaryDirectory() as tmp:
        timed_run(args.suite, args.policy, 2, 1, Path(tmp) / "warmup", **env)
        t1 = timed_run(args.suite, args.policy, args.episodes, 1, Path(tmp) / "w1", **env)
        t2 = timed_run(args.suite, args.policy, args.episodes, 2, Path(tmp) / "w2", **env)
        same = _comparable(Path(tmp) / "w1") == _comparable(Path(tmp) / "w2")
    obs = f"{args.image_size}x{args.image_size} images" if args.image_size else "state only"
    n_tasks = len(get_suite(args.suite).tasks)
    print(f"suite {args.suite}, policy {args.policy}, {args.episodes} episodes x {n_tasks} task(s), "
          f"observations: {obs}")
    total = args.episodes * n_tasks
    print(f"1 worker : {60 * total / t1:8.1f} episodes/min ({t1:.2f} s)")
    print(f"2 workers: {60 * total / t2:8.1f} episodes/min ({t2:.2f} s)")
    print(f"speed-up : {t1 / t2:8.2f}x")
    print(f"records identical (all fields but wall_time_s): {same}")


if __name__ == "__main__":
    main()
