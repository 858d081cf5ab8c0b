"""--state-clip none|range: a setting of RunConfig (run.json and the hash only when range; the command parses back),
refused for policies that are not checkpoints; the reference policy clips its state input to the training demos'
range (checked against the unclipped policy fed the clipped state by hand)."""

from __future__ import annotations

import dataclasses
import json
import shlex
import shutil

import numpy as np
import pytest

from dsd_bench.errors import ArgumentTypeError, UnknownNameError
from dsd_bench.harness.config import RunConfig
from dsd_bench.harness.records import settings_hash


def test_the_default_writes_nothing_and_keeps_every_old_hash():
    plain = RunConfig("libero-goal", "scripted", episodes=2, tasks=[3])
    none = RunConfig("libero-goal", "scripted", episodes=2, tasks=[3], state_clip="none")
    assert "state_clip" not in plain.to_dict() and none == plain
    assert plain.settings_hash() == settings_hash({k: v for k, v in plain.to_dict().items()})


def test_range_is_recorded_hashed_and_parses_back(tmp_path):
    from dsd_bench.cli import build_parser
    from dsd_bench.cli.run import config_from_args

    config = RunConfig("libero-goal", str(tmp_path), episodes=1, tasks=[7], state_clip="range")
    assert config.to_dict()["state_clip"] == "range"
    assert config.settings_hash() != RunConfig("libero-goal", str(tmp_path), episodes=1, tasks=[7]).settings_hash()
    assert RunConfig.from_dict(config.to_dict()) == config
    command = config.to_command(out=tmp_path / "o")
    assert command.endswith("--state-clip range --out " + shlex.quote(str(tmp_path / "o")))
    assert config_from_args(build_parser().parse_args(shlex.split(command)[1:])) == config


@pytest.mark.parametrize("policy, error, match", [
    ("scripted", ArgumentTypeError, r"^state_clip: 'range' clips a checkpoint's state input to its training demos' "
                                    r"range, and policy 'scripted' is not a checkpoint directory; expected "
                                    r"state_clip='none' \(or --policy CHECKPOINT_DIR\)$"),
    ("ws://localhost:1", ArgumentTypeError, r"policy 'ws://localhost:1' is not a checkpoint directory"),
])
def test_range_is_refused_for_a_policy_that_is_not_a_checkpoint(policy, error, match):
    with pytest.raises(error, match=match):
        RunConfig("libero-goal", policy, episodes=1, state_clip="range").load_policy()


def test_an_unknown_clip_is_one_line():
    with pytest.raises(UnknownNameError, match=r"^state_clip: expected one of \['none', 'range'\], received 'q99'$"):
        RunConfig("libero-goal", "scripted", episodes=1, state_clip="q99")


def test_the_cli_refuses_an_unknown_clip(capsys):
    from dsd_bench.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--suite", "libero-goal", "--policy", "scripted", "--state-clip", "q99"])
    assert "invalid choice: 'q99' (choose from 'none', 'range')" in capsys.readouterr().err


# -- the reference policy (a toy LIBERO-style checkpoint of the robustness_smoke fixture) -----------------------------


@pytest.fixture(scope="module")
def checkpoint(robustness_smoke):
    return robustness_smoke[1] / "libero" / "checkpoints" / "goal" / "BIN" / "seed0"


def test_a_clipped_policy_sees_the_state_clipped_to_the_training_range(checkpoint):
    from dsd_bench.baselines.vla.policy import load_checkpoint_policy, training_state_range

    plain = load_checkpoint_policy(checkpoint)
    clipped = load_checkpoint_policy(checkpoint, state_clip="range")
    assert plain.state_keys == ("state", "objects") and clipped.state_clip == "range"
    low, high = training_state_range(checkpoint, plain.config["state_dim"])
    stats = json.loads((checkpoint / "dataset_statistics.json").read_text())
    proprio = [b["proprio"] for b in stats.values()]
    np.testing.assert_array_equal(low, np.min([p["min"] for p in proprio], axis=0).astype(np.float32))
    rng = np.random.default_rng(0)
    inside = low + (high - low) * rng.random(low.shape)
    outside = inside + np.where(rng.random(low.shape) < 0.5, -1.0, 1.0) * (5.0 + rng.random(low.shape))
    by_hand = np.clip(outside, low, high)
    assert not np.allclose(by_hand, outside)
    obs = lambda s: {"instruction": "x", "state": s[:7].astype(np.float32), "objects": s[7:].astype(np.float32)}  # noqa: E731
    np.testing.assert_array_equal(clipped.predict_logits([obs(outside)]), plain.predict_logits([obs(by_hand)]))
    np.testing.assert_array_equal(clipped.predict_logits([obs(inside)]), plain.predict_logits([obs(inside)]))
    assert not np.array_equal(plain.predict_logits([obs(outside)]), plain.predict_logits([obs(by_hand)]))


def test_a_checkpoint_without_the_state_range_is_refused(checkpoint, tmp_path):
    from dsd_bench.baselines.vla.policy import CheckpointError, training_state_range

    shutil.copy(checkpoint / "dataset_statistics.json", tmp_path / "dataset_statistics.json")
    stats = json.loads((tmp_path / "dataset_statistics.json").read_text())
    for block in stats.values():
        block.pop("proprio")
    (tmp_path / "dataset_statistics.json").write_text(json.dumps(stats))
    with pytest.raises(CheckpointError, match=r"^state_clip='range': checkpoint .*: dataset_statistics\.json holds no "
                                              r"proprio min/max of 67 channels \(found \[\]\); expected the training"):
        training_state_range(tmp_path, 67)


def test_an_image_policy_has_no_state_to_clip(checkpoint):
    from dsd_bench.baselines.vla.policy import VLAPolicy, read_checkpoint
    from dsd_bench.errors import ShapeError

    model, codec, config = read_checkpoint(checkpoint)
    model.cfg = dataclasses.replace(model.cfg, obs="image")
    with pytest.raises(ShapeError, match=r"^state_clip='range': this policy sees 'image' observations, no state "
                                         r"input to clip; expected state_clip='none'$"):
        VLAPolicy(model, codec, config, state_clip="range", state_range=(np.zeros(3), np.ones(3)))


def test_range_without_the_range_is_refused(checkpoint):
    from dsd_bench.baselines.vla.policy import VLAPolicy, read_checkpoint
    from dsd_bench.errors import ShapeError

    model, codec, config = read_checkpoint(checkpoint)
    with pytest.raises(ShapeError, match=r"^state_clip='range': expected state_range=\(low, high\), the training "
                                         r"demos' per-channel state range \(training_state_range\), received NoneType$"):
        VLAPolicy(model, codec, config, state_clip="range")
