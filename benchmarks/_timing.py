"""Timing helper shared by the benchmark scripts (each runs with this folder on ``sys.path``)."""

from __future__ import annotations

import time


def best_of(fn, repeats: int) -> float:
    """Best wall time in seconds of ``repeats`` calls of ``fn``."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best
