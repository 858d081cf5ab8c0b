"""The real LIBERO simulator behind DSD/LIBERO-Real-v0: runs in the LIBERO environment (``dsd-bench[libero]``), skips
elsewhere. CI builds that environment and runs this file there (.ci/libero-smoke)."""

import json

import numpy as np
import pytest

pytest.importorskip("libero")

import gymnasium as gym  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.actions import ActionLayout  # noqa: E402
from dsd_bench.codecs import make_codec  # noqa: E402
from dsd_bench.envs.libero_real_tasks import N_INIT_STATES, REAL_TASKS, real_instructions  # noqa: E402
from dsd_bench.errors import (ArgumentTypeError, NonFiniteError, OutOfRangeError, ShapeError,  # noqa: E402
                              UnknownNameError, UsageError)
from dsd_bench.wrappers import DSDActionWrapper, TokenizedActionWrapper  # noqa: E402
from dsd_bench.wrappers.libero_config import import_libero, libero_versions  # noqa: E402
from dsd_bench.wrappers.libero_real import OSC_POSE_OUTPUT_MAX, REAL_SUITES, LiberoRealEnv  # noqa: E402

UP = np.array([0.01, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0])   # DSD: 1 cm along +z, no rotation, gripper open


@pytest.fixture(scope="module")
def env():
    env = gym.make("DSD/LIBERO-Real-v0", suite="spatial", task_id=0)
    env.reset(seed=0, options={"init_state": 0})
    yield env
    env.close()


def test_installed_benchmark_matches_the_task_data():
    lib = import_libero()
    for name, real in REAL_SUITES.items():
        bench = lib.benchmark.get_benchmark(real.libero_name)(task_order_index=0)
        assert tuple(bench.get_task_names()) == REAL_TASKS[name]
        assert tuple(t.language for t in bench.tasks) == real_instructions(name)
    bench = lib.benchmark.get_benchmark("libero_10")(task_order_index=0)
    assert all(len(bench.get_task_init_states(i)) == N_INIT_STATES for i in range(bench.n_tasks))
    assert libero_versions() == {"libero": "0.1.1", "robosuite": "1.4.0"}


def test_check_env_and_the_protocol(env):
    base = env.unwrapped
    check_env(base, skip_render_check=True)
    obs, info = env.reset(seed=3, options={"init_state": 4})
    assert base.sim.env.timestep == base.settle_steps == 10   # the no-op settle steps ran, uncounted
    assert info == {"is_success": False, "init_state": 4, "task": REAL_TASKS["spatial"][0],
                    "benchmark": "real LIBERO (libero 0.1.1, robosuite 1.4.0)"}
    assert obs["instruction"] == real_instructions("spatial")[0] and obs["state"].shape == (8,)
    from robosuite.utils.transform_utils import quat2axisangle

    raw = base.sim.env._get_observations()   # the state is openpi's: eef position, quat2axisangle, fingers
    np.testing.assert_allclose(base._obs(raw)["state"], np.concatenate(
        [raw["robot0_eef_pos"], quat2axisangle(raw["robot0_eef_quat"].copy()), raw["robot0_gripper_qpos"]]),
        rtol=1e-6, atol=1e-6)
    assert base.init_states.shape[0] == N_INIT_STATES
    scale = np.asarray(base.sim.robots[0].controller.output_max) / base.sim.robots[0].controller.input_max
    np.testing.assert_allclose(scale, OSC_POSE_OUTPUT_MAX)


def test_same_seed_and_state_same_episode_in_any_order(env):
    def play(seed, state):
        obs, _ = env.reset(seed=seed, options={"init_state": state})
        return [obs["state"]] + [env.step(np.full(7, 0.3))[0]["state"] for _ in range(3)]

    first = play(7, 2)
    play(8, 5)
    np.testing.assert_array_equal(play(7, 2), first)


def test_success_is_libero_check_success(env):
    env.reset(seed=0, options={"init_state": 1})
    for _ in range(3):
        _, reward, terminated, truncated, info = env.step(np.zeros(7))
        assert terminated == info["is_success"] == bool(env.unwrapped.sim.check_success()) == (reward > 0)
    env.unwrapped.max_steps, steps = 5, 3
    try:
        while not truncated:
            _, _, terminated, truncated, _ = env.step(np.zeros(7))
            steps += 1
    finally:
        env.unwrapped.max_steps = REAL_SUITES["spatial"].max_steps
    assert steps == 5 and not terminated


def test_dsd_up_moves_the_end_effector_up_and_the_gripper_closes_with_plus_one(env):
    wrapped = DSDActionWrapper(env)
    obs, _ = wrapped.reset(seed=0, options={"init_state": 0})
    start = obs["state"].copy()
    for _ in range(10):
        obs, *_ = wrapped.step(UP)
    moved = obs["state"][:3] - start[:3]
    assert moved[2] > 0.015, moved       # 10 cm commanded; OSC lags, the direction is what counts
    assert np.abs(moved[:2]).max() < 0.005, moved
    open_gap = obs["state"][6] - obs["state"][7]
    close = UP.copy()
    close[0], close[2] = 0.0, 1.0
    for _ in range(10):
        obs, *_ = wrapped.step(close)
    assert obs["state"][6] - obs["state"][7] < 0.5 * open_gap   # +1 closes


def test_tokenized_wrapper_executes_a_decoded_chunk(env):
    rng = np.random.default_rng(0)
    chunks = np.concatenate([rng.normal(0, 0.005, (32, 4, 6)), -np.ones((32, 4, 1))], axis=-1)
    codec = make_codec("DSD-BIN", chunk_len=4, layout=ActionLayout(rotation="rotvec"))
    codec.fit({"demo": chunks})
    wrapped = TokenizedActionWrapper(env, codec, horizon=3)
    wrapped.reset(seed=0, options={"init_state": 0})
    _, _, _, _, info = wrapped.step(codec.encode(chunks[:1])[0])
    assert info["chunk_steps"] == 3 and np.abs(info["chunk_native_actions"]).max() <= 1.0
    np.testing.assert_allclose(info["chunk_native_actions"][:, :3], info["chunk_raw_actions"][:, :3] / 0.05)


def test_step_and_reset_errors(env):
    fresh = LiberoRealEnv("spatial", 0)
    with pytest.raises(UsageError, match=r"step: expected reset\(\) before the first step"):
        fresh.step(np.zeros(7))
    with pytest.raises(ShapeError, match=r"action: expected shape \(7,\) .*received \(6,\)"):
        env.step(np.zeros(6))
    with pytest.raises(NonFiniteError, match=r"action: expected finite values, received \[nan"):
        env.step(np.full(7, np.nan))
    with pytest.raises(OutOfRangeError, match=r"init_state: expected an integer in 0..49, received 50"):
        env.reset(options={"init_state": 50})
    with pytest.raises(ArgumentTypeError, match=r"init_state: expected an integer index, received 1.5"):
        env.reset(options={"init_state": 1.5})
    with pytest.raises(UnknownNameError, match=r"reset: expected options among \['init_state'\], received \['x'\]"):
        env.reset(options={"x": 1})


def test_one_camera_images_are_libero_renders_turned_upright():
    env = LiberoRealEnv("object", 0, obs_mode="image", cameras=("agentview",))
    try:
        obs, _ = env.reset(seed=0, options={"init_state": 0})
        assert obs["agentview"].shape == (128, 128, 3) and obs["agentview"].dtype == np.uint8
        assert obs["agentview"].std() > 5   # a scene, not a blank frame
        raw = env.sim.env._get_observations(force_update=True)
        upright = env._obs(raw)["agentview"]
        env.upright = False
        np.testing.assert_array_equal(env._obs(raw)["agentview"], upright[::-1, ::-1])   # LIBERO's own render
    finally:
        env.close()


def test_harness_records_say_real_libero(tmp_path):
    from dsd_bench.harness.config import Execution, RunConfig
    from dsd_bench.harness.runner import run

    summary = run(RunConfig("libero-real-10", "random", episodes=1, shard="9/10", env_options={"max_steps": 3}),
                  tmp_path, execution=Execution(progress=False))
    (record,) = [json.loads(line) for line in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert record["task_id"] == 9 and record["init_state"] == 0 and record["steps"] == 3
    assert record["termination_rule"].startswith("real LIBERO (libero 0.1.1, robosuite 1.4.0)")
    assert summary["env_id"] == "DSD/LIBERO-Real-v0" and summary["suite"] == "libero-real-10"
