"""TokenizedActionWrapper with real codecs over the echo env; SB3 smoke runs on both wrappers."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dsd_bench.actions import ActionLayout
from dsd_bench.codecs import make_codec
from dsd_bench.errors import ArgumentTypeError, NotFittedError, ShapeError, TokenError
from dsd_bench.wrappers import DSDActionWrapper, TokenizedActionWrapper

from echo_env import EchoEnv

T = 5


def demo_chunks(n=64, seed=0, dim=7):
    rng = np.random.default_rng(seed)
    c = np.zeros((n, T, dim))
    c[..., :3] = rng.normal(0, 0.01, (n, T, 3))
    if dim == 7:
        c[..., 3:6] = rng.normal(0, 0.05, (n, T, 3))
    c[..., -1] = rng.choice([-1.0, 1.0], (n, 1))
    return c


def fitted(name, dim=7):
    layout = ActionLayout() if dim == 7 else ActionLayout(rotation="none")
    codec = make_codec(name, chunk_len=T, layout=layout)
    codec.fit({"demos": demo_chunks(dim=dim)})
    return codec


@pytest.mark.parametrize("name", ["BIN", "DSD-BIN"])
def test_step_executes_the_decoded_chunk(name):
    codec = fitted(name)
    env = TokenizedActionWrapper(EchoEnv(bound=1.0), codec)
    assert env.action_space == gym.spaces.MultiDiscrete(np.full(codec.tokens_per_chunk, codec.vocab_size))
    env.reset(seed=0)
    pos0 = env.unwrapped._pos.copy()
    chunk = demo_chunks(1, seed=3)
    tokens = codec.encode(chunk)[0]
    obs, reward, terminated, truncated, info = env.step(tokens)
    expected = codec.decode(tokens[None])[0]
    assert info["chunk_steps"] == T and len(info["chunk_infos"]) == T
    np.testing.assert_allclose(info["chunk_raw_actions"], expected)
    np.testing.assert_allclose(np.array([i["native"] for i in info["chunk_infos"]]), expected.astype(np.float32))
    natives = np.array([i["native"][:3] for i in info["chunk_infos"]], np.float64)
    assert reward == pytest.approx(-np.linalg.norm(pos0 + np.cumsum(natives, 0), axis=1).sum(), rel=1e-12)


def test_horizon_and_early_stop():
    codec = fitted("DSD-BIN")
    env = TokenizedActionWrapper(EchoEnv(bound=1.0), codec, horizon=2)
    env.reset(seed=0)
    _, _, _, _, info = env.step(codec.encode(demo_chunks(1))[0])
    assert info["chunk_steps"] == 2 and info["t"] == 2
    env = TokenizedActionWrapper(EchoEnv(bound=1.0, terminate_at=3), codec)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(codec.encode(demo_chunks(1))[0])
    assert terminated and info["chunk_steps"] == 3 and info["chunk_raw_actions"].shape == (3, 7)


def test_translation_only_env_with_bin():
    codec = fitted("BIN", dim=4)
    env = TokenizedActionWrapper(EchoEnv(dim=4, bound=1.0), codec)
    env.reset(seed=0)
    _, _, _, _, info = env.step(codec.encode(demo_chunks(1, dim=4))[0])
    assert info["chunk_native_actions"].shape == (T, 4)


def test_check_env_and_make_vec():
    codec = fitted("DSD-BIN")
    check_env(TokenizedActionWrapper(EchoEnv(), codec), skip_render_check=True)
    gym.register("DSDTest/EchoTok-v0", entry_point=EchoEnv, max_episode_steps=50)
    try:
        for mode in ("sync", "async"):
            envs = gym.make_vec("DSDTest/EchoTok-v0", num_envs=2, vectorization_mode=mode,
                                wrappers=[lambda e: TokenizedActionWrapper(e, codec)])
            envs.reset(seed=0)
            tokens = np.stack([codec.encode(demo_chunks(1, s))[0] for s in (1, 2)])
            _, _, _, _, info = envs.step(tokens)
            assert list(info["chunk_steps"]) == [T, T]
            envs.close()
    finally:
        gym.registry.pop("DSDTest/EchoTok-v0")


def test_bad_input():
    codec = fitted("DSD-BIN")
    env = TokenizedActionWrapper(EchoEnv(), codec)
    env.reset(seed=0)
    with pytest.raises(ShapeError, match=rf"tokens: expected shape \({codec.tokens_per_chunk},\) \(one chunk\), received \(3,\)"):
        env.step(np.zeros(3, int))
    bad = np.zeros(codec.tokens_per_chunk, int)
    bad[4] = codec.vocab_size
    with pytest.raises(TokenError, match=r"tokens: expected ids in \[0, 256\), received 1 outside it at \(0, 4\)=256"):
        env.step(bad)
    with pytest.raises(NotFittedError, match="is not fitted; call codec.fit"):
        TokenizedActionWrapper(EchoEnv(), make_codec("BIN", chunk_len=T))
    with pytest.raises(ArgumentTypeError, match="codec: expected a dsd_bench codec"):
        TokenizedActionWrapper(EchoEnv(), object())
    with pytest.raises(ShapeError, match=r"horizon: expected an integer in \[1, 5\]"):
        TokenizedActionWrapper(EchoEnv(), codec, horizon=6)
    with pytest.raises(ShapeError, match="codec: is for actions of"):
        TokenizedActionWrapper(EchoEnv(dim=4), codec)


def test_sb3_ppo_on_tokenized_and_sac_on_dsd():
    sb3 = pytest.importorskip("stable_baselines3")
    codec = fitted("DSD-BIN")
    env = TokenizedActionWrapper(EchoEnv(bound=0.05, max_steps=40), codec)
    ppo = sb3.PPO("MlpPolicy", env, n_steps=32, batch_size=16, n_epochs=1, seed=0, device="cpu")
    ppo.learn(total_timesteps=64)
    action, _ = ppo.predict(env.reset(seed=0)[0])
    assert env.action_space.contains(action)
    sac = sb3.SAC("MlpPolicy", DSDActionWrapper(EchoEnv(max_steps=40)), learning_starts=50, buffer_size=500,
                  batch_size=16, seed=0, device="cpu")
    sac.learn(total_timesteps=200)
