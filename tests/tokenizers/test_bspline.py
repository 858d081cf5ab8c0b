"""BSplineTokenizer (BEAST): basis against scipy, exact fits of splines, error on smooth paths, order, bounds."""

import json

import numpy as np
import pytest
from scipy.interpolate import BSpline

from dsd_bench.errors import NotFittedError, ShapeError, StatisticsError, TokenError
from dsd_bench.tokenizers import BSplineTokenizer, tokenizer_from_dict
from dsd_bench.tokenizers.bspline import clamped_knots

T, N, P = 20, 10, 4


def spline_chunks(rng, n, dim, tok=None):
    """Chunks that are degree-4 clamped B-splines, evaluated by scipy (the oracle), and their control points."""
    ctrl = rng.uniform(-1, 1, (n, N, dim))
    knots = clamped_knots(N, P)
    t = np.linspace(0, 1, T)
    x = np.stack([BSpline(knots, c, P)(t) for c in ctrl])
    return x, ctrl


def test_basis_matches_scipy_design_matrix():
    tok = BSplineTokenizer()
    t = np.linspace(0, 1, T)
    ref = BSpline.design_matrix(t, clamped_knots(N, P), P).toarray()
    assert np.allclose(tok.basis, ref, atol=1e-13)
    ref0 = BSpline.design_matrix(t, np.linspace(0, 1, N + 1), 0, extrapolate=True).toarray()
    assert np.allclose(tok.gripper_basis, ref0)
    assert np.allclose(tok.basis.sum(1), 1) and (tok.basis >= 0).all()


def test_spline_trajectories_are_fitted_exactly_and_tokenized_within_half_a_bin():
    rng = np.random.default_rng(0)
    x, ctrl = spline_chunks(rng, 64, 3)
    tok = BSplineTokenizer().fit(x)
    assert np.allclose(tok.control_points(x), ctrl, atol=1e-6)
    half_bin = ((tok.high - tok.low) / 2 / 256).max()
    assert np.abs(tok.decode(tok.encode(x)) - x).max() <= half_bin * (1 + 1e-6) + 1e-6


def test_batched_fit_equals_per_chunk_lstsq():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(30, T, 7))
    tok = BSplineTokenizer()
    ref = np.stack([np.linalg.lstsq(tok.basis, c, rcond=None)[0] for c in x])
    assert np.allclose(tok.control_points(x), ref, atol=1e-6)


def test_smooth_trajectories_round_trip_below_0_01():
    # Stated bound: sinusoids of up to one period per chunk in [-1, 1] come back within 0.01.
    rng = np.random.default_rng(2)
    t = np.linspace(0, 1, T)[None, :, None]
    x = np.sin(2 * np.pi * t * rng.uniform(0.1, 1.0, (200, 1, 7)) + rng.uniform(0, 2 * np.pi, (200, 1, 7)))
    tok = BSplineTokenizer().fit(x)
    assert np.abs(tok.decode(tok.encode(x)) - x).max() < 0.01


def test_token_order_is_control_point_major():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(5, T, 3))
    tok = BSplineTokenizer().fit(x)
    tokens = tok.encode(x)
    ctrl = tok.control_points(x)
    assert tokens.shape == (5, N * 3) == (5, tok.tokens_per_chunk())
    for k in (0, 4, 9):
        for d in range(3):
            w = (tok.high[k, d] - tok.low[k, d]) / 256
            expect = np.clip(np.floor((ctrl[:, k, d] - tok.low[k, d]) / w), 0, 255)
            assert np.array_equal(tokens[:, k * 3 + d], expect)


def test_gripper_uses_a_piecewise_constant_spline():
    tok = BSplineTokenizer(gripper_dims=[1])
    g = np.where(np.arange(T) < 8, -1.0, 1.0)  # switches at a piece boundary (pieces of 2 steps)
    x = np.stack([np.linspace(0, 1, T), g], -1)[None]
    x = np.concatenate([x, -x])
    tok.fit(x)
    assert np.allclose(tok.control_points(x)[0, :, 1], [-1] * 4 + [1] * 6)
    assert np.abs(tok.decode(tok.encode(x))[..., 1] - x[..., 1]).max() <= 2 / 512 + 1e-9


def test_bounds_are_frozen_after_fit_and_out_of_bounds_points_clip():
    rng = np.random.default_rng(4)
    tok = BSplineTokenizer(fixed_bounds={1: (-1.0, 1.0)}).fit(rng.uniform(-0.1, 0.1, (20, T, 2)))
    low, high = tok.low.copy(), tok.high.copy()
    assert (tok.low[:, 1] == -1).all() and (tok.high[:, 1] == 1).all()
    tokens = tok.encode(np.full((1, T, 2), 5.0))
    assert np.array_equal(tok.low, low) and np.array_equal(tok.high, high)
    assert (tokens == 255).all()


def test_constant_channel_and_save_load_identity():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(10, T, 3))
    x[..., 2] = 0.5
    tok = BSplineTokenizer(gripper_dims=[2]).fit(x)
    assert np.allclose(tok.decode(tok.encode(x))[..., 2], 0.5, atol=1e-7)
    again = tokenizer_from_dict(json.loads(json.dumps(tok.to_dict())))
    assert np.array_equal(again.encode(x), tok.encode(x))
    assert np.array_equal(again.decode(tok.encode(x)), tok.decode(tok.encode(x)))


def test_errors():
    with pytest.raises(NotFittedError, match="call fit"):
        BSplineTokenizer().encode(np.zeros((1, T, 2)))
    tok = BSplineTokenizer().fit(np.random.default_rng(0).normal(size=(4, T, 2)))
    with pytest.raises(ShapeError, match=r"\(\.\.\., 20, 2\).*received shape \(1, 19, 2\)"):
        tok.encode(np.zeros((1, 19, 2)))
    with pytest.raises(TokenError, match=r"expected an array shaped \(\.\.\., 20\).*received shape \(1, 21\)"):
        tok.decode(np.zeros((1, 21), int))
    with pytest.raises(TokenError, match=r"received 1 outside it at \(0, 3\)=300"):
        tok.decode(np.array([[0, 0, 0, 300] + [0] * 16]))
    with pytest.raises(ShapeError, match="degree < n_ctrl"):
        BSplineTokenizer(n_ctrl=4, degree=4)
    with pytest.raises(ShapeError, match="at most chunk_len"):
        BSplineTokenizer(n_ctrl=10, chunk_len=5)
    with pytest.raises(ShapeError, match=r"channels \[6\] do not exist in 2-D chunks"):
        BSplineTokenizer(gripper_dims=[6]).fit(np.zeros((2, T, 2)))
    with pytest.raises(ShapeError, match="basis is for 20 steps, received 10"):
        tok.tokens_per_chunk(10, 2)
    with pytest.raises(StatisticsError, match=r"fixed_bounds\[0\]: expected low < high"):
        BSplineTokenizer(fixed_bounds={0: (1, 1)})
    with pytest.raises(StatisticsError, match="at least one chunk"):
        BSplineTokenizer().fit(np.zeros((0, T, 2)))
    d = tok.to_dict()
    d["low"] = [[0.0]]
    with pytest.raises(StatisticsError, match=r"expected shape \(10, 2\)"):
        BSplineTokenizer.from_dict(d)


def test_parameter_errors():
    with pytest.raises(ShapeError, match="n_ctrl: expected an integer >= 1, received 0"):
        BSplineTokenizer(n_ctrl=0)
    with pytest.raises(NotFittedError, match="dimension are unknown"):
        BSplineTokenizer().tokens_per_chunk()
    from dsd_bench.errors import UnknownNameError
    with pytest.raises(UnknownNameError, match="expected type 'bspline', received 'fast'"):
        BSplineTokenizer.from_dict({"type": "fast"})
