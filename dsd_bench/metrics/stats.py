"""Success statistics for benchmark results: Wilson intervals, paired bootstrap, McNemar, Holm.

All functions are numpy only (no scipy at run time) and draw randomness from an
explicit :class:`numpy.random.Generator` seeded by their ``seed`` argument; the
same inputs and seed give the same numbers.

>>> from dsd_bench.metrics.stats import wilson_interval, mcnemar_exact, holm
>>> [round(x, 4) for x in wilson_interval(8, 10)]
[0.4902, 0.9433]
>>> round(mcnemar_exact([1, 1, 1, 0, 0], [0, 0, 0, 0, 1]), 4)  # 3 discordant one way, 1 the other
0.625
>>> holm([0.01, 0.04, 0.03]).tolist()
[0.03, 0.06, 0.06]
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from fractions import Fraction
from statistics import NormalDist

import numpy as np

from dsd_bench.errors import DSDBenchError, NonFiniteError, ShapeError

__all__ = ["StatsError", "wilson_interval", "PairedDifference", "paired_bootstrap", "mcnemar_exact", "holm"]

_BLOCK = 1 << 22  # bootstrap draws generated per batch (32 MiB of float64)


class StatsError(DSDBenchError, ValueError):
    """An argument of a statistic lies outside its domain (a count, a confidence level, ``n_boot``)."""


def _check_confidence(confidence) -> float:
    confidence = float(confidence)
    if not 0.0 < confidence < 1.0:
        raise StatsError(f"confidence must lie in (0, 1), received {confidence}")
    return confidence


def _z(confidence: float) -> float:
    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson_interval(successes, n, confidence=0.95):
    """Wilson score interval ``(low, high)`` of a binomial proportion (no continuity correction).

    ``successes`` and ``n`` may be integers or integer arrays of one shape; the result
    is a pair of floats or of arrays. The bounds are exactly 0 at ``successes == 0``
    and exactly 1 at ``successes == n``.

    >>> [round(x, 4) for x in wilson_interval(0, 10)]
    [0.0, 0.2775]
    >>> low, high = wilson_interval([5, 10], [10, 10])
    >>> high.round(4).tolist()
    [0.7634, 1.0]
    """
    conf = _check_confidence(confidence)
    k = np.asarray(successes)
    m = np.asarray(n)
    if not (np.issubdtype(k.dtype, np.integer) or k.dtype == bool) or not np.issubdtype(m.dtype, np.integer):
        raise StatsError(f"successes and n must be integers, received dtypes {k.dtype} and {m.dtype}")
    if np.any(m < 1) or np.any(k < 0) or np.any(k > m):
        raise StatsError(f"need 0 <= successes <= n and n >= 1, received successes={k.tolist()}, n={m.tolist()}")
    z2 = _z(conf) ** 2
    p = k / m
    denom = 1.0 + z2 / m
    centre = (p + z2 / (2 * m)) / denom
    half = math.sqrt(z2) / denom * np.sqrt(p * (1 - p) / m + z2 / (4 * m * m))
    low = np.where(k == 0, 0.0, np.clip(centre - half, 0.0, 1.0))
    high = np.where(k == m, 1.0, np.clip(centre + half, 0.0, 1.0))
    if low.ndim == 0:
        return float(low), float(high)
    return low, high


@dataclass(frozen=True)
class PairedDifference:
    """A mean paired difference ``mean(b - a)`` and its bootstrap percentile interval."""

    difference: float
    low: float
    high: float
    n_pairs: int
    n_boot: int
    confidence: float

    def as_dict(self) -> dict:
        return asdict(self)


def _paired_arrays(a, b, name_a="a", name_b="b"):
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 1 or a.shape != b.shape or a.size == 0:
        raise ShapeError(f"{name_a} and {name_b} must be non-empty 1-D arrays of one length (matched pairs), "
                         f"received shapes {a.shape} and {b.shape}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise NonFiniteError(f"{name_a} and {name_b} must be finite; drop pairs with undefined values first")
    return a, b


def paired_bootstrap(a, b, strata, n_boot=10000, seed=0, confidence=0.95) -> PairedDifference:
    """Mean of ``b - a`` over matched pairs with a paired, stratified percentile bootstrap interval.

    Pair ``i`` is ``(a[i], b[i])`` from the same seed and task; ``strata[i]`` is its
    stratum (the task). Each replicate resamples pairs with replacement *within* every
    stratum, keeping the stratum sizes, and takes the mean of the resampled differences;
    the interval is the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles
    (numpy's default linear interpolation) of the ``n_boot`` replicate means. The sign
    convention is *b minus a*: positive means ``b`` is larger.

    The draws are one batched resampling: with pairs sorted stably by stratum (strata in
    ``numpy.unique`` order), ``u = default_rng(seed).random((n_boot, n))`` and pair
    position ``j`` of replicate ``r`` takes pair ``start[j] + floor(u[r, j] * size[j])``,
    where ``start``/``size`` are the offset and size of ``j``'s stratum (generated in row
    blocks, which consume the stream exactly as one call would).

    >>> res = paired_bootstrap([0, 0, 1, 1, 0, 1], [1, 0, 1, 1, 1, 1], ["x", "x", "x", "y", "y", "y"], n_boot=2000)
    >>> round(res.difference, 4), res.low <= res.difference <= res.high
    (0.3333, True)
    """
    a, b = _paired_arrays(a, b)
    strata = np.asarray(strata)
    if strata.shape != a.shape:
        raise ShapeError(f"strata must have one label per pair, shape {a.shape}, received {strata.shape}")
    conf = _check_confidence(confidence)
    if int(n_boot) != n_boot or n_boot < 1:
        raise StatsError(f"n_boot must be a positive integer, received {n_boot!r}")
    n_boot = int(n_boot)
    d = b - a
    _, codes = np.unique(strata, return_inverse=True)
    order = np.argsort(codes, kind="stable")
    d_sorted, codes = d[order], codes[order]
    size = np.bincount(codes)
    start = np.concatenate([[0], np.cumsum(size)[:-1]])
    start_j, size_j = start[codes], size[codes]

    rng = np.random.default_rng(seed)
    n = d.size
    means = np.empty(n_boot)
    rows = max(1, _BLOCK // n)
    for r0 in range(0, n_boot, rows):  # a few large blocks, bounded memory; not a loop per replicate
        u = rng.random((min(rows, n_boot - r0), n))
        idx = start_j + np.minimum(np.floor(u * size_j).astype(np.int64), size_j - 1)
        means[r0:r0 + len(u)] = d_sorted[idx].mean(axis=1)
    alpha = 1.0 - conf
    low, high = np.quantile(means, [alpha / 2, 1 - alpha / 2])
    return PairedDifference(float(d.mean()), float(low), float(high), int(n), n_boot, conf)


def mcnemar_exact(a_success, b_success) -> float:
    """Exact two-sided McNemar p-value for matched binary outcomes.

    With ``n01`` pairs where only ``b`` succeeds and ``n10`` where only ``a`` does, the
    p-value is the two-sided binomial test of ``min(n01, n10)`` out of ``n01 + n10`` at
    probability 1/2: ``min(1, 2 P[X <= min(n01, n10)])``, computed in exact integer
    arithmetic; 1.0 when no pair is discordant.

    >>> mcnemar_exact([1, 1, 0], [1, 1, 0])
    1.0
    >>> round(mcnemar_exact([0] * 10, [1] * 10), 6)  # 10 discordant, all one way: 2 / 2**10
    0.001953
    """
    a = np.asarray(a_success)
    b = np.asarray(b_success)
    if a.ndim != 1 or a.shape != b.shape or a.size == 0:
        raise ShapeError(f"a_success and b_success must be non-empty 1-D arrays of one length (matched pairs), "
                         f"received shapes {a.shape} and {b.shape}")
    for name, x in (("a_success", a), ("b_success", b)):
        if not np.isin(x, (0, 1)).all():
            raise StatsError(f"{name} must hold booleans or 0/1, received values {np.unique(x).tolist()}")
    a = a.astype(bool)
    b = b.astype(bool)
    n01 = int(np.count_nonzero(~a & b))
    n10 = int(np.count_nonzero(a & ~b))
    n = n01 + n10
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(n01, n10) + 1))
    return float(min(Fraction(1), Fraction(2 * tail, 2 ** n)))


def holm(pvalues) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values, in the input order.

    Sorted ascending, the ``i``-th smallest of ``m`` p-values becomes
    ``max_{j <= i} min(1, (m - j) p_(j))`` (``j`` from 0); reject where adjusted <= alpha.

    >>> holm([0.04]).tolist()
    [0.04]
    """
    p = np.asarray(pvalues, dtype=float)
    if p.ndim != 1:
        raise ShapeError(f"pvalues must be a 1-D array, received shape {p.shape}")
    if not ((p >= 0) & (p <= 1)).all():
        raise StatsError(f"p-values must lie in [0, 1], received {p.tolist()}")
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adjusted
    return out
