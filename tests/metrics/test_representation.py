"""Problems 1-3 diagnostics: speed scaling, DSD speed invariance, agreement, distortion, analyze CLI."""

import argparse
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dsd_bench.cli.analyze import add_parser, load_chunks
from dsd_bench.codecs import make_codec
from dsd_bench.errors import StatisticsError, UnknownNameError
from dsd_bench.metrics.representation import (analyze, cross_dataset_agreement, direction_distortion,
                                              format_markdown, speed_invariance, speed_scaled, synthetic_datasets)

T = 10


@pytest.fixture(scope="module")
def data():
    return synthetic_datasets(n_chunks=60, chunk_len=T, seed=1)


@pytest.fixture(scope="module")
def codecs(data):
    return {n: make_codec(n, chunk_len=T).fit(data) for n in ("BIN", "DSD-BIN", "BEAST", "DSD-BEAST")}


def test_speed_scaled_scales_translation_and_rotation_angle_about_the_same_axis(data):
    x = data["bridge"][:5]
    y = speed_scaled(x, 1.5)
    assert np.allclose(y[..., :3], 1.5 * x[..., :3]) and np.array_equal(y[..., 6], x[..., 6])
    rv = Rotation.from_euler("ZYX", x[..., 3:6].reshape(-1, 3)[:, ::-1]).as_rotvec()  # oracle: R = Rz Ry Rx
    rv2 = Rotation.from_euler("ZYX", y[..., 3:6].reshape(-1, 3)[:, ::-1]).as_rotvec()
    assert np.allclose(rv2, 1.5 * rv, atol=1e-10)


def test_dsd_direction_tokens_are_speed_invariant_and_bin_tokens_are_not(data, codecs):
    for name in ("DSD-BIN", "DSD-BEAST"):
        res = speed_invariance(codecs[name], data["bridge"], dataset="bridge")
        assert all(v == 1.0 for v in res["per_factor"].values()), (name, res)
    for name in ("BIN", "BEAST"):
        res = speed_invariance(codecs[name], data["bridge"], dataset="bridge")
        assert res["per_factor"][1.0] == 1.0 and res["mean"] < 0.3, (name, res)


def test_cross_dataset_agreement(data, codecs):
    x = data["bridge"]
    assert cross_dataset_agreement(codecs["DSD-BIN"], x, "bridge", "viola") == 1.0
    assert cross_dataset_agreement(codecs["BIN"], x, "bridge", "viola") < 0.5
    same = make_codec("BIN", chunk_len=T).fit({"a": x, "b": x.copy()})  # identical statistics: oracle 1.0
    assert cross_dataset_agreement(same, x, "a", "b") == 1.0


def test_hand_made_sign_flip_gives_180_degrees():
    rng = np.random.default_rng(0)
    a = np.zeros((50, T, 7))
    a[..., 0] = rng.uniform(0, 0.02, (50, T))      # dataset A only moves +x
    b = np.zeros((50, T, 7))
    b[..., 0] = rng.uniform(-0.02, 0.02, (50, T))  # dataset B is centred on 0
    codec = make_codec("BIN", chunk_len=T).fit({"a": a, "b": b})
    probe = np.zeros((1, T, 7))
    probe[..., 0] = 0.004                           # +x, below A's midpoint: normalizes negative
    res = direction_distortion(codec, probe, "a", "b")
    assert res["mean_deg"] == pytest.approx(180.0) and res["n"] == T
    assert direction_distortion(codec, probe, "a", "a")["p95_deg"] == pytest.approx(0.0)
    dsd = make_codec("DSD-BIN", chunk_len=T).fit({"a": a, "b": b})
    assert direction_distortion(dsd, probe, "a", "b")["p95_deg"] < 0.5


def test_direction_distortion_dsd_small_bin_large(data, codecs):
    x = data["bridge"]
    dsd = direction_distortion(codecs["DSD-BIN"], x, "bridge", "viola")
    raw = direction_distortion(codecs["BIN"], x, "bridge", "viola")
    assert dsd["p95_deg"] < 1.0 < 10.0 < raw["mean_deg"]
    with pytest.raises(StatisticsError, match="no step has a translation of norm >= 1e-09"):
        direction_distortion(codecs["BIN"], np.zeros((1, T, 7)), "bridge", "viola")


def test_analyze_rows_and_markdown(data):
    rows = analyze(["BIN", "DSD-BIN", "DSD-FAST"], data=data)
    assert [r["codec"] for r in rows] == ["BIN", "DSD-BIN", "DSD-FAST"]
    assert rows[1]["speed_invariance"] == 1.0 and rows[1]["cross_dataset_agreement"] == 1.0
    assert rows[0]["speed_invariance"] < rows[1]["speed_invariance"]
    md = format_markdown(rows)
    assert md.count("\n") == 4 and "| DSD-BIN | 90 | 256 | 1.000 | 1.000 |" in md
    with pytest.raises(StatisticsError, match=r"expected at least two datasets, received \['bridge'\]"):
        analyze(["BIN"], data={"bridge": data["bridge"]})


def run_cli(argv):
    parser = argparse.ArgumentParser(prog="dsd-bench")
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_writes_markdown_and_json(tmp_path, capsys):
    out = tmp_path / "out"
    assert run_cli(["analyze", "--codecs", "BIN", "DSD-BIN", "--n-chunks", "30", "--chunk-len", "8",
                    "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "| BIN |" in printed and "| DSD-BIN |" in printed
    rows = json.loads((out / "analysis.json").read_text())["rows"]
    assert [r["codec"] for r in rows] == ["BIN", "DSD-BIN"]
    assert "| DSD-BIN | 72 |" in (out / "analysis.md").read_text()


def test_cli_reads_npz_data(tmp_path, data):
    path = tmp_path / "chunks.npz"
    np.savez(path, other=data["viola"][:5], bridge=data["bridge"], viola=data["viola"])
    assert list(load_chunks(path, ["viola", "bridge"])) == ["viola", "bridge"]
    with pytest.raises(UnknownNameError, match=r"\['oxe'\] are not in"):
        load_chunks(path, ["oxe", "bridge"])
    assert run_cli(["analyze", "--codecs", "DSD-BEAST", "--data", str(path), "--datasets", "bridge", "viola",
                    "--out", str(tmp_path / "o")]) == 0
    assert json.loads((tmp_path / "o" / "analysis.json").read_text())["rows"][0]["datasets"] == ["bridge", "viola"]
