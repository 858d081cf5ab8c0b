"""SB3 agents on the suites: configs, env wrappers against oracles, training, checkpoints, resume, harness play."""

import json

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3")

from dsd_bench.actions import dsd_to_raw  # noqa: E402
from dsd_bench.baselines.rl import train as rl_mod  # noqa: E402
from dsd_bench.baselines.rl.train import RLConfig, RLSettingsError, read_curve, run_rl  # noqa: E402
from dsd_bench.baselines.rl.env import (RLTask, TrainInitStates, check_action, fit_task_codec,  # noqa: E402
                                        make_rl_env, native_action_fn)
from dsd_bench.baselines.rl.policy import AgentCheckpointError, load_sb3_policy, read_agent_config  # noqa: E402
from dsd_bench.errors import ArgumentTypeError, UnknownNameError  # noqa: E402

LT = RLTask("lighttrack", max_steps=30)
TINY_PPO = {"n_steps": 64, "batch_size": 32, "n_epochs": 1}


def tiny(action="raw", algo="ppo", steps=128, **kw):
    hyper = TINY_PPO if algo == "ppo" else {"learning_starts": 32, "batch_size": 16, "buffer_size": 1000}
    return RLConfig(LT, algo=algo, action=action, steps=steps, eval_every=64, eval_episodes=2, net=(16,),
                    hyper=hyper, codec_episodes=5, **kw)


def test_config_errors():
    with pytest.raises(UnknownNameError, match="SAC needs a continuous action space.*received 'BIN'"):
        RLConfig(LT, algo="sac", action="BIN")
    with pytest.raises(UnknownNameError, match=r"algo: expected one of \['ppo', 'sac'\], received 'dqn'"):
        RLConfig(LT, algo="dqn")
    with pytest.raises(ArgumentTypeError, match=r"eval_every: expected a multiple of PPO's n_steps \(1024\)"):
        RLConfig(LT, eval_every=1000)
    with pytest.raises(UnknownNameError, match=r"hyper: expected keys among .* for ppo, received \['tau'\]"):
        RLConfig(LT, hyper={"tau": 0.1})
    with pytest.raises(ArgumentTypeError, match="steps: expected a positive integer, received 0"):
        RLConfig(LT, steps=0)
    with pytest.raises(ArgumentTypeError, match="task: expected an RLTask, received str"):
        RLConfig("lighttrack")
    with pytest.raises(UnknownNameError, match="action: expected 'raw', 'dsd' or a codec name"):
        check_action("polar")


def test_task_errors():
    with pytest.raises(UnknownNameError, match=r"suite: 'libero-real-spatial' is not an RL suite \(its Suite.rl is "
                                               r"False.*\); expected one of \[.*'lighttrack'.*\]"):
        RLTask("libero-real-spatial")
    with pytest.raises(UnknownNameError, match="task_id: expected 0..9 for suite 'libero-goal', received 12"):
        RLTask("libero-goal", 12)
    with pytest.raises(UnknownNameError, match=r"reward_type: expected one of \['sparse', 'dense'\]"):
        RLTask("lighttrack", reward_type="shaped")
    with pytest.raises(ArgumentTypeError, match="max_steps: expected a positive integer or None, received 0"):
        RLTask("lighttrack", max_steps=0)
    with pytest.raises(ArgumentTypeError, match="task: expected an integer task id, received '1'"):
        RLTask("bridge", "1")


def test_config_json_round_trip():
    cfg = tiny("DSD-BIN")
    assert RLConfig.from_json(json.loads(json.dumps(cfg.to_json()))) == cfg
    assert cfg.hyper["gamma"] == 0.99 and cfg.hyper["n_steps"] == 64


def test_continuous_spaces_map_to_raw_like_an_affine_oracle():
    env = make_rl_env(LT, "raw")
    low, high = env.unwrapped.action_space.low, env.unwrapped.action_space.high
    assert env.action_space.shape == (7,) and np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    to_raw = native_action_fn(env)
    a = np.random.default_rng(0).uniform(-1, 1, 7)
    np.testing.assert_allclose(to_raw(a), low + (a + 1) / 2 * (high - low), rtol=1e-6, atol=1e-9)
    env.close()

    env = make_rl_env(LT, "dsd")
    assert env.action_space.shape == (9,) and env.observation_space.shape == (7,)
    inner = env.env.env   # RescaleAction's inner: the DSD wrapper
    lo, hi = inner.action_space.low.astype(float), inner.action_space.high.astype(float)
    a = np.random.default_rng(1).uniform(-1, 1, 9)
    dsd = lo + (a + 1) / 2 * (hi - lo)
    expected = np.clip(dsd_to_raw(dsd[None])[0], low, high)   # the adapter clips to the env's box
    np.testing.assert_allclose(native_action_fn(env)(a), expected, atol=1e-5)
    env.close()


def test_token_space_decodes_like_its_codec():
    codec = fit_task_codec("DSD-BIN", LT, episodes=5)
    env = make_rl_env(LT, "DSD-BIN", codec=codec)
    assert env.action_space.nvec.tolist() == [codec.vocab_size] * codec.tokens_per_chunk
    tokens = env.action_space.sample()
    np.testing.assert_allclose(native_action_fn(env)(tokens), codec.decode(tokens[None], dataset="lighttrack")[0, 0])
    env.reset(seed=0)
    env.step(tokens)
    env.close()
    with pytest.raises(ArgumentTypeError, match=r"codec: expected a one-step DSD-BIN codec \(chunk_len=1\)"):
        from dsd_bench.codecs import make_codec

        make_rl_env(LT, "DSD-BIN", codec=make_codec("DSD-BIN", chunk_len=4))


def test_libero_training_starts_are_training_states():
    env = make_rl_env(RLTask("libero-spatial", 0), "raw")
    assert env.observation_space.shape == (7 + 60,)
    wrapper = env
    while not isinstance(wrapper, TrainInitStates):
        wrapper = wrapper.env
    seen = []
    for s in (3, 3, 4):
        _, info = env.reset(seed=s)
        assert info["init_split"] == "train" and 0 <= info["init_state"] < 50
        seen.append(info["init_state"])
    assert seen[0] == seen[1]
    env.close()


def test_run_trains_evaluates_and_resumes(tmp_path):
    cfg = tiny("dsd")
    out = tmp_path / "rl"
    result = run_rl(cfg, 1, out, progress=False)
    rows = read_curve(out / "seed_0" / "curve.csv")
    assert [r["steps"] for r in rows] == [0, 64, 128]
    assert result["final"][0]["steps"] == 128 and rows[-1]["episodes"] == 2
    assert all(0 <= r["success_rate"] <= 1 and r["dtw_mean"] is not None for r in rows)
    ckpts = sorted((out / "seed_0" / "checkpoints").iterdir())
    assert [c.name for c in ckpts] == ["step_00000128"]
    assert read_agent_config(ckpts[0])["num_timesteps"] == 128
    assert (out / "curves.csv").exists() and (out / "curves.png").stat().st_size > 0
    before = (out / "seed_0" / "curve.csv").read_text()
    run_rl(cfg, 1, out, progress=False)          # finished: nothing is trained or evaluated again
    assert (out / "seed_0" / "curve.csv").read_text() == before
    with pytest.raises(RLSettingsError, match=r"holds an RL run with other settings \(steps differ"):
        run_rl(tiny("dsd", steps=192), 1, out, progress=False)


def test_a_killed_seed_continues_from_its_checkpoint(tmp_path, monkeypatch):
    cfg = tiny("BIN", steps=192)
    real = rl_mod.algo_class

    class Killed(Exception):
        pass

    def killing(algo):
        cls = real(algo)

        class Dies(cls):
            def learn(self, *a, **kw):
                if self.num_timesteps >= 64:
                    raise Killed
                return super().learn(*a, **kw)
        return Dies

    monkeypatch.setattr(rl_mod, "algo_class", killing)
    with pytest.raises(Killed):
        run_rl(cfg, 1, tmp_path, progress=False)
    assert [r["steps"] for r in read_curve(tmp_path / "seed_0" / "curve.csv")] == [0, 64]
    monkeypatch.setattr(rl_mod, "algo_class", real)
    run_rl(cfg, 1, tmp_path, progress=False)
    assert [r["steps"] for r in read_curve(tmp_path / "seed_0" / "curve.csv")] == [0, 64, 128, 192]
    assert (tmp_path / "seed_0" / "checkpoints" / "step_00000192" / "codec.json").exists()


def test_an_evaluation_cut_short_is_played_again(tmp_path, monkeypatch):
    cfg = tiny("raw", algo="sac", steps=64)
    real = rl_mod._evaluate

    def dies_at_the_end(cfg_, ckpt, out):
        if "step_00000064" in str(ckpt):
            raise KeyboardInterrupt
        return real(cfg_, ckpt, out)

    monkeypatch.setattr(rl_mod, "_evaluate", dies_at_the_end)
    with pytest.raises(KeyboardInterrupt):
        run_rl(cfg, 1, tmp_path, progress=False)
    ckpt = tmp_path / "seed_0" / "checkpoints" / "step_00000064"
    assert (ckpt / "replay_buffer.pkl").exists() and len(read_curve(tmp_path / "seed_0" / "curve.csv")) == 1
    monkeypatch.setattr(rl_mod, "_evaluate", real)
    run_rl(cfg, 1, tmp_path, progress=False)
    assert [r["steps"] for r in read_curve(tmp_path / "seed_0" / "curve.csv")] == [0, 64]


def test_the_harness_plays_a_checkpoint_by_its_format(tmp_path):
    from dsd_bench.cli import main
    from dsd_bench.harness.policies import load_checkpoint
    from dsd_bench.tokenizers.decoding import DecodingError

    run_rl(tiny("DSD-BIN", steps=64), 1, tmp_path / "rl", progress=False)
    ckpt = tmp_path / "rl" / "seed_0" / "checkpoints" / "step_00000064"
    policy = load_checkpoint(ckpt)
    assert policy.name == "sb3-ppo-DSD-BIN" and policy.decode == "argmax"
    assert policy.env_overrides == {"reward_type": "dense", "max_steps": 30}
    assert main(["run", "--suite", "lighttrack", "--policy", str(ckpt), "--episodes", "1", "--out",
                 str(tmp_path / "run"), "--quiet"]) == 0
    record = json.loads((tmp_path / "run" / "episodes.jsonl").read_text().splitlines()[0])
    assert record["codec"] == "DSD-BIN" and record["decode"] == "argmax" and record["steps"] <= 30
    with pytest.raises(DecodingError, match="acts deterministically.*received decode='median'"):
        load_sb3_policy(ckpt, decode="median")
    with pytest.raises(AgentCheckpointError, match="expected a complete dsd-bench-sb3 checkpoint"):
        read_agent_config(tmp_path)


def test_cli_rl_smoke(tmp_path, capsys):
    from dsd_bench.cli import main

    assert main(["rl", "--suite", "lighttrack", "--algo", "ppo", "--action", "raw", "--steps", "1024",
                 "--eval-episodes", "1", "--eval-every", "1024", "--max-steps", "20", "--net", "16",
                 "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "seed 0: success 0.0 %" in out or "seed 0: success 100.0 %" in out
    assert [r["steps"] for r in read_curve(tmp_path / "seed_0" / "curve.csv")] == [0, 1024]


def test_one_writer_per_seed_directory(tmp_path):
    from dsd_bench._io import exclusive_directory
    from dsd_bench.errors import DirectoryBusyError

    with exclusive_directory(tmp_path / "seed_0", "seed directory"):
        with pytest.raises(DirectoryBusyError, match="seed directory .*seed_0': another process is writing to it"):
            rl_mod.train_seed(tiny(), 0, tmp_path, progress=False)
