"""Compiled, BLAS-free arithmetic of the delta-EEF controller's step (internal; see
:mod:`dsd_bench.envs.core.controller`).

``j @ j.T``, ``numpy.linalg.solve`` and ``np.linalg.norm`` of a vector go to BLAS and
LAPACK, whose kernel is picked per CPU at run time and moves the result's last bit
from one machine to the next (see :mod:`dsd_bench._exact`); in contact, the physics
amplifies that bit until a demo differs. These numba kernels compute the same
quantities with scalar loops in a fixed order: every sum runs left to right over its
index, and the symmetric positive definite ``J J^T + lambda^2 I`` is solved by a
Cholesky factorisation. numba compiles them without ``fastmath``, so LLVM neither
reorders a sum nor fuses a multiply and an add: the same inputs give the same bits on
every CPU. One call does what took ~10 numpy calls, so a step is also faster.

The first call in a process loads them from numba's on-disk cache (or compiles them,
a few seconds, once per machine); the controller imports this module lazily.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["goal_update", "dls", "servo_targets"]


@numba.njit(cache=True, nogil=True)
def _matmul(a, b, transpose_b):
    """``a @ b`` (``a @ b.T`` with ``transpose_b``) of two small matrices, each sum in index order."""
    n, k = a.shape
    m = b.shape[0] if transpose_b else b.shape[1]
    out = np.empty((n, m))
    for r in range(n):
        for c in range(m):
            acc = a[r, 0] * (b[c, 0] if transpose_b else b[0, c])
            for i in range(1, k):
                acc = acc + a[r, i] * (b[c, i] if transpose_b else b[i, c])
            out[r, c] = acc
    return out


@numba.njit(cache=True, nogil=True)
def goal_update(goal_pos, dpos, lo, hi, tcp, max_lead, drot, goal_rot, tcp_rot):
    """The goal pose after one raw delta: ``(goal_pos, goal_rot, goal_rot @ tcp_rot.T, goal_pos - tcp)``.

    ``goal_pos + dpos`` clipped to ``[lo, hi]``, then pulled to within ``max_lead`` of
    ``tcp``; ``goal_rot`` is ``drot @ goal_rot``.
    """
    goal = np.empty(3)
    lead = np.empty(3)
    for i in range(3):
        goal[i] = min(max(goal_pos[i] + dpos[i], lo[i]), hi[i])
        lead[i] = goal[i] - tcp[i]
    dist = np.sqrt(lead[0] * lead[0] + lead[1] * lead[1] + lead[2] * lead[2])
    if dist > max_lead:
        scale = max_lead / dist
        for i in range(3):
            goal[i] = tcp[i] + lead[i] * scale
            lead[i] = goal[i] - tcp[i]
    rot = _matmul(drot, goal_rot, False)
    return goal, rot, _matmul(rot, tcp_rot, True), lead


@numba.njit(cache=True, nogil=True)
def _solve_spd(a, diag, b):
    """``x`` with ``(a + diag I) x = b`` for a symmetric positive definite ``a`` (Cholesky ``L L^T``)."""
    n = a.shape[0]
    low = np.zeros((n, n))
    for r in range(n):
        for c in range(r + 1):
            acc = a[r, c] + diag if r == c else a[r, c]
            for i in range(c):
                acc = acc - low[r, i] * low[c, i]
            low[r, c] = np.sqrt(acc) if r == c else acc / low[c, c]
    x = np.empty(n)
    for r in range(n):  # L y = b
        acc = b[r]
        for i in range(r):
            acc = acc - low[r, i] * x[i]
        x[r] = acc / low[r, r]
    for r in range(n - 1, -1, -1):  # L^T x = y
        acc = x[r]
        for i in range(r + 1, n):
            acc = acc - low[i, r] * x[i]
        x[r] = acc / low[r, r]
    return x


@numba.njit(cache=True, nogil=True)
def _mat_vec(a, v, transpose_a):
    """``a @ v`` (``a.T @ v`` with ``transpose_a``), each sum in index order."""
    n, k = (a.shape[1], a.shape[0]) if transpose_a else (a.shape[0], a.shape[1])
    out = np.empty(n)
    for r in range(n):
        acc = (a[0, r] if transpose_a else a[r, 0]) * v[0]
        for i in range(1, k):
            acc = acc + (a[i, r] if transpose_a else a[r, i]) * v[i]
        out[r] = acc
    return out


@numba.njit(cache=True, nogil=True)
def dls(jac, dof_idx, qpos, qpos_idx, err, damping2, gain, home):
    """One damped least-squares step ``dq = J^T (J J^T + damping2 I)^-1 err`` plus the null-space pull
    ``(I - J^T (J J^T + 1e-8 I)^-1 J) gain (home - q)`` (none where ``gain`` is 0).

    ``jac`` is MuJoCo's ``(6, nv)`` site Jacobian (translation rows first), ``dof_idx`` the arm's
    columns, ``q = qpos[qpos_idx]``.
    """
    n = dof_idx.shape[0]
    j = np.empty((6, n))
    for r in range(6):
        for c in range(n):
            j[r, c] = jac[r, dof_idx[c]]
    jjt = _matmul(j, j, True)
    dq = _mat_vec(j, _solve_spd(jjt, damping2, err), True)
    if gain != 0.0:
        pull = np.empty(n)
        for c in range(n):
            pull[c] = gain * (home[c] - qpos[qpos_idx[c]])
        back = _mat_vec(j, _solve_spd(jjt, 1e-8, _mat_vec(j, pull, False)), True)
        for c in range(n):
            dq[c] = dq[c] + (pull[c] - back[c])
    return dq


@numba.njit(cache=True, nogil=True)
def servo_targets(jac, dof_idx, qpos, qpos_idx, err, damping2, gain, home, joint_ranges, ctrl, act_idx):
    """``ctrl[act_idx] = clip(q + dls(...), joint_ranges[:, 0], joint_ranges[:, 1])``, in place."""
    dq = dls(jac, dof_idx, qpos, qpos_idx, err, damping2, gain, home)
    for c in range(dof_idx.shape[0]):
        ctrl[act_idx[c]] = min(max(qpos[qpos_idx[c]] + dq[c], joint_ranges[c, 0]), joint_ranges[c, 1])
