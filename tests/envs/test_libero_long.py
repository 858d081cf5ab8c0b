"""DSD/LIBERO-Long-v1 (LIBERO-10): the four suites' instructions against the real benchmark's, the v1 tasks'
scenes and BDDL goals, check_env on every v1 task, the new fixtures' predicates, the deprecated Long-v0, errors."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.envs.core.cabinet import WHITE, drawer_face  # noqa: E402
from dsd_bench.envs.core.caddy import CADDY_BASE, back_slot_centre  # noqa: E402
from dsd_bench.envs.core.microwave import MICROWAVE_FLOOR, cavity_centre  # noqa: E402
from dsd_bench.envs.libero_reference import LIBERO_INSTRUCTIONS, LIBERO_SOURCE, LIBERO_TASKS, libero_scene  # noqa: E402
from dsd_bench.envs.libero_style import LiberoStyleEnv, Placement, SpecError, TaskSpec, get_task, suites  # noqa: E402
from dsd_bench.envs.libero_tasks import SUITE_ENV_IDS, objects_dim, suite_tasks  # noqa: E402
from dsd_bench.envs.manipulation import ObjectSpec, Predicates, check_table_regions, scene_xml  # noqa: E402
from dsd_bench.errors import UnknownNameError  # noqa: E402
from dsd_bench.experts.libero import ScriptedLiberoPolicy  # noqa: E402
from dsd_bench.experts.protocol import TaskInfo  # noqa: E402

V1 = "DSD/LIBERO-Long-v1"


# -- against the real benchmark -----------------------------------------------------------------------
def test_instructions_equal_the_benchmarks_in_its_order():
    assert "Lifelong-Robot-Learning/LIBERO" in LIBERO_SOURCE
    ours = suites()
    assert sorted(ours) == sorted(LIBERO_INSTRUCTIONS) == ["goal", "long", "object", "spatial"]
    for suite, real in LIBERO_INSTRUCTIONS.items():
        assert len(real) == 10 and ours[suite] == real, suite
    assert ours["long"][3] == "put the black bowl in the bottom drawer of the cabinet and close it"


#: LIBERO-10's BDDL ``:goal`` per task, in the file's order, in dsd-bench's names (see libero_long_tasks).
BDDL_GOALS = [
    (("In", "alphabet_soup", "basket"), ("In", "tomato_sauce", "basket")),
    (("In", "cream_cheese", "basket"), ("In", "butter", "basket")),
    (("TurnOn", "stove"), ("On", "moka_pot", "stove_burner")),
    (("Close", "bottom_drawer"), ("In", "black_bowl", "bottom_drawer")),
    (("On", "white_mug", "left_plate"), ("On", "yellow_white_mug", "right_plate")),
    (("In", "black_book", "caddy_back"),),
    (("On", "white_mug", "plate"), ("On", "chocolate_pudding", "plate_right")),
    (("In", "alphabet_soup", "basket"), ("In", "cream_cheese", "basket")),
    (("On", "moka_pot_1", "stove_burner"), ("On", "moka_pot_2", "stove_burner"), ("TurnOn", "stove")),
    (("In", "yellow_white_mug", "microwave_heating"), ("Close", "microwave")),
]
#: Each scene's fixtures and object count (BDDL ``:fixtures`` without the table, ``:objects``).
SCENES = {"LIVING_ROOM_SCENE2": ((), 8), "KITCHEN_SCENE3": (("stove",), 2),
          "KITCHEN_SCENE4": (("white_cabinet", "rack"), 2), "LIVING_ROOM_SCENE5": ((), 5),
          "STUDY_SCENE1": (("caddy",), 2), "LIVING_ROOM_SCENE6": ((), 4), "LIVING_ROOM_SCENE1": ((), 5),
          "KITCHEN_SCENE8": (("stove",), 2), "KITCHEN_SCENE6": (("microwave",), 2)}


def test_v1_tasks_have_the_bddl_scenes_and_goals():
    for i, spec in enumerate(suite_tasks("long")):
        scene = libero_scene(LIBERO_TASKS["long"][i])
        assert scene.lower() in spec.name and spec.goal == BDDL_GOALS[i], i
        fixtures, n_objects = SCENES[scene]
        assert spec.fixtures == fixtures and len(spec.objects) == n_objects, (i, spec.fixtures)
    assert get_task("long", 3).joints == {"bottom_drawer_slide": 0.20}  # BDDL :init (Open bottom_region)
    assert get_task("long", 8).joints["stove_knob_hinge"] >= 0.5  # (Turnon flat_stove_1)
    assert get_task("long", 9).joints["microwave_door_hinge"] >= 1.3  # (Open microwave_1)
    right = get_task("long", 6).regions["plate_right"]  # LIBERO's plate_right_region: 10 cm to the right, 10 x 10 cm
    assert right[1] - 0.10 == pytest.approx(0.0) and right[2:] == (0.05, 0.05)


@pytest.mark.parametrize("task_id", range(10))
def test_check_env_every_v1_task(task_id):
    env = gym.make(V1, task_id=task_id, obs_mode="state")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(options={"init_state": 0})
    assert obs["objects"].shape == (objects_dim("long"),) == (61,) and not info["is_success"]
    env.close()


def test_v1_reports_the_door_and_the_open_drawer_and_harness_uses_v1():
    from dsd_bench.suites.suite import get_suite

    assert get_suite("libero-long").env_id == V1 == SUITE_ENV_IDS["long"]
    env = gym.make(V1, task_id=9, obs_mode="state")
    obs, _ = env.reset(options={"init_state": 4})
    assert obs["objects"][60] == pytest.approx(get_task("long", 9).joints["microwave_door_hinge"], abs=0.02)
    env.close()
    env = gym.make(V1, task_id=3, obs_mode="state")
    obs, _ = env.reset(options={"init_state": 4})
    assert obs["objects"][58] == pytest.approx(0.20, abs=0.01)  # the bottom drawer's opening
    env.close()


def test_book_heading_follows_the_placement():
    env = gym.make(V1, task_id=5, obs_mode="state")
    for i in range(4):
        obs, _ = env.reset(options={"init_state": i})
        w, x, y, z = obs["objects"][3:7]
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        assert -np.pi / 2 - 0.05 <= yaw <= -np.pi / 4 + 0.05  # LIBERO's black_book range
    env.close()


@pytest.mark.filterwarnings("ignore:.*is out of date")  # gymnasium's own notice, besides ours
def test_long_v0_is_deprecated_names_v1_and_keeps_its_tasks():
    with pytest.warns(DeprecationWarning, match=r"DSD/LIBERO-Long-v1"):
        env = gym.make("DSD/LIBERO-Long-v0", task_id=0, obs_mode="state")
    obs, _ = env.reset(options={"init_state": 0})
    assert obs["instruction"] == "turn on the stove and put the moka pot on it" and obs["objects"].shape == (60,)
    env.close()
    assert "long-v0" not in suites() and len(suite_tasks("long-v0")) == 10


@pytest.mark.parametrize("task_id,state", [(6, 1), (9, 2)])  # more: test_libero_style.py, the experts' doctest
def test_scripted_policy_solves_sampled_v1_tasks(task_id, state):
    env = gym.make(V1, task_id=task_id, obs_mode="state")
    policy = ScriptedLiberoPolicy("long")
    policy.reset(TaskInfo("libero-long", task_id, "", seed=state))
    obs, info = env.reset(options={"init_state": state})
    for _ in range(env.unwrapped.max_steps):
        obs, reward, terminated, truncated, info = env.step(policy.act(obs)[0])
        if terminated or truncated:
            break
    assert terminated and info["is_success"], (task_id, state, info)
    env.close()


# -- the new fixtures' predicates on hand-placed states -------------------------------------------------
def _scene(objects, fixtures, regions=None, joints=()):
    model = mujoco.MjModel.from_xml_string(scene_xml(objects, fixtures, regions=regions))
    data = mujoco.MjData(model)
    for name, value in joints:
        data.qpos[model.joint(name).qposadr[0]] = value
    return model, data, Predicates(model, data, objects)


def _settle(model, data, where, steps=100):
    for name, pos in where.items():
        a = model.joint(f"{name}_joint").qposadr[0]
        data.qpos[a:a + 7] = [*pos, 1, 0, 0, 0]
    mujoco.mj_forward(model, data)
    mujoco.mj_step(model, data, nstep=steps)


def test_microwave_door_and_heating_region():
    mug = [ObjectSpec("mug", "mug")]
    model, data, pred = _scene(mug, ("microwave",), joints=[("microwave_door_hinge", 1.5)])
    cx, cy = cavity_centre()
    _settle(model, data, {"mug": (cx, cy, MICROWAVE_FLOOR + 0.001)})
    assert pred.inside("mug", "microwave_heating") and pred.evaluate(("Open", "microwave"))
    assert not pred.evaluate(("Close", "microwave"))
    for angle, closed in ((0.0, True), (0.004, True), (0.02, False)):
        data.qpos[model.joint("microwave_door_hinge").qposadr[0]] = angle
        mujoco.mj_forward(model, data)
        assert pred.closed("microwave") is closed and not pred.open("microwave")
    model, data, pred = _scene(mug, ("microwave",))
    _settle(model, data, {"mug": (cx, cy - 0.30, 0.0)})  # in front of the oven, on the table
    assert not pred.inside("mug", "microwave_heating")


def test_caddy_back_compartment_and_white_cabinet_bottom_drawer():
    book = ObjectSpec("book", "box", (0.05, 0.014, 0.09))
    model, data, pred = _scene([book], ("caddy",))
    bx, by = back_slot_centre()
    q = [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]  # standing along the slot
    a = model.joint("book_joint").qposadr[0]
    data.qpos[a:a + 7] = [bx, by, CADDY_BASE + 0.001, *q]
    mujoco.mj_forward(model, data)
    mujoco.mj_step(model, data, nstep=100)
    assert pred.inside("book", "caddy_back") and not pred.inside("book", "caddy_front")
    bowl = [ObjectSpec("bowl", "bowl")]
    model, data, pred = _scene(bowl, ("white_cabinet",), joints=[("bottom_drawer_slide", 0.20)])
    face, normal = drawer_face(WHITE)
    x, y = face + normal * 0.12
    _settle(model, data, {"bowl": (x, y, 0.03)})
    assert pred.inside("bowl", "bottom_drawer") and pred.open("bottom_drawer") and pred.closed("top_drawer")
    assert not pred.evaluate(("Close", "bottom_drawer")) and pred.evaluate(("Closed", "middle_drawer"))


def test_table_region_on_needs_the_table_under_it():
    pudding = [ObjectSpec("pudding", "box", (0.025, 0.02, 0.04)), ObjectSpec("plate", "plate")]
    regions = {"plate_right": (0.57, 0.10, 0.05, 0.05)}
    model, data, pred = _scene(pudding, (), regions)
    _settle(model, data, {"pudding": (0.58, 0.11, 0.0), "plate": (0.57, 0.0, 0.0)})
    assert pred.on("pudding", "plate_right")
    _settle(model, data, {"pudding": (0.57, 0.0, 0.02), "plate": (0.57, 0.0, 0.0)})  # on the plate instead
    assert not pred.on("pudding", "plate_right")
    model, data, pred = _scene(pudding, (), regions)
    _settle(model, data, {"pudding": (0.57, 0.10, 0.05), "plate": (0.57, 0.0, 0.0)}, steps=0)  # hovering
    assert not pred.on("pudding", "plate_right")


# -- bad input ---------------------------------------------------------------------------------------
def test_new_predicate_and_scene_errors():
    model, data, pred = _scene([ObjectSpec("mug", "mug")], ("stove",))
    with pytest.raises(UnknownNameError, match=r"Open/Close: expected one of \[\], received 'microwave'"):
        pred.open("microwave")
    with pytest.raises(UnknownNameError, match=r"expected one of \['mug', 'stove_burner', 'stove_front'\], "
                                               r"received 'plate_right'"):
        pred.on("mug", "plate_right")
    with pytest.raises(UnknownNameError, match=r"fixtures: expected at most one of \['cabinet', 'white_cabinet'\]"):
        scene_xml([], ("cabinet", "white_cabinet"))
    with pytest.raises(UnknownNameError, match=r"regions\['r'\]: expected \(x, y, hx, hy\) with hx, hy > 0 \(m\), "
                                               r"received \(0.5, 0.1, 0.0, 0.05\)"):
        check_table_regions({"r": (0.5, 0.1, 0.0, 0.05)})
    with pytest.raises(UnknownNameError, match=r"regions: expected a new identifier .*received 'rack'"):
        check_table_regions({"rack": (0.5, 0.1, 0.05, 0.05)})


def _spec(**changes):
    kwargs = dict(name="t", instruction="put the mug in the microwave",
                  objects=(ObjectSpec("mug", "mug"),), placements=(Placement("mug", (0.4, 0.0)),),
                  goal=(("In", "mug", "microwave_heating"), ("Close", "microwave")), max_steps=100,
                  fixtures=("microwave",))
    kwargs.update(changes)
    return TaskSpec(**kwargs)


def test_task_spec_checks_the_v1_fields():
    assert _spec().goal[1] == ("Close", "microwave")
    assert _spec(regions={"spot": [0.5, 0.1, 0.05, 0.05]}).regions == {"spot": (0.5, 0.1, 0.05, 0.05)}
    with pytest.raises(SpecError, match=r"TaskSpec.fixtures: expected at most one cabinet, received "
                                        r"\['cabinet', 'white_cabinet'\]"):
        _spec(fixtures=("cabinet", "white_cabinet", "microwave"))
    with pytest.raises(SpecError, match=r"TaskSpec.goal: \('Close', 'microwave'\): expected a drawer or door of \[\]"):
        _spec(fixtures=(), goal=(("Close", "microwave"),))
    with pytest.raises(SpecError, match=r"TaskSpec.regions\['spot'\]: expected \(x, y, hx, hy\)"):
        _spec(regions={"spot": (0.5, 0.1)})
    with pytest.raises(SpecError, match=r"TaskSpec.regions: expected a new identifier .*received 'mug'"):
        _spec(regions={"mug": (0.5, 0.1, 0.05, 0.05)})
    with pytest.raises(SpecError, match=r"TaskSpec.goal: \('On', 'mug', 'spot'\): expected an object of"):
        _spec(goal=(("On", "mug", "spot"),))
    with pytest.raises(UnknownNameError, match=r"suite: expected one of .*received 'libero_10'"):
        LiberoStyleEnv("libero_10", 0, obs_mode="state")
