"""Speed of the LightTrack DTW (256 x 256, with its alignment) against a pure-numpy DP, in one run.

Run: ``python benchmarks/bench_dtw.py [--n 256] [--repeats 5] [--calls 200]``

Times :func:`dsd_bench.metrics.path.dtw` (numba, after a warm-up call that
compiles or loads the kernel) and ``numpy_dtw`` below: the same dynamic programme
and tie rule written with numpy, vectorized over each anti-diagonal (a row-wise
recurrence has a serial left-neighbour dependency that numpy cannot vectorize).
Prints ms per call for both and their ratio, and checks that both give the same
cost and alignment. dtaidistance is not used: its C path ignores
``inner_dist="euclidean"``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dsd_bench.metrics.path import dtw, normalize_path, resample_arc_length


def numpy_dtw(x: np.ndarray, r: np.ndarray) -> tuple[float, np.ndarray]:
    """Endpoint-constrained DTW, Euclidean cost, fewest pairs among ties, then (1,1) < (1,0) < (0,1).

    Anti-diagonal ``d = i + j`` at a time, as slices of rolling buffers indexed by
    row (slot ``i + 1``; slot 0 is the virtual row -1 at ``+inf``); ``r`` is reversed
    so that cell ``(i, d - i)`` reads it contiguously.
    """
    n, m = len(x), len(r)
    rev = r[::-1]
    prev2, prev1 = np.full(n + 1, np.inf), np.full(n + 1, np.inf)
    len2, len1 = np.zeros(n + 1), np.zeros(n + 1)
    prev2[0] = 0.0  # zero-cost virtual start before (0, 0)
    steps = []
    for d in range(n + m - 1):
        lo, hi = max(0, d - m + 1), min(n - 1, d) + 1
        local = np.sqrt(((x[lo:hi] - rev[m - 1 - d + lo:m - 1 - d + hi]) ** 2).sum(axis=1))
        best, blen = prev2[lo:hi], len2[lo:hi]
        step = np.zeros(hi - lo, np.uint8)
        for code, c, cl in ((1, prev1[lo:hi], len1[lo:hi]), (2, prev1[lo + 1:hi + 1], len1[lo + 1:hi + 1])):
            take = (c < best) | ((c == best) & (cl < blen))
            best, blen = np.where(take, c, best), np.where(take, cl, blen)
            step[take] = code
        cur, cur_len = np.full(n + 1, np.inf), np.zeros(n + 1)
        cur[lo + 1:hi + 1], cur_len[lo + 1:hi + 1] = best + local, blen + 1
        steps.append((lo, step))
        if d == 0:
            prev2[0] = np.inf
        prev2, prev1, len2, len1 = prev1, cur, len1, cur_len
    i, j, cells = n - 1, m - 1, []
    while i >= 0 and j >= 0:
        cells.append((i, j))
        lo, step = steps[i + j]
        s = step[i - lo]
        i, j = (i - 1, j - 1) if s == 0 else (i - 1, j) if s == 1 else (i, j - 1)
    return float(prev1[n]), np.array(cells[::-1], dtype=np.int64)


def make_paths(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Two noisy, differently timed traversals of a triangle, normalized and resampled to n points."""
    rng = np.random.default_rng(seed)
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.8], [0.0, 0.0]])
    paths = []
    for speed in (1.0, 1.7):
        t = 3.0 * np.linspace(0.0, 1.0, int(300 * speed)) ** speed  # slow start at the higher speed
        seg = np.minimum(t.astype(int), 2)
        p = corners[seg] + (t - seg)[:, None] * (corners[seg + 1] - corners[seg])
        paths.append(resample_arc_length(normalize_path(p + rng.normal(0, 0.01, p.shape)), n=n))
    return paths[0], paths[1]


def per_call(fn, repeats: int, calls: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=256, help="points per path")
    parser.add_argument("--repeats", type=int, default=5, help="timing rounds (best is kept)")
    parser.add_argument("--calls", type=int, default=200, help="numba calls per round")
    args = parser.parse_args(argv)

    x, r = make_paths(args.n)
    t0 = time.perf_counter()
    d, alignment = dtw(x, r)  # warm-up: compiles the kernel or loads it from the on-disk cache
    warm_up = time.perf_counter() - t0
    cost_np, alignment_np = numpy_dtw(x, r)

    t_numba = per_call(lambda: dtw(x, r), args.repeats, args.calls)
    t_numpy = per_call(lambda: numpy_dtw(x, r), args.repeats, max(1, args.calls // 40))

    print(f"DTW {args.n} x {args.n} with alignment (best of {args.repeats} rounds)")
    print(f"numba dtw (dsd_bench)   : {1e3 * t_numba:8.3f} ms/call   (first call incl. compile/load: {warm_up:.2f} s)")
    print(f"pure-numpy DP           : {1e3 * t_numpy:8.3f} ms/call")
    print(f"speed-up (numpy / numba): {t_numpy / t_numba:8.1f}x")
    same = np.array_equal(alignment, alignment_np) and np.isclose(d * len(alignment), cost_np, rtol=1e-12)
    print(f"same cost and alignment : {same}   (d_DTW = {d:.6f}, |pi*| = {len(alignment)})")


if __name__ == "__main__":
    main()
