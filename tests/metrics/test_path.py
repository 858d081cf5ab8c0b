"""Tests of dsd_bench.metrics.path against brute force, hand computation and the paper's numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dsd_bench.errors import ArgumentTypeError, NonFiniteError, OutOfRangeError, ShapeError
from dsd_bench.metrics.path import (
    PAPER_D_DEMO,
    demo_distance,
    dtw,
    first_lap,
    normalize_path,
    path_distance,
    reference_path,
    resample_arc_length,
    score,
)

# ---------------------------------------------------------------- brute force

_STEPS = ((0, (1, 1)), (1, (1, 0)), (2, (0, 1)))  # step codes in the documented preference order


def _all_alignments(n, m):
    """Every monotone alignment from (0, 0) to (n-1, m-1), with its step codes in order."""
    out = []

    def walk(i, j, cells, codes):
        if (i, j) == (n - 1, m - 1):
            out.append((list(cells), list(codes)))
            return
        for code, (di, dj) in _STEPS:
            if i + di < n and j + dj < m:
                cells.append((i + di, j + dj))
                codes.append(code)
                walk(i + di, j + dj, cells, codes)
                cells.pop()
                codes.pop()

    walk(0, 0, [(0, 0)], [])
    return out


def brute_force_dtw(x, r):
    """(cost, alignment) under the documented rule, by enumerating every alignment.

    Rule: minimal cost, then fewest pairs, then the step sequence read from the end
    lexicographically smallest with (1,1) < (1,0) < (0,1). Costs are summed left to
    right along the alignment, in float64, as the documented arithmetic says.
    """
    local = np.sqrt(((x[:, None, :] - r[None, :, :]) ** 2).sum(axis=-1))
    best_key, best_cells = None, None
    for cells, codes in _all_alignments(len(x), len(r)):
        cost = 0.0
        for i, j in cells:
            cost += float(local[i, j])
        key = (cost, len(cells), tuple(reversed(codes)))
        if best_key is None or key < best_key:
            best_key, best_cells = key, cells
    return best_key[0], np.array(best_cells)


def test_alignment_enumeration_counts_are_delannoy_numbers():
    # Independent check of the brute force itself: D(a, b) counts lattice paths with these 3 steps.
    delannoy = {(1, 1): 1, (2, 2): 3, (3, 3): 13, (4, 4): 63, (3, 5): 41, (6, 6): 1683}
    for (n, m), count in delannoy.items():
        assert len(_all_alignments(n, m)) == count


@pytest.mark.parametrize("k", [2, 3])
def test_dtw_matches_brute_force_on_random_points(k):
    rng = np.random.default_rng(100 + k)
    for _ in range(60):
        n, m = rng.integers(1, 7, size=2)
        x, r = rng.normal(size=(n, k)), rng.normal(size=(m, k))
        cost, cells = brute_force_dtw(x, r)
        d, alignment = dtw(x, r)
        assert alignment.dtype == np.int64 and alignment.shape == cells.shape
        np.testing.assert_array_equal(alignment, cells)
        assert d == pytest.approx(cost / len(cells), rel=1e-12)


@pytest.mark.parametrize("k", [2, 3])
def test_dtw_matches_brute_force_with_many_exact_ties(k):
    # Collinear integer points: every local distance is an integer, so sums are exact and
    # equal-cost alignments of different lengths are common; the tie rule decides them.
    rng = np.random.default_rng(200 + k)
    ties_of_different_length = 0
    for _ in range(120):
        n, m = rng.integers(1, 7, size=2)
        x, r = np.zeros((n, k)), np.zeros((m, k))
        x[:, -1] = rng.integers(0, 3, size=n)
        r[:, -1] = rng.integers(0, 3, size=m)
        cost, cells = brute_force_dtw(x, r)
        d, alignment = dtw(x, r)
        np.testing.assert_array_equal(alignment, cells)
        assert d == cost / len(cells)
        # count the cases the length rule actually decided
        local = np.abs(x[:, None, -1] - r[None, :, -1])
        lengths = {len(c) for c, _ in _all_alignments(n, m) if sum(local[i, j] for i, j in c) == cost}
        ties_of_different_length += len(lengths) > 1
    assert ties_of_different_length >= 20  # the test does exercise the rule


def test_dtw_hand_case_preference_order():
    # local costs x0: [0, .5, 1], x1: [1, .5, 0]; (0,0)(0,1)(1,2) and (0,0)(1,1)(1,2) both cost 0.5
    # with 3 pairs; at (1, 2) the diagonal predecessor (0, 1) is preferred over (1, 1).
    x = np.array([[0.0, 0.0], [1.0, 0.0]])
    r = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]])
    d, alignment = dtw(x, r)
    assert d == 0.5 / 3
    assert alignment.tolist() == [[0, 0], [0, 1], [1, 2]]


def test_dtw_hand_case_fewest_pairs_among_equal_cost():
    # local costs [[1, 0], [0, 1]]: the diagonal (2 pairs) and both detours (3 pairs) cost 2.
    x = np.array([[0.0, 0.0], [1.0, 0.0]])
    r = np.array([[1.0, 0.0], [0.0, 0.0]])
    d, alignment = dtw(x, r)
    assert d == 1.0  # 2 / 2, not 2 / 3
    assert alignment.tolist() == [[0, 0], [1, 1]]


def test_dtw_hand_cases():
    # identical paths: the diagonal, distance 0
    p = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0], [3.0, 3.0]])
    d, alignment = dtw(p, p)
    assert d == 0.0 and alignment.tolist() == [[i, i] for i in range(4)]
    # a constant offset of 0.1: every pair costs >= 0.1, the diagonal exactly 0.1 each
    d, alignment = dtw(p, p + [0.0, 0.1])
    assert d == pytest.approx(0.1, rel=1e-14) and len(alignment) == 4
    # a repeated reference point is absorbed by a (0, 1) step at no cost
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    r = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    d, alignment = dtw(x, r)
    assert d == 0.0 and alignment.tolist() == [[0, 0], [0, 1], [1, 2], [2, 3]]
    # one point against two: both pairs are forced, cost 0 + 5 over 2 pairs
    d, alignment = dtw([[0.0, 0.0]], [[0.0, 0.0], [3.0, 4.0]])
    assert d == 2.5 and alignment.tolist() == [[0, 0], [0, 1]]


def test_dtw_alignment_is_valid_and_distance_symmetric_at_256():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.normal(size=(256, 2)), axis=0)
    r = np.cumsum(rng.normal(size=(200, 2)), axis=0)
    d, alignment = dtw(x, r)
    assert alignment[0].tolist() == [0, 0] and alignment[-1].tolist() == [255, 199]
    steps = np.diff(alignment, axis=0)
    assert {tuple(s) for s in steps} <= {(1, 0), (0, 1), (1, 1)}
    local = np.linalg.norm(x[alignment[:, 0]] - r[alignment[:, 1]], axis=1)
    assert d == pytest.approx(local.sum() / len(alignment), rel=1e-12)
    # cost and the fewest-pairs rule are symmetric in (x, r), hence so is d
    assert dtw(r, x)[0] == pytest.approx(d, rel=1e-12)


# ------------------------------------------------------- normalize / resample


@pytest.mark.parametrize("k", [2, 3])
def test_normalize_path_properties(k):
    rng = np.random.default_rng(10 + k)
    for _ in range(20):
        n = int(rng.integers(2, 40))
        scale = rng.uniform(0.1, 5.0, size=k) * 10.0 ** rng.integers(-3, 4)
        p = rng.normal(size=(n, k)) * scale + rng.normal(size=k) * 100
        q = normalize_path(p)
        lo, hi = q.min(axis=0), q.max(axis=0)
        np.testing.assert_allclose((lo + hi) / 2, 0.0, atol=1e-8)  # offsets up to 1e6 spans
        assert (hi - lo).max() == pytest.approx(1.0, rel=1e-12)
        # uniform scaling: the bounding box keeps its aspect ratio
        span = p.max(axis=0) - p.min(axis=0)
        np.testing.assert_allclose(hi - lo, span / span.max(), rtol=1e-12)
        # invariant to translation and positive uniform scale
        np.testing.assert_allclose(normalize_path(3.5 * p - 7.0), q, atol=1e-12)


def test_normalize_path_hand_case_and_dtype():
    q = normalize_path(np.array([[2, 1], [6, 1], [6, 3]], dtype=np.int32))
    assert q.dtype == np.float64
    np.testing.assert_array_equal(q, [[-0.5, -0.25], [0.5, -0.25], [0.5, 0.25]])


def _point_at_arc_length(path, s):
    """Walk the polyline segment by segment to the point at arc length s (independent of the code)."""
    for a, b in zip(path[:-1], path[1:]):
        length = math.dist(a, b)
        if s <= length and length > 0:
            return a + (b - a) * (s / length)
        s -= length
    return path[-1]


@pytest.mark.parametrize("k", [2, 3])
def test_resample_points_lie_at_equal_arc_length_steps(k):
    rng = np.random.default_rng(20 + k)
    for _ in range(10):
        p = rng.normal(size=(int(rng.integers(2, 30)), k))
        n = int(rng.integers(2, 300))
        q = resample_arc_length(p, n=n)
        assert q.shape == (n, k)
        total = sum(math.dist(a, b) for a, b in zip(p[:-1], p[1:]))
        expected = np.array([_point_at_arc_length(p, i * total / (n - 1)) for i in range(n)])
        np.testing.assert_allclose(q, expected, atol=1e-9)
        np.testing.assert_array_equal(q[[0, -1]], p[[0, -1]])


def test_resample_equal_spacing_on_a_square():
    # perimeter 4, 9 samples: spacing 0.5, the corners fall on samples, every chord is 0.5
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float)
    q = resample_arc_length(square, n=9)
    np.testing.assert_allclose(np.linalg.norm(np.diff(q, axis=0), axis=1), 0.5, rtol=1e-14)
    np.testing.assert_allclose(q[::2], square, atol=1e-15)
    # the default n = 256 on a straight line: all chords equal
    q = resample_arc_length(np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 12.0]]))
    np.testing.assert_allclose(np.linalg.norm(np.diff(q, axis=0), axis=1), 13 / 255, rtol=1e-12)


def test_resample_repeated_points_change_nothing():
    rng = np.random.default_rng(5)
    p = rng.normal(size=(12, 2))
    repeated = np.repeat(p, rng.integers(1, 4, size=12), axis=0)
    np.testing.assert_allclose(resample_arc_length(repeated, n=50), resample_arc_length(p, n=50), atol=1e-14)
    assert np.isfinite(resample_arc_length(np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]]), n=2)).all()


# ----------------------------------------------------- path distance, demos


def test_path_distance_invariances_and_order():
    t = np.linspace(0, 2 * np.pi, 300)
    figure8 = np.stack([np.sin(t), np.sin(t) * np.cos(t)], axis=1)
    # the same shape at another place and size: distance 0
    assert path_distance(4.0 * figure8 - [10.0, 2.0], figure8) == pytest.approx(0.0, abs=1e-12)
    assert path_distance(figure8, figure8) == 0.0
    # the same polyline sampled more densely (midpoints inserted, points repeated): distance 0
    dense = np.empty((2 * len(figure8) - 1, 2))
    dense[0::2] = figure8
    dense[1::2] = (figure8[:-1] + figure8[1:]) / 2
    dense = np.repeat(dense, 2, axis=0)
    assert path_distance(dense, figure8) == pytest.approx(0.0, abs=1e-12)
    # traversal order matters: the reversed figure is far away
    assert path_distance(figure8[::-1], figure8) > 0.1


def test_path_distance_hand_case():
    # both normalized segments have their 2 samples at (+-0.5, 0) and (0, +-0.5): all 4 pairs
    # are sqrt(0.5) apart, and the diagonal (2 pairs) is the cheapest alignment.
    horizontal = np.array([[0.0, 0.0], [2.0, 0.0]])
    vertical = np.array([[5.0, 1.0], [5.0, 4.0]])
    assert path_distance(horizontal, vertical, n=2) == pytest.approx(math.sqrt(0.5), rel=1e-15)


def test_reference_path_hand_case():
    a = np.array([[0.0, 0.0], [1.0, 0.0]])  # normalized: (-0.5, 0) -> (0.5, 0)
    b = np.array([[3.0, 3.0], [3.0, 7.0]])  # normalized: (0, -0.5) -> (0, 0.5)
    expected = [[-0.25, -0.25], [0.0, 0.0], [0.25, 0.25]]
    np.testing.assert_allclose(reference_path([a, b], n=3), expected, atol=1e-15)
    np.testing.assert_allclose(reference_path(np.stack([a, b]), n=3), expected, atol=1e-15)
    assert reference_path([a, np.vstack([a, [[2.0, 0.0]]])]).shape == (256, 2)  # lengths may differ


def test_demo_distance_hand_case_two_demos():
    # with two demos each one's "mean of the others" is the other: d_demo = path_distance(a, b)
    a = np.array([[0.0, 0.0], [2.0, 0.0]])
    b = np.array([[5.0, 1.0], [5.0, 4.0]])
    assert demo_distance([a, b], n=2) == pytest.approx(math.sqrt(0.5), rel=1e-15)


def test_demo_distance_is_leave_one_out_mean():
    rng = np.random.default_rng(8)
    t = np.linspace(0, 1, 80)[:, None]
    base = np.hstack([t, t**2])
    demos = [base[:: int(s)] + rng.normal(0, 0.01, size=base[:: int(s)].shape) for s in (1, 2, 3, 1, 2)]
    resampled = [resample_arc_length(normalize_path(demo)) for demo in demos]
    expected = np.mean([
        path_distance(demo, np.mean([q for j, q in enumerate(resampled) if j != i], axis=0))
        for i, demo in enumerate(demos)
    ])
    got = demo_distance(demos)
    assert got == pytest.approx(expected, rel=1e-12)
    assert 0.0 < got < 0.05


# -------------------------------------------------------------------- score


def test_score_paper_numbers():
    # 100 * (0.05 - 0.01997) / (0.05 - 0.005768) = 100 * 0.03003 / 0.044232 = 67.892...
    assert round(score(0.01997, 0.005768), 2) == 67.89
    assert score(0.01997) == pytest.approx(100 * 0.03003 / 0.044232, rel=1e-12)
    # the paper's best rollouts: DTW (x1e-2, rounded to 4 digits) -> best Score in its table
    best = {"BIN": (1.414, 81.08), "DSD-BIN": (0.781, 95.38), "BEAST": (1.222, 85.41), "DSD-BEAST": (0.947, 91.62)}
    for d_percent, paper_score in best.values():
        assert abs(score(d_percent / 100, PAPER_D_DEMO) - paper_score) <= 0.02


def test_score_clipping_and_vectorization():
    assert score(0.005768, 0.005768) == 100.0
    assert score(0.0, 0.005768) == 100.0
    assert score(0.05, 0.005768) == 0.0
    assert score(0.7, 0.005768) == 0.0
    assert score(0.03, d_demo=0.01, cutoff=0.05) == pytest.approx(50.0, rel=1e-12)
    d = np.array([[0.0, 0.0275], [0.05, 1.0]])
    out = score(d, d_demo=0.005)
    assert out.shape == (2, 2)
    np.testing.assert_allclose(out, [[100.0, 50.0], [0.0, 0.0]], rtol=1e-12)
    assert isinstance(score(0.02), float)


# ------------------------------------------------------------------- errors


def test_path_errors():
    with pytest.raises(ShapeError, match=r"path: expected an array shaped \(N, 2\) or \(N, 3\), received shape \(5,\)"):
        normalize_path(np.zeros(5))
    with pytest.raises(ShapeError, match=r"path: .* received shape \(3, 4\)"):
        normalize_path(np.zeros((3, 4)))
    with pytest.raises(ShapeError, match=r"path: expected at least 2 points, received 1"):
        normalize_path([[1.0, 2.0]])
    with pytest.raises(NonFiniteError, match=r"path: expected finite values, received 1 NaN/inf entries \(first at index \(1, 0\)\)"):
        normalize_path([[0.0, 0.0], [np.nan, 1.0]])
    with pytest.raises(ShapeError, match=r"path: expected at least two distinct points .*received 3 points all equal to \[1.0, 2.0\]"):
        normalize_path([[1.0, 2.0]] * 3)
    with pytest.raises(ShapeError, match=r"path: expected at least two distinct points"):
        resample_arc_length([[1.0, 2.0, 3.0]] * 4)
    with pytest.raises(ArgumentTypeError, match=r"path: expected a real numeric array, received dtype <U1"):
        normalize_path([["a", "b"], ["c", "d"]])


def test_resample_n_errors():
    p = [[0.0, 0.0], [1.0, 1.0]]
    with pytest.raises(OutOfRangeError, match=r"n: expected an integer >= 2, received 1"):
        resample_arc_length(p, n=1)
    with pytest.raises(ArgumentTypeError, match=r"n: expected an integer >= 2, received 2.5 \(float\)"):
        resample_arc_length(p, n=2.5)
    with pytest.raises(ArgumentTypeError, match=r"n: expected an integer >= 2, received True \(bool\)"):
        path_distance(p, p, n=True)


def test_dtw_errors():
    with pytest.raises(ShapeError, match=r"r: expected points of the same dimension as x \(2\), received shape \(4, 3\)"):
        dtw(np.zeros((3, 2)), np.zeros((4, 3)))
    with pytest.raises(ShapeError, match=r"x: expected at least 1 point, received 0"):
        dtw(np.zeros((0, 2)), np.zeros((4, 2)))
    with pytest.raises(NonFiniteError, match=r"r: expected finite values"):
        dtw(np.zeros((3, 2)), [[0.0, np.inf]])


def test_path_distance_errors_name_the_argument():
    good = [[0.0, 0.0], [1.0, 1.0]]
    with pytest.raises(ShapeError, match=r"reference: expected at least two distinct points"):
        path_distance(good, [[0.5, 0.5], [0.5, 0.5]])
    with pytest.raises(NonFiniteError, match=r"executed: expected finite values"):
        path_distance([[0.0, np.nan], [1.0, 1.0]], good)
    with pytest.raises(ShapeError, match=r"reference: expected points of the same dimension as executed \(2\), received 3-D"):
        path_distance(good, [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])


def test_demo_errors():
    good = np.array([[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(ShapeError, match=r"demos: expected at least 2 demos, received 1"):
        demo_distance([good])
    with pytest.raises(ShapeError, match=r"demos: expected at least 1 demo, received 0"):
        reference_path([])
    with pytest.raises(ShapeError, match=r"demos\[2\]: expected at least two distinct points"):
        demo_distance([good, good, np.ones((3, 2))])
    with pytest.raises(ShapeError, match=r"demos: expected paths of one dimension k, received a mix of k = \[2, 3\]"):
        reference_path([good, np.eye(3)])
    with pytest.raises(ShapeError, match=r"demos: expected a sequence of \(T, k\) paths .* received int"):
        demo_distance(3)


def test_score_errors():
    with pytest.raises(NonFiniteError, match=r"d: expected finite values"):
        score([0.01, np.nan])
    with pytest.raises(OutOfRangeError, match=r"d_demo: expected a value below cutoff=0.05, received 0.06"):
        score(0.01, d_demo=0.06)
    with pytest.raises(OutOfRangeError, match=r"d_demo: expected a value below cutoff=0.05, received 0.05"):
        score(0.01, d_demo=0.05)
    with pytest.raises(ShapeError, match=r"d_demo: expected a scalar, received shape \(2,\)"):
        score(0.01, d_demo=[0.005, 0.006])
    with pytest.raises(NonFiniteError, match=r"cutoff: expected finite values"):
        score(0.01, cutoff=np.inf)
    with pytest.raises(ArgumentTypeError, match=r"d: expected a real numeric array"):
        score("0.01")


# ------------------------------------------------------------------ first lap


def _arc(path):
    return float(np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1)).sum())


def _circle_lap(n=100, radius=50.0, center=(64.0, 64.0)):
    """One lap of ``n`` steps (~3.1 px each), clockwise on screen, from the top (smallest v) round to a point
    1.1 px below-left of the start."""
    t = np.linspace(0.0, 2 * np.pi, n + 1)
    lap = np.stack([center[0] + radius * np.sin(t), center[1] - radius * np.cos(t)], axis=1)
    lap[-1] = lap[0] + [-0.5, 1.0]
    return lap


def test_first_lap_of_two_laps_is_the_first_lap():
    lap = _circle_lap()
    twice = np.concatenate([lap, lap[1:]])
    length = _arc(lap)
    cut = first_lap(twice, start_radius=2.0, lap_length=1.5 * length)
    np.testing.assert_array_equal(cut, lap)  # the hand cut: every point up to the first return, inclusive
    # the same DTW as the hand-cut path, and not the two-lap path's
    reference = _circle_lap(n=37)
    assert path_distance(cut, reference) == path_distance(lap, reference) < 0.005
    assert path_distance(twice, reference) > 0.1
    np.testing.assert_array_equal(first_lap(twice, 2.0, 1.5 * length, down=(0.0, 1.0)), lap)  # lap ends from below


def test_first_lap_stops_at_the_first_point_inside_the_ball():
    lap = _circle_lap(n=100)
    twice = np.concatenate([lap, lap[1:]])
    step = _arc(lap[:2])  # ~3.1 px between points: a 7 px ball catches the lap two points early
    cut = first_lap(twice, start_radius=7.0, lap_length=1e6)
    inside = np.linalg.norm(lap - lap[0], axis=1) < 7.0
    first_back = np.flatnonzero(inside & (np.arange(len(lap)) > len(lap) // 2))[0]
    assert 2 * step < 7.0 < 3 * step and first_back == len(lap) - 3
    np.testing.assert_array_equal(cut, lap[: first_back + 1])


def test_first_lap_of_a_path_that_never_returns_is_one_lap_long():
    t = np.linspace(0.0, 6 * np.pi, 600)
    spiral = np.stack([(10 + 5 * t) * np.cos(t), (10 + 5 * t) * np.sin(t)], axis=1)  # moves away, never back
    lap_length = 0.4 * _arc(spiral)
    cut = first_lap(spiral, start_radius=5.0, lap_length=lap_length)
    seg = np.sqrt((np.diff(spiral, axis=0) ** 2).sum(axis=1))
    j = int(np.searchsorted(np.cumsum(seg), lap_length))  # the segment spiral[j] -> spiral[j + 1] holds the cut
    np.testing.assert_array_equal(cut[:-1], spiral[: j + 1])
    assert _arc(cut) == pytest.approx(lap_length, rel=1e-12)
    # the last point lies on that segment
    a, b = spiral[j], spiral[j + 1]
    w = np.dot(cut[-1] - a, b - a) / np.dot(b - a, b - a)
    assert 0 < w <= 1 and np.allclose(a + w * (b - a), cut[-1])


def test_first_lap_of_a_path_shorter_than_a_lap_is_unchanged():
    lap = _circle_lap()
    part = lap[:76]  # three quarters of the way round: never back, shorter than a lap
    cut = first_lap(part, start_radius=6.0, lap_length=_arc(lap))
    np.testing.assert_array_equal(cut, part)
    assert cut is not part and cut.dtype == np.float64
    np.testing.assert_array_equal(first_lap([[3.0, 4.0]], 1.0, 1.0), [[3.0, 4.0]])  # a single point
    np.testing.assert_array_equal(first_lap(lap, 2.0, _arc(lap) + 1e-9), lap)  # return at one lap length: kept


def test_first_lap_return_later_than_one_lap_length_is_cut_at_the_length():
    lap = _circle_lap()
    length = _arc(lap)
    cut = first_lap(lap, start_radius=6.0, lap_length=0.9 * length)
    assert _arc(cut) == pytest.approx(0.9 * length, rel=1e-12) and len(cut) < len(lap)


def test_first_lap_leave_radius_and_down():
    # a 3 px wobble below the start, then a full lap: the wobble is a return only when leaving the ball is enough
    wobble = np.array([[64.0, 14.0], [64.0, 17.0], [64.0, 14.5]])
    path = np.concatenate([wobble, _circle_lap()[1:]])
    np.testing.assert_array_equal(first_lap(path, 2.0, 1e6), wobble)
    np.testing.assert_array_equal(first_lap(path, 2.0, 1e6, leave_radius=20.0), path)
    # with down = +v (image rows), a return from above the start (smaller v) does not count
    above = np.array([[0.0, 0.0], [0.0, -30.0], [0.0, -1.0], [0.0, 1.0], [0.0, 3.0]])
    np.testing.assert_array_equal(first_lap(above, 2.0, 1e6, down=(0, 1)), above[:4])
    np.testing.assert_array_equal(first_lap(above, 2.0, 1e6), above[:3])
    # 3-D paths too: world "down" is -z
    path3 = np.array([[0.0, 0.0, 0.0], [0.0, 0.2, -0.2], [0.0, 0.0, -0.01]])
    np.testing.assert_array_equal(first_lap(path3, 0.025, 10.0, leave_radius=0.1, down=(0, 0, -1)), path3)
    np.testing.assert_array_equal(first_lap(path3, 0.025, 10.0, leave_radius=0.5), path3)


def test_first_lap_errors():
    p = _circle_lap()
    with pytest.raises(OutOfRangeError, match=r"start_radius: expected a finite number > 0, received 0.0"):
        first_lap(p, 0.0, 10.0)
    with pytest.raises(OutOfRangeError, match=r"lap_length: expected a finite number > 0, received -1.0"):
        first_lap(p, 1.0, -1.0)
    with pytest.raises(NonFiniteError, match=r"lap_length: expected finite values"):
        first_lap(p, 1.0, np.nan)
    with pytest.raises(OutOfRangeError, match=r"leave_radius: expected a value >= start_radius \(2.0\), received 1.0"):
        first_lap(p, 2.0, 10.0, leave_radius=1.0)
    with pytest.raises(ShapeError, match=r"down: expected a non-zero direction of shape \(2,\) like the path's points, "
                                         r"received \[0.0, 0.0, 1.0\] \(shape \(3,\)\)"):
        first_lap(p, 2.0, 10.0, down=(0, 0, 1))
    with pytest.raises(ShapeError, match=r"down: expected a non-zero direction .* received \[0.0, 0.0\] \(shape \(2,\)\)"):
        first_lap(p, 2.0, 10.0, down=(0, 0))
    with pytest.raises(NonFiniteError, match=r"down: expected finite values"):
        first_lap(p, 2.0, 10.0, down=(0, np.nan))
    with pytest.raises(ShapeError, match=r"path: expected an array shaped \(N, 2\) or \(N, 3\), received shape \(4,\)"):
        first_lap(np.zeros(4), 1.0, 1.0)
    with pytest.raises(ShapeError, match=r"start_radius: expected a scalar, received shape \(2,\)"):
        first_lap(p, [1.0, 2.0], 1.0)
