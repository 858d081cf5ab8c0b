"""Speed of raw -> DSD -> raw against scipy's Rotation pipeline, in one run.

Run: ``python benchmarks/bench_actions.py [--n 1000000] [--repeats 5]``

Prints ns/action for dsd-bench's batched conversion and for scipy's
``from_euler("xyz") -> as_rotvec -> from_rotvec -> as_euler`` (the rotation part
only, so the baseline is a lower bound of a full DSD pipeline written with
scipy), their ratio, and whether repeated runs are bit-for-bit identical.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dsd_bench.actions import dsd_to_raw, raw_to_dsd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best_of  # noqa: E402


def make_actions(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = np.empty((n, 7))
    a[:, :3] = rng.normal(0, 0.01, (n, 3))
    a[:, 3:6] = rng.uniform(-np.pi, np.pi, (n, 3)) * np.array([1, 0.5, 1])
    a[:, 6] = rng.choice([-1.0, 1.0], n)
    return a




def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    from scipy.spatial.transform import Rotation

    a = make_actions(args.n)

    def ours():
        return dsd_to_raw(raw_to_dsd(a))

    def scipy_pipeline():
        rv = Rotation.from_euler("xyz", a[:, 3:6]).as_rotvec()
        return Rotation.from_rotvec(rv).as_euler("xyz")

    t_ours = best_of(ours, args.repeats)
    t_scipy = best_of(scipy_pipeline, args.repeats)
    out1 = ours()
    out2 = ours()
    ns_ours, ns_scipy = 1e9 * t_ours / args.n, 1e9 * t_scipy / args.n
    print(f"actions: {args.n:,} (best of {args.repeats})")
    print(f"dsd-bench raw->DSD->raw : {ns_ours:8.1f} ns/action")
    print(f"scipy Rotation pipeline : {ns_scipy:8.1f} ns/action")
    print(f"speed-up (scipy / ours) : {ns_scipy / ns_ours:8.2f}x")
    print(f"bit-for-bit identical across runs: {np.array_equal(out1, out2)}")
    print(f"max |raw - roundtrip| on translation: {np.abs(out1[:, :3] - a[:, :3]).max():.2e}")


if __name__ == "__main__":
    main()
