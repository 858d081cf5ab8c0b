"""Speed of DSD/LightTrack-v0 (state and camera observations) and of its DTW metric, in one run.

Run: ``MUJOCO_GL=egl python benchmarks/bench_lighttrack.py [--steps 5000] [--image-steps 500]
[--repeats 3] [--one-core]``

* env steps per second with ``obs_mode="state"`` (target >= 2,000) and with a 64 x 64
  and a 128 x 128 camera image (target >= 300), driven by the scripted tracer's
  actions (resetting when an episode ends; the reset time is included), against
  the bare physics of the same model (``mj_step`` x 10 substeps per control step,
  no controller, no observation) as the baseline: the ratio is the env's overhead;
* :func:`dsd_bench.metrics.path.path_distance` (normalize, resample to 256, DTW with
  its alignment) and :func:`~dsd_bench.metrics.path.dtw` alone on real demo paths,
  against the pure-numpy DP of ``benchmarks/bench_dtw.py`` (same cost and
  alignment, checked).

``--one-core`` pins the process to one CPU first (Linux). Timings are the best of
``--repeats``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import dsd_bench  # noqa: E402,F401
from _timing import best_of  # noqa: E402  (the script's folder is on sys.path)
from dsd_bench.demos.lighttrack import generate_demos  # noqa: E402
from dsd_bench.experts.tracker import PathTracer  # noqa: E402
from dsd_bench.envs.light_track import shape_path  # noqa: E402
from dsd_bench.metrics.path import dtw, normalize_path, path_distance, reference_path, resample_arc_length  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dtw import numpy_dtw  # noqa: E402



def env_steps(n: int, **kwargs):
    """A closure stepping a fresh env ``n`` times with the tracer's actions."""
    env = gym.make("DSD/LightTrack-v0", **kwargs)
    tracer = PathTracer(shape_path("triangle", np.zeros(3)), 0.01)

    def run():
        obs, info = env.reset(seed=0)
        tracer.reset(info["start"])
        for _ in range(n):
            obs, _, term, trunc, info = env.step(tracer(obs["state"]))
            if term or trunc:
                obs, info = env.reset()
                tracer.reset(info["start"])

    return env, run


def physics_only(n: int):
    env = gym.make("DSD/LightTrack-v0", obs_mode="state").unwrapped
    env.reset(seed=0)
    model, data = env.model, env.data

    def run():
        for _ in range(n):
            mujoco.mj_step(model, data, nstep=10)

    return run


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="env steps for the state-only timing")
    parser.add_argument("--image-steps", type=int, default=500, help="env steps for each camera timing")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--dtw-calls", type=int, default=50)
    parser.add_argument("--one-core", action="store_true", help="pin the process to one CPU (Linux)")
    args = parser.parse_args(argv)
    if args.one_core and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    print(f"CPUs available to this process: {len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else '?'}")

    print("\n| what | steps/s | vs bare physics |")
    print("|---|---|---|")
    t_phys = best_of(physics_only(args.steps), args.repeats) / args.steps
    print(f"| bare physics (mj_step x 10 substeps) | {1 / t_phys:,.0f} | 1.00 |")
    rows = [("env, obs_mode='state'", args.steps, dict(obs_mode="state")),
            ("env, 64x64 camera", args.image_steps, dict(obs_mode="image", width=64, height=64)),
            ("env, 128x128 camera", args.image_steps, dict(obs_mode="image", width=128, height=128))]
    for label, n, kwargs in rows:
        env, run = env_steps(n, **kwargs)
        run()  # warm-up (GL context, first render)
        t = best_of(run, args.repeats) / n
        env.close()
        print(f"| {label} | {1 / t:,.0f} | {t / t_phys:.2f}x the time |")

    demos = generate_demos(n_speeds=5, reps=10, seed=0, progress=False)
    pixels = [d.marker_pixel for d in demos]
    ref = reference_path(pixels)
    x = resample_arc_length(normalize_path(pixels[0]))
    cost_nb, al_nb = dtw(x, ref)  # warm-up: compiles or loads the numba kernel
    d_np, al_np = numpy_dtw(x, ref)
    d_np /= len(al_np)
    same = np.isclose(cost_nb, d_np, rtol=1e-12, atol=0) and np.array_equal(al_nb, al_np)
    k = args.dtw_calls
    t_pd = best_of(lambda: [path_distance(p, ref) for p in pixels[:k]], args.repeats) / min(k, len(pixels))
    t_dtw = best_of(lambda: [dtw(x, ref) for _ in range(k)], args.repeats) / k
    t_np = best_of(lambda: numpy_dtw(x, ref), args.repeats)
    print("\n| DTW, 256 x 256 with alignment | ms/call | speed-up vs numpy DP |")
    print("|---|---|---|")
    print(f"| numpy DP (benchmarks/bench_dtw.py) | {1e3 * t_np:.3f} | 1.0 |")
    print(f"| dsd_bench.metrics.path.dtw | {1e3 * t_dtw:.3f} | {t_np / t_dtw:.1f} |")
    print(f"| path_distance (normalize + resample + dtw) | {1e3 * t_pd:.3f} | {t_np / t_pd:.1f} |")
    print(f"same d_DTW and alignment as the numpy DP: {same}")


if __name__ == "__main__":
    main()
