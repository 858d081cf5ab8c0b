"""SB3 checkpoints record the SHA-256 of their files (as the VLA's do) and are verified before anything is
unpickled; older ones without hashes load with a warning."""

import json
import pickle

import pytest

sb3 = pytest.importorskip("stable_baselines3")

from dsd_bench.baselines.rl import policy as rl_policy  # noqa: E402
from dsd_bench.baselines.rl.train import RLConfig  # noqa: E402
from dsd_bench.baselines.rl.env import RLTask, make_rl_env  # noqa: E402
from dsd_bench.baselines.rl.policy import (AgentCheckpointError, UnverifiedCheckpointWarning,  # noqa: E402
                                           verify_agent_checkpoint, write_agent_checkpoint)
from dsd_bench.baselines.vla.policy import CheckpointError, config_sha256  # noqa: E402
from dsd_bench.errors import DSDBenchError  # noqa: E402

LT = RLTask("lighttrack", max_steps=30)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """An untrained PPO agent's checkpoint (writing one needs no training)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    cfg = RLConfig(LT, algo="ppo", action="raw", steps=64, eval_every=64, eval_episodes=1, net=(8,),
                   hyper={"n_steps": 64, "batch_size": 32, "n_epochs": 1})
    norm = VecNormalize(DummyVecEnv([lambda: make_rl_env(LT, "raw")]), norm_obs=True, norm_reward=False)
    model = sb3.PPO("MlpPolicy", norm, seed=0, device="cpu", policy_kwargs={"net_arch": [8]}, n_steps=64,
                    batch_size=32, n_epochs=1)
    out = tmp_path_factory.mktemp("sb3") / "ckpt"
    write_agent_checkpoint(out, model, norm, {"run": cfg.to_json(), "seed": 0, "num_timesteps": 0})
    return out


def copy_of(checkpoint, tmp_path):
    import shutil

    shutil.copytree(checkpoint, tmp_path / "ckpt")
    return tmp_path / "ckpt"


def test_config_records_every_file_and_its_own_content(checkpoint):
    config = json.loads((checkpoint / "config.json").read_text())
    assert sorted(config["sha256"]) == ["config.json", "model.zip", "vecnormalize.pkl"]
    assert config["sha256"]["config.json"] == config_sha256(config)
    assert config["environment"]["packages"]["numpy"] and config["environment"]["packages"]["torch"]
    assert verify_agent_checkpoint(checkpoint) == config


def test_a_flipped_byte_in_model_zip_is_refused_before_loading(checkpoint, tmp_path, monkeypatch):
    ckpt = copy_of(checkpoint, tmp_path)
    data = bytearray((ckpt / "model.zip").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (ckpt / "model.zip").write_bytes(bytes(data))
    monkeypatch.setattr(pickle, "load", lambda *a, **k: pytest.fail("unpickled before the hashes were checked"))
    with pytest.raises(AgentCheckpointError, match=r"model.zip has SHA-256 [0-9a-f]{16}\.\.\., not [0-9a-f]{16}\.\.\. "
                                                   r"as recorded in config.json: the file was damaged, truncated"):
        rl_policy.SB3Policy(ckpt)


def test_a_truncated_vecnormalize_is_a_checkpoint_error(checkpoint, tmp_path):
    ckpt = copy_of(checkpoint, tmp_path)
    data = (ckpt / "vecnormalize.pkl").read_bytes()
    (ckpt / "vecnormalize.pkl").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="vecnormalize.pkl has SHA-256 .* damaged, truncated or replaced"):
        rl_policy.load_sb3_policy(ckpt)


def test_an_edited_config_is_refused(checkpoint, tmp_path):
    ckpt = copy_of(checkpoint, tmp_path)
    config = json.loads((ckpt / "config.json").read_text())
    (ckpt / "config.json").write_text(json.dumps({**config, "num_timesteps": 999}))
    with pytest.raises(AgentCheckpointError, match="config.json has SHA-256 .* edited or damaged"):
        verify_agent_checkpoint(ckpt)


def test_a_checkpoint_from_before_the_hashes_loads_with_a_warning(checkpoint, tmp_path):
    ckpt = copy_of(checkpoint, tmp_path)
    config = json.loads((ckpt / "config.json").read_text())
    del config["sha256"], config["environment"]
    (ckpt / "config.json").write_text(json.dumps(config))
    with pytest.warns(UnverifiedCheckpointWarning, match="records no SHA-256 of its files .* loading it unverified"):
        policy = rl_policy.load_sb3_policy(ckpt)
    assert policy.name == "sb3-ppo-raw"


def test_cli_run_on_a_corrupt_checkpoint_is_one_error_line(checkpoint, tmp_path, capsys):
    from dsd_bench.cli import main

    ckpt = copy_of(checkpoint, tmp_path)
    data = bytearray((ckpt / "model.zip").read_bytes())
    data[100] ^= 0x01
    (ckpt / "model.zip").write_bytes(bytes(data))
    capsys.readouterr()
    code = main(["run", "--suite", "lighttrack", "--policy", str(ckpt), "--episodes", "1", "--out",
                 str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: ") and "model.zip has SHA-256" in err[0]
    assert not (tmp_path / "run" / "run.json").exists()


def test_the_checkpoint_error_is_the_packages(checkpoint):
    assert issubclass(AgentCheckpointError, CheckpointError) and issubclass(AgentCheckpointError, DSDBenchError)
