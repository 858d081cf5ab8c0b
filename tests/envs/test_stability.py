"""MuJoCo's instability resets end the episode (``dsd_bench.envs.core.stability``)."""

import gymnasium as gym
import numpy as np
import pytest

import dsd_bench  # noqa: F401
from dsd_bench.envs.core.stability import instability_count
from dsd_bench.harness.records import RecordError, make_record
from dsd_bench.harness.workers import _termination


def _data(env):
    u = env.unwrapped
    return u.data if hasattr(u, "data") else u._scene.data


def _blow_up(env):
    """Make the next physics step's state non-finite, as a jammed object's accelerations do."""
    _data(env).qvel[:] = np.inf


@pytest.mark.parametrize("env_id", ["DSD/LIBERO-Goal-v0", "DSD/Bridge-v0"])
def test_an_unstable_step_ends_the_episode_without_success(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape)
    _, _, terminated, truncated, info = env.step(zero)
    assert not terminated and info["sim_unstable"] is False
    before = instability_count(_data(env))
    _blow_up(env)
    _, reward, terminated, truncated, info = env.step(zero)
    assert instability_count(_data(env)) > before          # MuJoCo flagged and reset the state
    assert terminated and not truncated and info["sim_unstable"] is True
    assert not info["is_success"] and reward == 0.0
    assert _termination(terminated, info) == (False, "sim_unstable")
    env.reset(seed=1)
    _, _, terminated, _, info = env.step(zero)                   # a reset starts stable again
    assert not terminated and info["sim_unstable"] is False
    env.close()


def test_records_accept_the_unstable_termination_and_refuse_unknown_ones():
    assert make_record(termination="sim_unstable", success=False)["termination"] == "sim_unstable"
    with pytest.raises(RecordError, match=r"termination must be one of .*'sim_unstable'"):
        make_record(termination="exploded", success=False)
