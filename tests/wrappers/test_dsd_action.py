"""DSDActionWrapper checked exactly against an echo env, plus Gymnasium citizenship."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dsd_bench.actions import ActionLayout, ScaleNormalizer, raw_to_dsd
from dsd_bench.actions.rotations import rpy_to_matrix
from dsd_bench.errors import AdapterError, ArgumentTypeError, NonFiniteError, ShapeError
from dsd_bench.wrappers import DSDActionWrapper
from dsd_bench.wrappers.adapters import ActionAdapter, adapter_for

from echo_env import EchoEnv


def test_action_space_bounds_follow_the_adapter():
    env = DSDActionWrapper(EchoEnv())
    space = env.action_space
    assert space.shape == (9,) and space.dtype == np.float32
    np.testing.assert_allclose(space.high[:3], [np.sqrt(3) * 0.05, np.pi, 1.0], rtol=1e-6)
    np.testing.assert_allclose(space.low[:3], [0.0, 0.0, -1.0])
    np.testing.assert_array_equal(space.low[3:], -1)
    np.testing.assert_array_equal(space.high[3:], 1)


def test_normalized_scales_span_minus_one_to_one():
    env = DSDActionWrapper(EchoEnv(), scale_normalizer=ScaleNormalizer(high=[0.05, 0.5]))
    np.testing.assert_array_equal(env.action_space.low[:2], [-1, -1])
    env.reset(seed=0)
    # scale -1 is zero motion, +1 is the normalizer's high
    _, _, _, _, info = env.step(np.array([1.0, -1.0, 1.0, 0, 0, 1, 0, 0, 1], np.float32))
    np.testing.assert_allclose(info["native"][:3], [0, 0, 0.05], atol=1e-7)
    np.testing.assert_allclose(info["native"][3:6], 0, atol=1e-7)


def test_echoed_native_action_is_the_exact_raw_command():
    env = DSDActionWrapper(EchoEnv(bound=1.0))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(50):
        raw = np.concatenate([rng.normal(0, 0.02, 3), rng.uniform(-1, 1, 3) * [1, 0.5, 1], [rng.choice([-1.0, 1.0])]])
        dsd = raw_to_dsd(raw)
        _, _, _, _, info = env.step(dsd)
        native = info["native"].astype(np.float64)
        np.testing.assert_allclose(native[:3], raw[:3], atol=1e-7)
        np.testing.assert_allclose(rpy_to_matrix(native[3:6]), rpy_to_matrix(raw[3:6]), atol=1e-6)
        assert native[6] == raw[6]


def test_direction_preserving_clip():
    env = DSDActionWrapper(EchoEnv(bound=0.05))
    env.reset(seed=0)
    n = np.array([0.6, 0.0, 0.8])
    _, _, _, _, info = env.step(np.array([0.5, 0.0, 1.0, *n, 0, 0, 1]))  # 50 cm requested
    got = info["native"][:3]
    np.testing.assert_allclose(got / np.linalg.norm(got), n, atol=1e-6)
    assert np.abs(got).max() == pytest.approx(0.05)


def test_translation_only_env():
    env = DSDActionWrapper(EchoEnv(dim=4, bound=0.05))
    assert env.action_space.shape == (5,)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.01, -1.0, 0.0, 1.0, 0.0]))
    np.testing.assert_allclose(info["native"], [0, 0.01, 0, -1], atol=1e-7)


def test_check_env_passes():
    check_env(DSDActionWrapper(EchoEnv()), skip_render_check=True)


def test_spec_rebuilds_the_stack():
    gym.register("DSDTest/Echo-v0", entry_point=EchoEnv, max_episode_steps=50)
    try:
        env = DSDActionWrapper(gym.make("DSDTest/Echo-v0"), scale_normalizer=ScaleNormalizer(high=[0.05, 0.5]))
        rebuilt = gym.make(env.spec)
        assert isinstance(rebuilt, DSDActionWrapper)
        assert rebuilt.scale_normalizer.to_dict() == env.scale_normalizer.to_dict()
        assert rebuilt.action_space == env.action_space
    finally:
        gym.registry.pop("DSDTest/Echo-v0")


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    gym.register("DSDTest/Echo-v0", entry_point=EchoEnv, max_episode_steps=50)
    try:
        envs = gym.make_vec("DSDTest/Echo-v0", num_envs=2, vectorization_mode=mode, wrappers=[DSDActionWrapper])
        envs.reset(seed=[1, 2])
        actions = np.tile(np.array([0.01, 0.1, 1.0, 0, 0, 1, 1, 0, 0], np.float32), (2, 1))
        obs, _, _, _, info = envs.step(actions)
        np.testing.assert_allclose(info["native"][:, 2], 0.01, atol=1e-7)
        np.testing.assert_allclose(info["native"][:, 3], 0.1, atol=1e-6)
        envs.close()
    finally:
        gym.registry.pop("DSDTest/Echo-v0")


@pytest.mark.parametrize(
    "action, err, match",
    [
        (np.zeros(7), ShapeError, r"action: expected shape \(9,\) \(DSD s_pos, s_ori, g, .*\), received \(7,\)"),
        (np.array([np.nan] + [0.0] * 8), NonFiniteError, r"action: expected finite values, received \[nan"),
        (np.array([0.01, 0, 1, 0, 0, 0, 0, 0, 1]), ShapeError, r"n_pos direction of action 0 \(flattened\) has norm 0"),
    ],
)
def test_bad_actions_raise(action, err, match):
    env = DSDActionWrapper(EchoEnv())
    env.reset(seed=0)
    with pytest.raises(err, match=match):
        env.step(action)


def test_bad_construction_raises():
    with pytest.raises(AdapterError, match=r"no known action adapter for CartPoleEnv .*pass it to the wrapper"):
        DSDActionWrapper(gym.make("CartPole-v1"))
    with pytest.raises(ArgumentTypeError, match="adapter: expected an ActionAdapter, received dict"):
        DSDActionWrapper(EchoEnv(), adapter={})
    with pytest.raises(AdapterError, match=r"layout: .* does not match the env adapter's"):
        DSDActionWrapper(EchoEnv(), layout=ActionLayout(arms=2))
    with pytest.raises(AdapterError, match="scale_normalizer: is for"):
        DSDActionWrapper(EchoEnv(), scale_normalizer=ScaleNormalizer(high=[0.1], layout=ActionLayout(rotation="none")))
    with pytest.raises(ArgumentTypeError, match="scale_normalizer: expected a ScaleNormalizer, received float"):
        DSDActionWrapper(EchoEnv(), scale_normalizer=1.0)


def test_adapter_validation():
    with pytest.raises(AdapterError, match=r"adapter 'x': units must have 4 entries, received \(3,\)"):
        ActionAdapter.linear("x", ActionLayout(rotation="none"), units=[1, 1, 1])
    with pytest.raises(AdapterError, match=r"adapter 'x': units must be non-zero"):
        ActionAdapter.linear("x", ActionLayout(rotation="none"), units=[1, 0, 1, 1])
    with pytest.raises(AdapterError, match=r"adapter 'x': clip must be 'direction' or 'box', received 'soft'"):
        ActionAdapter.linear("x", ActionLayout(rotation="none"), units=[1, 1, 1, 1], clip="soft")
    a = ActionAdapter.linear("x", ActionLayout(rotation="none"), units=[1, 1, 1, 1])
    with pytest.raises(ShapeError, match=r"raw: expected shape \(\.\.\., 4\) for adapter 'x', received \(3,\)"):
        a.to_native(np.zeros(3))


def test_box_clip_and_inverse():
    a = ActionAdapter.linear("b", ActionLayout(rotation="none"), units=[0.01] * 3 + [1], clip="box", gripper_sign=-1)
    np.testing.assert_allclose(a.to_native([0.02, 0.005, 0, 1.0]), [1, 0.5, 0, -1])
    np.testing.assert_allclose(a.to_raw(a.to_native([0.002, -0.005, 0.001, 0.3])), [0.002, -0.005, 0.001, 0.3])
    assert adapter_for(EchoEnv()).name == "echo"


def test_per_step_list_paths_agree_with_batched_numpy_paths():
    rng = np.random.default_rng(5)
    adapter = ActionAdapter.linear("rv", ActionLayout(rotation="rotvec"), units=[0.05] * 3 + [0.5] * 3 + [1])
    raws = rng.normal(0, 0.05, (200, 7))
    batched = adapter.to_native(raws)  # 2-D input: numpy path
    single = np.array([adapter.to_native_list(r.tolist()) for r in raws])
    np.testing.assert_allclose(single, batched, atol=1e-15)
    norm = ScaleNormalizer(high=[0.05, 0.5], factors={"cm": 0.01})
    d = rng.uniform(-1, 1, (50, 9))
    np.testing.assert_allclose([norm.denormalize_list(x.tolist(), "cm") for x in d], norm.denormalize(d, "cm"), rtol=1e-15)
