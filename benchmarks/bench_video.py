"""What ``dsd-bench run --video`` costs: the same run with every episode filmed against it unfilmed, in one process.

Run: ``MUJOCO_GL=egl python benchmarks/bench_video.py [--suites lighttrack libero-spatial] [--episodes 4]
[--size 256] [--repeats 3]``

For each suite, task 0 with the scripted expert (state observations: the film renders the suite's camera with its
own renderer, so this is the full price of a camera a state-only policy never pays otherwise) is played
``--episodes`` times, unfilmed and with ``--video EPISODES`` (every episode filmed), interleaved ``--repeats``
times; the medians give seconds per episode and per step, the ratio filmed / unfilmed, and the MP4 bytes per
episode and per second of video. The records are the same (the golden and video tests check it); only the time
and the files differ.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.runner import run  # noqa: E402


def timed(config: RunConfig, out: Path, video: int, size: int) -> tuple[float, int, int]:
    """``(wall s, env steps, MP4 bytes)`` of one run of ``config`` into ``out``."""
    t0 = time.perf_counter()
    summary = run(config, out, execution=Execution(progress=False, log=lambda *a: None, video=video,
                                                   video_size=size))
    wall = time.perf_counter() - t0
    steps = sum(r["steps"] for r in summary["episodes"])
    mp4 = sum((out / r["video"]).stat().st_size for r in summary["episodes"] if r.get("video"))
    return wall, steps, mp4


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--suites", nargs="+", default=["lighttrack", "libero-spatial"])
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", default=None, help="also write the figures to this JSON file")
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for suite in args.suites:
            config = RunConfig(suite, "scripted", episodes=args.episodes, tasks=[0])
            timed(config, Path(tmp) / f"{suite}-warm", 1, args.size)   # kernels, shaders, the encoder's first start
            plain, filmed = [], []
            for k in range(args.repeats):
                plain.append(timed(config, Path(tmp) / f"{suite}-plain{k}", 0, args.size))
                filmed.append(timed(config, Path(tmp) / f"{suite}-video{k}", args.episodes, args.size))
            steps = plain[0][1]
            fps = 5.0 if suite in ("bridge", "oxe5") else 20.0
            t_plain, t_film = (statistics.median(w for w, _, _ in x) for x in (plain, filmed))
            mp4 = filmed[0][2] / args.episodes
            rows.append({"suite": suite, "episodes": args.episodes, "steps": steps, "size": args.size,
                         "plain_s_per_episode": t_plain / args.episodes, "video_s_per_episode": t_film / args.episodes,
                         "ratio": t_film / t_plain, "video_ms_per_step": 1e3 * (t_film - t_plain) / steps,
                         "mp4_kb_per_episode": mp4 / 1e3,
                         "mp4_kb_per_video_second": mp4 / 1e3 / ((steps / args.episodes + fps) / fps)})
    print(f"{'suite':16} {'steps/ep':>8} {'plain s/ep':>10} {'video s/ep':>10} {'ratio':>6} {'ms/step':>8} "
          f"{'MP4 kB/ep':>9} {'kB/s video':>10}")
    for r in rows:
        print(f"{r['suite']:16} {r['steps'] / r['episodes']:8.0f} {r['plain_s_per_episode']:10.3f} "
              f"{r['video_s_per_episode']:10.3f} {r['ratio']:6.2f} {r['video_ms_per_step']:8.2f} "
              f"{r['mp4_kb_per_episode']:9.1f} {r['mp4_kb_per_video_second']:10.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
