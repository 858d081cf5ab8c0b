"""Trigonometric functions that give the same bits on every x86-64 CPU (internal).

numpy picks the kernel of ``np.sin``, ``np.cos``, ``np.tan``, ``np.arccos`` and ``np.arctan2`` per CPU at run time:
on a CPU with AVX-512 (e.g. Cooper Lake) float64 goes to SIMD (SVML) kernels, elsewhere (e.g. Zen 2, AVX2) to the
C library's scalar functions. The two differ in the last bit of some results, so a DSD action decoded on one
machine differed from the same action decoded on another (seen: the golden records' DTW moved in its 16th digit
between an AVX-512 and an AVX2 machine), as BLAS kernels do for sums (:mod:`dsd_bench._exact`). The functions
here always call the C library's scalar function for each element (``math.sin`` etc., compiled by numba into
ufuncs, :mod:`dsd_bench._libm_kernels`), so they equal numpy's results on an AVX2 machine and ``math``'s
everywhere. They take what the numpy functions take (arrays, scalars, ``out=``) for float64 and float32 input.

>>> import math
>>> import numpy as np
>>> x = np.linspace(-3, 3, 7)
>>> bool(np.all(sin(x) == [math.sin(v) for v in x])), float(arctan2(1.0, 1.0)) == math.atan2(1.0, 1.0)
(True, True)
"""

from __future__ import annotations

__all__ = ["sin", "cos", "tan", "arccos", "arctan2"]

_kernels = None


def _k():
    global _kernels
    if _kernels is None:
        from dsd_bench import _libm_kernels

        _kernels = _libm_kernels
    return _kernels


def sin(x, out=None):
    """``numpy.sin`` with the C library's scalar ``sin`` on every CPU."""
    return _k().sin(x) if out is None else _k().sin(x, out=out)


def cos(x, out=None):
    """``numpy.cos`` with the C library's scalar ``cos`` on every CPU."""
    return _k().cos(x) if out is None else _k().cos(x, out=out)


def tan(x, out=None):
    """``numpy.tan`` with the C library's scalar ``tan`` on every CPU."""
    return _k().tan(x) if out is None else _k().tan(x, out=out)


def arccos(x, out=None):
    """``numpy.arccos`` with the C library's scalar ``acos`` on every CPU."""
    return _k().arccos(x) if out is None else _k().arccos(x, out=out)


def arctan2(y, x, out=None):
    """``numpy.arctan2`` with the C library's scalar ``atan2`` on every CPU."""
    return _k().arctan2(y, x) if out is None else _k().arctan2(y, x, out=out)
