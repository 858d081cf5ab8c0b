"""Delta-EEF control of the core arm: a goal pose, damped least-squares IK, joint servos.

Each control step (:meth:`DeltaEEFController.apply`):

1. the goal pose integrates the raw action: ``p_goal += dp`` (world frame, m) and
   ``R_goal = R(rpy) @ R_goal`` with ``R(rpy) = Rz(yaw) Ry(pitch) Rx(roll)`` (a
   rotation about world axes through the tcp);
2. the goal position is clipped to the workspace box and to within ``max_lead`` of
   the measured tcp, so a blocked arm never winds up a far-away goal;
3. one damped least-squares IK step from the measured joint angles,
   ``dq = J^T (J J^T + lambda^2 I)^-1 e`` with ``e = (p_goal - p, log(R_goal R^T))``,
   plus a null-space pull towards the home posture, gives joint targets;
4. the joint position servos (``kp``/``kv`` in :mod:`dsd_bench.envs.core.arm`) track
   those targets over the physics substeps; the fingers get ``g`` mapped from
   ``[-1, 1]`` (open .. closed) to their opening range.

>>> import mujoco, numpy as np
>>> from dsd_bench.envs.core.arm import scene_xml
>>> model = mujoco.MjModel.from_xml_string(scene_xml())
>>> data = mujoco.MjData(model)
>>> ctrl = DeltaEEFController(model, data)
>>> ctrl.reset_to_home()
>>> start = ctrl.tcp_pos.copy()
>>> for _ in range(10):
...     ctrl.apply(np.array([0.0, 0.01, 0.0]), np.eye(3), -1.0)
...     mujoco.mj_step(model, data, nstep=10)
>>> bool(abs(ctrl.tcp_pos[1] - start[1] - 0.1) < 0.01)
True
"""

from __future__ import annotations

import mujoco
import numpy as np

from dsd_bench import _exact
from dsd_bench.envs.core.arm import FINGER_RANGE, HOME_QPOS, JOINT_RANGES

__all__ = ["DeltaEEFController", "rotation_error", "MAX_DPOS", "MAX_DROT", "delta_eef_action_space",
           "proprio_space", "proprio_state"]

#: Bounds of the raw delta-EEF action: translation per step (m) and rotation per step (rad).
MAX_DPOS, MAX_DROT = 0.05, 0.5


def delta_eef_action_space():
    """``Box((7,), float64)`` of the raw action ``(dx, dy, dz, roll, pitch, yaw, g)`` (+-0.05 m, +-0.5 rad, [-1, 1])."""
    from gymnasium import spaces

    return spaces.Box(low=np.array([-MAX_DPOS] * 3 + [-MAX_DROT] * 3 + [-1.0]),
                      high=np.array([MAX_DPOS] * 3 + [MAX_DROT] * 3 + [1.0]), dtype=np.float64)


def proprio_space():
    """``Box((7,), float32)`` of :func:`proprio_state`."""
    from gymnasium import spaces

    return spaces.Box(low=np.array([-2, -2, -2, -np.pi, -np.pi, -np.pi, 0], np.float32),
                      high=np.array([2, 2, 2, np.pi, np.pi, np.pi, 0.08], np.float32), dtype=np.float32)


def proprio_state(controller: "DeltaEEFController") -> np.ndarray:
    """``(x, y, z, roll, pitch, yaw, opening)`` float32: tcp position, RPY (``R = Rz Ry Rx``), finger opening.

    The opening is clipped to ``[0, 0.08]`` (soft joint limits may overshoot by a hair). One compiled
    call (:func:`dsd_bench.envs.core._step_kernels.proprio`), the same values as
    ``matrix_to_rpy(controller.tcp_rot)`` and ``controller.finger_opening`` give.
    """
    return controller._kernels.proprio(controller.tcp_pos, controller.tcp_rot, controller._qpos,
                                       controller.finger_qpos_idx)


def rotation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """World-frame rotation vector ``log(target @ current.T)`` of two 3x3 matrices (BLAS-free).

    >>> rotation_error(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), np.eye(3)).round(12) + 0.0
    array([0.        , 0.        , 1.57079633])
    """
    return _log(_exact.matmul(target, np.asarray(current, float).T))


def _log(rot: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Rotation vector of the 3x3 rotation ``rot`` (MuJoCo's quaternion route), into ``out``."""
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot).ravel())
    out = np.empty(3) if out is None else out
    mujoco.mju_quat2Vel(out, quat, 1.0)
    return out


class DeltaEEFController:
    """Goal-pose integrator + one-step damped least-squares IK + joint position servos.

    ``workspace`` is a ``(2, 3)`` array of the lowest and highest goal position (m).
    ``arm`` describes another primitive arm (any object with ``n_joints``, ``home``,
    ``joint_ranges`` and ``finger_range``, e.g. :data:`dsd_bench.envs.core.widowx.WIDOWX`);
    ``None`` is the Franka-like arm of :mod:`dsd_bench.envs.core.arm`.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, prefix: str = "", *,
                 workspace=((0.2, -0.45, 0.08), (0.8, 0.45, 0.9)), max_lead: float = 0.05,
                 damping: float = 0.05, nullspace_gain: float = 0.2, arm=None):
        n = 7 if arm is None else int(arm.n_joints)
        self.joint_ranges = JOINT_RANGES if arm is None else np.asarray(arm.joint_ranges, float)
        self.finger_range = FINGER_RANGE if arm is None else tuple(arm.finger_range)
        self.site = model.site(f"{prefix}tcp").id
        self.model, self.data = model, data
        joints = [model.joint(f"{prefix}joint{i}") for i in range(1, n + 1)]
        self.qpos_idx = np.array([j.qposadr[0] for j in joints])
        self.dof_idx = np.array([j.dofadr[0] for j in joints])
        self.finger_qpos_idx = np.array([model.joint(f"{prefix}finger_{s}").qposadr[0] for s in ("left", "right")])
        self.arm_act = np.array([model.actuator(f"{prefix}act{i}").id for i in range(1, n + 1)])
        self.finger_act = np.array([model.actuator(f"{prefix}act_finger_{s}").id for s in ("left", "right")])
        self.workspace = np.asarray(workspace, float)
        self.max_lead = float(max_lead)
        self.damping2 = float(damping) ** 2
        self.nullspace_gain = float(nullspace_gain)
        self.home = (HOME_QPOS if arm is None else np.asarray(arm.home, float)).copy()
        self._jac = np.zeros((6, model.nv))
        self._jacp, self._jacr = self._jac[:3], self._jac[3:]
        self._finger_lo, self._finger_hi = (float(v) for v in self.finger_range)
        from dsd_bench.envs.core import _step_kernels  # lazy: numba imports (and loads its cache) on first use

        self._kernels = _step_kernels
        self.goal_pos = np.zeros(3)
        self.goal_rot = np.eye(3)

    # -- measured state -------------------------------------------------------------
    @property
    def data(self) -> mujoco.MjData:
        """The ``MjData`` the controller reads and drives; assigning another one rebinds the cached views."""
        return self._data

    @data.setter
    def data(self, data: mujoco.MjData) -> None:
        self._data = data  # views into data's buffers (live: they follow every mj_step / mj_resetData)
        self._tcp_pos = data.site_xpos[self.site]
        self._tcp_rot = data.site_xmat[self.site].reshape(3, 3)
        self._qpos, self._ctrl = data.qpos, data.ctrl

    @property
    def tcp_pos(self) -> np.ndarray:
        """The tcp position (world, m): a live view into ``data.site_xpos``."""
        return self._tcp_pos

    @property
    def tcp_rot(self) -> np.ndarray:
        """The tcp orientation, a 3x3 live view into ``data.site_xmat``."""
        return self._tcp_rot

    @property
    def finger_opening(self) -> float:
        """Distance between the finger pads (m), 0 closed .. 0.08 open."""
        return float(self.data.qpos[self.finger_qpos_idx].sum())

    # -- resets ---------------------------------------------------------------------
    def set_joints(self, qpos: np.ndarray, gripper: float = -1.0) -> None:
        """Teleport the arm to ``qpos`` at rest, servo targets and goal on the new pose."""
        d = self.data
        d.qpos[self.qpos_idx] = qpos
        d.qvel[:] = 0.0
        d.ctrl[self.arm_act] = qpos
        self._set_gripper(gripper)
        d.qpos[self.finger_qpos_idx] = d.ctrl[self.finger_act]
        mujoco.mj_forward(self.model, d)
        self.goal_pos = self.tcp_pos.copy()
        self.goal_rot = self.tcp_rot.copy()

    def reset_to_home(self, gripper: float = -1.0) -> None:
        self.set_joints(self.home, gripper)

    def solve_ik(self, pos, rot, q_init=None, iters: int = 100, tol: float = 1e-5) -> np.ndarray:
        """Joint angles placing the tcp at ``pos``/``rot`` (iterated DLS on kinematics only).

        Leaves ``data`` at the solution's kinematics; raises ``ValueError`` if unreachable.
        """
        m, d = self.model, self.data
        d.qpos[self.qpos_idx] = self.home if q_init is None else q_init
        pos, rot = np.asarray(pos, float), np.asarray(rot, float)
        for _ in range(iters):
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            err = np.concatenate([pos - self.tcp_pos, rotation_error(rot, self.tcp_rot)])
            if _exact.norm(err) < tol:
                return d.qpos[self.qpos_idx].copy()
            d.qpos[self.qpos_idx] = np.clip(d.qpos[self.qpos_idx] + self._dls(err, 1e-4, 0.0), *self.joint_ranges.T)
        raise ValueError(f"solve_ik: pose pos={pos.tolist()} not reached in {iters} iterations "
                         f"(residual {_exact.norm(err):.2e}, expected < {tol:.0e})")

    # -- control --------------------------------------------------------------------
    def _dls(self, err: np.ndarray, damping2: float | None = None, gain: float | None = None) -> np.ndarray:
        """Joint step of one damped least-squares IK step at the current kinematics (step 3 above)."""
        mujoco.mj_jacSite(self.model, self.data, self._jac[:3], self._jac[3:], self.site)
        return self._kernels.dls(self._jac, self.dof_idx, self.data.qpos, self.qpos_idx, err,
                                 self.damping2 if damping2 is None else float(damping2),
                                 self.nullspace_gain if gain is None else float(gain), self.home)

    def _set_gripper(self, g: float) -> None:
        lo, hi = self.finger_range
        opening = hi - (min(max(float(g), -1.0), 1.0) + 1.0) * 0.5 * (hi - lo)
        self.data.ctrl[self.finger_act] = opening

    def apply(self, dpos: np.ndarray, drot: np.ndarray, gripper: float) -> None:
        """Integrate one raw delta (``dpos`` m, ``drot`` 3x3 world rotation) into the goal
        and set the servo targets; the caller then steps the physics."""
        err = np.empty(6)
        self.goal_pos, self.goal_rot, rel, err[:3] = self._kernels.goal_update(
            self.goal_pos, np.asarray(dpos, float), self.workspace[0], self.workspace[1], self.tcp_pos,
            self.max_lead, np.ascontiguousarray(drot, float), self.goal_rot, self.tcp_rot)
        _log(rel, err[3:])
        d = self.data
        mujoco.mj_jacSite(self.model, d, self._jac[:3], self._jac[3:], self.site)
        self._kernels.servo_targets(self._jac, self.dof_idx, d.qpos, self.qpos_idx, err, self.damping2,
                                    self.nullspace_gain, self.home, self.joint_ranges, d.ctrl, self.arm_act)
        self._set_gripper(gripper)

    def apply_action(self, action: np.ndarray, low: np.ndarray, high: np.ndarray, finger_rate: float = 0.0) -> None:
        """:meth:`apply` of a whole raw action ``(dx, dy, dz, roll, pitch, yaw, g)`` in one compiled call.

        ``action`` (float64 ``(7,)``, left unchanged) is first clipped to ``[low, high]``; the rotation is
        ``R = Rz(yaw) Ry(pitch) Rx(roll)``. ``finger_rate > 0`` limits how far each finger's servo target
        moves in one call (m). The same values as ``apply(a[:3], rpy_to_matrix(a[3:6]), a[6])`` on the
        clipped ``a`` (then the rate limit), bit for bit.
        """
        mujoco.mj_jacSite(self.model, self._data, self._jacp, self._jacr, self.site)
        self._kernels.apply_action(action, low, high, self.goal_pos, self.goal_rot, self.workspace[0],
                                   self.workspace[1], self._tcp_pos, self._tcp_rot, self.max_lead, self._jac,
                                   self.dof_idx, self._qpos, self.qpos_idx, self.damping2, self.nullspace_gain,
                                   self.home, self.joint_ranges, self._ctrl, self.arm_act, self.finger_act,
                                   self._finger_lo, self._finger_hi, float(finger_rate))
