"""The LightTrack path metric of the DSD paper: normalized DTW distance and Score.

Exactly the paper's definition (section *Motion Tracking with Speed Varying
Demonstrations*):

1. :func:`normalize_path`: center a path at its bounding-box center and scale it
   uniformly by its maximum bounding-box span (the result fits in the unit box
   ``[-0.5, 0.5]^k`` and touches it along its longest side).
2. :func:`resample_arc_length`: ``n = 256`` points equally spaced in arc length.
3. :func:`dtw`: endpoint-constrained monotone DTW (steps ``(1, 0)``, ``(0, 1)``,
   ``(1, 1)``) with Euclidean local distance;
   ``d_DTW = cost(pi*) / |pi*|``, the optimal alignment's cost over its number
   of index pairs.
4. :func:`reference_path`: pointwise mean of the normalized, resampled demos;
   :func:`demo_distance`: ``d_demo``, the mean leave-one-out distance of each demo
   to the mean of the others (paper: 0.005768 over 50 demos).
5. :func:`score`: ``100 * clip((0.05 - d) / (0.05 - d_demo), 0, 1)``.

Paths are ``(N, k)`` arrays with ``k = 2`` (camera image plane) or ``k = 3``;
computation is in float64 whatever the input dtype.

**Ties.** Several alignments may share the optimal cost, and their lengths may
differ, which changes ``d_DTW``. The rule here, exact and deterministic:

* among all alignments of minimal total cost, take one with the **fewest
  pairs** (so zero-cost padding pairs never lower ``d_DTW``: the larger of the
  tied values is reported);
* among those (equal cost and equal length, hence equal ``d_DTW``), take the one
  found by backtracking from ``(n - 1, m - 1)`` and preferring, at every cell,
  the predecessor reached by step ``(1, 1)``, then ``(1, 0)`` (``x`` advances),
  then ``(0, 1)`` (``r`` advances). Equivalently: the alignment whose sequence
  of steps, read from the end, is lexicographically smallest in the order
  ``(1, 1) < (1, 0) < (0, 1)``.

Costs are compared as accumulated in float64 along the alignment from its start
(``D[i, j] = D[pred] + c[i, j]``), so "equal" means equal in that arithmetic.

>>> import numpy as np
>>> from dsd_bench.metrics.path import path_distance, score
>>> t = np.linspace(0.0, 1.0, 50)
>>> reference = np.stack([t, np.sin(np.pi * t)], axis=1)
>>> executed = 2.0 * reference + 3.0        # same shape, other place and size
>>> path_distance(executed, reference) < 1e-12
True
>>> round(score(0.01997, d_demo=0.005768), 2)
67.89
"""

from __future__ import annotations

import numpy as np

from dsd_bench.actions._checks import as_float_array, check_finite
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, ShapeError

__all__ = [
    "normalize_path",
    "resample_arc_length",
    "dtw",
    "path_distance",
    "reference_path",
    "demo_distance",
    "score",
    "first_lap",
    "DEFAULT_N",
    "DEFAULT_CUTOFF",
    "PAPER_D_DEMO",
]

DEFAULT_N = 256
"""Number of arc-length samples per path in the paper."""

DEFAULT_CUTOFF = 0.05
"""``d_DTW`` at and above which :func:`score` gives 0 points."""

PAPER_D_DEMO = 0.005768
"""The paper's ``d_demo`` (50 demos: 5 speeds x 10 repetitions, on the real robot)."""


def _check_path(path, name: str, min_points: int = 2) -> np.ndarray:
    """``path`` as a finite float64 ``(N, 2)`` or ``(N, 3)`` array with ``N >= min_points``."""
    arr = as_float_array(path, name).astype(np.float64, copy=False)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ShapeError(f"{name}: expected an array shaped (N, 2) or (N, 3), received shape {arr.shape}")
    if arr.shape[0] < min_points:
        raise ShapeError(
            f"{name}: expected at least {min_points} point{'s' * (min_points != 1)}, "
            f"received {arr.shape[0]} (shape {arr.shape})"
        )
    check_finite(arr, name)
    return arr


def _normalize(arr: np.ndarray, name: str) -> np.ndarray:
    lo, hi = arr.min(axis=0), arr.max(axis=0)
    span = float((hi - lo).max())
    if span == 0.0:
        raise ShapeError(
            f"{name}: expected at least two distinct points (a bounding box of non-zero size), "
            f"received {arr.shape[0]} points all equal to {arr[0].tolist()}"
        )
    return (arr - (lo + hi) / 2) / span


def _resample(arr: np.ndarray, n: int) -> np.ndarray:
    """Arc-length resampling of a checked path with at least two distinct points."""
    seg = np.sqrt((np.diff(arr, axis=0) ** 2).sum(axis=1))
    keep = seg > 0  # repeated consecutive points add no length: drop them so arc length increases strictly
    pts = np.concatenate([arr[:1], arr[1:][keep]])
    s = np.concatenate([[0.0], np.cumsum(seg[keep])])
    t = np.linspace(0.0, s[-1], n)
    idx = np.clip(np.searchsorted(s, t, side="right") - 1, 0, len(s) - 2)
    w = (t - s[idx]) / (s[idx + 1] - s[idx])
    out = pts[idx] + w[:, None] * (pts[idx + 1] - pts[idx])
    out[-1] = pts[-1]  # the end point exactly, not up to rounding
    return out


def _check_scalar(value, name: str, positive: bool = False) -> float:
    arr = as_float_array(value, name)
    if arr.ndim != 0:
        raise ShapeError(f"{name}: expected a scalar, received shape {arr.shape}")
    check_finite(arr, name)
    if positive and not arr > 0:
        raise OutOfRangeError(f"{name}: expected a finite number > 0, received {float(arr)}")
    return float(arr)


def _check_n(n) -> int:
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)):
        raise ArgumentTypeError(f"n: expected an integer >= 2, received {n!r} ({type(n).__name__})")
    if n < 2:
        raise OutOfRangeError(f"n: expected an integer >= 2, received {n}")
    return int(n)


def _prepare(path, name: str, n: int) -> np.ndarray:
    arr = _check_path(path, name)
    return _resample(_normalize(arr, name), n)


def normalize_path(path) -> np.ndarray:
    """Center ``path`` at its bounding-box center and divide by its largest bounding-box span.

    Args:
        path: ``(N, 2)`` or ``(N, 3)`` points, ``N >= 2``, finite, not all equal.

    Returns:
        float64 ``(N, k)``: same shape, bounding box centered at 0, largest side 1
        (aspect ratio kept: scaling is uniform over the axes).

    Raises:
        ShapeError: wrong shape, fewer than 2 points, or all points equal.
        NonFiniteError: NaN or infinite coordinates.

    >>> import numpy as np
    >>> normalize_path(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0]]))
    array([[-0.5 , -0.25],
           [ 0.5 , -0.25],
           [ 0.5 ,  0.25]])
    """
    return _normalize(_check_path(path, "path"), "path")


def resample_arc_length(path, n: int = DEFAULT_N) -> np.ndarray:
    """``n`` points equally spaced in arc length along the polyline ``path``, by linear interpolation.

    The first and last points are kept exactly; the ``i``-th output point lies on
    the polyline at arc length ``i * S / (n - 1)``, ``S`` the total length.
    Repeated consecutive points (zero-length segments) are skipped.

    Args:
        path: ``(N, 2)`` or ``(N, 3)`` points, ``N >= 2``, finite, not all equal.
        n: number of output points, ``>= 2``.

    Returns:
        float64 ``(n, k)``.

    Raises:
        ShapeError: wrong shape, fewer than 2 points, or all points equal.
        NonFiniteError: NaN or infinite coordinates.
        ArgumentTypeError, OutOfRangeError: ``n`` is not an integer, or below 2.

    >>> import numpy as np
    >>> resample_arc_length(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), n=5)
    array([[0. , 0. ],
           [0.5, 0. ],
           [1. , 0. ],
           [1. , 0.5],
           [1. , 1. ]])
    """
    n = _check_n(n)
    arr = _check_path(path, "path")
    _normalize(arr, "path")  # only for its check: at least two distinct points
    return _resample(arr, n)


def dtw(x, r) -> tuple[float, np.ndarray]:
    """Endpoint-constrained monotone DTW with Euclidean local distance, and its alignment.

    Alignments run from ``(0, 0)`` to ``(len(x) - 1, len(r) - 1)`` by steps
    ``(1, 0)``, ``(0, 1)``, ``(1, 1)``; the local cost of a pair is
    ``|x_i - r_j|_2``. Ties are broken as described in the module docstring
    (fewest pairs among the cheapest alignments, then ``(1, 1)`` before ``(1, 0)``
    before ``(0, 1)`` when backtracking). The inputs are used as given: for the
    paper's metric pass normalized, resampled paths (or use :func:`path_distance`).

    The first call compiles a numba kernel (cached on disk for later processes);
    after that a 256 x 256 call takes well under a millisecond.

    Args:
        x: ``(n, k)`` executed path, ``k`` in {2, 3}, ``n >= 1``, finite.
        r: ``(m, k)`` reference path, same ``k``.

    Returns:
        ``(d_dtw, alignment)``: ``d_dtw = cost / len(alignment)`` as a float, and
        ``alignment``, an ``(L, 2)`` int64 array of ``(i, j)`` index pairs in order,
        ``max(n, m) <= L <= n + m - 1``.

    Raises:
        ShapeError: wrong shapes or different ``k``.
        NonFiniteError: NaN or infinite coordinates.

    >>> import numpy as np
    >>> x = np.array([[0.0, 0.0], [1.0, 0.0]])
    >>> r = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]])
    >>> d, alignment = dtw(x, r)     # two alignments cost 0.5 with 3 pairs; (1, 1) is preferred last
    >>> round(d, 12), alignment.tolist()
    (0.166666666667, [[0, 0], [0, 1], [1, 2]])
    """
    xa = _check_path(x, "x", min_points=1)
    ra = _check_path(r, "r", min_points=1)
    if xa.shape[1] != ra.shape[1]:
        raise ShapeError(
            f"r: expected points of the same dimension as x ({xa.shape[1]}), received shape {ra.shape}"
        )
    from dsd_bench.metrics._dtw_kernels import dtw_kernel  # lazy: numba imports and compiles on first use

    cost, alignment = dtw_kernel(np.ascontiguousarray(xa), np.ascontiguousarray(ra))
    return float(cost) / len(alignment), alignment


def path_distance(executed, reference, n: int = DEFAULT_N) -> float:
    """The paper's ``d_DTW``: normalize and resample both paths to ``n`` points, then :func:`dtw`.

    Args:
        executed: ``(N, k)`` executed path (e.g. the tracked marker), ``k`` in {2, 3}.
        reference: ``(M, k)`` reference path (e.g. :func:`reference_path`), same ``k``.
        n: arc-length samples per path (paper: 256).

    Returns:
        ``d_DTW`` as a float; 0 for paths equal up to translation and uniform scale.

    Raises:
        ShapeError, NonFiniteError: as :func:`normalize_path`, naming ``executed`` or
        ``reference``; ShapeError also when their ``k`` differ.
        ArgumentTypeError, OutOfRangeError: bad ``n``.

    >>> import numpy as np
    >>> square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float)
    >>> path_distance(3 * square[::-1], square) > 0.1     # traversal order matters
    True
    """
    n = _check_n(n)
    x = _prepare(executed, "executed", n)
    r = _prepare(reference, "reference", n)
    if x.shape[1] != r.shape[1]:
        raise ShapeError(
            f"reference: expected points of the same dimension as executed ({x.shape[1]}), "
            f"received {r.shape[1]}-D points"
        )
    return dtw(x, r)[0]


def _prepare_demos(demos, n: int, min_demos: int) -> np.ndarray:
    """Normalized, resampled demos stacked as ``(N, n, k)``."""
    if isinstance(demos, np.ndarray) and demos.ndim == 3:
        demos = list(demos)
    try:
        count = len(demos)
    except TypeError:
        raise ShapeError(
            f"demos: expected a sequence of (T, k) paths or an (N, T, k) array, received {type(demos).__name__}"
        ) from None
    if count < min_demos:
        raise ShapeError(f"demos: expected at least {min_demos} demo{'s' * (min_demos != 1)}, received {count}")
    paths = [_prepare(demo, f"demos[{i}]", n) for i, demo in enumerate(demos)]
    dims = sorted({p.shape[1] for p in paths})
    if len(dims) > 1:
        raise ShapeError(f"demos: expected paths of one dimension k, received a mix of k = {dims}")
    return np.stack(paths)


def reference_path(demos, n: int = DEFAULT_N) -> np.ndarray:
    """The reference path: pointwise mean of the normalized, arc-length-resampled demos.

    Args:
        demos: a sequence of ``(T_i, k)`` paths (lengths may differ) or an ``(N, T, k)`` array.
        n: arc-length samples per path (paper: 256).

    Returns:
        float64 ``(n, k)``. It is not re-normalized; :func:`path_distance` does that.

    Raises:
        ShapeError: no demos, a bad demo (named ``demos[i]``), or mixed ``k``.
        NonFiniteError: NaN or infinite coordinates in a demo.
        ArgumentTypeError, OutOfRangeError: bad ``n``.

    >>> import numpy as np
    >>> a = np.array([[0.0, 0.0], [1.0, 0.0]])
    >>> reference_path([a, a + [0.0, 5.0]], n=3)        # the same segment, once moved: its own mean
    array([[-0.5,  0. ],
           [ 0. ,  0. ],
           [ 0.5,  0. ]])
    """
    n = _check_n(n)
    return _prepare_demos(demos, n, min_demos=1).mean(axis=0)


def demo_distance(demos, n: int = DEFAULT_N) -> float:
    """``d_demo``: mean over demos of ``path_distance(demo_i, mean of the other demos)``.

    Each demo is compared (with the same preprocessing as :func:`path_distance`)
    with the pointwise mean of the other ``N - 1`` normalized, resampled demos.

    Args:
        demos: at least 2 paths, as for :func:`reference_path`.
        n: arc-length samples per path (paper: 256).

    Returns:
        ``d_demo`` as a float (the paper's value is :data:`PAPER_D_DEMO`).

    Raises:
        ShapeError: fewer than 2 demos, a bad demo (named ``demos[i]``), or mixed ``k``.
        NonFiniteError: NaN or infinite coordinates in a demo.
        ArgumentTypeError, OutOfRangeError: bad ``n``.

    >>> import numpy as np
    >>> t = np.linspace(0.0, 1.0, 40)[:, None]
    >>> line = np.hstack([t, 0.5 * t])
    >>> round(demo_distance([line, 2 * line, line + 1.0]), 12)     # equal shapes: no spread
    0.0
    """
    n = _check_n(n)
    stack = _prepare_demos(demos, n, min_demos=2)
    count = len(stack)
    total = stack.sum(axis=0)
    distances = []
    for i in range(count):
        others = (total - stack[i]) / (count - 1)
        # the demo is already normalized and resampled; the mean of the others is normalized and resampled again
        distances.append(dtw(stack[i], _resample(_normalize(others, f"mean of demos other than demos[{i}]"), n))[0])
    return float(np.mean(distances))


def score(d, d_demo: float = PAPER_D_DEMO, cutoff: float = DEFAULT_CUTOFF):
    """The paper's Score: ``100 * clip((cutoff - d) / (cutoff - d_demo), 0, 1)``, elementwise.

    100 points at or below the demos' own spread ``d_demo``, 0 at or above ``cutoff``,
    linear in between.

    Args:
        d: ``d_DTW`` value(s), any shape, finite.
        d_demo: the demos' distance (:func:`demo_distance`), finite, ``< cutoff``.
        cutoff: the distance that scores 0 (paper: 0.05).

    Returns:
        A float for a scalar ``d``, else a float64 array of ``d``'s shape.

    Raises:
        NonFiniteError: NaN or infinite ``d``, ``d_demo`` or ``cutoff``.
        OutOfRangeError: ``d_demo >= cutoff``.

    >>> score([0.0, 0.005768, 0.02, 0.05, 0.3], d_demo=0.005768).round(2)
    array([100.  , 100.  ,  67.82,   0.  ,   0.  ])
    """
    arr = as_float_array(d, "d").astype(np.float64, copy=False)
    check_finite(arr, "d")
    d_demo = _check_scalar(d_demo, "d_demo")
    cutoff = _check_scalar(cutoff, "cutoff")
    if not d_demo < cutoff:
        raise OutOfRangeError(f"d_demo: expected a value below cutoff={cutoff}, received {d_demo}")
    out = 100.0 * np.clip((cutoff - arr) / (cutoff - d_demo), 0.0, 1.0)
    return float(out) if out.ndim == 0 else out


def first_lap(path, start_radius, lap_length, *, leave_radius=None, down=None) -> np.ndarray:
    """The first lap of ``path``: cut at its first return to the start or at ``lap_length`` of arc length.

    The path *returns* at the first point ``i`` within ``start_radius`` of its start
    ``p_0`` after having been ``leave_radius`` away (``max_{j <= i} |p_j - p_0| >=
    leave_radius``) and, with ``down``, below the start (``(p_i - p_0) . down > 0``):
    the episode-end test of :class:`~dsd_bench.envs.light_track.LightTrackEnv` on a
    recorded path. The cut is whichever comes first in arc length: the return gives
    ``path[: i + 1]``; else a path longer than ``lap_length`` keeps its points before
    that length plus the point interpolated at it; else the path is kept (a copy). One
    path per call (cut paths differ in length); vectorized inside.

    Args:
        path: ``(N, 2)`` or ``(N, 3)`` points, ``N >= 1``, finite; its unit (e.g.
            image pixels) is that of the radii and the length.
        start_radius, lap_length: the ball around the start that counts as back, and
            the arc length of one lap (e.g. the reference path's); both ``> 0``.
        leave_radius: how far away the path must have been before a return counts,
            ``>= start_radius``; default ``start_radius`` (it left the ball).
        down: ``None`` (a return from any side counts) or the ``(k,)`` direction of
            "down": ``(0, 1)`` for image pixels ``(u, v)``, ``(0, 0, -1)`` for world ``xyz``.

    Returns:
        float64 ``(M, k)``, ``1 <= M <= N + 1``, starting at ``path[0]``.

    Raises:
        ShapeError, NonFiniteError: a bad ``path``, or ``down`` of the wrong shape, zero or not finite.
        OutOfRangeError: a radius or ``lap_length`` not ``> 0``, or ``leave_radius < start_radius``.

    >>> import numpy as np
    >>> square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float)
    >>> twice = np.concatenate([square, square[1:]])        # two laps, 8 units of arc length
    >>> first_lap(twice, start_radius=0.1, lap_length=4.5).tolist()    # back at the start after one lap
    [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]
    >>> first_lap(twice, start_radius=0.1, lap_length=2.5).tolist()    # one lap of length 2.5 comes first
    [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.5, 1.0]]
    """
    arr = _check_path(path, "path", min_points=1)
    start_radius, lap_length = (_check_scalar(start_radius, "start_radius", True),
                                _check_scalar(lap_length, "lap_length", True))
    leave = start_radius if leave_radius is None else _check_scalar(leave_radius, "leave_radius", True)
    if leave < start_radius:
        raise OutOfRangeError(f"leave_radius: expected a value >= start_radius ({start_radius}), received {leave}")
    offset = arr - arr[0]
    dist = np.sqrt((offset ** 2).sum(axis=1))
    back = (np.maximum.accumulate(dist) >= leave) & (dist < start_radius)
    if down is not None:
        d = as_float_array(down, "down").astype(np.float64, copy=False)
        if d.shape != (arr.shape[1],) or not np.any(d):
            raise ShapeError(f"down: expected a non-zero direction of shape ({arr.shape[1]},) like the path's points, "
                             f"received {d.tolist()} (shape {d.shape})")
        check_finite(d, "down")
        back &= offset @ d > 0
    seg = np.sqrt((np.diff(arr, axis=0) ** 2).sum(axis=1))
    s = np.concatenate([[0.0], np.cumsum(seg)])
    hits = np.flatnonzero(back)
    if hits.size and s[hits[0]] <= lap_length:
        return arr[: hits[0] + 1].copy()
    if s[-1] <= lap_length:
        return arr.copy()
    j = int(np.searchsorted(s, lap_length, side="left"))  # s[j - 1] < lap_length <= s[j], j >= 1
    w = (lap_length - s[j - 1]) / seg[j - 1]
    end = arr[j] if w == 1.0 else arr[j - 1] + w * (arr[j] - arr[j - 1])  # on a vertex: exactly that point
    return np.concatenate([arr[:j], end[None]])
