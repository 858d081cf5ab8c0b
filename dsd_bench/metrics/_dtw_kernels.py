"""The numba DTW kernel behind :func:`dsd_bench.metrics.path.dtw` (internal).

Imported lazily by :mod:`dsd_bench.metrics.path`, so that importing the metrics
costs neither a numba import nor a compilation; ``cache=True`` keeps the compiled
kernel on disk for later processes.

The dynamic programme runs over anti-diagonals ``d = i + j``: the cells of one
anti-diagonal depend only on the two before it, so each one is a single loop
without a carried dependency, which LLVM turns into SIMD code (about 5x faster
than the row-by-row recurrence, whose left-neighbour dependency is serial).
Costs live in three rolling buffers indexed by row ``i`` (slot ``i + 1``; slot 0
is the virtual row -1, always ``+inf``); the step taken into each cell is kept
in an anti-diagonal-major ``uint8`` table for the backtrack.
"""

from __future__ import annotations

import numba
import numpy as np

DIAG = 0
"""Step code: predecessor ``(i - 1, j - 1)``, step ``(1, 1)``."""
UP = 1
"""Step code: predecessor ``(i - 1, j)``, step ``(1, 0)`` (``x`` advances)."""
LEFT = 2
"""Step code: predecessor ``(i, j - 1)``, step ``(0, 1)`` (``r`` advances)."""


@numba.njit(nogil=True, inline="always")
def _better(c, clen, code, best, blen, step):
    """The candidate ``(c, clen)`` if it beats ``(best, blen)`` in (cost, length), else the incumbent."""
    take = (c < best) | ((c == best) & (clen < blen))
    return (c if take else best), (clen if take else blen), (np.uint8(code) if take else step)


@numba.njit(nogil=True, inline="always")
def _relax(p2, p2l, p1, p1l, p1n, p1nl, cur, curl, st, x0, x1, x2, r0, r1, r2):
    """Fill one anti-diagonal: cell ``i`` of the slices is row ``lo + i``.

    ``p2``: diagonal predecessors, ``p1``: ``(i - 1, j)``, ``p1n``: ``(i, j - 1)``;
    ``*l``: their alignment lengths (float64, exact integers, so that every lane
    of the SIMD loop has the same width). The candidate with the smaller
    ``(cost, length)`` wins; a full tie keeps the earlier of DIAG, UP, LEFT.
    """
    for i in range(cur.shape[0]):
        t0 = x0[i] - r0[i]
        t1 = x1[i] - r1[i]
        t2 = x2[i] - r2[i]
        local = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        best, blen, step = _better(p1[i], p1l[i], UP, p2[i], p2l[i], np.uint8(DIAG))
        best, blen, step = _better(p1n[i], p1nl[i], LEFT, best, blen, step)
        cur[i] = best + local
        curl[i] = blen + 1.0
        st[i] = step


@numba.njit(cache=True, nogil=True)
def dtw_kernel(x, r):
    """Endpoint-constrained monotone DTW of ``x`` (n, k) against ``r`` (m, k), ``k <= 3``.

    Returns ``(cost, alignment)``: the optimal sum of Euclidean distances and the
    ``(L, 2)`` int64 index pairs of the chosen alignment (see :func:`_relax` for
    the choice). Costs accumulate in alignment order (``D = D_pred + c``), so a
    left-to-right float64 sum of the local distances along the returned alignment
    reproduces ``cost`` exactly. Channels beyond ``k`` are padded with zeros,
    which add exactly 0 to every squared distance.
    """
    n, k = x.shape
    m = r.shape[0]
    nd = n + m - 1
    xs = np.zeros((3, n))
    rs = np.zeros((3, m))  # r reversed: cell (i, d - i) reads rs[:, m - 1 - d + i], contiguous in i
    for c in range(k):
        for i in range(n):
            xs[c, i] = x[i, c]
        for q in range(m):
            rs[c, q] = r[m - 1 - q, c]
    x0, x1, x2 = xs[0], xs[1], xs[2]
    r0, r1, r2 = rs[0], rs[1], rs[2]
    a0 = np.full(n + 1, np.inf)  # anti-diagonal d - 2
    a1 = np.full(n + 1, np.inf)  # anti-diagonal d - 1
    a2 = np.full(n + 1, np.inf)  # anti-diagonal d, being filled
    l0 = np.zeros(n + 1)
    l1 = np.zeros(n + 1)
    l2 = np.zeros(n + 1)
    steps = np.empty((nd, n), np.uint8)
    a0[0] = 0.0  # a zero-cost virtual start before (0, 0), reached diagonally
    for d in range(nd):
        lo = max(0, d - m + 1)
        hi = min(n - 1, d) + 1
        q = m - 1 - d
        _relax(a0[lo:hi], l0[lo:hi], a1[lo:hi], l1[lo:hi], a1[lo + 1:hi + 1], l1[lo + 1:hi + 1],
               a2[lo + 1:hi + 1], l2[lo + 1:hi + 1], steps[d, lo:hi],
               x0[lo:hi], x1[lo:hi], x2[lo:hi], r0[q + lo:q + hi], r1[q + lo:q + hi], r2[q + lo:q + hi])
        if d == 0:
            a0[0] = np.inf
        a0, a1, a2 = a1, a2, a0
        l0, l1, l2 = l1, l2, l0
    cost = a1[n]
    length = int(l1[n])
    alignment = np.empty((length, 2), np.int64)
    i = n - 1
    j = m - 1
    for p in range(length - 1, -1, -1):
        alignment[p, 0] = i
        alignment[p, 1] = j
        s = steps[i + j, i]
        if s == DIAG:
            i -= 1
            j -= 1
        elif s == UP:
            i -= 1
        else:
            j -= 1
    return cost, alignment
