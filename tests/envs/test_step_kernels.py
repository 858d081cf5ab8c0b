"""The env-step kernels give the bits of the numpy / MuJoCo code they replace (not just close values)."""

import mujoco
import numpy as np
import pytest

from dsd_bench import _exact
from dsd_bench.actions.rotations import matrix_to_rpy, rpy_to_matrix
from dsd_bench.envs.core import _step_kernels as k
from dsd_bench.envs.core.arm import scene_xml
from dsd_bench.envs.core.controller import DeltaEEFController, rotation_error
from dsd_bench.envs.core.render import project_points

RNG_SEED = 20261223


def _rotations(rng, n):
    """Random rotations, near-identity ones (the controller's usual case), near-pi ones and a gimbal lock."""
    out = [rpy_to_matrix(rng.uniform(-np.pi, np.pi, 3)) for _ in range(n)]
    out += [rpy_to_matrix(rng.normal(scale=1e-3, size=3)) for _ in range(n)]
    for _ in range(n):  # angles near pi about random axes: mat2Quat's other three branches
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        w = axis * (np.pi - rng.uniform(0, 1e-3))
        quat = np.empty(4)
        mujoco.mju_axisAngle2Quat(quat, axis, np.linalg.norm(w))
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, quat)
        out.append(mat.reshape(3, 3))
    out += [rpy_to_matrix([0.3, np.pi / 2, 0.2]), np.eye(3), -np.eye(3) * np.array([1, 1, -1])]
    # products of rotations are slightly off orthonormal, as the controller's goal @ tcp.T
    out += [_exact.matmul(a, b.T) for a, b in zip(out[:n], out[n:2 * n])]
    return out


def test_rpy_matrix_is_rpy_to_matrix_bit_for_bit():
    rng = np.random.default_rng(RNG_SEED)
    for rpy in list(rng.uniform(-0.5, 0.5, (500, 3))) + list(rng.uniform(-4, 4, (500, 3))) + [np.zeros(3)]:
        assert np.array_equal(k.rpy_matrix(*rpy), rpy_to_matrix(rpy))


def test_log_rotation_is_mujocos_mat2quat_and_quat2vel_bit_for_bit():
    for rot in _rotations(np.random.default_rng(RNG_SEED), 300):
        want_q, want_v = np.empty(4), np.empty(3)
        mujoco.mju_mat2Quat(want_q, np.ascontiguousarray(rot).ravel())
        mujoco.mju_quat2Vel(want_v, want_q, 1.0)
        got_v = np.empty(3)
        k.log_rotation(np.ascontiguousarray(rot), got_v)
        assert np.array_equal(k.mat2quat(np.ascontiguousarray(rot)), want_q)
        assert np.array_equal(got_v, want_v)
    for quat in ([1.0, 0, 0, 0], [0.0, 0, 0, 1], [-0.5, 0.5, 0.5, 0.5]):  # zero axis; speed above pi
        want, got = np.empty(3), np.empty(3)
        mujoco.mju_quat2Vel(want, np.array(quat), 0.5)
        k.quat2vel(np.array(quat), 0.5, got)
        assert np.array_equal(got, want)


def test_proprio_is_matrix_to_rpy_and_the_clipped_finger_opening():
    rng = np.random.default_rng(RNG_SEED)
    for rot in _rotations(rng, 200):
        pos, fingers = rng.normal(size=3), rng.uniform(-0.001, 0.045, 2)
        qpos = np.concatenate([rng.normal(size=4), fingers])
        want = np.empty(7, np.float32)
        want[:3], want[3:6] = pos, matrix_to_rpy(rot)
        want[6] = min(max(float(qpos[[4, 5]].sum()), 0.0), 0.08)
        got = k.proprio(pos, np.ascontiguousarray(rot), qpos, np.array([4, 5]))
        assert got.dtype == np.float32 and np.array_equal(got, want)
    # the signed zeros of numpy's sum (0.0 + a + b) come through
    minus = k.proprio(np.zeros(3), np.eye(3), np.array([-0.0, -0.0]), np.array([0, 1]))
    assert np.signbit(minus[6]) == np.signbit(np.float32(min(max(float(np.array([-0.0, -0.0]).sum()), 0.0), 0.08)))


def test_distances_projection_rotation_and_boxes_are_the_exact_numpy_formulas():
    rng = np.random.default_rng(RNG_SEED)
    cam_rot, kmat = rpy_to_matrix(rng.uniform(-1, 1, 3)), np.array([[110.0, 0, 64], [0, 110.0, 64], [0, 0, 1]])
    cam_pos = np.array([1.55, 0.0, 0.36])
    for _ in range(500):
        a, b, c = rng.normal(size=(3, 3)) * rng.choice([1e-3, 1.0, 1e3])
        rot, rot0 = rpy_to_matrix(rng.uniform(-3, 3, 3)), rpy_to_matrix(rng.normal(scale=0.3, size=3))
        assert k.distance(a, b) == _exact.norm(a - b)
        assert k.distance_xy(a, b) == _exact.norm(a[:2] - b[:2])
        assert np.array_equal(k.rotate(rot, c), _exact.matmul(rot, c))
        assert k.rotation_deviation(rot, rot0) == _exact.norm(rotation_error(rot, rot0))
        px = np.empty(2)
        k.project_point(a, cam_pos, cam_rot, kmat, px)
        assert np.array_equal(px, project_points(a, cam_pos, cam_rot, kmat))
        half = np.abs(rng.normal(size=3))
        for dims in (2, 3):
            local = _exact.matmul(rot.T, a - b)
            assert k.box_contains(a, b, rot, half, dims) == bool(np.all(np.abs(local[:dims]) <= half[:dims]))
    assert not k.box_contains(np.full(3, np.nan), np.zeros(3), np.eye(3), np.ones(3), 3)


def test_gather_objects_is_the_slot_copy_then_the_float32_clip():
    rng = np.random.default_rng(RNG_SEED)
    qpos = rng.normal(scale=8.0, size=40)
    src, dst = np.array([3, 4, 5, 20, 39]), np.array([0, 1, 2, 9, 11])
    want = np.zeros(12, np.float32)
    want[dst] = qpos[src]
    assert np.array_equal(k.gather_objects(qpos, src, dst, 12, 0.0), want)
    assert np.array_equal(k.gather_objects(qpos, src, dst, 12, 10.0), np.clip(want, -10, 10))
    assert np.isnan(k.gather_objects(np.array([np.nan]), np.array([0]), np.array([0]), 1, 10.0)[0])


def _pair():
    """Two controllers on two copies of one scene, at the home posture."""
    model = mujoco.MjModel.from_xml_string(scene_xml())
    out = []
    for _ in range(2):
        data = mujoco.MjData(model)
        ctrl = DeltaEEFController(model, data)
        ctrl.reset_to_home()
        out.append(ctrl)
    return model, out


@pytest.mark.parametrize("rate", [0.0, 0.008])
def test_apply_action_is_clip_rpy_apply_and_the_finger_rate_bit_for_bit(rate):
    model, (old, new) = _pair()
    low, high = np.array([-0.05] * 3 + [-0.5] * 3 + [-1.0]), np.array([0.05] * 3 + [0.5] * 3 + [1.0])
    rng = np.random.default_rng(RNG_SEED)
    for t in range(60):
        action = rng.uniform(-0.07, 0.07, 7) * np.array([1, 1, 1, 8, 8, 8, 20])  # some beyond the bounds
        kept = action.copy()
        a = np.clip(action, low, high)
        before = old.data.ctrl[old.finger_act].copy()
        old.apply(a[:3], rpy_to_matrix(a[3:6]), a[6])
        if rate:
            old.data.ctrl[old.finger_act] = before + np.clip(old.data.ctrl[old.finger_act] - before, -rate, rate)
        new.apply_action(action, low, high, rate)
        assert np.array_equal(action, kept)  # the caller's action is left alone
        assert np.array_equal(new.data.ctrl, old.data.ctrl), t
        assert np.array_equal(new.goal_pos, old.goal_pos) and np.array_equal(new.goal_rot, old.goal_rot)
        for c in (old, new):
            mujoco.mj_step(model, c.data, nstep=10)
        assert np.array_equal(new.data.qpos, old.data.qpos)


def test_the_controllers_views_follow_its_data_and_a_new_data():
    model, (ctrl, _) = _pair()
    mujoco.mj_step(model, ctrl.data, nstep=5)
    assert np.shares_memory(ctrl.tcp_pos, ctrl.data.site_xpos) and np.array_equal(ctrl.tcp_pos,
                                                                                  ctrl.data.site_xpos[ctrl.site])
    other = mujoco.MjData(model)
    other.qpos[:7] = [0.3, -0.2, 0.1, -2.0, 0.1, 1.8, 0.5]
    mujoco.mj_forward(model, other)
    ctrl.data = other
    assert np.array_equal(ctrl.tcp_pos, other.site_xpos[ctrl.site])
    assert np.array_equal(ctrl.tcp_rot, other.site_xmat[ctrl.site].reshape(3, 3))
    assert np.shares_memory(ctrl.tcp_pos, other.site_xpos) and not np.shares_memory(ctrl.tcp_pos, _.data.site_xpos)
    mujoco.mj_resetData(model, other)  # the views are live: a reset moves them too
    mujoco.mj_forward(model, other)
    assert np.array_equal(ctrl.tcp_pos, other.site_xpos[ctrl.site])
