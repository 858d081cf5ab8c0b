"""The RL options of every registered env: ``instruction=False`` (no ``Text`` observation, so Stable-Baselines3's
``check_env`` passes, wrapped or not) and ``reward_type="dense"`` (potential-based shaping: it telescopes, rises
towards the goal, and leaves the sparse reward alone)."""

from __future__ import annotations

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.codecs import make_codec  # noqa: E402
from dsd_bench.envs import ENV_IDS  # noqa: E402
from dsd_bench.envs.core.controller import delta_eef_action_space  # noqa: E402
from dsd_bench.envs.core.shaping import closed_polyline_potential  # noqa: E402
from dsd_bench.envs.light_track import shape_vertices  # noqa: E402
from dsd_bench.envs.manipulation import DOOR_OPEN_THRESHOLD, OPEN_THRESHOLD, TURN_ON_THRESHOLD  # noqa: E402
from dsd_bench.errors import ArgumentTypeError, ShapeError, UnknownNameError  # noqa: E402
from dsd_bench.experts.lighttrack import LightTrackScriptedPolicy  # noqa: E402
from dsd_bench.experts.protocol import TaskInfo  # noqa: E402
from dsd_bench.wrappers import DSDActionWrapper, TokenizedActionWrapper  # noqa: E402
from dsd_bench.wrappers.libero_real import LiberoRealEnv  # noqa: E402

OWN_IDS = [i for i in ENV_IDS if i != "DSD/LIBERO-Real-v0"]
DENSE_IDS = OWN_IDS  # every env but LIBERO-Real takes reward_type


def make(env_id, **kwargs):
    kwargs.setdefault("obs_mode", "state")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # DSD/LIBERO-Long-v0
        return gym.make(env_id, **kwargs).unwrapped


@pytest.fixture(scope="module")
def bin_codec():
    space = delta_eef_action_space()
    chunks = np.random.default_rng(0).uniform(space.low, space.high, (300, 1, 7))
    codec = make_codec("BIN", chunk_len=1)
    codec.fit({"random": chunks})
    return codec


# -- instruction=False: Stable-Baselines3 --------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", OWN_IDS)
def test_sb3_check_env_without_instruction(env_id, bin_codec):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    for reward_type in ("sparse", "dense"):
        env = make(env_id, instruction=False, reward_type=reward_type)
        assert "instruction" not in env.observation_space.spaces
        obs, _ = env.reset(seed=0)
        assert "instruction" not in obs and set(obs) == set(env.observation_space.spaces)
        obs, *_ = env.step(env.action_space.sample())
        assert "instruction" not in obs
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # SB3's advice on the Box's bounds and dtype
            sb3_checker.check_env(env)
            sb3_checker.check_env(DSDActionWrapper(env))
            sb3_checker.check_env(TokenizedActionWrapper(env, bin_codec))
        env.close()


def test_sb3_rejects_the_default_text_observation():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings(), pytest.raises(AssertionError, match="instruction"):
        warnings.simplefilter("ignore", UserWarning)
        sb3_checker.check_env(make("DSD/LightTrack-v0"))


@pytest.mark.parametrize("env_id", OWN_IDS)
def test_instruction_stays_by_default(env_id):
    env = make(env_id)
    assert isinstance(env.observation_space["instruction"], gym.spaces.Text)
    obs, info = env.reset(seed=0)
    assert obs["instruction"] == env.instruction and "potential" not in info
    obs, *_ = env.step(np.zeros(7))
    assert obs["instruction"] == env.instruction


def test_instruction_false_keeps_the_other_observations_bit_for_bit():
    with_text, without = make("DSD/LIBERO-Goal-v0", task_id=3), make("DSD/LIBERO-Goal-v0", task_id=3, instruction=False)
    a, _ = with_text.reset(options={"init_state": 2})
    b, _ = without.reset(options={"init_state": 2})
    action = np.array([0.01, -0.01, 0.0, 0.0, 0.0, 0.1, 1.0])
    for _ in range(3):
        assert sorted(a) == sorted([*b, "instruction"])
        for key in b:
            np.testing.assert_array_equal(a[key], b[key])
        a, *_ = with_text.step(action)
        b, *_ = without.step(action)


def test_libero_real_constructs_without_instruction():
    env = LiberoRealEnv("spatial", task_id=0, instruction=False)  # no reset: the simulator needs LIBERO
    assert sorted(env.observation_space.spaces) == ["state"]
    env = LiberoRealEnv("10", task_id=2, obs_mode="image", cameras=("agentview",), instruction=False)
    assert sorted(env.observation_space.spaces) == ["agentview", "state"]
    assert "instruction" in LiberoRealEnv("spatial").observation_space.spaces
    with pytest.raises(ArgumentTypeError, match=r"instruction: expected True or False, received str 'no'"):
        LiberoRealEnv("spatial", instruction="no")
    with pytest.raises(TypeError, match="reward_type"):  # LIBERO's own reward: no shaping option
        LiberoRealEnv("spatial", reward_type="dense")


@pytest.mark.parametrize("env_id", OWN_IDS)
def test_option_errors(env_id):
    with pytest.raises(ArgumentTypeError, match=r"instruction: expected True or False, received int 1"):
        make(env_id, instruction=1)
    with pytest.raises(ArgumentTypeError, match=r"instruction: expected True or False, received NoneType None"):
        make(env_id, instruction=None)
    with pytest.raises(UnknownNameError, match=r"reward_type: expected one of \['sparse', 'dense'\], "
                                               r"received 'shaped'"):
        make(env_id, reward_type="shaped")


def test_closed_polyline_potential_errors():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], float)
    with pytest.raises(ShapeError, match=r"target in 1\.\.4, received shape \(5, 2\) and target 0"):
        closed_polyline_potential([0, 0], square, 0)
    with pytest.raises(ShapeError, match=r"received shape \(2, 2\)"):
        closed_polyline_potential([0, 0], square[:2], 1)


# -- reward_type="dense" ---------------------------------------------------------------------------------------------
def twin_rollout(env_id, actions_for, n_steps, reset_kwargs, **kwargs):
    """The same actions in a sparse and a dense env; returns (sparse rewards, dense rewards, potentials, infos)."""
    sparse, dense = make(env_id, **kwargs), make(env_id, reward_type="dense", **kwargs)
    obs_s, _ = sparse.reset(**reset_kwargs)
    obs, info = dense.reset(**reset_kwargs)
    r_sparse, r_dense, phis, infos = [], [], [info["potential"]], [info]
    for _ in range(n_steps):
        a = actions_for(dense, obs)
        obs_s, rs, term_s, trunc_s, _ = sparse.step(a)
        obs, rd, term, trunc, info = dense.step(a)
        for key in obs:  # the shaping changes nothing but the reward
            np.testing.assert_array_equal(obs[key], obs_s[key])
        assert (term, trunc) == (term_s, trunc_s)
        r_sparse.append(rs)
        r_dense.append(rd)
        phis.append(info["potential"])
        infos.append(info)
        if term or trunc:
            break
    phis = np.array(phis)
    assert ((phis >= 0) & (phis <= 1)).all()
    np.testing.assert_allclose(np.array(r_dense) - np.array(r_sparse), np.diff(phis), rtol=0, atol=1e-12)
    assert sum(r_dense) == pytest.approx(sum(r_sparse) + phis[-1] - phis[0], abs=1e-9)  # it telescopes
    return np.array(r_sparse), np.array(r_dense), phis, infos


def towards(point_of, speed=0.01, gripper=-1.0):
    """Actions moving the tcp straight towards ``point_of(env)`` at ``speed`` m per step."""
    def act(env, obs):
        delta = point_of(env) - obs["state"][:3]
        a = np.zeros(7)
        a[:3] = delta * min(1.0, speed / max(np.linalg.norm(delta), 1e-9))
        a[6] = gripper
        return a
    return act


def brute_force_lighttrack_potential(pos, vertices, reached, n=4000):
    """``1 - remaining / lap`` by sampling the closed path densely (arc lengths summed over the samples)."""
    path = np.concatenate([vertices, vertices[:1]])
    samples, at_vertex = [path[:1]], [0]
    for p, q in zip(path[:-1], path[1:]):
        samples.append(p + np.linspace(0, 1, n + 1)[1:, None] * (q - p))
        at_vertex.append(at_vertex[-1] + n)
    samples = np.concatenate(samples)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
    target = at_vertex[reached + 1]
    remaining = np.linalg.norm(pos - samples[target]) + arc[-1] - arc[target]
    return float(np.clip(1 - remaining / arc[-1], 0, 1))


@pytest.mark.parametrize("termination", ["coverage", "paper"])
def test_lighttrack_dense_on_the_scripted_lap(termination):
    policy = LightTrackScriptedPolicy(speed=0.012)
    policy.reset(TaskInfo("lighttrack", 0, "trace", seed=0))
    r_sparse, r_dense, phis, infos = twin_rollout("DSD/LightTrack-v0", lambda env, obs: policy.act(obs)[0], 400,
                                                  {"seed": 1}, termination=termination)
    assert infos[-1]["is_success"] and r_sparse.sum() == 1.0 and r_sparse[-1] == 1.0
    assert phis[0] == pytest.approx(0.0, abs=1e-12) and phis[-1] > 0.9
    vertices = shape_vertices("triangle", infos[0]["start"])
    for info in infos:
        expected = brute_force_lighttrack_potential(info["marker_pos"], vertices, info["waypoints_reached"])
        assert info["potential"] == pytest.approx(expected, abs=1e-9)


def test_lighttrack_potential_rises_towards_vertex_one():
    _, _, phis, infos = twin_rollout("DSD/LightTrack-v0", towards(lambda env: env.vertices[1]), 8, {"seed": 0})
    assert (np.diff(phis) > 0.005).all()  # 1 cm of a 77 cm lap per step
    assert all(i["waypoints_reached"] == 0 for i in infos)
    # on the path the potential is the fraction of the lap travelled
    env = make("DSD/LightTrack-v0", reward_type="dense")
    env.reset(seed=0)
    v = env.vertices
    lap = sum(np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1))
    halfway = (v[1] + v[2]) / 2
    expected = (np.linalg.norm(v[1] - v[0]) + np.linalg.norm(v[2] - v[1]) / 2) / lap
    assert closed_polyline_potential(halfway, env._closed_path, 2) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("env_id, task_id", [("DSD/LIBERO-Object-v0", 3), ("DSD/LIBERO-Spatial-v0", 0),
                                              ("DSD/LIBERO-Long-v1", 0)])
def test_libero_potential_rises_as_the_tcp_nears_the_object(env_id, task_id):
    def above_object(env):
        return env._scene.predicates.pos(env.spec_task.goal[0][1]) + np.array([0.0, 0.0, 0.08])

    # 8 cm above the object: the tcp closes in on it at every step and never reaches it
    r_sparse, _, phis, infos = twin_rollout(env_id, towards(above_object, speed=0.02), 15,
                                            {"options": {"init_state": 0}}, task_id=task_id)
    assert (np.diff(phis) > 0).all() and phis[-1] - phis[0] > 0.01
    assert r_sparse.sum() == 0.0 and not infos[-1]["is_success"]


def settled(scene, steps=10):
    scene.data.qvel[:] = 0
    mujoco.mj_forward(scene.model, scene.data)
    for _ in range(steps):
        scene.controller.apply(np.zeros(3), np.eye(3), -1.0)
        mujoco.mj_step(scene.model, scene.data, nstep=10)


def test_libero_potential_is_one_where_the_goal_holds():
    env = make("DSD/LIBERO-Spatial-v0", task_id=0, reward_type="dense")
    env.reset(options={"init_state": 0})
    scene = env._scene
    (_, a, b), = scene.spec.goal
    q = scene.obj_qpos[[o.name for o in scene.spec.objects].index(a)]
    scene.data.qpos[q:q + 3] = scene.place_target("On", b) + [0, 0, 0.003]   # onto the plate
    scene.data.qpos[q + 3:q + 7] = [1, 0, 0, 0]
    settled(scene)
    assert scene.success() and scene.potential() == 1.0
    _, reward, terminated, _, info = env.step(np.zeros(7))
    assert terminated and info["potential"] == 1.0 and reward >= 1.0


@pytest.mark.parametrize("env_id, task_id, predicate, joint, threshold", [
    ("DSD/LIBERO-Goal-v0", 0, ("Open", "middle_drawer"), "middle_drawer_slide", OPEN_THRESHOLD),
    ("DSD/LIBERO-Goal-v0", 7, ("TurnOn", "stove"), "stove_knob_hinge", TURN_ON_THRESHOLD),
    ("DSD/LIBERO-Long-v1", 3, ("Close", "bottom_drawer"), "bottom_drawer_slide", OPEN_THRESHOLD),
    ("DSD/LIBERO-Long-v0", 1, ("Closed", "top_drawer"), "top_drawer_slide", OPEN_THRESHOLD),
    ("DSD/LIBERO-Long-v1", 9, ("Close", "microwave"), "microwave_door_hinge", DOOR_OPEN_THRESHOLD),
])
def test_libero_joint_predicate_potentials(env_id, task_id, predicate, joint, threshold):
    env = make(env_id, task_id=task_id, reward_type="dense")
    env.reset(options={"init_state": 0})
    scene = env._scene
    assert predicate in scene.spec.goal
    adr = scene.model.joint(joint).qposadr[0]
    closing = predicate[0] in ("Close", "Closed")
    for fraction in (0.0, 0.25, 0.5, 1.0, 1.2):
        scene.data.qpos[adr] = fraction * threshold
        mujoco.mj_forward(scene.model, scene.data)
        progress = min(fraction, 1.0)
        expected = 1.0 if closing and scene.predicates.closed(predicate[1]) else (
            1.0 - progress if closing else progress)
        assert scene._predicate_potential(predicate) == pytest.approx(expected, abs=1e-12)
    if len(scene.spec.goal) == 1:
        assert scene.potential() == scene._predicate_potential(predicate)


def test_bridge_dense_rises_towards_the_source_and_is_one_on_success():
    def above_source(env):
        return env.data.qpos[env._scene.src_qpos:env._scene.src_qpos + 3] + np.array([0.0, 0.0, 0.03])

    r_sparse, _, phis, _ = twin_rollout("DSD/Bridge-v0", towards(above_source, speed=0.02), 6,
                                        {"options": {"init_state": 0}}, task_id=1)
    assert (np.diff(phis) > 0).all() and r_sparse.sum() == 0.0
    env = make("DSD/Bridge-v0", task_id=1, reward_type="dense", max_steps=2)  # the spoon onto the towel
    env.reset(options={"init_state": 0})
    scene, q = env._scene, env._scene.src_qpos
    scene.data.qpos[q:q + 3] = scene.place_target() + [0, 0, 0.003]
    scene.data.qpos[q + 3:q + 7] = [1, 0, 0, 0]
    mujoco.mj_forward(scene.model, scene.data)
    _, reward, _, truncated, info = env.step(np.zeros(7))
    assert info["is_success"] and info["potential"] == 1.0 and reward > 0
    _, reward, _, truncated, info = env.step(np.zeros(7))
    assert truncated and info["is_success"] and reward == 1.0  # the sparse 1 at the final step, no shaping left
