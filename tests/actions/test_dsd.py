"""raw <-> DSD conversion: scipy as the oracle for angle/axis, round trips at edge cases, layouts."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from dsd_bench.actions import ActionLayout, dsd_to_raw, raw_to_dsd
from dsd_bench.actions.rotations import rpy_to_matrix, rotvec_to_matrix
from dsd_bench.errors import ArgumentTypeError, LayoutError, NonFiniteError, OutOfRangeError, ShapeError

ROUND_TRIP_TOL = {np.float64: 1e-9, np.float32: 1e-4}


def random_raw(n, seed=0, scale=0.02):
    rng = np.random.default_rng(seed)
    a = np.empty((n, 7))
    a[:, :3] = rng.normal(0, scale, (n, 3))
    a[:, 3:6] = rng.uniform(-np.pi, np.pi, (n, 3)) * [1, 0.5, 1]
    a[:, 6] = rng.choice([-1.0, 1.0], n)
    return a


def edge_raw():
    rows = [np.zeros(7), [0, 0, 0, 0, 0, 0, 1.0]]
    for angle in [1e-12, 1e-7, np.pi - 1e-7, np.pi]:
        for axis in range(3):
            r = np.zeros(7)
            r[3 + axis] = angle
            rows.append(r)
            r = r.copy()
            r[3 + axis] = -angle
            rows.append(r)
    for pitch in [np.pi / 2, -np.pi / 2]:
        rows.append([0.01, 0, 0, 0.3, pitch, -0.2, 1.0])
        rows.append([0, 0, 0, 0.0, pitch, 0.0, -1.0])
    rows.append([1e-12, -1e-12, 0, 1e-12, 1e-12, 0, 1])
    rows.append([0, 0, 0.05, np.pi, np.pi / 2, np.pi, 0.5])
    return np.array(rows, float)


def assert_same_command(raw, back, tol):
    np.testing.assert_allclose(back[..., :3], raw[..., :3], atol=tol)
    np.testing.assert_allclose(rpy_to_matrix(back[..., 3:6].astype(np.float64)),
                               rpy_to_matrix(raw[..., 3:6].astype(np.float64)), atol=tol)
    np.testing.assert_array_equal(back[..., 6], raw[..., 6])


def test_dsd_matches_scipy_axis_angle():
    raw = random_raw(2000)
    dsd = raw_to_dsd(raw)
    assert dsd.shape == (2000, 9)
    rotvec = Rotation.from_euler("xyz", raw[:, 3:6]).as_rotvec()
    np.testing.assert_allclose(dsd[:, 0], np.linalg.norm(raw[:, :3], axis=1), rtol=1e-15)
    np.testing.assert_allclose(dsd[:, 3:6] * dsd[:, :1], raw[:, :3], atol=1e-16)
    np.testing.assert_allclose(dsd[:, 1], np.linalg.norm(rotvec, axis=1), atol=1e-13)
    np.testing.assert_allclose(dsd[:, 6:9] * dsd[:, 1:2], rotvec, atol=1e-13)
    np.testing.assert_array_equal(dsd[:, 2], raw[:, 6])
    np.testing.assert_allclose(np.linalg.norm(dsd[:, 3:6], axis=1), 1, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(dsd[:, 6:9], axis=1), 1, atol=1e-15)


def test_paper_order_on_a_hand_made_action():
    dsd = raw_to_dsd(np.array([0.03, 0.0, -0.04, 0.0, 0.0, 0.2, 1.0]))
    np.testing.assert_allclose(dsd, [0.05, 0.2, 1.0, 0.6, 0.0, -0.8, 0.0, 0.0, 1.0], atol=1e-15)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_round_trip_random_and_edges(dtype):
    raw = np.concatenate([random_raw(5000), edge_raw()]).astype(dtype)
    dsd = raw_to_dsd(raw)
    back = dsd_to_raw(dsd)
    assert dsd.dtype == dtype and back.dtype == dtype
    assert_same_command(raw, back, ROUND_TRIP_TOL[dtype])


def test_zero_motion_maps_to_e3():
    dsd = raw_to_dsd(np.zeros(7))
    np.testing.assert_array_equal(dsd, [0, 0, 0, 0, 0, 1, 0, 0, 1])
    np.testing.assert_array_equal(dsd_to_raw(dsd), np.zeros(7))


def test_tiny_angles_keep_the_axis():
    for angle in [1e-12, 1e-7]:
        dsd = raw_to_dsd([0, 0, 0, angle, 0, 0, 0])
        np.testing.assert_allclose(dsd[1], angle, rtol=1e-12)
        np.testing.assert_allclose(dsd[6:9], [1, 0, 0], atol=1e-12)
        back = dsd_to_raw(dsd)
        np.testing.assert_allclose(back[3], angle, rtol=1e-9)


def test_angle_pi_uses_upper_hemisphere_and_stays_within_pi():
    dsd = raw_to_dsd(np.array([[0, 0, 0, 0, 0, -np.pi, 0], [0, 0, 0, 0, 0, np.pi, 0], [0, 0, 0, np.pi - 1e-7, 0, 0, 0]]))
    np.testing.assert_allclose(dsd[:2, 6:9], [[0, 0, 1], [0, 0, 1]], atol=1e-15)
    assert np.all(dsd[:, 1] <= np.pi)
    np.testing.assert_allclose(dsd[2, 1], np.pi - 1e-7, atol=1e-14)
    np.testing.assert_allclose(dsd[2, 6:9], [1, 0, 0], atol=1e-14)


def test_batched_leading_dims_match_flat():
    raw = random_raw(60).reshape(3, 4, 5, 7)
    dsd = raw_to_dsd(raw)
    assert dsd.shape == (3, 4, 5, 9)
    np.testing.assert_array_equal(dsd.reshape(-1, 9), raw_to_dsd(raw.reshape(-1, 7)))
    assert dsd_to_raw(dsd).shape == (3, 4, 5, 7)


def test_large_batches_cross_block_boundaries_identically():
    raw = random_raw(40_000, seed=3)
    dsd = raw_to_dsd(raw)
    np.testing.assert_array_equal(dsd[-10:], raw_to_dsd(raw[-10:]))
    np.testing.assert_array_equal(dsd_to_raw(dsd)[-10:], dsd_to_raw(np.ascontiguousarray(dsd[-10:])))


def test_repeated_runs_are_bit_identical():
    raw = random_raw(1000, seed=4)
    assert np.array_equal(dsd_to_raw(raw_to_dsd(raw)), dsd_to_raw(raw_to_dsd(raw.copy())))


def test_two_arms_concatenate():
    a, b = random_raw(10, 1), random_raw(10, 2)
    layout = ActionLayout(arms=2)
    dsd = raw_to_dsd(np.concatenate([a, b], axis=1), layout)
    assert dsd.shape == (10, 18)
    np.testing.assert_array_equal(dsd[:, :9], raw_to_dsd(a))
    np.testing.assert_array_equal(dsd[:, 9:], raw_to_dsd(b))
    back = dsd_to_raw(dsd, layout)
    assert_same_command(a, back[:, :7], 1e-9)
    assert_same_command(b, back[:, 7:], 1e-9)


def test_translation_only_layout():
    layout = ActionLayout(rotation="none")
    raw = np.array([[0.0, 0.3, 0.4, 1.0], [0.0, 0.0, 0.0, -1.0]])
    dsd = raw_to_dsd(raw, layout)
    np.testing.assert_allclose(dsd, [[0.5, 1.0, 0.0, 0.6, 0.8], [0.0, -1.0, 0.0, 0.0, 1.0]])
    np.testing.assert_allclose(dsd_to_raw(dsd, layout), raw)


def test_rotvec_layout_reads_axis_angle_and_wraps_beyond_pi():
    layout = ActionLayout(rotation="rotvec")
    w = np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 4.0], [0.0, 0.0, -np.pi]])
    raw = np.concatenate([np.zeros((3, 3)), w, np.ones((3, 1))], axis=1)
    dsd = raw_to_dsd(raw, layout)
    np.testing.assert_allclose(dsd[:, 1], [0.3, 2 * np.pi - 4.0, np.pi])
    np.testing.assert_allclose(dsd[:, 6:9], [[0, 0, 1], [0, 0, -1], [0, 0, 1]])
    back = dsd_to_raw(dsd, layout)
    np.testing.assert_allclose(rotvec_to_matrix(back[:, 3:6]), rotvec_to_matrix(w), atol=1e-12)


def test_heterogeneous_arms_and_no_gripper():
    layout = ActionLayout(arms=2, rotation=("rpy", "none"), gripper=(False, True))
    assert (layout.raw_dim, layout.dsd_dim) == (6 + 4, 8 + 5)
    raw = np.concatenate([random_raw(5)[:, :6], random_raw(5, 1)[:, [0, 1, 2, 6]]], axis=1)
    back = dsd_to_raw(raw_to_dsd(raw, layout), layout)
    np.testing.assert_allclose(back[:, 6:], raw[:, 6:], atol=1e-15)
    np.testing.assert_allclose(rpy_to_matrix(back[:, 3:6]), rpy_to_matrix(raw[:, 3:6]), atol=1e-12)


def test_dsd_to_raw_renormalizes_directions():
    dsd = np.array([0.05, 0.2, 1.0, 0.0, 0.0, 0.9, 0.0, 0.0, 1.1])
    np.testing.assert_allclose(dsd_to_raw(dsd), [0, 0, 0.05, 0, 0, 0.2, 1.0], atol=1e-15)


@settings(max_examples=300, deadline=None)
@given(arrays(np.float64, (8, 7), elements=st.floats(-4, 4)))
def test_property_round_trip(raw):
    assert_same_command(raw, dsd_to_raw(raw_to_dsd(raw)), 1e-9)


def test_problem3_direction_survives_a_change_of_statistics():
    """Paper, Problem 3: a positive z step normalized with one dataset's percentiles and
    denormalized with another's flips sign; DSD keeps the direction exactly."""
    from dsd_bench.actions import PercentileNormalizer, ScaleNormalizer

    bridge = PercentileNormalizer(low=[-0.02, -0.02, -0.01, -0.1, -0.1, -0.1, 0], high=[0.02, 0.02, 0.03, 0.1, 0.1, 0.1, 1],
                                  mask=[True] * 6 + [False])
    ur5 = PercentileNormalizer(low=[-0.02, -0.02, -0.02, -0.1, -0.1, -0.1, 0], high=[0.02, 0.02, 0.02, 0.1, 0.1, 0.1, 1],
                               mask=[True] * 6 + [False])
    action = np.array([0.0, 0.0, 0.005, 0.0, 0.0, 0.0, 1.0])  # below bridge's z midpoint (0.01)
    transferred = ur5.denormalize(bridge.normalize(action))
    assert action[2] > 0 and transferred[2] < 0

    scales = ScaleNormalizer(high=[0.03, 0.1])
    dsd = raw_to_dsd(action)
    decoded = dsd_to_raw(scales.denormalize(scales.normalize(dsd)))
    np.testing.assert_array_equal(raw_to_dsd(decoded)[3:6], dsd[3:6])
    assert decoded[2] > 0


@pytest.mark.parametrize(
    "fn, arg, kwargs, err, match",
    [
        (raw_to_dsd, np.zeros((2, 6)), {}, ShapeError, r"actions: expected an array shaped \(\.\.\., 7\).*received shape \(2, 6\)"),
        (raw_to_dsd, np.zeros((2, 7)), {"layout": ActionLayout(arms=2)}, ShapeError, r"actions: expected .*\(\.\.\., 14\)"),
        (dsd_to_raw, np.zeros((2, 7)), {}, ShapeError, r"dsd: expected an array shaped \(\.\.\., 9\).*received shape \(2, 7\)"),
        (raw_to_dsd, [np.nan] + [0.0] * 6, {}, NonFiniteError, r"actions: expected finite values, received 1 NaN/inf entries \(first at index \(0,\)\)"),
        (dsd_to_raw, [0.0] * 8 + [np.inf], {}, NonFiniteError, r"dsd: expected finite values, received 1 NaN/inf"),
        (raw_to_dsd, np.zeros(7), {"layout": "rpy"}, LayoutError, r"layout: expected an ActionLayout or None, received str"),
        (dsd_to_raw, [0.1, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], {}, ShapeError, r"n_pos direction of action 0 \(flattened\) has norm 0; expected a direction of norm >= 1e-06"),
        (dsd_to_raw, [0.1, 0.0, 1.0, 0.0, 0.0, 1.0, 1e-9, 0.0, 0.0], {}, ShapeError, r"n_ori direction .* has norm 1e-09"),
    ],
)
def test_bad_input_raises(fn, arg, kwargs, err, match):
    with pytest.raises(err, match=match):
        fn(arg, **kwargs)


@pytest.mark.parametrize("layout", [ActionLayout(), ActionLayout(arms=2, rotation=("rotvec", "none")), ActionLayout(rotation="none", gripper=False)])
def test_single_action_path_agrees_with_batched_kernels(layout):
    rng = np.random.default_rng(7)
    raws = rng.uniform(-4, 4, (300, layout.raw_dim))
    raws[:5] = 0.0
    raws[5, :] = np.pi  # RPY (pi, pi, pi) is the identity up to rounding: its axis is noise
    batched = raw_to_dsd(raws, layout)
    single = np.array([raw_to_dsd(r, layout) for r in raws])
    defined = np.ones(len(raws), bool)
    defined[5] = False
    np.testing.assert_allclose(single[defined], batched[defined], atol=1e-13)
    back_batched = dsd_to_raw(batched, layout)
    back_single = np.array([dsd_to_raw(d, layout) for d in batched])
    np.testing.assert_allclose(back_single, back_batched, atol=1e-12)


def test_single_action_edges_round_trip():
    for raw in edge_raw():
        assert_same_command(raw, dsd_to_raw(raw_to_dsd(raw)), 1e-9)
    with pytest.raises(ShapeError, match="n_pos direction of action 0"):
        dsd_to_raw(np.array([0.1, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]))


_NEGATIVE = r"expected a magnitude >= 0 \(a negative scale would silently reverse the direction"


@pytest.mark.parametrize("batched", [False, True])
@pytest.mark.parametrize("index, name, value", [(0, "s_pos", -0.01), (1, "s_ori", -0.2)])
def test_dsd_to_raw_rejects_a_negative_scale(batched, index, name, value):
    """A negative s_pos/s_ori used to flip the motion silently."""
    d = np.array([0.05, 0.2, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    d[index] = value
    x = np.stack([np.abs(d), np.abs(d), d]) if batched else d
    with pytest.raises(OutOfRangeError, match=rf"dsd: {name} of action {2 if batched else 0} \(flattened\) is "
                                              rf"{value:g}; {_NEGATIVE}"):
        dsd_to_raw(x)
    two = ActionLayout(arms=2)
    with pytest.raises(OutOfRangeError, match=rf"dsd: arm1\.{name} of action 0 \(flattened\) is {value:g}"):
        dsd_to_raw(np.concatenate([np.abs(d), d]) if not batched else np.concatenate([np.abs(d), d])[None], two)
    np.testing.assert_array_equal(dsd_to_raw([-0.0, -0.0, 1, 1, 0, 0, 0, 0, 1])[:6], 0)  # -0.0 is a zero scale


def test_dsd_wrapper_path_rejects_a_negative_scale():
    from dsd_bench.actions._single import dsd_to_raw_one

    with pytest.raises(OutOfRangeError, match=rf"dsd: s_pos of action 0 \(flattened\) is -0.5; {_NEGATIVE}"):
        dsd_to_raw_one([-0.5, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0], ActionLayout(), 1e-6)


@pytest.mark.parametrize("arg", [np.ones(7, bool), [True, False, True, False, False, False, True], np.bool_(True)])
@pytest.mark.parametrize("fn", [raw_to_dsd, dsd_to_raw])
def test_booleans_are_refused(fn, arg):
    if fn is dsd_to_raw and np.ndim(arg):
        arg = np.ones(9, bool)
    with pytest.raises(ArgumentTypeError, match=r"expected a real numeric array, received dtype bool"):
        fn(arg)


@pytest.mark.parametrize("dtype, big", [(np.float64, 1e300), (np.float32, 1e20)])
@pytest.mark.parametrize("batched", [False, True])
def test_a_norm_that_overflows_is_an_error_not_inf(dtype, big, batched):
    """A finite 1e300 used to give s_pos = inf with only a RuntimeWarning."""
    import warnings

    raw = np.array([big, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], dtype)
    dsd = np.array([0.01, 0.0, 1.0, big, 0.0, 0.0, 0.0, 0.0, 1.0], dtype)
    rotvec = np.array([0.0, 0.0, 0.0, big, 0.0, 0.0, 1.0], dtype)
    if batched:
        raw, dsd, rotvec = (np.stack([np.zeros_like(x), x]) for x in (raw, dsd, rotvec))
    where = f"action {int(batched)} \\(flattened\\) has a norm that overflows {np.dtype(dtype)}"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(OutOfRangeError, match=f"actions: the translation of {where}; expected components"):
            raw_to_dsd(raw)
        with pytest.raises(OutOfRangeError, match=f"dsd: the n_pos direction of {where}"):
            dsd_to_raw(dsd)
        with pytest.raises(OutOfRangeError, match=f"actions: the rotation vector of {where}"):
            raw_to_dsd(rotvec, ActionLayout(rotation="rotvec"))
        raw_to_dsd(np.full(7, 1e150))  # large but representable: still converts
