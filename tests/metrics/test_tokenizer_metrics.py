"""Tokenizer metrics: reconstruction against hand-made perturbations, token usage, decode failures of hand-made
sequences, the probes, and the analyze rows and table (with learned codecs, tiny ones)."""

import argparse
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dsd_bench.actions import ActionLayout
from dsd_bench.cli.analyze import add_parser
from dsd_bench.codecs import make_codec
from dsd_bench.errors import DecodeError, OutOfRangeError, ShapeError, StatisticsError
from dsd_bench.metrics.representation import analyze, format_tokenizer_markdown, split_holdout, synthetic_datasets
from dsd_bench.metrics.tokenizer_metrics import (decode_failures, emitted_mask, latency_us, one_token_changed,
                                                 random_sequences, reconstruction_error, rotation_angles, token_usage)

T = 10


@pytest.fixture(scope="module")
def data():
    return synthetic_datasets(n_chunks=60, chunk_len=T, seed=2)


@pytest.fixture(scope="module")
def fast(data):
    return make_codec("FAST", chunk_len=T, vocab_size=300).fit(data)


class Lookup:
    """A codec stand-in: a chunk's token is its row; decoding returns a stored, perturbed copy."""

    family, vocab_size, layout = "BIN", 1000, ActionLayout()

    def __init__(self, decoded, fail_on=None):
        self.decoded, self.fail_on, self.calls = decoded, fail_on, 0

    def encode(self, x, dataset=None):
        return np.arange(len(x))[:, None]

    def decode(self, tokens, dataset=None, strict=True):
        self.calls += 1
        tokens = np.asarray(tokens)
        if self.fail_on is not None and (tokens == self.fail_on).any():
            raise DecodeError("contains the marker id")
        return None if self.decoded is None else self.decoded[tokens[:, 0]]


def test_reconstruction_error_of_hand_made_perturbations():
    rng = np.random.default_rng(0)
    x = np.zeros((20, T, 7))
    x[..., :3] = rng.normal(0, 0.01, (20, T, 3))
    x[..., 3:6] = rng.uniform(-0.3, 0.3, (20, T, 3))
    x[..., 6] = rng.choice([-1.0, 1.0], (20, T))
    y = x.copy()
    y[..., 0] += 0.001                                      # 1 mm along x at every step
    delta = Rotation.from_rotvec(rng.normal(size=(20 * T, 3)) * [1, 1, 1])
    delta = Rotation.from_rotvec(delta.as_rotvec() / np.linalg.norm(delta.as_rotvec(), axis=-1, keepdims=True) * 0.02)
    rot = Rotation.from_euler("ZYX", x[..., 3:6].reshape(-1, 3)[:, ::-1]) * delta   # R = Rz Ry Rx, then 0.02 rad
    y[..., 3:6] = rot.as_euler("ZYX").reshape(20, T, 3)[..., ::-1]
    y[..., 6] *= 0.9                                         # weaker, not flipped
    y[:3, 4, 6] = -x[:3, 4, 6] * 0.2                         # three flips
    err = reconstruction_error(Lookup(y), x)
    p, q = x[..., :3].reshape(-1, 3), y[..., :3].reshape(-1, 3)
    oracle = np.degrees(np.arctan2(np.linalg.norm(np.cross(p, q), axis=-1), (p * q).sum(-1)))
    assert err["position_mm"] == pytest.approx(1.0, rel=1e-9)
    assert err["direction_deg"] == pytest.approx(oracle.mean(), rel=1e-9)
    assert err["rotation_deg"] == pytest.approx(np.degrees(0.02), rel=1e-7)
    assert err["gripper_flips"] == pytest.approx(3 / (20 * T))


def test_rotation_angles_match_scipy_and_handle_no_rotation_and_no_gripper():
    rng = np.random.default_rng(1)
    a = np.concatenate([rng.normal(0, 1, (500, 3)), rng.uniform(-1.5, 1.5, (500, 3)), np.ones((500, 1))], -1)
    b = a.copy()
    b[:, 3:6] = rng.uniform(-3, 3, (500, 3))
    ra, rb = (Rotation.from_euler("ZYX", v[:, 3:6][:, ::-1]) for v in (a, b))
    assert np.allclose(rotation_angles(a, b, ActionLayout())[:, 0], np.degrees((ra.inv() * rb).magnitude()), atol=1e-9)
    bare = Lookup(np.zeros((2, T, 3)))
    bare.layout = ActionLayout(rotation="none", gripper=False)
    err = reconstruction_error(bare, np.full((2, T, 3), 0.01))
    assert err["rotation_deg"] is None and err["gripper_flips"] is None and err["position_mm"] > 0


def test_token_usage_and_emitted_positions(fast, data):
    usage = token_usage(make_codec("BIN", chunk_len=1), np.array([[0, 0, 0, 0, 1, 1, 2, 3]]))
    assert usage == {"mean_tokens": 8.0, "utilization": 4 / 256, "entropy_bits": 1.75}
    tokens = fast.encode(data["bridge"], dataset="bridge")
    mask = emitted_mask(fast, tokens)
    for row, m in zip(tokens, mask):                           # oracle: up to and including the first <eos>
        end = row.tolist().index(1)
        assert m.tolist() == [True] * (end + 1) + [False] * (len(row) - end - 1)
    u = token_usage(fast, tokens)
    assert u["mean_tokens"] == pytest.approx(mask.sum(1).mean())
    ids = tokens[mask]
    assert u["utilization"] == len(np.unique(ids)) / fast.vocab_size
    with pytest.raises(ShapeError, match=r"tokens: expected \(N, L\) token sequences, received shape \(3,\)"):
        token_usage(fast, np.zeros(3, int))


def test_decode_failures_isolate_exactly_the_bad_sequences():
    rows = np.random.default_rng(3).integers(0, 10, (300, 3))
    codec = Lookup(None, fail_on=7)
    assert np.array_equal(decode_failures(codec, rows), (rows == 7).any(1))
    assert decode_failures(codec, rows.reshape(3, 100, 3)).shape == (3, 100)
    clean = Lookup(None, fail_on=7)
    decode_failures(clean, rows[(rows != 7).all(1)])
    assert clean.calls == 1                                  # a batch that decodes costs one call
    assert decode_failures(codec, np.zeros((0, 3), int)).shape == (0,)


def test_decode_failure_rates_of_hand_made_fast_sequences(fast, data):
    tokens = fast.encode(data["bridge"][:10], dataset="bridge")
    bad = tokens.copy()
    bad[[1, 4, 5, 8], 0] = 1                                  # <eos> first: no coefficients
    lengths = fast.tokenizer.sequence_lengths(tokens)
    bad[2, lengths[2] - 1:] = 0                               # the last id dropped: too few coefficients
    assert decode_failures(fast, tokens, "bridge").mean() == 0.0
    assert decode_failures(fast, bad, "bridge").nonzero()[0].tolist() == [1, 2, 4, 5, 8]
    bin_ = make_codec("DSD-BIN", chunk_len=T).fit(data)
    assert decode_failures(bin_, random_sequences(bin_, 200, np.random.default_rng(0))).mean() == 0.0


def test_probes(fast, data):
    rng = np.random.default_rng(4)
    r = random_sequences(fast, 50, rng)
    assert r.shape == (50, T * 7 + 1) and r.min() >= 0 and r.max() < fast.vocab_size
    assert np.array_equal(random_sequences(fast, 50, np.random.default_rng(4)), r)
    tokens = fast.encode(data["bridge"], dataset="bridge")
    changed = one_token_changed(fast, tokens, rng)
    diff = changed != tokens
    assert (diff.sum(1) == 1).all() and not (diff & ~emitted_mask(fast, tokens)).any()
    assert changed.min() >= 0 and changed.max() < fast.vocab_size
    tiny = make_codec("BIN", chunk_len=1, n_bins=3, layout=ActionLayout(rotation="none", gripper=False))
    tiny.fit({"a": np.zeros((2, 1, 3))})
    start = np.zeros((3000, 3), int)
    out = one_token_changed(tiny, start, rng)
    assert set(np.unique(out[out != 0]).tolist()) == {1, 2}      # every other id, never the same one
    assert set(np.nonzero(out)[1].tolist()) == {0, 1, 2}         # every position
    with pytest.raises(ShapeError, match=r"expected \(N, L\) token sequences, received shape \(2, 3, 4\)"):
        one_token_changed(tiny, np.zeros((2, 3, 4), int), rng)
    assert set(latency_us(fast, data["bridge"][0], "bridge", repeats=2)) == {"encode_us", "decode_us"}


def test_split_holdout():
    fit, held = split_holdout({"a": np.arange(10)[:, None, None], "b": np.arange(5)[:, None, None]}, 0.2)
    assert fit["a"][:, 0, 0].tolist() == list(range(8)) and held["a"][:, 0, 0].tolist() == [8, 9]
    assert held["b"][:, 0, 0].tolist() == [4]
    fit, held = split_holdout({"a": np.zeros((3, 1, 1))}, 0)
    assert fit["a"] is held["a"]
    for bad in (1.0, -0.1, True, "0.2"):
        with pytest.raises(OutOfRangeError, match=r"holdout: expected a fraction in \[0, 1\), received"):
            split_holdout({"a": np.zeros((3, 1, 1))}, bad)
    with pytest.raises(StatisticsError, match=r"data\['a'\]: holdout=0.2 of 2 chunks leaves 0 to evaluate and 2 to "
                                              r"fit; expected at least one of each"):
        split_holdout({"a": np.zeros((2, 1, 1))}, 0.2)


def test_analyze_rows_with_learned_codecs(data):
    pytest.importorskip("torch")
    tiny = dict(hidden=16, steps=30, batch_size=64)
    rows = analyze(["DSD-BIN", "FAST", "DSD-FSQ", "VQ"], data=data, n_random=200, latency=False,
                   codec_options={"FAST": {"vocab_size": 300}, "DSD-FSQ": tiny, "VQ": tiny})
    by = {r["codec"]: r for r in rows}
    assert by["DSD-FSQ"]["n_fit"] == {"bridge": 48, "viola": 48} and by["DSD-FSQ"]["n_eval"] == 12
    assert by["DSD-FSQ"]["speed_invariance"] == 1.0 and by["DSD-FSQ"]["cross_dataset_agreement"] == 1.0
    for name in ("DSD-BIN", "DSD-FSQ", "VQ"):        # dense code spaces: every sequence decodes
        assert by[name]["decode_failure_random"] == 0.0 and by[name]["decode_failure_one_token"] == 0.0
    assert by["FAST"]["decode_failure_random"] > 0.9 and by["FAST"]["mean_tokens"] < by["FAST"]["tokens_per_chunk"]
    assert by["VQ"]["compression"] == T * 7 / 8 and by["DSD-BIN"]["compression"] == 7 / 9
    assert by["VQ"]["encode_us"] is None and 0 < by["VQ"]["utilization"] <= 1
    md = format_tokenizer_markdown(rows)
    assert md.count("\n") == 5 and "| VQ | 8 | 8.8 | 256 |" in md and "| DSD-BIN | 90 | 0.8 | 256 | " in md
    assert f"| FAST | {by['FAST']['mean_tokens']:.1f} (<= 71) |" in md


def run_cli(argv):
    parser = argparse.ArgumentParser(prog="dsd-bench")
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_holdout(tmp_path, capsys):
    out = tmp_path / "o"
    assert run_cli(["analyze", "--codecs", "BIN", "--n-chunks", "20", "--chunk-len", "6", "--holdout", "0",
                    "--out", str(out)]) == 0
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["holdout"] == 0 and doc["rows"][0]["n_eval"] == 20
    text = (out / "analysis.md").read_text()
    assert "measured on A's 20 chunks, the fitted ones (holdout 0)" in text and "| BIN | 42 | 1.0 | 256 |" in text
    with pytest.raises(SystemExit):
        run_cli(["analyze", "--holdout", "1.5"])
    assert "expected a fraction in [0, 1), received 1.5" in capsys.readouterr().err
