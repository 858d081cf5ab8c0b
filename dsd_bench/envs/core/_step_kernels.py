"""Compiled env-step arithmetic: the controller's IK and one call where the step took tens of numpy calls
(internal; see :mod:`dsd_bench.envs.core.controller`).

**The controller's IK** (:func:`goal_update`, :func:`dls`, :func:`servo_targets`): ``j @ j.T``,
``numpy.linalg.solve`` and ``np.linalg.norm`` of a vector go to BLAS and LAPACK, whose kernel
is picked per CPU at run time and moves the result's last bit from one machine to the next
(see :mod:`dsd_bench._exact`); in contact, the physics amplifies that bit until a demo
differs. These kernels compute the same quantities with scalar loops in a fixed order:
every sum runs left to right over its index, and the symmetric positive definite
``J J^T + lambda^2 I`` is solved by a Cholesky factorisation. numba compiles them without
``fastmath``, so LLVM neither reorders a sum nor fuses a multiply and an add: the same
inputs give the same bits on every CPU.

**The rest of the step.** The envs' step (:mod:`dsd_bench.envs.light_track`, :mod:`dsd_bench.envs.libero_style`,
:mod:`dsd_bench.envs.bridge_like`) spent more time on small numpy calls around the
physics than on anything they computed: clipping a 7-vector, an RPY matrix, a rotation
logarithm, the proprioceptive state, a projection. The kernels here do the same
arithmetic as the numpy code they replace, **operation for operation**, so every value
keeps its bits (``tests/test_golden.py`` holds them to that, and
``tests/envs/test_step_kernels.py`` compares each kernel with the numpy or MuJoCo
function it stands for):

* sums run left to right, as :mod:`dsd_bench._exact` and :mod:`dsd_bench.actions.rotations`
  write them; numba compiles without ``fastmath``, so nothing is reordered or fused
  into a multiply-add;
* ``sin``, ``cos``, ``atan2``, ``hypot`` and ``sqrt`` call the C library's, as numpy's
  float64 loops do on CPUs without AVX-512 (numpy's AVX-512 builds may use SVML for
  the first three; these kernels do not, so their values do not depend on the CPU);
* :func:`mat2quat` and :func:`quat2vel` follow MuJoCo's ``mju_mat2Quat`` /
  ``mju_quat2Vel`` / ``mju_normalize3`` / ``mju_normalize4`` (MuJoCo is built with
  ``-mavx`` and no FMA, so its C evaluates these expressions as written), which
  :func:`dsd_bench.envs.core.controller.rotation_error` calls.

Every kernel lives in this one file because numba's cache tracks only a kernel's own
source file: a kernel that inlined one from another module would keep running the old
copy from its cache after that module changed. (:mod:`dsd_bench.envs.core._ik_kernels`
re-exports the IK kernels under their former home.) The first call in a process loads
the kernels from numba's on-disk cache (or compiles them, a few seconds, once per
machine); the controller imports this module lazily.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["goal_update", "dls", "servo_targets", "rpy_matrix", "mat2quat", "quat2vel", "log_rotation", "apply_action", "proprio", "project_point",
           "distance", "distance_xy", "rotate", "box_contains", "rotation_deviation", "gather_objects", "touching",
           "track_update"]

_MINVAL = 1e-15  # MuJoCo's mjMINVAL (double)
_PI = 3.14159265358979323846  # mjPI
_LOCK = 16 * float(np.finfo(np.float64).eps)  # matrix_to_rpy's gimbal-lock threshold on hypot(r00, r10)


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


@numba.njit(cache=True, nogil=True)
def rpy_matrix(roll, pitch, yaw):
    """``Rz(yaw) Ry(pitch) Rx(roll)``, :func:`dsd_bench.actions.rotations.rpy_to_matrix` of one triple."""
    cr, cp, cy = math.cos(roll), math.cos(pitch), math.cos(yaw)
    sr, sp, sy = math.sin(roll), math.sin(pitch), math.sin(yaw)
    out = np.empty((3, 3))
    out[0, 0] = cy * cp
    out[0, 1] = cy * sp * sr - sy * cr
    out[0, 2] = cy * sp * cr + sy * sr
    out[1, 0] = sy * cp
    out[1, 1] = sy * sp * sr + cy * cr
    out[1, 2] = sy * sp * cr - cy * sr
    out[2, 0] = -sp
    out[2, 1] = cp * sr
    out[2, 2] = cp * cr
    return out


@numba.njit(cache=True, nogil=True)
def mat2quat(mat):
    """Unit quaternion ``(w, x, y, z)`` of a 3x3 rotation, as MuJoCo's ``mju_mat2Quat`` computes it."""
    m = mat.ravel()
    q = np.empty(4)
    if m[0] + m[4] + m[8] > 0:
        q[0] = 0.5 * math.sqrt(1 + m[0] + m[4] + m[8])
        q[1] = 0.25 * (m[7] - m[5]) / q[0]
        q[2] = 0.25 * (m[2] - m[6]) / q[0]
        q[3] = 0.25 * (m[3] - m[1]) / q[0]
    elif m[0] > m[4] and m[0] > m[8]:
        q[1] = 0.5 * math.sqrt(1 + m[0] - m[4] - m[8])
        q[0] = 0.25 * (m[7] - m[5]) / q[1]
        q[2] = 0.25 * (m[1] + m[3]) / q[1]
        q[3] = 0.25 * (m[2] + m[6]) / q[1]
    elif m[4] > m[8]:
        q[2] = 0.5 * math.sqrt(1 - m[0] + m[4] - m[8])
        q[0] = 0.25 * (m[2] - m[6]) / q[2]
        q[1] = 0.25 * (m[1] + m[3]) / q[2]
        q[3] = 0.25 * (m[5] + m[7]) / q[2]
    else:
        q[3] = 0.5 * math.sqrt(1 - m[0] - m[4] + m[8])
        q[0] = 0.25 * (m[3] - m[1]) / q[3]
        q[1] = 0.25 * (m[2] + m[6]) / q[3]
        q[2] = 0.25 * (m[5] + m[7]) / q[3]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if norm < _MINVAL:
        q[0], q[1], q[2], q[3] = 1.0, 0.0, 0.0, 0.0
    elif abs(norm - 1) > _MINVAL:
        inv = 1 / norm
        for i in range(4):
            q[i] *= inv
    return q


@numba.njit(cache=True, nogil=True)
def quat2vel(quat, dt, out):
    """``out`` = the rotation vector of ``quat`` over ``dt``, as MuJoCo's ``mju_quat2Vel`` computes it."""
    x, y, z = quat[1], quat[2], quat[3]
    sin_half = math.sqrt(x * x + y * y + z * z)
    if sin_half < _MINVAL:
        x, y, z = 1.0, 0.0, 0.0
    else:
        inv = 1 / sin_half
        x, y, z = x * inv, y * inv, z * inv
    speed = 2 * math.atan2(sin_half, quat[0])
    if speed > _PI:
        speed -= 2 * _PI
    speed /= dt
    out[0], out[1], out[2] = x * speed, y * speed, z * speed


@numba.njit(cache=True, nogil=True)
def log_rotation(rot, out):
    """``out`` = the rotation vector of the 3x3 ``rot`` (the controller's ``_log``: quaternion, then velocity)."""
    quat2vel(mat2quat(rot), 1.0, out)


@numba.njit(cache=True, nogil=True)
def apply_action(action, low, high, goal_pos, goal_rot, ws_lo, ws_hi, tcp_pos, tcp_rot, max_lead, jac, dof_idx,
                 qpos, qpos_idx, damping2, gain, home, joint_ranges, ctrl, arm_act, finger_act, finger_lo,
                 finger_hi, finger_rate):
    """One raw action ``(dx, dy, dz, roll, pitch, yaw, g)`` through the delta-EEF controller, in place.

    ``action`` clipped to ``[low, high]``; the goal pose integrated (``goal_pos``, ``goal_rot``
    overwritten); the arm's servo targets ``ctrl[arm_act]`` from one DLS step on ``jac`` (the site
    Jacobian at the current kinematics); the fingers' targets ``ctrl[finger_act]`` at the opening that
    ``g`` maps to, moved by at most ``finger_rate`` from their previous value where ``finger_rate > 0``.
    """
    a = np.empty(7)
    for i in range(7):
        v = action[i]
        if v < low[i]:
            v = low[i]
        if v > high[i]:
            v = high[i]
        a[i] = v
    drot = rpy_matrix(a[3], a[4], a[5])
    goal, rot, rel, lead = goal_update(goal_pos, a[:3], ws_lo, ws_hi, tcp_pos, max_lead, drot, goal_rot, tcp_rot)
    goal_pos[:] = goal
    goal_rot[:, :] = rot
    err = np.empty(6)
    err[:3] = lead
    log_rotation(rel, err[3:])
    servo_targets(jac, dof_idx, qpos, qpos_idx, err, damping2, gain, home, joint_ranges, ctrl, arm_act)
    g = a[6]  # the controller's _set_gripper: min(max(g, -1), 1) in Python's argument order
    if -1.0 > g:
        g = -1.0
    if 1.0 < g:
        g = 1.0
    opening = finger_hi - (g + 1.0) * 0.5 * (finger_hi - finger_lo)
    for k in range(finger_act.shape[0]):
        target = opening
        if finger_rate > 0:
            before = ctrl[finger_act[k]]
            step = target - before
            if step < -finger_rate:
                step = -finger_rate
            if step > finger_rate:
                step = finger_rate
            target = before + step
        ctrl[finger_act[k]] = target


@numba.njit(cache=True, nogil=True)
def _rpy(r):
    """:func:`dsd_bench.actions.rotations.matrix_to_rpy` of one 3x3 matrix: ``(roll, pitch, yaw)``."""
    r00, r01, r02, r10, r11, r12, r20 = r[0, 0], r[0, 1], r[0, 2], r[1, 0], r[1, 1], r[1, 2], r[2, 0]
    h = math.hypot(r00, r10)
    if h <= _LOCK:
        cy, sy, yaw = 1.0, 0.0, 0.0
    else:
        cy, sy, yaw = r00 / h, r10 / h, math.atan2(r10, r00)
    m00 = cy * r00 + sy * r10
    m11 = cy * r11 - sy * r01
    m12 = cy * r12 - sy * r02
    return math.atan2(-m12, m11), math.atan2(-r20, m00), yaw


@numba.njit(cache=True, nogil=True)
def proprio(tcp_pos, tcp_rot, qpos, finger_idx):
    """The proprioceptive state ``(x, y, z, roll, pitch, yaw, opening)`` float32 (``controller.proprio_state``)."""
    out = np.empty(7, np.float32)
    for i in range(3):
        out[i] = tcp_pos[i]
    roll, pitch, yaw = _rpy(tcp_rot)
    out[3], out[4], out[5] = roll, pitch, yaw
    opening = (0.0 + qpos[finger_idx[0]]) + qpos[finger_idx[1]]  # numpy's sum: from 0.0, left to right
    if 0.0 > opening:  # min(max(opening, 0.0), 0.08) in Python's argument order
        opening = 0.0
    if 0.08 < opening:
        opening = 0.08
    out[6] = opening
    return out


@numba.njit(cache=True, nogil=True)
def distance(a, b):
    """``_exact.norm(a - b)`` of two 3-vectors (products summed left to right)."""
    d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@numba.njit(cache=True, nogil=True)
def project_point(point, cam_pos, cam_rot, k, out):
    """``out`` = the pixel ``(u, v)`` of one world point (:func:`dsd_bench.envs.core.render.project_points`)."""
    r0, r1, r2 = point[0] - cam_pos[0], point[1] - cam_pos[1], point[2] - cam_pos[2]
    pc0 = r0 * cam_rot[0, 0] + r1 * cam_rot[1, 0] + r2 * cam_rot[2, 0]
    pc1 = r0 * cam_rot[0, 1] + r1 * cam_rot[1, 1] + r2 * cam_rot[2, 1]
    pc2 = r0 * cam_rot[0, 2] + r1 * cam_rot[1, 2] + r2 * cam_rot[2, 2]
    depth = -pc2
    out[0] = k[0, 0] * pc0 / depth + k[0, 2]
    out[1] = k[1, 2] - k[1, 1] * pc1 / depth


@numba.njit(cache=True, nogil=True)
def rotation_deviation(rot, rot0):
    """``_exact.norm(rotation_error(rot, rot0))``: the angle (rad) between two 3x3 rotations."""
    v = np.empty(3)
    log_rotation(_matmul(rot, rot0, True), v)
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@numba.njit(cache=True, nogil=True)
def gather_objects(qpos, src, dst, n, limit):
    """``float32[n]`` zeros with ``out[dst] = qpos[src]``, clipped to ``[-limit, limit]`` where ``limit > 0``."""
    out = np.zeros(n, np.float32)
    for i in range(src.shape[0]):
        out[dst[i]] = qpos[src[i]]
    if limit > 0:
        lo, hi = np.float32(-limit), np.float32(limit)
        for i in range(n):
            if out[i] < lo:
                out[i] = lo
            elif out[i] > hi:
                out[i] = hi
    return out


@numba.njit(cache=True, nogil=True)
def distance_xy(a, b):
    """``_exact.norm(a[:2] - b[:2])``: the horizontal distance of two points."""
    d0, d1 = a[0] - b[0], a[1] - b[1]
    return math.sqrt(d0 * d0 + d1 * d1)


@numba.njit(cache=True, nogil=True)
def rotate(rot, v):
    """``_exact.matmul(rot, v)`` of a 3x3 matrix and a 3-vector (each row's products summed left to right)."""
    out = np.empty(3)
    for r in range(3):
        out[r] = rot[r, 0] * v[0] + rot[r, 1] * v[1] + rot[r, 2] * v[2]
    return out


@numba.njit(cache=True, nogil=True)
def box_contains(point, center, rot, half, dims):
    """Whether ``|rot.T @ (point - center)| <= half`` on the first ``dims`` axes (``_exact.matmul`` order)."""
    d0, d1, d2 = point[0] - center[0], point[1] - center[1], point[2] - center[2]
    for r in range(dims):
        local = rot[0, r] * d0 + rot[1, r] * d1 + rot[2, r] * d2
        if not abs(local) <= half[r]:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def touching(contact_geom, geom_bodyid, body_a, body_b):
    """Whether a contact (rows of ``contact_geom``: the two geoms) joins bodies ``body_a`` and ``body_b``."""
    for i in range(contact_geom.shape[0]):
        b1, b2 = geom_bodyid[contact_geom[i, 0]], geom_bodyid[contact_geom[i, 1]]
        if (b1 == body_a and b2 == body_b) or (b1 == body_b and b2 == body_a):
            return True
    return False


@numba.njit(cache=True, nogil=True)
def track_update(n, path, pixels, tcp_pos, tcp_rot, qpos, finger_idx, cam_pos, cam_rot, k, vertices, reached,
                 cover_tolerance, start, max_distance, rot0):
    """LightTrack's bookkeeping after the physics of step ``n`` (:meth:`LightTrackEnv.step`).

    Records the marker (``path[n]``, ``pixels[n]``), advances ``reached`` when the next vertex is
    within ``cover_tolerance``, and returns ``(reached, max_distance, distance_to_start,
    rotation_deviation, state)`` with ``state`` the float32 observation.
    """
    pos = path[n]
    pos[:] = tcp_pos
    project_point(pos, cam_pos, cam_rot, k, pixels[n])
    if reached < vertices.shape[0] - 1 and distance(pos, vertices[reached + 1]) < cover_tolerance:
        reached += 1
    to_start = distance(pos, start)
    if to_start > max_distance:  # max(max_distance, to_start) in Python's argument order
        max_distance = to_start
    return (reached, max_distance, to_start, rotation_deviation(tcp_rot, rot0),
            proprio(tcp_pos, tcp_rot, qpos, finger_idx))
