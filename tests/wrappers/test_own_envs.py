"""The wrappers on this package's own registered envs."""

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import dsd_bench  # noqa: F401
from dsd_bench.actions import ActionLayout, raw_to_dsd
from dsd_bench.codecs import make_codec
from dsd_bench.wrappers import DSDActionWrapper, TokenizedActionWrapper
from dsd_bench.wrappers.adapters import adapter_for


def test_lighttrack_adapter_is_identity_and_dsd_moves_the_marker():
    env = gym.make("DSD/LightTrack-v0", obs_mode="state")
    adapter = adapter_for(env)
    assert adapter.layout == ActionLayout()
    np.testing.assert_array_equal(adapter.to_native([0.01, 0, 0, 0.1, 0, 0, 1.0]), [0.01, 0, 0, 0.1, 0, 0, 1.0])
    wrapped = DSDActionWrapper(env)
    check_env(wrapped.unwrapped, skip_render_check=True)
    _, info = wrapped.reset(seed=0)
    start = info["marker_pos"]
    for _ in range(10):
        _, _, _, _, info = wrapped.step(raw_to_dsd(np.array([0.0, 0.01, 0.0, 0, 0, 0, -1.0])))
    moved = info["marker_pos"] - start
    assert moved[1] > 0.06 and abs(moved[2]) < 0.01


def test_tokenized_lighttrack_chunk():
    rng = np.random.default_rng(0)
    chunks = np.zeros((32, 20, 7))
    chunks[..., :3] = rng.normal(0, 0.005, (32, 20, 3))
    chunks[..., 6] = -1
    codec = make_codec("DSD-BIN", chunk_len=20)
    codec.fit({"demo": chunks})
    env = TokenizedActionWrapper(gym.make("DSD/LightTrack-v0", obs_mode="state"), codec, horizon=10)
    env.reset(seed=0)
    _, _, _, _, info = env.step(codec.encode(chunks[:1])[0])
    assert info["chunk_steps"] == 10 and "marker_pos" in info
