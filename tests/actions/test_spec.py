"""ActionSpec: declared action conventions, their comparison field by field and the conversions between them."""

import math

import numpy as np
import pytest

from dsd_bench.actions.rotations import rotvec_to_matrix, rpy_to_matrix
from dsd_bench.actions.spec import CONVERTIBLE, ActionConversion, ActionSpec, SpecMismatch, compare_specs
from dsd_bench.errors import ArgumentTypeError, LayoutError, ShapeError, UnknownNameError

SUITE = ActionSpec("world", "delta", "rpy", (-1.0, 1.0), "m", "rad", control_hz=20, chunk=16, arms=1)


def test_a_spec_normalizes_units_and_the_gripper_and_round_trips_through_its_dict():
    spec = ActionSpec(gripper=[1, 0], position_unit="cm", rotation_unit="deg", control_hz=5)
    assert spec.gripper == (1.0, 0.0) and spec.position_unit == 0.01 and spec.rotation_unit == math.pi / 180
    assert spec.control_hz == 5.0 and spec.frame is None
    assert ActionSpec.from_dict(spec.to_dict()) == spec and spec.to_dict()["gripper"] == [1.0, 0.0]
    assert ActionSpec().declared() == {} and SUITE.layout.raw_dim == 7
    assert ActionSpec(rotation="rotvec").filled(SUITE) == ActionSpec(**{**SUITE.declared(), "rotation": "rotvec"})


@pytest.mark.parametrize("kwargs, err, match", [
    ({"frame": "camera"}, UnknownNameError, r"frame: expected one of \['world', 'base', 'tcp'\]"),
    ({"mode": "velocity"}, UnknownNameError, r"mode: expected one of \['delta', 'absolute'\]"),
    ({"rotation": "quat"}, UnknownNameError, r"rotation: expected one of \['rpy', 'rpy-intrinsic', 'rotvec'"),
    ({"gripper": (1, 1)}, ArgumentTypeError, r"gripper: expected \(open, closed\), two different finite numbers"),
    ({"gripper": "closed"}, ArgumentTypeError, r"gripper: expected \(open, closed\).*received 'closed'"),
    ({"position_unit": "inch"}, UnknownNameError, r"position_unit: expected a positive number or one of \['m'"),
    ({"rotation_unit": -1.0}, ArgumentTypeError, r"rotation_unit: expected a positive finite number"),
    ({"control_hz": True}, ArgumentTypeError, r"control_hz: expected a positive finite number or None"),
    ({"chunk": 0}, ArgumentTypeError, r"chunk: expected an integer >= 1 or None, received 0"),
    ({"arms": 1.5}, ArgumentTypeError, r"arms: expected an integer >= 1 or None, received 1.5"),
])
def test_each_malformed_field_is_named(kwargs, err, match):
    with pytest.raises(err, match=match):
        ActionSpec(**kwargs)


def test_from_dict_refuses_unknown_keys_and_non_dicts_and_the_layout_needs_its_fields():
    with pytest.raises(ArgumentTypeError, match=r"expected a dict with keys among \[.*\], received \['order'\]"):
        ActionSpec.from_dict({"rotation": "rpy", "order": "xyz"})
    with pytest.raises(ArgumentTypeError, match=r"received list"):
        ActionSpec.from_dict(["rpy"])
    with pytest.raises(LayoutError, match=r"the vector's layout needs \['arms', 'gripper'\] declared"):
        ActionSpec(rotation="rpy").layout
    with pytest.raises(ArgumentTypeError, match=r"compare_specs: suite: expected an ActionSpec, received dict"):
        compare_specs(ActionSpec(), {})


@pytest.mark.parametrize("field, policy_value, convertible", [
    ("frame", "tcp", False),
    ("mode", "absolute", False),
    ("rotation", "rotvec", True),
    ("rotation", "rpy-intrinsic", True),
    ("rotation", "none", False),
    ("gripper", (1.0, -1.0), True),    # sign
    ("gripper", (0.0, 1.0), True),     # range
    ("gripper", "none", False),
    ("position_unit", 0.01, True),
    ("rotation_unit", math.pi / 180, True),
    ("control_hz", 5.0, False),
    ("chunk", 32, False),
    ("arms", 2, False),
])
def test_every_field_mismatch_is_found_and_classed(field, policy_value, convertible):
    (mismatch,) = compare_specs(ActionSpec(**{field: policy_value}), SUITE)
    assert mismatch == SpecMismatch(field, policy_value, getattr(SUITE, field), convertible)
    assert (field in CONVERTIBLE and "none" != policy_value) == convertible


def test_agreeing_undeclared_and_shorter_chunks_are_no_mismatch():
    assert compare_specs(SUITE, SUITE) == [] and compare_specs(ActionSpec(), SUITE) == []
    assert compare_specs(ActionSpec(chunk=8), SUITE) == []          # a shorter chunk fits the suite's limit
    assert compare_specs(ActionSpec(control_hz=20 * (1 + 1e-12)), SUITE) == []
    assert compare_specs(ActionSpec(chunk=8), ActionSpec()) == []   # the suite sets no limit


def _actions(n=64, seed=0):
    rng = np.random.default_rng(seed)
    out = np.concatenate([rng.normal(0, 0.02, (n, 3)), rng.uniform(-1.2, 1.2, (n, 3)), rng.choice([-1.0, 1.0], (n, 1))],
                         axis=1)
    out[0, 3:6] = 0.0
    return out


@pytest.mark.parametrize("rotation", ["rotvec", "rpy-intrinsic"])
def test_a_rotation_format_converts_to_the_same_rotation_and_back(rotation):
    rpy = _actions()
    to_suite = ActionConversion(ActionSpec(rotation=rotation), SUITE)
    from_suite = ActionConversion(SUITE, ActionSpec(**{**SUITE.declared(), "rotation": rotation}))
    theirs = from_suite(rpy)
    np.testing.assert_allclose(to_suite(theirs), rpy, atol=1e-12)
    if rotation == "rotvec":
        np.testing.assert_allclose(rotvec_to_matrix(theirs[:, 3:6]), rpy_to_matrix(rpy[:, 3:6]), atol=1e-12)
    else:   # intrinsic x-y-z: Rx(a) Ry(b) Rz(c)
        a, b, c = theirs[5, 3:6]
        intrinsic = rpy_to_matrix([a, 0, 0]) @ rpy_to_matrix([0, b, 0]) @ rpy_to_matrix([0, 0, c])
        np.testing.assert_allclose(intrinsic, rpy_to_matrix(rpy[5, 3:6]), atol=1e-12)
    assert np.array_equal(theirs[:, [0, 1, 2, 6]], rpy[:, [0, 1, 2, 6]])   # other channels bit for bit


def test_gripper_sign_and_range_map_open_to_open_and_closed_to_closed():
    flipped = ActionConversion(ActionSpec(gripper=(1.0, -1.0)), SUITE)
    bridge = ActionConversion(ActionSpec(gripper=(1.0, 0.0)), SUITE)
    a = _actions()
    assert np.array_equal(flipped(a)[:, 6], -a[:, 6]) and np.array_equal(flipped(a)[:, :6], a[:, :6])
    g = np.zeros((3, 7))
    g[:, 6] = [1.0, 0.0, 0.5]   # Bridge V2: 1 open, 0 closed
    assert bridge(g)[:, 6].tolist() == [-1.0, 1.0, 0.0]


def test_units_scale_their_channels_only():
    cm_deg = ActionConversion(ActionSpec(position_unit="cm", rotation_unit="deg"), SUITE)
    a = np.array([[1.0, -2.0, 0.5, 90.0, 0.0, -45.0, 1.0]])
    np.testing.assert_allclose(cm_deg(a), [[0.01, -0.02, 0.005, math.pi / 2, 0.0, -math.pi / 4, 1.0]], rtol=1e-15)
    # a rotation format and a unit at once: degrees of a rotation vector into RPY radians
    both = ActionConversion(ActionSpec(rotation="rotvec", rotation_unit="deg"), SUITE)
    np.testing.assert_allclose(both(np.array([0, 0, 0, 0, 0, 90.0, -1]))[3:6], [0, 0, math.pi / 2], atol=1e-15)
    # into LIBERO's normalized input (0.05 m, 0.5 rad per unit)
    libero = ActionSpec(**{**SUITE.declared(), "rotation": "rotvec", "position_unit": 0.05, "rotation_unit": 0.5})
    native = ActionConversion(SUITE, libero)(np.array([0.05, 0, 0, 0, 0, 0.25, 1.0]))
    np.testing.assert_allclose(native, [1.0, 0, 0, 0, 0, 0.5, 1.0], atol=1e-15)


def test_two_arms_convert_each_arm_and_float32_chunks_come_back_float64():
    two = ActionSpec(**{**SUITE.declared(), "arms": 2})
    conv = ActionConversion(ActionSpec(gripper=(1.0, -1.0)), two)
    a = np.ones((2, 14), np.float32)
    out = conv(a)
    assert out.dtype == np.float64 and out[:, [6, 13]].tolist() == [[-1.0, -1.0]] * 2
    assert conv.describe() == ["gripper=(1.0, -1.0) (suite: (-1.0, 1.0))"]


def test_a_conversion_refuses_what_it_cannot_convert_and_the_wrong_width():
    with pytest.raises(LayoutError, match=r"control_hz=5.0 \(suite: 20.0\) cannot be converted"):
        ActionConversion(ActionSpec(rotation="rotvec", control_hz=5), SUITE)
    with pytest.raises(LayoutError, match=r"layout needs \['arms', 'rotation', 'gripper'\] declared"):
        ActionConversion(ActionSpec(position_unit="cm"), ActionSpec(position_unit="m"))
    with pytest.raises(ShapeError, match=r"expected actions shaped \(\.\.\., 7\) \(\('dx'.*received shape \(2, 6\)"):
        ActionConversion(ActionSpec(position_unit="cm"), SUITE)(np.zeros((2, 6)))
