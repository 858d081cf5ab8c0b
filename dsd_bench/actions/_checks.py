"""Argument checks shared by the action functions (internal)."""

from __future__ import annotations

import numpy as np

from dsd_bench.errors import ArgumentTypeError, NonFiniteError, ShapeError


def as_float_array(x, name: str) -> np.ndarray:
    """Return ``x`` as a floating array; float32/float64 are kept, integers become float64, booleans are refused."""
    try:
        arr = np.asarray(x)
    except Exception as exc:  # pragma: no cover - numpy raises many kinds here
        raise ArgumentTypeError(f"{name}: could not convert {type(x).__name__} to an array ({exc})") from exc
    if arr.dtype == np.float32 or arr.dtype == np.float64:
        return arr
    if arr.dtype.kind in "iuf":
        return arr.astype(np.float64)
    if arr.dtype.kind == "b":
        raise ArgumentTypeError(f"{name}: expected a real numeric array, received dtype bool (booleans are not "
                                "magnitudes or angles; convert with .astype(float) if that is meant)")
    raise ArgumentTypeError(f"{name}: expected a real numeric array, received dtype {arr.dtype}")


def check_last_dim(arr: np.ndarray, size: int, name: str, what: str = "") -> None:
    if arr.ndim == 0 or arr.shape[-1] != size:
        extra = f" ({what})" if what else ""
        raise ShapeError(
            f"{name}: expected an array shaped (..., {size}){extra}, received shape {arr.shape}"
        )


def check_trailing_shape(arr: np.ndarray, shape: tuple[int, ...], name: str) -> None:
    if arr.shape[arr.ndim - len(shape):] != shape or arr.ndim < len(shape):
        dims = ", ".join(str(s) for s in shape)
        raise ShapeError(f"{name}: expected an array shaped (..., {dims}), received shape {arr.shape}")


def check_finite(arr: np.ndarray, name: str) -> None:
    # A sum is finite unless some entry is NaN/inf (or the sum overflows, which the full check sorts out).
    if np.isfinite(np.add.reduce(arr, axis=None)) or np.isfinite(arr).all():
        return
    bad = np.argwhere(~np.isfinite(arr))
    first = tuple(int(i) for i in bad[0])
    raise NonFiniteError(
        f"{name}: expected finite values, received {len(bad)} NaN/inf entries (first at index {first})"
    )
