"""DSD/LIBERO-{Spatial,Object,Goal}-v0, -Long-v1: API checks, predicates on hand-placed states, fixed initial
states, scripted success, errors (the LIBERO-10 specifics: test_libero_long.py)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.experts.libero import ScriptedLiberoPolicy  # noqa: E402
from dsd_bench.envs import suites  # noqa: E402
from dsd_bench.envs import libero_style  # noqa: E402
from dsd_bench.envs.libero_style import (N_INIT_STATES, LiberoStyleEnv, Placement, SpecError, TaskSpec,  # noqa: E402
                                         get_task, init_states)
from dsd_bench.envs.manipulation import ObjectSpec, Predicates, scene_xml  # noqa: E402
from dsd_bench.errors import OutOfRangeError, ShapeError, UnknownNameError  # noqa: E402
from dsd_bench.experts.protocol import TaskInfo  # noqa: E402

IDS = {"spatial": "DSD/LIBERO-Spatial-v0", "object": "DSD/LIBERO-Object-v0", "goal": "DSD/LIBERO-Goal-v0",
       "long": "DSD/LIBERO-Long-v1"}


@pytest.mark.parametrize("suite", list(IDS))
def test_check_env_state_mode(suite):
    env = gym.make(IDS[suite], task_id=1, obs_mode="state")
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_image_observation_has_both_cameras():
    env = gym.make(IDS["spatial"], task_id=0, width=32, height=24)
    obs, _ = env.reset(seed=0)
    assert obs["agentview"].shape == obs["wrist"].shape == (24, 32, 3)
    assert obs["agentview"].dtype == np.uint8 and obs["agentview"].std() > 0
    env.close()


def test_suites_listing():
    s = suites()
    assert sorted(s) == ["goal", "long", "object", "spatial"]
    assert all(len(v) == 10 for v in s.values())
    assert all(t.endswith("place it on the plate") for t in s["spatial"])
    assert all(t.endswith("in the basket") for t in s["object"])
    assert [get_task(k, 0).max_steps for k in ("spatial", "object", "goal", "long")] == [220, 280, 300, 520]


# -- predicates on hand-placed states ----------------------------------------------------------------
def _scene(fixtures=("cabinet", "stove")):
    objs = [ObjectSpec("bowl", "bowl"), ObjectSpec("plate", "plate"), ObjectSpec("basket", "basket"),
            ObjectSpec("can", "can")]
    model = mujoco.MjModel.from_xml_string(scene_xml(objs, fixtures))
    data = mujoco.MjData(model)
    return model, data, Predicates(model, data, objs)


def _put(model, data, name, pos):
    a = model.joint(f"{name}_joint").qposadr[0]
    data.qpos[a:a + 7] = [*pos, 1, 0, 0, 0]


def _settle(model, data, steps=100):
    mujoco.mj_forward(model, data)
    mujoco.mj_step(model, data, nstep=steps)


def _placed(**where):
    model, data, pred = _scene()
    defaults = {"bowl": (0.40, 0.10, 0.0), "plate": (0.40, -0.10, 0.0), "basket": (0.30, 0.25, 0.0),
                "can": (0.30, -0.25, 0.0)}
    for name, pos in {**defaults, **where}.items():
        _put(model, data, name, pos)
    _settle(model, data)
    return model, data, pred


def test_on_holds_for_a_bowl_resting_on_the_plate():
    _, _, pred = _placed(bowl=(0.41, -0.09, 0.013))
    assert pred.on("bowl", "plate")
    assert not pred.on("plate", "bowl")  # below it


def test_on_fails_beside_off_centre_or_hovering():
    _, _, pred = _placed()
    assert not pred.on("bowl", "plate")  # beside it
    _, _, pred = _placed(bowl=(0.40, -0.10 + 0.045, 0.013))  # on the rim, 4.5 cm off centre
    assert not pred.on("bowl", "plate")
    model, data, pred = _scene()
    _put(model, data, "plate", (0.40, -0.10, 0.0))
    _put(model, data, "bowl", (0.40, -0.10, 0.05))  # above, not touching
    mujoco.mj_forward(model, data)
    assert not pred.on("bowl", "plate")


def test_in_basket_and_on_region():
    _, _, pred = _placed(can=(0.30, 0.25, 0.006))
    assert pred.inside("can", "basket") and not pred.inside("bowl", "basket")
    model, data, pred = _scene()
    _put(model, data, "bowl", (0.60, -0.28, 0.031))  # on the stove burner
    _settle(model, data)
    assert pred.on("bowl", "stove_burner") and not pred.on("bowl", "cabinet_top")


def test_open_and_closed_drawers_and_knob():
    model, data, pred = _scene()
    mujoco.mj_forward(model, data)
    assert pred.closed("top_drawer") and not pred.open("top_drawer")
    data.qpos[model.joint("middle_drawer_slide").qposadr[0]] = 0.12
    data.qpos[model.joint("stove_knob_hinge").qposadr[0]] = 0.8
    mujoco.mj_forward(model, data)
    assert pred.open("middle_drawer") and not pred.closed("middle_drawer") and pred.closed("bottom_drawer")
    assert pred.turned_on()
    data.qpos[model.joint("middle_drawer_slide").qposadr[0]] = 0.04  # ajar: neither
    mujoco.mj_forward(model, data)
    assert not pred.open("middle_drawer") and not pred.closed("middle_drawer")
    assert pred.evaluate(("TurnOn", "stove")) and not pred.evaluate(("Open", "top_drawer"))


def test_predicate_errors_name_the_valid_arguments():
    _, _, pred = _scene(fixtures=())
    with pytest.raises(UnknownNameError, match=r"expected one of .*'bowl'.*received 'mug'"):
        pred.on("mug", "plate")
    with pytest.raises(UnknownNameError, match=r"predicate: expected one of .*'On'.*received 'Under'"):
        pred.evaluate(("Under", "bowl", "plate"))
    with pytest.raises(UnknownNameError, match="no stove"):
        pred.turned_on()


# -- fixed initial states ----------------------------------------------------------------------------
def test_init_states_are_deterministic_and_distinct():
    a = init_states("spatial", 2)
    for cached in (init_states, libero_style._init_state, libero_style._generator):
        cached.cache_clear()
    one = libero_style._init_state("spatial", 2, 17)  # a state alone, from a fresh scene: the same qpos
    b = init_states("spatial", 2)
    assert a.shape[0] == N_INIT_STATES and np.array_equal(a, b) and np.array_equal(one, a[17])
    assert len({tuple(np.round(s, 6)) for s in a}) == N_INIT_STATES


def test_reset_selects_init_state_and_seed_picks_one():
    env = gym.make(IDS["object"], task_id=0, obs_mode="state")
    obs3, info = env.reset(options={"init_state": 3})
    assert info["init_state"] == 3
    obs3b, _ = env.reset(seed=123, options={"init_state": 3})
    assert np.array_equal(obs3["objects"], obs3b["objects"])
    _, i1 = env.reset(seed=7)
    _, i2 = env.reset(seed=7)
    assert i1["init_state"] == i2["init_state"]
    env.close()


# -- scripted policy on a sampled subset (the full sweep: benchmarks/sweep_libero_scripted.py) ---------
SAMPLED = {"spatial": [(0, 0), (4, 1), (9, 2)], "object": [(2, 0), (6, 1)], "goal": [(0, 0), (7, 1), (8, 2)],
           "long": [(3, 0), (8, 1)]}


@pytest.mark.parametrize("suite", list(SAMPLED))
def test_scripted_policy_solves_sampled_tasks(suite):
    for task_id, state in SAMPLED[suite]:
        env = gym.make(IDS[suite], task_id=task_id, obs_mode="state")
        policy = ScriptedLiberoPolicy(suite)
        policy.reset(TaskInfo(f"libero-{suite}", task_id, "", seed=state))
        obs, info = env.reset(options={"init_state": state})
        for _ in range(env.unwrapped.max_steps):
            obs, reward, terminated, truncated, info = env.step(policy.act(obs)[0])
            if terminated or truncated:
                break
        assert terminated and info["is_success"] and reward == 1.0, (suite, task_id, state, info)
        env.close()


def test_episode_truncates_at_max_steps():
    env = gym.make(IDS["goal"], task_id=0, obs_mode="state", max_steps=3)
    env.reset(seed=0)
    out = [env.step(np.zeros(7)) for _ in range(3)]
    assert [o[3] for o in out] == [False, False, True] and not any(o[2] for o in out)
    env.close()


# -- bad input -------------------------------------------------------------------------------------
def test_unknown_suite_and_task_id_list_the_valid_ones():
    with pytest.raises(UnknownNameError, match=r"suite: expected one of \['spatial', 'object', 'goal', 'long-v0', 'long'\], "
                                               r"received 'kitchen'"):
        LiberoStyleEnv("kitchen", 0, obs_mode="state")
    with pytest.raises(UnknownNameError, match=r"task_id: expected an integer in 0\.\.9 \(LIBERO-style suite 'goal' "
                                               r"has 10 tasks; .*\), received 12$") as exc:
        gym.make(IDS["goal"], task_id=12)
    assert len(str(exc.value)) < 200 and "\n" not in str(exc.value)  # one sentence, not the 10 instructions
    with pytest.raises(UnknownNameError, match=r"0\.\.9 \(LIBERO-style suite 'spatial'.*received 99$"):
        gym.make(IDS["spatial"], task_id=99)


def test_init_state_out_of_range_and_unknown_option():
    env = gym.make(IDS["spatial"], task_id=0, obs_mode="state")
    with pytest.raises(OutOfRangeError, match=r"init_state: expected an integer in 0\.\.49 for split 'eval', "
                                              r"received 50"):
        env.reset(options={"init_state": 50})
    with pytest.raises(UnknownNameError, match=r"options among \['init_state', 'split'\], received \['state'\]"):
        env.reset(options={"state": 1})
    env.reset(seed=0)
    with pytest.raises(ShapeError, match=r"expected shape \(7,\)"):
        env.step(np.zeros(6))
    env.close()


def _spec(**changes):
    kwargs = dict(name="t", instruction="put the bowl on the plate",
                  objects=(ObjectSpec("bowl", "bowl"), ObjectSpec("plate", "plate")),
                  placements=(Placement("bowl", (0.4, 0.1)), Placement("plate", (0.4, -0.1))),
                  goal=(("On", "bowl", "plate"),), max_steps=100)
    kwargs.update(changes)
    return TaskSpec(**kwargs)


def test_task_spec_validates_each_field():
    assert _spec().object("bowl").kind == "bowl"
    with pytest.raises(SpecError, match=r"TaskSpec\.max_steps: expected a positive integer, received 0"):
        _spec(max_steps=0)
    with pytest.raises(SpecError, match=r"TaskSpec\.goal: .*'mug'"):
        _spec(goal=(("On", "mug", "plate"),))
    with pytest.raises(SpecError, match=r"TaskSpec\.goal: .*\('Open', 'top_drawer'\): expected a drawer"):
        _spec(goal=(("Open", "top_drawer"),))
    with pytest.raises(SpecError, match=r"TaskSpec\.placements: expected a placement for each of"):
        _spec(placements=(Placement("bowl", (0.4, 0.1)),))
    with pytest.raises(SpecError, match=r"TaskSpec\.instruction"):
        _spec(instruction="")
    with pytest.raises(SpecError, match=r"TaskSpec\.fixtures: expected names in"):
        _spec(fixtures=("oven",))
    with pytest.raises(SpecError, match=r"Placement\.jitter"):
        Placement("bowl", (0.4, 0.1), jitter=0.5)
    with pytest.raises(UnknownNameError, match=r"ObjectSpec\.kind: expected one of .*received 'teapot'"):
        ObjectSpec("pot", "teapot")
