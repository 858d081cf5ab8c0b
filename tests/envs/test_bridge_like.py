"""DSD/Bridge-v0: API checks, success predicates on hand-placed states, init states, scripted success, adapter, errors."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.experts.bridge import BridgeScriptedPolicy  # noqa: E402
from dsd_bench.envs import ENV_IDS  # noqa: E402
from dsd_bench.envs.bridge_like import BRIDGE_TASKS, N_INIT_STATES, init_states, success_status  # noqa: E402
from dsd_bench.envs.core.controller import DeltaEEFController  # noqa: E402
from dsd_bench.envs.core.widowx import UR5, WIDOWX, arm_xml  # noqa: E402
from dsd_bench.envs.core.options import EpisodeOverError  # noqa: E402
from dsd_bench.errors import OutOfRangeError, ShapeError, UnknownNameError  # noqa: E402
from dsd_bench.experts.protocol import TaskInfo  # noqa: E402
from dsd_bench.suites.suite import get_suite  # noqa: E402
from dsd_bench.wrappers.adapters import bridge_v2_adapter  # noqa: E402


def test_registered():
    assert "DSD/Bridge-v0" in ENV_IDS and "DSD/Bridge-v0" in gym.registry


@pytest.mark.parametrize("task_id", range(4))
def test_check_env_every_task(task_id):
    env = gym.make("DSD/Bridge-v0", task_id=task_id, obs_mode="state")
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_image_observation():
    env = gym.make("DSD/Bridge-v0", task_id=0, width=32, height=24)
    obs, _ = env.reset(seed=0)
    assert obs["3rd_view"].shape == (24, 32, 3) and obs["3rd_view"].dtype == np.uint8 and obs["3rd_view"].std() > 0
    env.close()


def test_max_steps_and_final_step_truncation():
    assert [t.max_steps for t in BRIDGE_TASKS] == [60, 60, 60, 120]
    env = gym.make("DSD/Bridge-v0", task_id=1, obs_mode="state", max_steps=3)
    env.reset(seed=1)
    out = [env.step(np.zeros(7)) for _ in range(3)]
    assert [o[3] for o in out] == [False, False, True] and not any(o[2] for o in out)
    with pytest.raises(EpisodeOverError, match="max_steps"):
        env.step(np.zeros(7))
    env.close()


def _place(env, src, tgt):
    """Hand-place the source and target (bottom-centre positions), arm at home, then settle."""
    s = env.unwrapped._scene
    d = env.unwrapped.data
    env.reset(options={"init_state": 0})
    d.qpos[s.src_qpos:s.src_qpos + 7] = [*src, 1, 0, 0, 0]
    d.qpos[s.tgt_qpos:s.tgt_qpos + 7] = [*tgt, 1, 0, 0, 0]
    d.qvel[:] = 0
    mujoco.mj_forward(env.unwrapped.model, d)
    for _ in range(3):
        *_, info = env.step(np.array([0, 0, 0.01, 0, 0, 0, -1.0]))
    return info


@pytest.mark.parametrize("task_id", range(4))
def test_success_on_hand_placed_states(task_id):
    env = gym.make("DSD/Bridge-v0", task_id=task_id, obs_mode="state")
    t = BRIDGE_TASKS[task_id]
    floor = 0.006 if t.target.kind == "basket" else t.target.height  # the basket's floor
    on = _place(env, [0.30, 0.08, floor + 0.002], [0.30, 0.08, 0.0])
    assert on["is_success"], on
    beside = _place(env, [0.30, -0.10, 0.0], [0.30, 0.08, 0.0])
    assert not beside["is_success"] and not beside["checks"]["xy"]
    env.close()


def test_success_status_tolerances():
    carrot, stack, egg = BRIDGE_TASKS[0], BRIDGE_TASKS[2], BRIDGE_TASKS[3]
    plate_r = carrot.target.size[0]
    ok = dict(src_contacts={"plate"})
    assert success_status(carrot, [plate_r + 0.0029, 0, 0.012], [0, 0, 0], **ok)["xy"]
    assert not success_status(carrot, [plate_r + 0.0031, 0, 0.012], [0, 0, 0], **ok)["xy"]
    assert success_status(carrot, [0, 0, 0.012 + 0.0199], [0, 0, 0], **ok)["z"]
    assert not success_status(carrot, [0, 0, 0.012 + 0.021], [0, 0, 0], **ok)["z"]
    assert not success_status(stack, [0, 0, 0.03], [0, 0, 0], {"yellow_block", "finger_left_body"})["success"]
    assert success_status(egg, [0, 0, 0.035 + 0.059], [0, 0, 0], set())["z"]   # 6 cm gap for the eggplant
    assert not success_status(egg, [0, 0, 0.035 + 0.061], [0, 0, 0], set())["z"]
    assert success_status(BRIDGE_TASKS[1], [0, 0, 0.004], [0, 0, 0], {"table", "towel"})["success"]  # no contact rule


def test_init_states_deterministic_and_distinct():
    a = init_states(2)
    assert a.shape[0] == N_INIT_STATES == 25 and not a.flags.writeable
    init_states.cache_clear()
    b = init_states(2)
    np.testing.assert_array_equal(a, b)
    assert len({tuple(np.round(r[-14:-11], 4)) for r in a}) == 25
    env = gym.make("DSD/Bridge-v0", task_id=2, obs_mode="state")
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset(seed=5)
    np.testing.assert_array_equal(o1["objects"], o2["objects"])
    env.close()


@pytest.mark.parametrize("task_id", range(4))
def test_scripted_succeeds(task_id):
    env = gym.make("DSD/Bridge-v0", task_id=task_id, obs_mode="state")
    policy = BridgeScriptedPolicy()
    wins = 0
    for i in (0, 1, 2):
        policy.reset(TaskInfo("bridge", task_id, "", seed=i))
        obs, info = env.reset(options={"init_state": i})
        truncated = False
        while not truncated:
            obs, reward, _, truncated, info = env.step(policy.act(obs)[0])
        wins += info["is_success"]
        assert reward == float(info["is_success"])
    assert wins >= 2
    env.close()


def test_suite_entry():
    suite = get_suite("bridge")
    assert len(suite.tasks) == 4 and suite.tasks[3] == "put the eggplant in the basket"
    assert isinstance(suite.make_scripted_policy(), BridgeScriptedPolicy)


def test_bridge_v2_adapter():
    a = bridge_v2_adapter()
    raw = np.array([0.01, -0.02, 0.03, 0.1, -0.2, 0.3, -1.0])
    native = a.to_native(raw)
    np.testing.assert_allclose(native, [0.01, -0.02, 0.03, 0.1, -0.2, 0.3, 1.0])
    assert a.to_native(np.r_[np.zeros(6), 1.0])[6] == 0.0 and a.to_native(np.r_[np.zeros(6), 0.0])[6] == 0.5
    np.testing.assert_allclose(a.to_raw(native), raw)
    with pytest.raises(ShapeError, match="expected shape"):
        a.to_native(np.zeros(6))


@pytest.mark.parametrize("arm", [WIDOWX, UR5])
def test_small_arms_follow_deltas(arm):
    body, act = arm_xml(arm)
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><compiler angle="radian"/><option timestep="0.005" integrator="implicitfast"/>'
        f"<worldbody>{body}</worldbody><actuator>{act}</actuator></mujoco>")
    data = mujoco.MjData(model)
    ctrl = DeltaEEFController(model, data, arm=arm, damping=0.01, workspace=((-1, -1, 0), (1, 1, 1)))
    ctrl.reset_to_home()
    start = ctrl.tcp_pos.copy()
    for _ in range(20):
        ctrl.apply(np.array([0.0, 0.005, 0.0]), np.eye(3), -1.0)
        mujoco.mj_step(model, data, nstep=40)  # 5 Hz
    assert abs(ctrl.tcp_pos[1] - start[1] - 0.1) < 0.01


def test_errors():
    with pytest.raises(UnknownNameError, match="task_id"):
        gym.make("DSD/Bridge-v0", task_id=4)
    env = gym.make("DSD/Bridge-v0", obs_mode="state")
    with pytest.raises(OutOfRangeError, match="init_state"):
        env.reset(options={"init_state": 25})
    with pytest.raises(UnknownNameError, match="options"):
        env.reset(options={"layout": 1})
    env.reset(seed=0)
    with pytest.raises(ShapeError, match="shape"):
        env.step(np.zeros(6))
    env.close()


def test_harness_runs_the_bridge_suite(tmp_path):
    import json

    from dsd_bench.cli import main

    assert main(["run", "--suite", "bridge", "--policy", "scripted", "--episodes", "1", "--out", str(tmp_path),
                 "--quiet"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["env_id"] == "DSD/Bridge-v0" and len(summary["seeds"]) == 4
    assert summary["overall"]["n"] == 4 and summary["overall"]["successes"] >= 3
