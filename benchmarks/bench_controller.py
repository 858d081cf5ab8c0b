"""Speed of the BLAS-free delta-EEF controller against the numpy/BLAS one it replaced (issue 28).

Run: ``MUJOCO_GL=egl python benchmarks/bench_controller.py [--steps 2000] [--repeats 3]``

For LIBERO-Spatial task 0 and LightTrack (``obs_mode="state"``), one fixed sequence of
small random raw actions (resets at episode ends included) is stepped twice in one
process: with the env's controller (:mod:`dsd_bench.envs.core.controller`, numba
kernels, fixed-order sums) and with the old controller kept below as the baseline
(``j @ j.T``, ``np.linalg.solve``, ``@`` and ``np.linalg.norm``: BLAS and LAPACK).
Printed: env steps/s of each, the ratio new/old, the controller's own time per call
(``apply_action``: a raw action clipped, turned into a rotation and applied, as the env
step calls it; since 2026-12-23 the new one is a single compiled call of
:mod:`dsd_bench.envs.core._step_kernels`), the bare physics of the same model (``mj_step`` x substeps), and the
largest difference between the two runs' final joint positions (the two do the same
maths; they differ in the last bits, which contact amplifies).
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import dsd_bench  # noqa: E402,F401
from _timing import best_of  # noqa: E402  (the script's folder is on sys.path)
from dsd_bench.actions.rotations import rpy_to_matrix  # noqa: E402
from dsd_bench.envs.core.controller import DeltaEEFController  # noqa: E402

CASES = {"LIBERO-Spatial-0": ("DSD/LIBERO-Spatial-v0", {"task_id": 0, "obs_mode": "state"}),
         "LightTrack": ("DSD/LightTrack-v0", {"obs_mode": "state"})}


def _old_rotation_error(target, current):
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, (target @ current.T).ravel())
    err = np.empty(3)
    mujoco.mju_quat2Vel(err, quat, 1.0)
    return err


def _old_dls(self, err, damping2=None, gain=None):
    damping2 = self.damping2 if damping2 is None else damping2
    gain = self.nullspace_gain if gain is None else gain
    jac = self._jac
    mujoco.mj_jacSite(self.model, self.data, jac[:3], jac[3:], self.site)
    j = jac[:, self.dof_idx]
    jjt = j @ j.T
    jjt[np.diag_indices(6)] += damping2
    dq = j.T @ np.linalg.solve(jjt, err)
    q = self.data.qpos[self.qpos_idx]
    if gain:
        pull = gain * (self.home - q)
        jjt[np.diag_indices(6)] += 1e-8 - damping2
        dq += pull - j.T @ np.linalg.solve(jjt, j @ pull)
    return dq


def _old_apply(self, dpos, drot, gripper):
    tcp = self.tcp_pos
    goal = np.clip(self.goal_pos + dpos, self.workspace[0], self.workspace[1])
    lead = goal - tcp
    dist = np.linalg.norm(lead)
    if dist > self.max_lead:
        goal = tcp + lead * (self.max_lead / dist)
    self.goal_pos = goal
    self.goal_rot = drot @ self.goal_rot
    err = np.concatenate([goal - tcp, _old_rotation_error(self.goal_rot, self.tcp_rot)])
    q_target = self.data.qpos[self.qpos_idx] + _old_dls(self, err)
    self.data.ctrl[self.arm_act] = np.clip(q_target, *self.joint_ranges.T)
    self._set_gripper(gripper)


def _old_apply_action(self, action, low, high, finger_rate=0.0):
    """What ``apply_action`` does, through the numpy/BLAS controller above (clip, RPY matrix, apply, finger rate)."""
    a = np.clip(action, low, high)
    fingers = self.finger_act
    before = self.data.ctrl[fingers].copy()
    _old_apply(self, a[:3], rpy_to_matrix(a[3:6]), a[6])
    if finger_rate > 0:
        self.data.ctrl[fingers] = before + np.clip(self.data.ctrl[fingers] - before, -finger_rate, finger_rate)


def _actions(n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    a = rng.normal(0.0, 0.4, (n, 7)) * np.array([0.01, 0.01, 0.01, 0.03, 0.03, 0.03, 1.0])
    return np.clip(a, -1.0, 1.0)


def run_case(env_id: str, kwargs: dict, n: int, repeats: int, old: bool):
    env = gym.make(env_id, **kwargs)
    ctrl = env.unwrapped.controller
    if old:  # the baseline: the same env, its controller's step through numpy/BLAS
        ctrl.apply = _old_apply.__get__(ctrl, DeltaEEFController)
        ctrl.apply_action = _old_apply_action.__get__(ctrl, DeltaEEFController)
    actions = _actions(n)
    final = []

    def episode_steps():
        env.reset(seed=0)
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        final.append(env.unwrapped.data.qpos.copy())

    episode_steps()  # warm-up (numba cache load, renderer-free envs)
    t_env = best_of(episode_steps, repeats)
    env.reset(seed=0)
    low, high = env.action_space.low, env.action_space.high

    def apply_only():  # the whole raw action through the controller, as the env step calls it
        for a in actions[:500]:
            ctrl.apply_action(a, low, high)

    t_apply = best_of(apply_only, repeats) / 500
    u = env.unwrapped
    substeps = sys.modules[type(u).__module__]._SUBSTEPS
    t_phys = best_of(lambda: mujoco.mj_step(u.model, u.data, nstep=substeps * 500), repeats) / 500
    env.close()
    return n / t_env, t_apply, t_phys, final[-1]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(f"{'env':18} {'old steps/s':>12} {'new steps/s':>12} {'new/old':>8} {'old apply us':>13} "
          f"{'new apply us':>13} {'physics us':>11} {'|dq_final|':>10}")
    for name, (env_id, kwargs) in CASES.items():
        old = run_case(env_id, kwargs, args.steps, args.repeats, old=True)
        new = run_case(env_id, kwargs, args.steps, args.repeats, old=False)
        print(f"{name:18} {old[0]:12.0f} {new[0]:12.0f} {new[0] / old[0]:8.2f} {old[1] * 1e6:13.1f} "
              f"{new[1] * 1e6:13.1f} {new[2] * 1e6:11.1f} {np.abs(old[3] - new[3]).max():10.2g}")


if __name__ == "__main__":
    main()
