"""TrainConfig's BEAST options (n_ctrl, degree): recorded, defaults unchanged, refused for other codecs."""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from dsd_bench.baselines.vla import checkpoints as K  # noqa: E402
from dsd_bench.baselines.vla import config as C  # noqa: E402
from dsd_bench.baselines.vla import samples as S  # noqa: E402
from dsd_bench.baselines.vla import train as T  # noqa: E402
from dsd_bench.baselines.vla.policy import read_checkpoint  # noqa: E402
from dsd_bench.errors import OutOfRangeError, ShapeError  # noqa: E402

TINY = dict(chunk_len=8, horizon=4, obs="state", d_model=16, n_layers=1, n_heads=2, ff_mult=2, batch_size=8,
            steps=4, warmup_steps=1, val_every=4, save_every=4, val_samples=32, threads=1, trunk="mlp")


def _data():
    rng = np.random.default_rng(0)
    eps = []
    for e in range(4):
        a = np.zeros((12, 7))
        a[:, :3] = 0.004 * np.array([np.cos(e), np.sin(e), -0.5]) + rng.normal(0, 1e-4, (12, 3))
        a[:, 6] = np.where(np.arange(12) < 6, -1.0, 1.0)
        st = np.cumsum(np.concatenate([np.zeros((1, 7)), a]), 0).astype(np.float32)
        eps.append((a, st, "pick it", None))
    return S.samples_from_episodes(eps, 8, need_images=False), None


def test_defaults_change_nothing_and_the_options_reach_the_codec(tmp_path):
    assert C.TrainConfig().codec_options() == {} and C.TrainConfig(codec="BEAST").n_ctrl == 0
    assert C.TrainConfig(codec="BEAST", n_ctrl=6, degree=2).codec_options() == {"n_ctrl": 6, "degree": 2}
    T.train(C.TrainConfig(**TINY, codec="BEAST"), tmp_path / "default", demos=_data(), progress=False,
            log=lambda *a: 0)
    _, codec, config = read_checkpoint(tmp_path / "default")
    assert codec.options == {"n_ctrl": 8, "degree": 4} and config["n_positions"] == 56   # min(10, 8), min(4, 7)
    T.train(C.TrainConfig(**TINY, codec="DSD-BEAST", n_ctrl=5, degree=1), tmp_path / "low", demos=_data(),
            progress=False, log=lambda *a: 0)
    _, codec, config = read_checkpoint(tmp_path / "low")
    assert codec.options == {"n_ctrl": 5, "degree": 1} and config["n_positions"] == 45
    assert config["train"]["degree"] == 1 and config["train"]["n_ctrl"] == 5
    state = json.loads((tmp_path / "low" / K.TRAINER_FILE).read_text())
    assert state["config"]["degree"] == 1


def test_a_run_from_before_the_options_resumes(tmp_path):
    cfg = C.TrainConfig(**{**TINY, "steps": 8}, codec="BEAST")
    T.train(cfg, tmp_path, demos=_data(), progress=False, log=lambda *a: 0, stop_after=4)
    state = json.loads((tmp_path / K.TRAINER_FILE).read_text())
    for k in ("n_ctrl", "degree"):
        del state["config"][k]
    (tmp_path / K.TRAINER_FILE).write_text(json.dumps(state))
    assert T.train(cfg, tmp_path, demos=_data(), progress=False, log=lambda *a: 0)["finished"]


def test_errors(tmp_path):
    with pytest.raises(OutOfRangeError, match=r"n_ctrl, degree: expected n_ctrl >= 0 .* received -1 and -1"):
        C.TrainConfig(n_ctrl=-1)
    with pytest.raises(OutOfRangeError, match=r"n_ctrl, degree: expected .* received 0 and -2"):
        C.TrainConfig(degree=-2)
    with pytest.raises(OutOfRangeError, match=r"n_ctrl, degree: only the BEAST codecs have B-spline control points; "
                                              r"BIN takes the defaults \(n_ctrl 0, degree -1\), received \{'degree': 2\}"):
        T.train(C.TrainConfig(**TINY, codec="BIN", degree=2), tmp_path / "bin", demos=_data(), progress=False,
                log=lambda *a: 0)
    with pytest.raises(ShapeError, match=r"degree: expected degree < n_ctrl \(4\), received 4"):
        T.train(C.TrainConfig(**TINY, codec="BEAST", n_ctrl=4, degree=4), tmp_path / "deg", demos=_data(),
                progress=False, log=lambda *a: 0)


def test_the_cli_flags():
    import argparse

    from dsd_bench.cli.train import add_parser, config_from_args

    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    cfg = config_from_args(parser.parse_args(["train", "--suite", "libero-spatial", "--codec", "BEAST", "--out", "x",
                                              "--degree", "2", "--n-ctrl", "10"]))
    assert (cfg.degree, cfg.n_ctrl, cfg.codec_options()) == (2, 10, {"n_ctrl": 10, "degree": 2})
