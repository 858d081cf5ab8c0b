"""Adapters on the real third-party envs (CI installs the `sim` extra): a DSD 'up' command moves the hand up."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

from dsd_bench.actions import ActionLayout
from dsd_bench.wrappers import DSDActionWrapper
from dsd_bench.wrappers.adapters import adapter_for

UP = 0.01  # 1 cm per step, straight up


def up_action(layout: ActionLayout, gripper: float = -1.0) -> np.ndarray:
    if layout.rotation == "none":
        return np.array([UP, gripper, 0.0, 0.0, 1.0])
    return np.array([UP, 0.0, gripper, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0])


def test_metaworld_v3_adapter():
    pytest.importorskip("metaworld")
    env = gym.make("Meta-World/MT1", env_name="reach-v3", seed=0)
    adapter = adapter_for(env)
    assert adapter.name == "metaworld-v3" and adapter.layout == ActionLayout(rotation="none")
    np.testing.assert_allclose(adapter.to_native([UP, 0, 0, 1.0]), [1.0, 0, 0, 1.0])  # 1 cm = one action unit
    wrapped = DSDActionWrapper(env)
    obs, _ = wrapped.reset(seed=0)
    start = obs.copy()
    for _ in range(10):
        obs, *_ = wrapped.step(up_action(adapter.layout))
    assert obs[2] - start[2] > 0.02
    assert np.abs(obs[:2] - start[:2]).max() < 0.01


def test_fetch_v4_adapter():
    gymnasium_robotics = pytest.importorskip("gymnasium_robotics")
    gym.register_envs(gymnasium_robotics)
    env = gym.make("FetchReach-v4")
    adapter = adapter_for(env)
    assert adapter.name == "fetch-v4"
    np.testing.assert_allclose(adapter.to_native([0.05, 0, 0, 1.0]), [1.0, 0, 0, -1.0])  # +1 = close = negative native
    wrapped = DSDActionWrapper(env)
    obs, _ = wrapped.reset(seed=0)
    z0 = obs["observation"][2]
    for _ in range(5):
        obs, *_ = wrapped.step(up_action(adapter.layout))
    assert obs["observation"][2] - z0 > 0.02


def test_robosuite_osc_pose_adapter():
    suite = pytest.importorskip("robosuite")
    from robosuite.controllers import load_composite_controller_config
    from robosuite.wrappers import GymWrapper

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rs = suite.make("Lift", robots="Panda", controller_configs=load_composite_controller_config(controller="BASIC"),
                        has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False, control_freq=20)
        env = GymWrapper(rs, keys=["robot0_eef_pos"])
    adapter = adapter_for(env)
    assert adapter.name == "robosuite-osc-pose" and adapter.layout == ActionLayout(rotation="rotvec")
    np.testing.assert_allclose(adapter.to_native([0.05, 0, 0, 0.25, 0, 0, 1.0]), [1, 0, 0, 0.5, 0, 0, 1])
    wrapped = DSDActionWrapper(env)
    obs, _ = wrapped.reset(seed=0)
    start = obs.copy()
    for _ in range(10):
        obs, *_ = wrapped.step(up_action(adapter.layout))
    assert obs[2] - start[2] > 0.015  # OSC lags the 10 cm commanded; the direction is what matters
    assert np.abs(obs[:2] - start[:2]).max() < 0.01
    env.close()
