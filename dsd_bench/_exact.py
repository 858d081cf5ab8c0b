"""BLAS-free vector arithmetic for the env step and the scripted experts' action path (internal).

``numpy.linalg.norm`` of a vector, ``numpy.dot`` and the ``@`` operator hand float64
work to BLAS (``ddot``, ``dgemv``, ``dgemm``), whose kernel is picked per CPU at
run time: OpenBLAS's Cooperlake, SkylakeX, Haswell, Zen and Prescott kernels use
fused multiply-adds or not, and sum in different orders, so the same expression can
differ in its last bit from one machine to another - whatever the BLAS thread count
(:mod:`dsd_bench._threads` pins that, not the kernel). A scripted expert in contact
amplifies one such bit until a demo fails on one machine and succeeds on the next.

The functions here compute the same quantities from element-wise products and sums
in a fixed order (``numpy``'s element-wise multiply and add round every operation
and never fuse them), so an expert built on them gives bit-identical actions for
bit-identical observations on every machine, and the envs' success checks and
rewards (:mod:`dsd_bench.envs`) the same values for the same states. They take
``(..., D)`` arrays. The delta-EEF controller's per-step IK has its own compiled
kernels in the same spirit (:mod:`dsd_bench.envs.core._ik_kernels`).

>>> import numpy as np
>>> float(norm([3.0, 4.0])), float(dot([1.0, 2.0], [3.0, 4.0]))
(5.0, 11.0)
>>> matmul(np.eye(3), [1.0, 2.0, 3.0])
array([1., 2., 3.])
"""

from __future__ import annotations

import numpy as np

from dsd_bench.errors import ShapeError

__all__ = ["dot", "norm", "matmul"]

_SMALL = 64  # up to this many products, :func:`dot` sums Python floats (IEEE doubles, the same operations)


def dot(a, b) -> np.ndarray:
    """``sum(a * b)`` over the last axis, summed left to right (a float for two vectors).

    >>> dot([[1.0, 0.0], [0.0, 2.0]], [1.0, 1.0])
    array([1., 2.])
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape[-1:] != b.shape[-1:]:
        raise ShapeError(f"dot: expected arrays with the same last dimension, received shapes {a.shape} and {b.shape}")
    p = a * b
    if p.ndim <= 2 and p.size <= _SMALL:  # a few vectors: the same roundings on Python floats, less overhead
        sums = [_sum(row) for row in p.tolist()] if p.ndim == 2 else _sum(p.tolist())
        return np.array(sums)[()]
    acc = p[..., 0]
    for i in range(1, p.shape[-1]):
        acc = acc + p[..., i]
    return acc[()]


def _sum(values: list) -> float:
    acc = values[0]
    for v in values[1:]:
        acc = acc + v
    return acc


def norm(x) -> np.ndarray:
    """Euclidean norm over the last axis, :func:`dot` of ``x`` with itself under a square root.

    >>> norm([[3.0, 4.0], [0.0, 0.0]])
    array([5., 0.])
    """
    x = np.asarray(x, float)
    return np.sqrt(dot(x, x))


def matmul(a, b) -> np.ndarray:
    """``a @ b`` for a matrix ``a`` ``(m, k)`` and a vector ``(k,)`` or matrix ``(k, n)`` ``b``, summed in ``k`` order.

    >>> matmul([[0.0, -1.0], [1.0, 0.0]], [[1.0, 2.0], [3.0, 4.0]])
    array([[-3., -4.],
           [ 1.,  2.]])
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.ndim != 2 or b.ndim not in (1, 2) or a.shape[1] != b.shape[0]:
        raise ShapeError(f"matmul: expected a (m, k) matrix and a (k,) or (k, n) array, received shapes "
                         f"{a.shape} and {b.shape}")
    if b.ndim == 1:
        return dot(a, b)
    acc = a[:, :1] * b[0]
    for i in range(1, a.shape[1]):
        acc = acc + a[:, i:i + 1] * b[i]
    return acc
