"""The learned codecs FSQ, DSD-FSQ, VQ, DSD-VQ: layout, held-out round trips, DSD invariances, decoding,
JSON, determinism, target statistics, errors (tiny networks, few steps)."""

import numpy as np
import pytest

from dsd_bench.actions import DatasetStatistics, dsd_to_raw
from dsd_bench.codecs import LEARNED_DEFAULTS, codec_from_json, make_codec
from dsd_bench.errors import ArgumentTypeError
from dsd_bench.metrics.representation import cross_dataset_agreement, speed_invariance, speed_scaled, synthetic_datasets
from dsd_bench.metrics.tokenizer_metrics import reconstruction_error
from dsd_bench.tokenizers import DecodingError, check_decoding, is_ordinal

torch = pytest.importorskip("torch")

T = 10
TINY = dict(hidden=48, steps=200, batch_size=128, lr=1e-2)
NAMES = ("FSQ", "DSD-FSQ", "VQ", "DSD-VQ")


@pytest.fixture(scope="module")
def data():
    return synthetic_datasets(n_chunks=200, chunk_len=T, seed=0)


@pytest.fixture(scope="module")
def held_out():
    return synthetic_datasets(n_chunks=40, chunk_len=T, seed=1)


@pytest.fixture(scope="module")
def fitted(data):
    return {name: make_codec(name, chunk_len=T, **TINY).fit(data) for name in NAMES}


def test_tokens_vocabulary_and_token_roles(fitted, data):
    expect = {"FSQ": (8, 1000), "DSD-FSQ": (8, 1000), "VQ": (8, 256), "DSD-VQ": (8, 256)}
    assert {n: (c.tokens_per_chunk, c.vocab_size) for n, c in fitted.items()} == expect
    assert fitted["DSD-FSQ"].tokenizer.groups == ((0, 1, 2), (3, 4, 5, 6, 7, 8))   # s_pos, s_ori, g | directions
    assert fitted["DSD-FSQ"].tokenizer.n_latent == (4, 4) and fitted["DSD-VQ"].tokenizer.n_latent == (1, 1)
    assert fitted["FSQ"].tokenizer.groups is None
    for name, codec in fitted.items():
        assert codec.token_channels is None and not is_ordinal(codec)
        assert check_decoding("sample", codec) == "sample"
        with pytest.raises(DecodingError, match=rf"codec '{name}' has non-ordinal tokens"):
            check_decoding("median", codec)
        w = codec.loss_weights(data["bridge"][:3], dataset="bridge")
        assert w.shape == (3, 8) and (w == 1).all()
        tokens = codec.encode(data["viola"][:5], dataset="viola")
        assert tokens.dtype == np.int64 and tokens.min() >= 0 and tokens.max() < codec.vocab_size
    assert fitted["DSD-FSQ"].direction_token_mask.tolist() == [False] * 4 + [True] * 4
    assert fitted["DSD-VQ"].direction_token_mask.tolist() == [False] * 4 + [True] * 4
    assert fitted["FSQ"].direction_token_mask.all() and fitted["VQ"].direction_token_mask.all()


def test_round_trip_error_on_held_out_chunks(fitted, held_out):
    x = held_out["bridge"]
    still = 1000 * np.linalg.norm(x[..., :3], axis=-1).mean()   # decoding zero motion
    for name, codec in fitted.items():
        err = reconstruction_error(codec, x, "bridge")
        assert err["position_mm"] < 0.4 * still, (name, err)
        assert err["direction_deg"] < 25 and err["rotation_deg"] < 1.0 and err["gripper_flips"] < 0.06, (name, err)
        assert codec.decode(codec.encode(x, dataset="bridge"), dataset="bridge").shape == x.shape


def test_split_dsd_direction_tokens_ignore_speed_and_dataset_statistics(fitted, held_out):
    x = held_out["bridge"]
    for name in ("DSD-FSQ", "DSD-VQ"):
        codec = fitted[name]
        assert speed_invariance(codec, x, dataset="bridge")["mean"] == 1.0
        assert cross_dataset_agreement(codec, x, "bridge", "viola") == 1.0
        slow = codec.encode(speed_scaled(x, 0.5), dataset="bridge")
        ref = codec.encode(x, dataset="bridge")
        assert not np.array_equal(slow[:, :4], ref[:, :4])       # the scale tokens do see the speed
    for name in ("FSQ", "VQ"):
        assert speed_invariance(fitted[name], x, dataset="bridge")["mean"] < 0.5
        assert cross_dataset_agreement(fitted[name], x, "bridge", "viola") < 0.5


def test_unsplit_dsd_variant_encodes_the_whole_chunk(data):
    codec = make_codec("DSD-FSQ", chunk_len=T, split=False, **{**TINY, "steps": 20}).fit(data)
    assert codec.options["split"] is False and codec.tokenizer.groups is None
    assert codec.direction_token_mask.all() and codec.tokens_per_chunk == 8
    assert codec_from_json(codec.to_json()).options["split"] is False


def test_dsd_decode_clips_scales_and_renormalizes_directions(fitted, held_out):
    codec = fitted["DSD-VQ"]
    tokens = codec.encode(held_out["viola"][:10], dataset="viola")
    y = codec.tokenizer.decode(tokens)
    norms = np.linalg.norm(y[..., 3:6], axis=-1)
    assert not np.allclose(norms, 1.0)                        # the decoder's directions are not unit vectors
    y[..., :2] = np.clip(y[..., :2], -1, 1)                   # oracle: clip, denormalize, renormalize, convert
    d = codec.normalizers["*shared*"].denormalize(y, dataset="viola")
    for sl in (slice(3, 6), slice(6, 9)):
        d[..., sl] /= np.linalg.norm(d[..., sl], axis=-1, keepdims=True)
    assert np.allclose(codec.decode(tokens, dataset="viola"), dsd_to_raw(d), atol=1e-12)


def test_json_round_trip_reproduces_tokens_and_decodes(fitted, held_out, tmp_path):
    x = held_out["viola"][:8]
    for name, codec in fitted.items():
        path = tmp_path / f"{name}.json"
        codec.to_json(path)
        again = codec_from_json(path)
        assert again.options == codec.options and again.name == name
        tokens = codec.encode(x, dataset="viola")
        assert np.array_equal(again.encode(x, dataset="viola"), tokens), name
        assert np.array_equal(again.decode(tokens, dataset="bridge"), codec.decode(tokens, dataset="bridge")), name


def test_fit_is_deterministic_for_a_seed(fitted, data, held_out):
    x = held_out["bridge"]
    again = make_codec("DSD-VQ", chunk_len=T, **TINY).fit(data)
    assert np.array_equal(again.encode(x, dataset="bridge"), fitted["DSD-VQ"].encode(x, dataset="bridge"))
    other = make_codec("DSD-VQ", chunk_len=T, **{**TINY, "seed": 3, "steps": 20}).fit(data)
    first = "group0.encoder.0.weight"
    assert not np.array_equal(other.tokenizer.weights[first], fitted["DSD-VQ"].tokenizer.weights[first])


def test_raw_codecs_decode_with_the_target_statistics(fitted, data):
    codec = fitted["FSQ"]
    tokens = codec.encode(data["bridge"][:6], dataset="bridge")
    viola = DatasetStatistics.from_actions(data["viola"].reshape(-1, 7), "viola")
    assert np.array_equal(codec.decode(tokens, dataset=viola), codec.decode(tokens, dataset="viola"))
    assert not np.allclose(codec.decode(tokens, dataset="viola"), codec.decode(tokens, dataset="bridge"))


def test_defaults_are_the_documented_ones():
    assert LEARNED_DEFAULTS["FSQ"]["levels"] == [8, 5, 5, 5] and LEARNED_DEFAULTS["VQ"]["codebook_size"] == 256
    fsq, vq = make_codec("DSD-FSQ"), make_codec("VQ")
    assert fsq.options == {**LEARNED_DEFAULTS["FSQ"], "split": True}
    assert vq.options == {**LEARNED_DEFAULTS["VQ"], "split": False}
    assert (fsq.tokenizer.hidden, fsq.tokenizer.steps, vq.tokenizer.n_codebooks) == (256, 1500, 4)
    assert make_codec("FSQ[minmax]").bounds == (0.0, 1.0)


@pytest.mark.parametrize("make, match", [
    (lambda: make_codec("FSQ", codebook_size=16), r"FSQ: unknown options \['codebook_size'\]; expected some of "
                                                  r"\['batch_size', 'hidden', 'levels'"),
    (lambda: make_codec("BIN", steps=10), r"BIN: options \['steps'\] apply only to the learned codecs FSQ, VQ"),
    (lambda: make_codec("VQ", split=True), r"split: expected True or False \(True only for DSD codecs.*received "
                                           r"True for VQ"),
    (lambda: make_codec("DSD-VQ", split="yes"), r"split: expected True or False.*received 'yes' for DSD-VQ"),
    (lambda: make_codec("DSD-FSQ", n_latent=1), r"n_latent: a split DSD-FSQ gives half of its latent vectors to "
                                                r"the scales and half to the directions; expected an integer >= 2, "
                                                r"received 1"),
])
def test_errors(make, match):
    with pytest.raises(ArgumentTypeError, match=match):
        make()
