"""The compiled element-wise kernels behind :mod:`dsd_bench._libm` (internal; imported on first use).

Each is a numpy ufunc built by ``numba.vectorize`` from the ``math`` function of the same name: numba lowers it to
a call of the C library's scalar ``sin``, ``atan2``, ... for every element, with no SIMD variant and no
``fastmath``. Cached on disk by numba like the IK kernels.
"""

from __future__ import annotations

import math

import numba

_SIGNATURES = ["float32(float32)", "float64(float64)"]   # float32 first: numpy picks the first loop that fits
_SIGNATURES2 = ["float32(float32, float32)", "float64(float64, float64)"]


@numba.vectorize(_SIGNATURES, cache=True)
def sin(x):
    return math.sin(x)


@numba.vectorize(_SIGNATURES, cache=True)
def cos(x):
    return math.cos(x)


@numba.vectorize(_SIGNATURES, cache=True)
def tan(x):
    return math.tan(x)


@numba.vectorize(_SIGNATURES, cache=True)
def arccos(x):
    return math.acos(x)


@numba.vectorize(_SIGNATURES2, cache=True)
def arctan2(y, x):
    return math.atan2(y, x)
