"""Scalar (one action at a time) versions of the DSD kernels, for per-step env use.

numpy's per-call overhead (~1 us) times the ~100 calls of the batched kernels
would cost ~100 us per env step; these use the ``math`` module on Python floats
(~5 us) and agree with the batched kernels to rounding (the tests compare them).
They follow exactly the conventions of :mod:`dsd_bench.actions.dsd`.
"""

from __future__ import annotations

import math

from dsd_bench.actions.layout import ActionLayout

_EPS64 = 2.220446049250313e-16
_BIG64 = math.sqrt(1.7976931348623157e308 / 3)  # components below this never overflow a norm


def _overflow(what: str, name: str):
    from dsd_bench.errors import OutOfRangeError

    return OutOfRangeError(f"{name}: the {what} of action 0 (flattened) has a norm that overflows float64; "
                           f"expected components of magnitude below {_BIG64:.3g}")


def _scale(value: float, what: str) -> float:
    if value < 0:
        from dsd_bench.errors import OutOfRangeError

        raise OutOfRangeError(
            f"dsd: {what} of action 0 (flattened) is {value:.6g}; expected a magnitude >= 0 (a negative scale "
            "would silently reverse the direction: negate the direction instead)")
    return value


def _upper(nx, ny, nz):
    if nz < 0 or (nz == 0 and (ny < 0 or (ny == 0 and nx < 0))):
        return -nx, -ny, -nz
    return nx, ny, nz


def _unit(x, y, z, norm, sign=1.0):
    if norm == 0:
        return 0.0, 0.0, 1.0
    inv = sign / norm
    return x * inv, y * inv, z * inv


def _rpy_angle_axis(roll, pitch, yaw):
    sr, cr = math.sin(0.5 * roll), math.cos(0.5 * roll)
    sp, cp = math.sin(0.5 * pitch), math.cos(0.5 * pitch)
    sy, cy = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    sign = math.copysign(1.0, w)
    w = abs(w)
    s = math.sqrt(x * x + y * y + z * z)
    axis = _unit(x, y, z, s, sign)
    if w <= 8 * _EPS64:
        axis = _upper(*axis)
    return 2 * math.atan2(s, w), axis


def _rotvec_angle_axis(rx, ry, rz):
    theta = math.sqrt(rx * rx + ry * ry + rz * rz)
    if theta == math.inf:
        raise _overflow("rotation vector", "actions")
    n = _unit(rx, ry, rz, theta)
    if theta > math.pi:
        theta = math.fmod(theta, 2 * math.pi)
        if theta > math.pi:
            theta = 2 * math.pi - theta
            n = (-n[0], -n[1], -n[2])
    if theta == math.pi:
        n = _upper(*n)
    return theta, n


def raw_to_dsd_one(a, layout: ActionLayout) -> list:
    out, r = [], 0
    for spec in layout.specs:
        px, py, pz = a[r], a[r + 1], a[r + 2]
        s_pos = math.sqrt(px * px + py * py + pz * pz)
        if s_pos == math.inf:
            raise _overflow("translation", "actions")
        out.append(s_pos)
        if spec.rotation == "rpy":
            s_ori, n_ori = _rpy_angle_axis(a[r + 3], a[r + 4], a[r + 5])
        elif spec.rotation == "rotvec":
            s_ori, n_ori = _rotvec_angle_axis(a[r + 3], a[r + 4], a[r + 5])
        if spec.has_rotation:
            out.append(s_ori)
        if spec.gripper:
            out.append(a[r + spec.raw_dim - 1])
        out.extend(_unit(px, py, pz, s_pos))
        if spec.has_rotation:
            out.extend(n_ori)
        r += spec.raw_dim
    return out


def _angle_axis_rpy(angle, nx, ny, nz):
    s, w = math.sin(0.5 * angle), math.cos(0.5 * angle)
    x, y, z = nx * s, ny * s, nz * s
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r01 = 2 * (x * y - w * z)
    r11 = 1 - 2 * (x * x + z * z)
    r02 = 2 * (x * z + w * y)
    r12 = 2 * (y * z - w * x)
    r20 = 2 * (x * z - w * y)
    h = math.hypot(r00, r10)
    if h <= 16 * _EPS64:
        cy, sy, yaw, m00 = 1.0, 0.0, 0.0, r00
    else:
        cy, sy, yaw, m00 = r00 / h, r10 / h, math.atan2(r10, r00), h
    return math.atan2(sy * r02 - cy * r12, cy * r11 - sy * r01), math.atan2(-r20, m00), yaw


def _direction(v0, v1, v2, name, min_norm):
    norm = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if norm == math.inf:
        raise _overflow(f"{name} direction", "dsd")
    if norm < min_norm:
        from dsd_bench.errors import ShapeError

        raise ShapeError(
            f"dsd: {name} direction of action 0 (flattened) has norm {norm:.3g}; expected a direction of "
            f"norm >= {min_norm:g} (directions are renormalized, but a zero vector has no direction)"
        )
    return v0 / norm, v1 / norm, v2 / norm


def dsd_to_raw_one(d, layout: ActionLayout, min_norm: float) -> list:
    out, c = [], 0
    for spec in layout.specs:
        n = c + 1 + spec.has_rotation + int(spec.gripper)
        if d[c] < 0 or (spec.has_rotation and d[c + 1] < 0):
            names = layout.dsd_names
            _scale(d[c], names[c])
            _scale(d[c + 1], names[c + 1])
        ux, uy, uz = _direction(d[n], d[n + 1], d[n + 2], "n_pos", min_norm)
        out += [ux * d[c], uy * d[c], uz * d[c]]
        if spec.has_rotation:
            ax = _direction(d[n + 3], d[n + 4], d[n + 5], "n_ori", min_norm)
            if spec.rotation == "rotvec":
                out += [ax[0] * d[c + 1], ax[1] * d[c + 1], ax[2] * d[c + 1]]
            else:
                out += list(_angle_axis_rpy(d[c + 1], *ax))
        if spec.gripper:
            out.append(d[c + 1 + spec.has_rotation])
        c += spec.dsd_dim
    return out
