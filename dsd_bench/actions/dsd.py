"""Exact, batched conversion between raw delta-EEF actions and the DSD representation.

Per arm (see :class:`~dsd_bench.actions.ActionLayout`)::

    raw  (dx, dy, dz, roll, pitch, yaw, g)          (7 numbers, "rpy")
    DSD  (s_pos, s_ori, g, n_pos[3], n_ori[3])      (9 numbers)

* ``s_pos = |p|``, ``n_pos = p / |p|``, or ``e3 = (0, 0, 1)`` when ``|p| = 0``.
* ``omega = log(R)`` with ``|omega| <= pi``, ``s_ori = |omega|``,
  ``n_ori = omega / |omega|``, or ``e3`` at zero rotation. At an angle of exactly
  pi the axis is put in the upper hemisphere
  (:func:`~dsd_bench.actions.rotations.canonical_pi_axis`).
* ``"rotvec"`` arms read ``omega`` directly (wrapped into ``|omega| <= pi``, the
  same physical rotation); ``"none"`` arms have no rotation channels.
* The gripper value is copied unchanged.

The rotation goes through a unit quaternion (RPY -> quaternion -> angle/axis and
back), which is accurate near 0 and near pi without a matrix logarithm; the
matrix route of :mod:`~dsd_bench.actions.rotations` gives the same result to
rounding and is what the tests compare against. The kernels work on
contiguous channel planes of cache-sized blocks, and take every sine and cosine
from one SIMD ``tan`` of the quarter angle (``sin h = 2t/(1+t^2)``,
``cos h = (1-t^2)/(1+t^2)``, ``t = tan(h/2)``), which keeps full float
accuracy and is several times cheaper than numpy's float64 ``sin``/``cos``.
A single float64 action (a 1-D array, the per-env-step case) takes a scalar
path (:mod:`dsd_bench.actions._single`) that avoids numpy's per-call overhead.

>>> import numpy as np
>>> from dsd_bench.actions import raw_to_dsd, dsd_to_raw
>>> a = np.array([0.03, 0.0, -0.04, 0.0, 0.0, 0.2, 1.0])
>>> raw_to_dsd(a).round(6)
array([ 0.05,  0.2 ,  1.  ,  0.6 ,  0.  , -0.8 ,  0.  ,  0.  ,  1.  ])
>>> np.allclose(dsd_to_raw(raw_to_dsd(a)), a)
True
"""

from __future__ import annotations

import numpy as np

from dsd_bench import _libm
from dsd_bench.actions._checks import as_float_array, check_finite, check_last_dim
from dsd_bench.actions.layout import ActionLayout, ArmSpec
from dsd_bench.actions._single import dsd_to_raw_one, raw_to_dsd_one
from dsd_bench.actions.rotations import canonical_pi_axis
from dsd_bench.errors import LayoutError, OutOfRangeError, ShapeError

__all__ = ["raw_to_dsd", "dsd_to_raw", "DEFAULT_LAYOUT", "MIN_DIRECTION_NORM"]

DEFAULT_LAYOUT = ActionLayout()

MIN_DIRECTION_NORM = 1e-6
"""Direction vectors shorter than this cannot be renormalized by :func:`dsd_to_raw`."""


_BLOCK = 16384


def _check_norm_finite(norm, what: str, name: str, offset: int) -> None:
    """A finite input whose norm overflows the dtype (e.g. 1e300 in float64) is an error, not ``inf``."""
    if not np.isfinite(norm).all():
        i = int(np.flatnonzero(~np.isfinite(norm))[0])
        big = np.sqrt(np.finfo(norm.dtype).max / 3)
        raise OutOfRangeError(
            f"{name}: the {what} of action {offset + i} (flattened) has a norm that overflows {norm.dtype}; "
            f"expected components of magnitude below {big:.3g}")


def _check_scale_sign(s, what: str, offset: int) -> None:
    neg = s < 0
    if neg.any():
        i = int(np.flatnonzero(neg)[0])
        raise OutOfRangeError(
            f"dsd: {what} of action {offset + i} (flattened) is {float(s[i]):.6g}; expected a magnitude >= 0 (a "
            "negative scale would silently reverse the direction: negate the direction instead)")


def _layout(layout) -> ActionLayout:
    if layout is None:
        return DEFAULT_LAYOUT
    if not isinstance(layout, ActionLayout):
        raise LayoutError(f"layout: expected an ActionLayout or None, received {type(layout).__name__}")
    return layout


def _blockwise(kernel, x: np.ndarray, out_dim: int) -> np.ndarray:
    """Apply ``kernel(planes, offset) -> (out_dim, n)`` over ``(..., D)`` in cache-sized blocks.

    ``planes`` is a ``(D, n)`` array whose rows are contiguous: free when ``x`` is
    channel-major (as this module's own outputs are), one copy per block otherwise.
    The result is a ``(..., out_dim)`` view of a channel-major buffer, so that a
    chain of conversions never transposes in between.
    """
    flat = x.reshape(-1, x.shape[-1])
    channel_major = flat.strides[0] == flat.itemsize
    buf = np.empty((out_dim, flat.shape[0]), dtype=x.dtype)
    for start in range(0, flat.shape[0], _BLOCK):
        planes = flat[start:start + _BLOCK].T
        if not channel_major:
            planes = np.ascontiguousarray(planes)
        buf[:, start:start + _BLOCK] = kernel(planes, start)
    return np.moveaxis(buf.reshape((out_dim,) + x.shape[:-1]), 0, -1)


def _half_sincos(angle: np.ndarray):
    """``sin(angle/2), cos(angle/2)`` from ``t = tan(angle/4)`` (one SIMD call, exact to rounding)."""
    t = _libm.tan(angle * angle.dtype.type(0.25))
    t2 = t * t
    inv = t2 + 1
    np.reciprocal(inv, out=inv)
    c = 1 - t2
    c *= inv
    t += t
    t *= inv
    return t, c


def _unit_planes(x, y, z, norm, sign=1, out=None):
    """``sign * (x, y, z) / norm`` with ``e3`` where the norm is zero (into ``out`` rows if given)."""
    zero = norm == 0
    any_zero = bool(zero.any())
    inv = sign / (np.where(zero, 1, norm) if any_zero else norm)
    if out is None:
        out = np.empty((3,) + np.shape(x), dtype=np.result_type(x))
    np.multiply(x, inv, out=out[0])
    np.multiply(y, inv, out=out[1])
    np.multiply(z, inv, out=out[2])
    if any_zero:
        out[0][zero], out[1][zero], out[2][zero] = 0, 0, 1
    return out


def _rpy_angle_axis(rpy, angle_out, axis_out):
    """``(3, n)`` RPY planes -> rotation angle in ``[0, pi]`` and unit axis, written into the out rows."""
    dtype = rpy.dtype
    (sr, sp, sy), (cr, cp, cy) = _half_sincos(rpy)
    cpcy, spsy, cpsy, spcy = cp * cy, sp * sy, cp * sy, sp * cy
    w = cr * cpcy + sr * spsy
    x = sr * cpcy - cr * spsy
    y = cr * spcy + sr * cpsy
    z = cr * cpsy - sr * spcy
    # (w, x, y, z) and -(w, x, y, z) are the same rotation: take w >= 0 by folding the sign into 1/s.
    sign = np.copysign(dtype.type(1), w)
    np.abs(w, out=w)
    s = np.sqrt(x * x + y * y + z * z)
    _libm.arctan2(s, w, out=angle_out)
    angle_out += angle_out
    _unit_planes(x, y, z, s, sign, out=axis_out)
    at_pi = w <= 8 * np.finfo(dtype).eps
    if at_pi.any():
        axis_out[:, at_pi] = canonical_pi_axis(axis_out[:, at_pi].T).T


def _rotvec_angle_axis(rv, angle_out, axis_out, offset=0):
    """``(3, n)`` rotation-vector planes -> angle in ``[0, pi]`` (wrapped, same rotation) and unit axis."""
    rx, ry, rz = rv
    theta = np.sqrt(rx * rx + ry * ry + rz * rz)
    _check_norm_finite(theta, "rotation vector", "actions", offset)
    _unit_planes(rx, ry, rz, theta, out=axis_out)
    pi = theta.dtype.type(np.pi)
    if (theta > pi).any():
        theta = np.mod(theta, 2 * pi)
        wrap = theta > pi
        theta = np.where(wrap, 2 * pi - theta, theta)
        axis_out[:, wrap] *= -1
    angle_out[:] = theta
    at_pi = theta == pi
    if at_pi.any():
        axis_out[:, at_pi] = canonical_pi_axis(axis_out[:, at_pi].T).T


def _to_dsd_kernel(layout: ActionLayout):
    def kernel(a: np.ndarray, offset: int) -> np.ndarray:
        out = np.empty((layout.dsd_dim, a.shape[1]), dtype=a.dtype)
        r = d = 0
        for spec in layout.specs:
            px, py, pz = a[r], a[r + 1], a[r + 2]
            s_pos = np.sqrt(px * px + py * py + pz * pz, out=out[d])
            _check_norm_finite(s_pos, "translation", "actions", offset)
            col = d + 1 + spec.has_rotation
            if spec.gripper:
                out[col] = a[r + spec.raw_dim - 1]
                col += 1
            _unit_planes(px, py, pz, s_pos, out=out[col:col + 3])
            if spec.rotation == "rpy":
                _rpy_angle_axis(a[r + 3:r + 6], out[d + 1], out[col + 3:col + 6])
            elif spec.rotation == "rotvec":
                _rotvec_angle_axis(a[r + 3:r + 6], out[d + 1], out[col + 3:col + 6], offset)
            r += spec.raw_dim
            d += spec.dsd_dim
        return out

    return kernel


def raw_to_dsd(actions, layout: ActionLayout | None = None) -> np.ndarray:
    """Raw actions ``(..., layout.raw_dim)`` -> DSD actions ``(..., layout.dsd_dim)``.

    ``layout=None`` means one arm, RPY rotation, with gripper: ``(..., 7) -> (..., 9)``.
    The output dtype follows the input (float32 or float64). Like every
    conversion here, the result is a channel-major view (``np.ascontiguousarray``
    gives C order if a consumer needs it).

    >>> raw_to_dsd([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]])
    array([[ 0.,  0., -1.,  0.,  0.,  1.,  0.,  0.,  1.]])
    """
    layout = _layout(layout)
    a = as_float_array(actions, "actions")
    check_last_dim(a, layout.raw_dim, "actions", f"raw actions of {layout!r}")
    check_finite(a, "actions")
    if a.ndim == 1 and a.dtype == np.float64:
        return np.array(raw_to_dsd_one(a.tolist(), layout))
    with np.errstate(over="ignore"):  # an overflowing norm is reported by the kernel, without a RuntimeWarning
        return _blockwise(_to_dsd_kernel(layout), a, layout.dsd_dim)


def _inverse_norm(x, y, z, name: str, min_norm: float, offset: int):
    norm = np.sqrt(x * x + y * y + z * z)
    _check_norm_finite(norm, f"{name} direction", "dsd", offset)
    short = norm < min_norm
    if short.any():
        i = int(np.flatnonzero(short)[0])
        raise ShapeError(
            f"dsd: {name} direction of action {offset + i} (flattened) has norm {float(norm[i]):.3g}; expected "
            f"a direction of norm >= {min_norm:g} (directions are renormalized, but a zero vector has no direction)"
        )
    return 1 / norm


def _to_raw_kernel(layout: ActionLayout, min_norm: float):
    names = layout.dsd_names

    def kernel(dsd: np.ndarray, offset: int) -> np.ndarray:
        dtype = dsd.dtype
        out = np.empty((layout.raw_dim, dsd.shape[1]), dtype=dtype)
        r = c = 0
        for spec in layout.specs:
            n = c + 1 + spec.has_rotation + int(spec.gripper)
            _check_scale_sign(dsd[c], names[c], offset)
            if spec.has_rotation:
                _check_scale_sign(dsd[c + 1], names[c + 1], offset)
            k = dsd[c] * _inverse_norm(dsd[n], dsd[n + 1], dsd[n + 2], "n_pos", min_norm, offset)
            np.multiply(dsd[n:n + 3], k, out=out[r:r + 3])
            if spec.has_rotation:
                inv = _inverse_norm(dsd[n + 3], dsd[n + 4], dsd[n + 5], "n_ori", min_norm, offset)
                if spec.rotation == "rotvec":
                    np.multiply(dsd[n + 3:n + 6], dsd[c + 1] * inv, out=out[r + 3:r + 6])
                else:
                    _angle_axis_rpy(dsd[c + 1], dsd[n + 3:n + 6], inv, out[r + 3:r + 6])
            if spec.gripper:
                out[r + spec.raw_dim - 1] = dsd[c + 1 + spec.has_rotation]
            r += spec.raw_dim
            c += spec.dsd_dim
        return out

    return kernel


def _angle_axis_rpy(angle, axis, inv_norm, out):
    """Angle and axis planes (axis scaled by ``inv_norm`` to unit) -> roll, pitch, yaw rows of ``out``.

    Through the quaternion's matrix entries; yaw from the first column, then
    ``Rz(yaw)^T R = Ry(pitch) Rx(roll)`` read off entries of magnitude ~1, so roll
    and pitch stay accurate arbitrarily close to gimbal lock (as
    :func:`~dsd_bench.actions.rotations.matrix_to_rpy`); yaw = 0 at gimbal lock.
    """
    dtype = angle.dtype
    s, w = _half_sincos(angle)
    s *= inv_norm
    x, y, z = axis * s
    s += s
    x2, y2, z2 = axis * s
    xx, yy, zz = x * x2, y * y2, z * z2
    xy, xz, yz = x * y2, x * z2, y * z2
    wx, wy, wz = w * x2, w * y2, w * z2
    r00 = 1 - (yy + zz)
    r10 = xy + wz
    r01 = xy - wz
    r11 = 1 - (xx + zz)
    r02 = xz + wy
    r12 = yz - wx
    r20 = xz - wy
    h = np.sqrt(r00 * r00 + r10 * r10)
    lock = h <= 16 * np.finfo(dtype).eps
    if lock.any():
        safe = np.where(lock, 1, h)
        cy, sy = np.where(lock, 1, r00 / safe), np.where(lock, 0, r10 / safe)
        out[2] = np.where(lock, 0, _libm.arctan2(r10, r00))
        m00 = np.where(lock, r00, h)
    else:
        inv = 1 / h
        cy, sy = r00 * inv, r10 * inv
        _libm.arctan2(r10, r00, out=out[2])
        m00 = h
    np.negative(r20, out=r20)
    _libm.arctan2(r20, m00, out=out[1])
    _libm.arctan2(sy * r02 - cy * r12, cy * r11 - sy * r01, out=out[0])


def dsd_to_raw(dsd, layout: ActionLayout | None = None, *, min_norm: float = MIN_DIRECTION_NORM) -> np.ndarray:
    """DSD actions ``(..., layout.dsd_dim)`` -> raw actions ``(..., layout.raw_dim)``.

    Direction vectors need not be unit (decoded tokens never are): each is
    divided by its norm first. A direction whose norm is below ``min_norm``
    (default 1e-6) raises :class:`~dsd_bench.errors.ShapeError`. Scales are
    magnitudes: a negative ``s_pos``/``s_ori`` raises
    :class:`~dsd_bench.errors.OutOfRangeError` (it would reverse the motion
    silently). RPY output follows
    :func:`~dsd_bench.actions.rotations.matrix_to_rpy` (yaw = 0 at gimbal lock).

    >>> dsd_to_raw([0.05, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0, 1.0]) + 0.0
    array([0.  , 0.  , 0.05, 0.  , 0.  , 0.  , 1.  ])
    """
    layout = _layout(layout)
    d = as_float_array(dsd, "dsd")
    check_last_dim(d, layout.dsd_dim, "dsd", f"DSD actions of {layout!r}")
    check_finite(d, "dsd")
    if d.ndim == 1 and d.dtype == np.float64:
        return np.array(dsd_to_raw_one(d.tolist(), layout, min_norm))
    with np.errstate(over="ignore"):  # an overflowing direction norm is reported by the kernel
        return _blockwise(_to_raw_kernel(layout, min_norm), d, layout.raw_dim)
