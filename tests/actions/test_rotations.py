"""Rotation conversions against scipy's Rotation (an oracle in tests only) and at edge angles."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from dsd_bench.actions.rotations import (
    canonical_pi_axis,
    matrix_to_rotvec,
    matrix_to_rpy,
    quat_to_matrix,
    quat_to_rotvec,
    rotvec_to_matrix,
    rotvec_to_quat,
    rpy_to_matrix,
    rpy_to_quat,
)
from dsd_bench.errors import ShapeError

TOL = {np.float64: 1e-12, np.float32: 2e-6}
EDGE_ANGLES = [0.0, 1e-12, 1e-8, 1e-7, 1e-4, 0.5, np.pi / 2, np.pi - 1e-3, np.pi - 5e-8, np.pi - 1e-7, np.pi]


def random_rpy(n, seed=0):
    rng = np.random.default_rng(seed)
    rpy = rng.uniform(-np.pi, np.pi, (n, 3))
    rpy[:, 1] /= 2
    return rpy


def edge_rotvecs():
    rng = np.random.default_rng(1)
    axes = rng.normal(size=(20, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    axes = np.concatenate([axes, np.eye(3), -np.eye(3)])
    return np.concatenate([axes * a for a in EDGE_ANGLES])


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_rpy_to_matrix_matches_scipy_extrinsic_xyz(dtype):
    rpy = random_rpy(500).astype(dtype)
    expected = Rotation.from_euler("xyz", rpy.astype(np.float64)).as_matrix()
    out = rpy_to_matrix(rpy)
    assert out.dtype == dtype
    np.testing.assert_allclose(out, expected, atol=TOL[dtype])


def test_rpy_to_matrix_is_rz_ry_rx():
    r, p, y = 0.3, -0.4, 1.1
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(rpy_to_matrix([r, p, y]), rz @ ry @ rx, atol=1e-15)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_matrix_to_rpy_recovers_angles_away_from_gimbal_lock(dtype):
    rpy = random_rpy(500)
    rpy = rpy[np.abs(np.abs(rpy[:, 1]) - np.pi / 2) > 1e-2].astype(dtype)
    out = matrix_to_rpy(rpy_to_matrix(rpy))
    assert out.dtype == dtype
    np.testing.assert_allclose(out, rpy, atol=50 * TOL[dtype])


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, -np.pi / 2 + 1e-12])
def test_gimbal_lock_reconstructs_the_matrix(pitch):
    rpy = np.array([[0.3, pitch, 0.2], [-1.0, pitch, 2.5], [0.0, pitch, 0.0]])
    R = rpy_to_matrix(rpy)
    back = matrix_to_rpy(R)
    np.testing.assert_allclose(rpy_to_matrix(back), R, atol=1e-12)
    np.testing.assert_allclose(back[:, 1], pitch, atol=1e-7)


def test_gimbal_lock_convention_sets_yaw_to_zero():
    back = matrix_to_rpy(rpy_to_matrix([0.3, np.pi / 2, 0.2]))
    assert back[2] == 0.0
    np.testing.assert_allclose(back[0], 0.1, atol=1e-12)  # roll - yaw is what is defined at +pi/2
    back = matrix_to_rpy(rpy_to_matrix([0.3, -np.pi / 2, 0.2]))
    np.testing.assert_allclose(back[0], 0.5, atol=1e-12)  # roll + yaw at -pi/2


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_rotvec_round_trip_at_edge_angles(dtype):
    w = edge_rotvecs().astype(dtype)
    R = rotvec_to_matrix(w)
    np.testing.assert_allclose(R, Rotation.from_rotvec(w.astype(np.float64)).as_matrix(), atol=TOL[dtype])
    back = matrix_to_rotvec(R)
    assert back.dtype == dtype
    assert np.all(np.linalg.norm(back, axis=-1) <= np.pi + 4 * np.finfo(dtype).eps)
    np.testing.assert_allclose(rotvec_to_matrix(back), R, atol=10 * TOL[dtype])


def test_matrix_to_rotvec_accuracy_near_zero_and_pi():
    for angle in [1e-12, 1e-8, 1e-7, np.pi - 1e-7, np.pi - 5e-8, np.pi - 1e-3]:
        axis = np.array([0.36, -0.48, 0.8])
        w = matrix_to_rotvec(rotvec_to_matrix(axis * angle))
        # the rotation vector itself (not just its matrix) is recovered to float precision
        np.testing.assert_allclose(w, axis * angle, atol=1e-12, rtol=1e-9)


def test_sweep_across_pi_stays_within_pi_and_matches_scipy():
    axis = np.array([0.6, 0.0, 0.8])
    for angle in np.linspace(np.pi - 1e-6, np.pi + 1e-6, 41):
        R = rotvec_to_matrix(axis * angle)
        w = matrix_to_rotvec(R)
        assert np.linalg.norm(w) <= np.pi + 1e-15
        np.testing.assert_allclose(rotvec_to_matrix(w), R, atol=1e-12)
        expected = Rotation.from_matrix(R).as_rotvec()
        # equal up to the pi ambiguity
        assert min(np.abs(w - expected).max(), np.abs(w + expected).max()) < 1e-6


def test_axis_at_exactly_pi_is_in_upper_hemisphere():
    for axis in [(0, 0, -1), (0.6, 0, -0.8), (1, 0, 0), (-1, 0, 0), (0, -1, 0), (0.6, -0.8, 0)]:
        axis = np.array(axis, float)
        R = np.eye(3) * -1 + 2 * np.outer(axis, axis)  # rotation by exactly pi about axis
        w = matrix_to_rotvec(R)
        n = w / np.linalg.norm(w)
        np.testing.assert_allclose(np.linalg.norm(w), np.pi, atol=1e-15)
        np.testing.assert_allclose(np.abs(n), np.abs(axis), atol=1e-15)
        assert (n[2] > 0) or (n[2] == 0 and (n[1] > 0 or (n[1] == 0 and n[0] > 0)))


def test_canonical_pi_axis_flips_lower_hemisphere_only():
    n = np.array([[0, 0, -1.0], [0, 0, 1.0], [0, -1.0, 0], [-1.0, 0, 0], [0.5, 0.5, 0.0]])
    np.testing.assert_array_equal(canonical_pi_axis(n), [[0, 0, 1], [0, 0, 1], [0, 1, 0], [1, 0, 0], [0.5, 0.5, 0]])


def test_quaternions_match_scipy():
    rpy = random_rpy(200)
    q = rpy_to_quat(rpy)
    expected = Rotation.from_euler("xyz", rpy).as_quat()[:, [3, 0, 1, 2]]
    expected *= np.sign(expected[:, :1])
    np.testing.assert_allclose(q, expected, atol=1e-14)
    np.testing.assert_allclose(quat_to_matrix(q), rpy_to_matrix(rpy), atol=1e-14)
    w = quat_to_rotvec(q)
    np.testing.assert_allclose(rotvec_to_matrix(w), rpy_to_matrix(rpy), atol=1e-13)
    q2 = rotvec_to_quat(w)
    np.testing.assert_allclose(quat_to_matrix(q2), rpy_to_matrix(rpy), atol=1e-13)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, (4, 3), elements=st.floats(-10, 10)))
def test_property_matrix_round_trips(rpy):
    R = rpy_to_matrix(rpy)
    np.testing.assert_allclose(rpy_to_matrix(matrix_to_rpy(R)), R, atol=1e-12)
    np.testing.assert_allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, atol=1e-12)


def test_batched_leading_dimensions():
    rpy = random_rpy(24).reshape(2, 3, 4, 3)
    R = rpy_to_matrix(rpy)
    assert R.shape == (2, 3, 4, 3, 3)
    assert matrix_to_rpy(R).shape == (2, 3, 4, 3)
    assert matrix_to_rotvec(R).shape == (2, 3, 4, 3)


@pytest.mark.parametrize(
    "fn, arg, match",
    [
        (rpy_to_matrix, np.zeros((5, 4)), r"rpy: expected an array shaped \(\.\.\., 3\).*received shape \(5, 4\)"),
        (rotvec_to_matrix, np.zeros(2), r"rotvec: expected .*\(\.\.\., 3\).*received shape \(2,\)"),
        (matrix_to_rpy, np.zeros((3, 2)), r"matrix: expected an array shaped \(\.\.\., 3, 3\), received shape \(3, 2\)"),
        (matrix_to_rotvec, np.zeros((4, 3)), r"matrix: expected .*received shape \(4, 3\)"),
    ],
)
def test_wrong_shapes_raise(fn, arg, match):
    with pytest.raises(ShapeError, match=match):
        fn(arg)


def test_non_numeric_input_raises():
    from dsd_bench.errors import ArgumentTypeError

    with pytest.raises(ArgumentTypeError, match="rpy: expected a real numeric array, received dtype <U1"):
        rpy_to_matrix(np.array(["a", "b", "c"]))
