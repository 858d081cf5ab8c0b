"""The envs' compiled step paths report what the numpy formulas say of the same state, and check as before."""

import mujoco
import numpy as np
import pytest

import dsd_bench  # noqa: F401
from dsd_bench import _exact
from dsd_bench.actions.rotations import matrix_to_rpy
from dsd_bench.envs.core.controller import rotation_error
from dsd_bench.envs.core.options import EpisodeOverError, check_delta_action
from dsd_bench.envs.core.render import project_points
from dsd_bench.envs.core.stability import InstabilityCounter, instability_count
from dsd_bench.envs.libero_style import LiberoStyleEnv
from dsd_bench.envs.light_track import LightTrackEnv
from dsd_bench.errors import NonFiniteError, ShapeError


def _numpy_state(ctrl):
    """The observation's state as the env computed it before the kernels."""
    state = np.empty(7, np.float32)
    state[:3], state[3:6] = ctrl.tcp_pos, matrix_to_rpy(ctrl.tcp_rot)
    state[6] = min(max(ctrl.finger_opening, 0.0), 0.08)
    return state


def test_a_lighttrack_step_reports_the_numpy_values_of_its_state():
    env = LightTrackEnv(obs_mode="state")
    env.reset(seed=4)
    u, rng = env, np.random.default_rng(0)
    for _ in range(40):
        obs, _, terminated, truncated, info = env.step(rng.uniform(-0.02, 0.02, 7) * [1, 1, 1, 1, 1, 1, 50])
        ctrl = u.controller
        pos = ctrl.tcp_pos
        assert np.array_equal(info["marker_pos"], pos) and np.array_equal(obs["state"], _numpy_state(ctrl))
        assert np.array_equal(info["marker_pixel"], project_points(pos, u._cam_pos, u._cam_rot, u.camera_matrix))
        assert info["distance_to_start"] == float(_exact.norm(pos - u.start))
        assert info["rotation_deviation"] == float(_exact.norm(rotation_error(ctrl.tcp_rot, u._rot0)))
        if terminated or truncated:
            break
    path = env.marker_path
    assert u._max_distance == max(float(_exact.norm(p - u.start)) for p in path)
    assert u._reached == 0  # a random walk near the start reaches no vertex


def test_a_libero_step_reports_the_numpy_objects_vector_and_goal():
    env = LiberoStyleEnv("spatial", 0, obs_mode="state")
    env.reset(options={"init_state": 3})
    scene, rng = env._scene, np.random.default_rng(1)
    for _ in range(10):
        obs, _, _, _, info = env.step(rng.uniform(-0.03, 0.03, 7))
        q, want = env.data.qpos, np.zeros(len(obs["objects"]), np.float32)
        for i, a in enumerate(scene.obj_qpos):
            want[7 * i:7 * i + 7] = q[a:a + 7]
        for j, a in enumerate(scene.fixture_joints):
            if a >= 0:
                want[56 + j] = q[a]
        assert np.array_equal(scene.objects_vector(), want)
        assert np.array_equal(obs["objects"], np.clip(want, -10, 10))
        assert np.array_equal(obs["state"], _numpy_state(env.controller))
        assert info["goal"] == [bool(scene.predicates.evaluate(p)) for p in scene.spec.goal]
    env.close()


def test_touching_scans_the_contacts_as_the_python_loop_did():
    env = LiberoStyleEnv("spatial", 0, obs_mode="state")
    env.reset(options={"init_state": 0})
    preds, d = env._scene.predicates, env.data
    gb = env.model.geom_bodyid
    pairs = {(gb[c.geom1], gb[c.geom2]) for c in d.contact[:d.ncon]}
    assert pairs, "the settled scene rests on the table"
    names = list(preds._body)
    for a in names:
        for b in names:
            ba, bb = preds._body[a], preds._body[b]
            assert preds.touching(a, b) == ((ba, bb) in pairs or (bb, ba) in pairs), (a, b)
    env.close()


def test_the_predicates_positions_follow_a_new_data():
    env = LiberoStyleEnv("spatial", 0, obs_mode="state")
    env.reset(options={"init_state": 0})
    preds = env._scene.predicates
    first = preds.pos("plate").copy()
    other = mujoco.MjData(env.model)
    other.qpos[:] = env.data.qpos
    a = env._scene.obj_qpos[env._scene.spec.objects.index(env._scene.spec.object("plate"))]
    other.qpos[a] += 0.1
    mujoco.mj_forward(env.model, other)
    preds.data = other
    assert np.allclose(preds.pos("plate"), first + [0.1, 0, 0]) and np.shares_memory(preds.pos("plate"), other.xpos)
    env.close()


def test_the_instability_counter_counts_what_instability_count_does():
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body>"
                                           "</worldbody></mujoco>")
    data = mujoco.MjData(model)
    counter = InstabilityCounter(data)
    assert counter() == instability_count(data) == 0
    data.qvel[:] = np.inf
    mujoco.mj_step(model, data)
    assert counter() == instability_count(data) == 1
    mujoco.mj_resetData(model, data)  # the view is live through a reset
    assert counter() == instability_count(data)


def test_check_delta_action_rejects_in_order_shape_non_finite_and_the_episodes_end():
    ok = np.full(7, 0.01)
    assert check_delta_action(ok, 0, 1) is ok  # a float64 (7,) array passes through
    huge = np.full(7, 1e308)  # finite values whose sum overflows are finite
    assert check_delta_action(huge, 0, 1) is huge
    with pytest.raises(ShapeError, match=r"expected shape \(7,\)"):
        check_delta_action(np.full(6, np.nan), 5, 5)
    for bad in (np.nan, np.inf, -np.inf):
        a = ok.copy()
        a[3] = bad
        with pytest.raises(NonFiniteError, match="expected finite values"):
            check_delta_action(a, 5, 5)  # before the episode's end
    both = ok.copy()
    both[[0, 1]] = np.inf, -np.inf  # their sum is NaN
    with pytest.raises(NonFiniteError, match="expected finite values"):
        check_delta_action(both, 0, 5)
    with pytest.raises(EpisodeOverError, match="already has its 5 steps"):
        check_delta_action(ok, 5, 5)
