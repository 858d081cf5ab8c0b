import numpy as np
import pytest

from dsd_bench.actions import ActionLayout
from dsd_bench.errors import LayoutError


def test_default_layout_is_one_rpy_arm_with_gripper():
    layout = ActionLayout()
    assert (layout.raw_dim, layout.dsd_dim) == (7, 9)
    assert layout.raw_names == ("dx", "dy", "dz", "roll", "pitch", "yaw", "g")
    assert layout.dsd_names == ("s_pos", "s_ori", "g", "n_pos.x", "n_pos.y", "n_pos.z", "n_ori.x", "n_ori.y", "n_ori.z")
    np.testing.assert_array_equal(layout.dsd_scale_index, [0, 1])
    np.testing.assert_array_equal(layout.dsd_gripper_index, [2])
    np.testing.assert_array_equal(layout.dsd_direction_index, [3, 4, 5, 6, 7, 8])
    np.testing.assert_array_equal(layout.raw_gripper_index, [6])


def test_two_arm_indices():
    layout = ActionLayout(arms=2)
    np.testing.assert_array_equal(layout.dsd_scale_index, [0, 1, 9, 10])
    np.testing.assert_array_equal(layout.raw_gripper_index, [6, 13])
    assert layout.dsd_names[9] == "arm1.s_pos"


def test_translation_only_layout_dims():
    layout = ActionLayout(rotation="none")
    assert (layout.raw_dim, layout.dsd_dim) == (4, 5)
    np.testing.assert_array_equal(layout.dsd_direction_index, [2, 3, 4])
    assert ActionLayout(rotation="none", gripper=False).dsd_dim == 4


def test_dict_round_trip_and_equality():
    for layout in [ActionLayout(), ActionLayout(arms=2, rotation=("rpy", "rotvec")), ActionLayout(rotation="none", gripper=False)]:
        assert ActionLayout.from_dict(layout.to_dict()) == layout


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"arms": 0}, r"arms: expected a positive integer, received 0"),
        ({"arms": True}, r"arms: expected a positive integer, received True"),
        ({"rotation": "euler"}, r"rotation: expected one of \('rpy', 'rotvec', 'none'\), received 'euler'"),
        ({"arms": 2, "rotation": ("rpy",)}, r"rotation: expected one entry per arm \(2\), received 1"),
        ({"gripper": "yes"}, r"gripper: expected bool or a tuple of them, received 'yes'"),
    ],
)
def test_bad_layouts_raise(kwargs, match):
    with pytest.raises(LayoutError, match=match):
        ActionLayout(**kwargs)
