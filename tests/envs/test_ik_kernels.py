"""The controller's BLAS-free kernels compute what the numpy/LAPACK formulas do (to rounding)."""

import numpy as np

from dsd_bench.envs.core import _ik_kernels as k


def _numpy_dls(j, err, damping2, gain, home, q):
    a = j @ j.T
    dq = j.T @ np.linalg.solve(a + damping2 * np.eye(6), err)
    pull = gain * (home - q)
    return dq + pull - j.T @ np.linalg.solve(a + 1e-8 * np.eye(6), j @ pull)


def test_dls_is_the_damped_least_squares_step_with_the_null_space_pull():
    rng = np.random.default_rng(0)
    for _ in range(20):
        jac = rng.normal(size=(6, 11))
        dof, qpos_idx = np.array([1, 2, 4, 5, 6, 8, 9]), np.array([0, 2, 3, 5, 6, 7, 10])
        qpos, home, err = rng.normal(size=12), rng.normal(size=7), rng.normal(size=6) * 1e-2
        got = k.dls(jac, dof, qpos, qpos_idx, err, 0.0025, 0.2, home)
        want = _numpy_dls(jac[:, dof], err, 0.0025, 0.2, home, qpos[qpos_idx])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
        no_pull = k.dls(jac, dof, qpos, qpos_idx, err, 0.0025, 0.0, home)
        np.testing.assert_allclose(no_pull, _numpy_dls(jac[:, dof], err, 0.0025, 0.0, home, qpos[qpos_idx]),
                                   rtol=1e-9, atol=1e-12)


def test_servo_targets_clip_to_the_joint_ranges_in_place():
    rng = np.random.default_rng(1)
    jac, ctrl = rng.normal(size=(6, 7)), np.full(9, 7.0)
    ranges = np.array([[-0.01, 0.01]] * 7)
    k.servo_targets(jac, np.arange(7), np.zeros(7), np.arange(7), np.ones(6), 1e-4, 0.0, np.zeros(7), ranges, ctrl,
                    np.arange(2, 9))
    assert ctrl[:2].tolist() == [7.0, 7.0] and np.all(np.abs(ctrl[2:]) <= 0.01) and np.any(np.abs(ctrl[2:]) == 0.01)


def test_goal_update_clips_to_the_workspace_and_the_lead_and_turns_the_goal():
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    goal, rot, rel, lead = k.goal_update(np.zeros(3), np.array([0.2, 0.0, -1.0]), np.array([-1.0, -1.0, -0.01]),
                                         np.ones(3), np.zeros(3), 0.05, rz, np.eye(3), rz)
    assert np.isclose(np.linalg.norm(goal), 0.05) and np.allclose(lead, goal) and goal[2] < 0
    assert np.allclose(goal / 0.05, np.array([0.2, 0.0, -0.01]) / np.hypot(0.2, 0.01))
    assert np.array_equal(rot, rz) and np.allclose(rel, np.eye(3))
