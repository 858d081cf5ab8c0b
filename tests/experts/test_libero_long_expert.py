"""The LIBERO-10 primitives: they leave every v0 plan alone, tilt the hand as documented, grasp cans lower,
and shut drawers and doors last."""

from __future__ import annotations

import numpy as np
import pytest

from dsd_bench.envs.libero_tasks import MAX_OBJECTS, get_task, objects_dim, suite_tasks
from dsd_bench.experts.libero import _View, grasp_height
from dsd_bench.experts.libero_long import TILT, _tilted, grasp_height_v1, special_planner


def _view(spec, suite):
    v = _View(spec)
    v.suite = suite
    dim = objects_dim(suite)
    v.obs = {"state": np.zeros(7, np.float32), "objects": np.zeros(dim, np.float32)}
    for i in range(len(spec.objects)):  # unit quaternions
        v.obs["objects"][7 * i + 3] = 1.0
    return v


@pytest.mark.parametrize("suite", ["spatial", "object", "goal", "long-v0"])
def test_no_special_primitive_for_any_v0_goal(suite):
    for spec in suite_tasks(suite):
        v = _view(spec, suite)
        assert all(special_planner(v, spec, pred) is None for pred in spec.goal), spec.name


def test_every_v1_placement_and_closing_has_a_primitive_and_an_on_stove_is_left_on():
    for spec in suite_tasks("long"):
        v = _view(spec, "long")
        assert all(special_planner(v, spec, pred) is not None for pred in spec.goal if pred[0] != "TurnOn"), spec.name
    spec = get_task("long", 2)
    v = _view(spec, "long")
    assert special_planner(v, spec, ("TurnOn", "stove")) is None  # off: the v0 knob push
    v.obs["objects"][7 * 8 + 3] = 0.9  # already on (KITCHEN_SCENE8's start): nothing to do
    assert list(special_planner(v, spec, ("TurnOn", "stove"))) == []


def test_tilted_hand_points_towards_the_direction_and_closes_across_it():
    for direction in (np.array([0.0, 1.0]), np.array([1.0, 0.0]), np.array([-0.6, -0.8])):
        rot = _tilted(direction)
        pointing, closing = -rot[:, 2], rot[:, 1]
        assert np.allclose(pointing, [*(np.sin(TILT) * direction), -np.cos(TILT)], atol=1e-9)
        assert abs(closing[:2] @ direction) < 1e-9 and abs(closing[2]) < 1e-9


def test_v1_grasps_cans_and_mugs_lower_and_the_rest_as_v0():
    spec = get_task("long", 0)
    for obj in spec.objects:
        if obj.kind == "can":
            assert grasp_height_v1(obj) < grasp_height(obj) and grasp_height_v1(obj) + 0.044 >= obj.height
        else:
            assert grasp_height_v1(obj) == grasp_height(obj)
    assert objects_dim("long") == MAX_OBJECTS * 7 + 5


def test_close_goals_run_after_the_placement():
    from dsd_bench.experts.libero import ScriptedLiberoPolicy
    from dsd_bench.experts.protocol import TaskInfo

    spec = get_task("long", 3)
    assert spec.goal[0] == ("Close", "bottom_drawer")  # the BDDL order ...
    policy = ScriptedLiberoPolicy("long")
    policy.reset(TaskInfo("libero-long", 3, "", seed=0))
    v = policy._view
    v.obs = _view(spec, "long").obs
    v.obs["objects"][7 * 8 + 2] = 0.2  # the drawer open
    v.obs["state"][:3] = (0.46, 0.0, 0.4)
    first = policy.act(v.obs)[0]  # ... but the plan starts with the pick (fingers open), not the push (closed)
    assert first.shape == (7,) and first[6] == -1.0
