"""Rotation conversions: roll-pitch-yaw, rotation matrices, rotation vectors, quaternions.

All functions are batched over leading dimensions, pure numpy, and keep the
input's floating dtype (float32 stays float32; integers become float64).

Conventions
-----------
* **RPY** ``(roll, pitch, yaw)`` means ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``
  (extrinsic x-y-z; scipy's ``Rotation.from_euler("xyz", rpy)``).
  :func:`matrix_to_rpy` returns roll, yaw in ``[-pi, pi]`` and pitch in
  ``[-pi/2, pi/2]``. At gimbal lock (``cos(pitch) = 0``) only ``roll - yaw``
  (pitch = +pi/2) or ``roll + yaw`` (pitch = -pi/2) is defined; dsd-bench sets
  **yaw = 0** there and puts the whole rotation into roll.
* **Rotation vectors** ``omega = angle * axis`` with ``|omega| <= pi``.
  :func:`matrix_to_rotvec` uses a series branch for small angles and a
  dedicated branch near pi (the axis from the symmetric part of R). At an angle
  of exactly pi (where ``axis`` and ``-axis`` give the same rotation) the axis
  is chosen in the *upper hemisphere*: ``z > 0``, or ``z == 0`` and ``y > 0``,
  or ``z == y == 0`` and ``x > 0`` (see :func:`canonical_pi_axis`).
* **Quaternions** are ``(w, x, y, z)`` with ``w >= 0``.

Example
-------
>>> import numpy as np
>>> from dsd_bench.actions.rotations import rpy_to_matrix, matrix_to_rpy
>>> R = rpy_to_matrix(np.array([0.1, -0.2, 0.3]))
>>> np.round(matrix_to_rpy(R), 12)
array([ 0.1, -0.2,  0.3])
"""

from __future__ import annotations

import numpy as np

from dsd_bench import _libm
from dsd_bench.actions._checks import as_float_array, check_finite, check_last_dim, check_trailing_shape

__all__ = [
    "rpy_to_matrix",
    "matrix_to_rpy",
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "rpy_to_quat",
    "quat_to_rotvec",
    "rotvec_to_quat",
    "quat_to_matrix",
    "canonical_pi_axis",
]


def _eps(dtype) -> float:
    return float(np.finfo(dtype).eps)


def rpy_to_matrix(rpy) -> np.ndarray:
    """``(..., 3)`` roll-pitch-yaw in radians -> ``(..., 3, 3)`` matrices ``Rz(yaw) Ry(pitch) Rx(roll)``.

    >>> rpy_to_matrix([0.0, 0.0, np.pi / 2]).round(12) + 0.0
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    """
    rpy = as_float_array(rpy, "rpy")
    check_last_dim(rpy, 3, "rpy", "roll, pitch, yaw")
    cr, cp, cy = _libm.cos(rpy[..., 0]), _libm.cos(rpy[..., 1]), _libm.cos(rpy[..., 2])
    sr, sp, sy = _libm.sin(rpy[..., 0]), _libm.sin(rpy[..., 1]), _libm.sin(rpy[..., 2])
    out = np.empty(rpy.shape[:-1] + (3, 3), dtype=rpy.dtype)
    out[..., 0, 0] = cy * cp
    out[..., 0, 1] = cy * sp * sr - sy * cr
    out[..., 0, 2] = cy * sp * cr + sy * sr
    out[..., 1, 0] = sy * cp
    out[..., 1, 1] = sy * sp * sr + cy * cr
    out[..., 1, 2] = sy * sp * cr - cy * sr
    out[..., 2, 0] = -sp
    out[..., 2, 1] = cp * sr
    out[..., 2, 2] = cp * cr
    return out


def _matrix_entries_to_rpy(r00, r01, r02, r10, r11, r12, r20):
    """Robust RPY extraction from seven matrix entries (batched arrays, one dtype).

    yaw comes from the first column; the remaining ``Rz(yaw)^T R = Ry(pitch) Rx(roll)``
    is then read off entries of magnitude ~1, so roll and pitch stay accurate
    arbitrarily close to gimbal lock.
    """
    dtype = np.result_type(r00)
    h = np.hypot(r00, r10)
    lock = h <= 16 * _eps(dtype)
    safe_h = np.where(lock, 1, h)
    cy = np.where(lock, 1, r00 / safe_h)
    sy = np.where(lock, 0, r10 / safe_h)
    yaw = np.where(lock, 0, _libm.arctan2(r10, r00))
    # M = Rz(-yaw) R; M00 = cp, M20 = -sp, M11 = cr, M12 = -sr
    m00 = cy * r00 + sy * r10
    m11 = cy * r11 - sy * r01
    m12 = cy * r12 - sy * r02
    pitch = _libm.arctan2(-r20, m00)
    roll = _libm.arctan2(-m12, m11)
    return roll, pitch, yaw


def matrix_to_rpy(matrix) -> np.ndarray:
    """``(..., 3, 3)`` rotation matrices -> ``(..., 3)`` roll-pitch-yaw (see the module conventions).

    At gimbal lock yaw is set to 0:

    >>> matrix_to_rpy(rpy_to_matrix([0.3, np.pi / 2, 0.2])).round(12)
    array([0.1       , 1.57079633, 0.        ])
    """
    m = as_float_array(matrix, "matrix")
    check_trailing_shape(m, (3, 3), "matrix")
    roll, pitch, yaw = _matrix_entries_to_rpy(
        m[..., 0, 0], m[..., 0, 1], m[..., 0, 2],
        m[..., 1, 0], m[..., 1, 1], m[..., 1, 2],
        m[..., 2, 0],
    )
    return np.stack([roll, pitch, yaw], axis=-1).astype(m.dtype, copy=False)


def _sinc_terms(theta):
    """``sin(t)/t`` and ``(1 - cos(t))/t**2`` with Taylor branches near 0."""
    small = theta < 1e-4 if theta.dtype == np.float64 else theta < 3e-2
    t2 = theta * theta
    safe = np.where(small, 1, theta)
    a = np.where(small, 1 - t2 / 6 + t2 * t2 / 120, _libm.sin(safe) / safe)
    b = np.where(small, 0.5 - t2 / 24 + t2 * t2 / 720, (1 - _libm.cos(safe)) / (safe * safe))
    return a, b


def rotvec_to_matrix(rotvec) -> np.ndarray:
    """``(..., 3)`` rotation vectors -> ``(..., 3, 3)`` matrices (Rodrigues, series near 0).

    >>> rotvec_to_matrix([0.0, 0.0, np.pi / 2]).round(12) + 0.0
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    """
    w = as_float_array(rotvec, "rotvec")
    check_last_dim(w, 3, "rotvec", "axis * angle")
    theta = np.linalg.norm(w, axis=-1)
    a, b = _sinc_terms(theta)
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    out = np.empty(w.shape[:-1] + (3, 3), dtype=w.dtype)
    out[..., 0, 0] = 1 - b * (y * y + z * z)
    out[..., 1, 1] = 1 - b * (x * x + z * z)
    out[..., 2, 2] = 1 - b * (x * x + y * y)
    out[..., 0, 1] = b * x * y - a * z
    out[..., 1, 0] = b * x * y + a * z
    out[..., 0, 2] = b * x * z + a * y
    out[..., 2, 0] = b * x * z - a * y
    out[..., 1, 2] = b * y * z - a * x
    out[..., 2, 1] = b * y * z + a * x
    return out


def canonical_pi_axis(axis) -> np.ndarray:
    """Flip ``(..., 3)`` axes into the upper hemisphere (the convention at angle pi).

    >>> canonical_pi_axis(np.array([0.6, 0.0, -0.8]))
    array([-0.6, -0. ,  0.8])
    """
    n = np.asarray(axis)
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    flip = (z < 0) | ((z == 0) & ((y < 0) | ((y == 0) & (x < 0))))
    return np.where(flip[..., None], -n, n)


def matrix_to_rotvec(matrix) -> np.ndarray:
    """``(..., 3, 3)`` rotation matrices -> ``(..., 3)`` rotation vectors with ``|omega| <= pi``.

    Series branch below 1e-4 rad (float64), axis from the symmetric part of R
    above pi/2, upper-hemisphere axis at exactly pi (module conventions).

    >>> matrix_to_rotvec(rotvec_to_matrix([0.0, 0.0, -np.pi])).round(12)
    array([0.        , 0.        , 3.14159265])
    """
    m = as_float_array(matrix, "matrix")
    check_trailing_shape(m, (3, 3), "matrix")
    dtype = m.dtype
    v = np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], axis=-1
    ) * dtype.type(0.5)
    sin_t = np.linalg.norm(v, axis=-1)
    cos_t = (np.trace(m, axis1=-2, axis2=-1) - 1) * dtype.type(0.5)
    theta = _libm.arctan2(sin_t, cos_t)
    near_pi = cos_t < 0
    a, _ = _sinc_terms(np.where(near_pi, 0, theta))
    omega = v / a[..., None]

    if np.any(near_pi):
        mp = m[near_pi]
        cp = cos_t[near_pi]
        sym = (mp + np.swapaxes(mp, -1, -2)) * dtype.type(0.5) - cp[..., None, None] * np.eye(3, dtype=dtype)
        diag = np.diagonal(sym, axis1=-2, axis2=-1)
        k = np.argmax(diag, axis=-1)
        col = np.take_along_axis(sym, k[..., None, None], axis=-1)[..., 0]
        axis = col / np.linalg.norm(col, axis=-1, keepdims=True)
        vp = v[near_pi]
        dot = np.einsum("...i,...i->...", axis, vp)
        at_pi = sin_t[near_pi] <= 16 * _eps(dtype)
        axis = np.where((dot < 0)[..., None], -axis, axis)
        axis = np.where(at_pi[..., None], canonical_pi_axis(axis), axis)
        omega[near_pi] = axis * theta[near_pi][..., None]
    return omega.astype(dtype, copy=False)


def rpy_to_quat(rpy) -> np.ndarray:
    """``(..., 3)`` roll-pitch-yaw -> ``(..., 4)`` unit quaternions ``(w, x, y, z)``, ``w >= 0``."""
    rpy = as_float_array(rpy, "rpy")
    check_last_dim(rpy, 3, "rpy", "roll, pitch, yaw")
    w, x, y, z = _rpy_to_quat_parts(rpy[..., 0], rpy[..., 1], rpy[..., 2])
    q = np.stack([w, x, y, z], axis=-1)
    return np.where((w < 0)[..., None], -q, q)


def _rpy_to_quat_parts(roll, pitch, yaw):
    half = roll.dtype.type(0.5)
    cr, sr = _libm.cos(roll * half), _libm.sin(roll * half)
    cp, sp = _libm.cos(pitch * half), _libm.sin(pitch * half)
    cy, sy = _libm.cos(yaw * half), _libm.sin(yaw * half)
    cpcy, spsy, cpsy, spcy = cp * cy, sp * sy, cp * sy, sp * cy
    w = cr * cpcy + sr * spsy
    x = sr * cpcy - cr * spsy
    y = cr * spcy + sr * cpsy
    z = cr * cpsy - sr * spcy
    return w, x, y, z


def _quat_parts_to_angle_axis(w, x, y, z):
    """Angle in ``[0, pi]`` and unit axis (``e3`` at angle 0, upper hemisphere at pi)."""
    dtype = np.result_type(w)
    flip = w < 0
    sign = np.where(flip, -1, 1).astype(dtype)
    w = w * sign
    x, y, z = x * sign, y * sign, z * sign
    s = np.sqrt(x * x + y * y + z * z)
    angle = 2 * _libm.arctan2(s, w)
    zero = s == 0
    inv = np.where(zero, 0, 1 / np.where(zero, 1, s))
    nx, ny, nz = x * inv, y * inv, z * inv
    nz = np.where(zero, 1, nz)
    at_pi = w <= 8 * _eps(dtype)
    if np.any(at_pi):
        n = np.stack([nx, ny, nz], axis=-1)
        n = np.where(at_pi[..., None], canonical_pi_axis(n), n)
        nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    return angle, nx, ny, nz


def quat_to_rotvec(quat) -> np.ndarray:
    """``(..., 4)`` quaternions ``(w, x, y, z)`` -> ``(..., 3)`` rotation vectors, ``|omega| <= pi``."""
    q = as_float_array(quat, "quat")
    check_last_dim(q, 4, "quat", "w, x, y, z")
    angle, nx, ny, nz = _quat_parts_to_angle_axis(q[..., 0], q[..., 1], q[..., 2], q[..., 3])
    return np.stack([nx, ny, nz], axis=-1) * angle[..., None]


def rotvec_to_quat(rotvec) -> np.ndarray:
    """``(..., 3)`` rotation vectors -> ``(..., 4)`` unit quaternions ``(w, x, y, z)``."""
    w = as_float_array(rotvec, "rotvec")
    check_last_dim(w, 3, "rotvec", "axis * angle")
    theta = np.linalg.norm(w, axis=-1)
    a, _ = _sinc_terms(theta * w.dtype.type(0.5))  # sin(t/2)/(t/2)
    half = w.dtype.type(0.5)
    return np.concatenate([_libm.cos(theta * half)[..., None], w * (a * half)[..., None]], axis=-1)


def quat_to_matrix(quat) -> np.ndarray:
    """``(..., 4)`` unit quaternions ``(w, x, y, z)`` -> ``(..., 3, 3)`` rotation matrices."""
    q = as_float_array(quat, "quat")
    check_last_dim(q, 4, "quat", "w, x, y, z")
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3), dtype=q.dtype)
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 1] = 2 * (y * z + w * x)
    return out
