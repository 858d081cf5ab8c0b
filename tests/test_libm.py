"""dsd_bench._libm: numpy's trigonometric functions with the C library's scalar results, on every CPU.

The oracle is Python's ``math`` module, which calls the same C functions one value at a time."""

import math

import numpy as np
import pytest

from dsd_bench import _libm

RNG = np.random.default_rng(7)
VALUES = np.concatenate([RNG.uniform(-4, 4, 4000), RNG.uniform(-1e6, 1e6, 500), RNG.normal(0, 1e-8, 500),
                         [0.0, -0.0, math.pi, -math.pi / 2, 1e300, 5e-324]])
UNARY = [("sin", math.sin), ("cos", math.cos), ("tan", math.tan)]


@pytest.mark.parametrize("name, oracle", UNARY)
def test_each_value_is_the_c_library_value(name, oracle):
    got = getattr(_libm, name)(VALUES)
    assert got.dtype == np.float64 and got.shape == VALUES.shape
    np.testing.assert_array_equal(got, [oracle(v) for v in VALUES])


def test_arccos_and_arctan2_are_the_c_library_values():
    x = np.clip(VALUES[:4000] / 4, -1, 1)
    np.testing.assert_array_equal(_libm.arccos(x), [math.acos(v) for v in x])
    y = RNG.uniform(-3, 3, (50, 3))
    x = np.concatenate([RNG.uniform(-3, 3, (49, 3)), np.zeros((1, 3))])
    np.testing.assert_array_equal(_libm.arctan2(y, x), [[math.atan2(a, b) for a, b in zip(r, s)] for r, s in zip(y, x)])


def test_they_follow_numpy_for_shapes_dtypes_scalars_and_out():
    grid = RNG.uniform(-2, 2, (4, 5, 3))
    assert _libm.sin(grid).shape == (4, 5, 3) and _libm.arctan2(grid, grid[0, 0]).shape == (4, 5, 3)
    assert _libm.cos(grid.astype(np.float32)).dtype == np.float32 and _libm.sin(np.arange(3)).dtype == np.float64
    assert float(_libm.sin(0.5)) == math.sin(0.5) and float(_libm.arctan2(1.0, -1.0)) == math.atan2(1.0, -1.0)
    out = np.empty_like(grid)
    assert _libm.cos(grid, out=out) is out and np.array_equal(out, _libm.cos(grid))
    with np.errstate(invalid="ignore"):
        assert np.isnan(_libm.sin(np.array([np.nan, np.inf]))).all()


def test_a_non_numeric_input_is_refused():
    with pytest.raises(TypeError, match="ufunc 'sin' not supported for the input types"):
        _libm.sin(np.array(["a"]))
