"""Codecs: token counts, hand-computed token oracles, target-specific decoding, loss weights, JSON, raw bounds,
errors."""

import json

import numpy as np
import pytest
from scipy.interpolate import BSpline

from dsd_bench.actions import ActionLayout, DatasetStatistics
from dsd_bench.codecs import CODEC_NAMES, codec_from_json, is_codec_name, make_codec, parse_codec_name
from dsd_bench.errors import (ArgumentTypeError, DecodeError, NonFiniteError, NotFittedError, OutOfRangeError,
                              ShapeError, StatisticsError, TokenError, UnknownNameError)
from dsd_bench.tokenizers.bspline import clamped_knots

T = 20


def make_chunks(rng, n, speed, offset=0.0, t=T):
    a = rng.normal(0, speed, (n, t, 7))
    a[..., :3] += offset
    a[..., 3:6] *= 5
    a[..., 6] = np.where(rng.random((n, t)) < 0.5, -1.0, 1.0)
    return a


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    return {"bridge": make_chunks(rng, 40, 0.01, 0.004), "viola": make_chunks(rng, 40, 0.03, -0.01)}


# the codecs without training (the learned FSQ / VQ ones are tested in tests/test_learned_codecs.py)
FIXED = ("BIN", "DSD-BIN", "BEAST", "DSD-BEAST", "FAST", "DSD-FAST")


@pytest.fixture(scope="module")
def fitted(data):
    return {name: make_codec(name, chunk_len=T).fit(data) for name in FIXED}


def test_tokens_per_chunk_and_vocab_at_t20(fitted):
    got = {n: c.tokens_per_chunk for n, c in fitted.items()}
    assert got == {"BIN": 140, "DSD-BIN": 180, "BEAST": 70, "DSD-BEAST": 90, "FAST": 141, "DSD-FAST": 181}
    assert all(fitted[n].vocab_size == 256 for n in ("BIN", "DSD-BIN", "BEAST", "DSD-BEAST"))
    for name, codec in fitted.items():
        tokens = codec.encode(np.zeros((3, T, 7)) + 0.001, dataset="bridge")
        assert tokens.shape == (3, codec.tokens_per_chunk) and tokens.dtype == np.int64
        assert tokens.min() >= 0 and tokens.max() < codec.vocab_size


def test_translation_only_layout():
    lay = ActionLayout(rotation="none")
    rng = np.random.default_rng(1)
    x = rng.normal(0, 0.01, (10, 5, 4))
    x[..., 3] = 1.0
    assert make_codec("BIN", chunk_len=5, layout=lay).fit({"a": x}).encode(x).shape == (10, 20)
    codec = make_codec("DSD-BEAST", chunk_len=5, layout=lay).fit({"a": x})
    assert codec.tokens_per_chunk == 25 and codec.decode(codec.encode(x)).shape == x.shape


def test_bin_tokens_match_hand_computed_openvla_oracle(data, fitted):
    x = data["viola"]
    flat = x.reshape(-1, 7)
    q01, q99 = np.quantile(flat, 0.01, 0), np.quantile(flat, 0.99, 0)
    y = np.clip(2 * (x - q01) / (q99 - q01 + 1e-8) - 1, -1, 1)
    expect = np.clip(np.floor((y + 1) * 128), 0, 255)
    g = np.floor((x[..., 6] + 1 + 1 / 255) / (2 / 255))  # gripper: centres at -1 and +1
    expect[..., 6] = np.clip(g, 0, 255)
    assert np.array_equal(fitted["BIN"].encode(x, dataset="viola"), expect.reshape(40, -1))


def test_dsd_bin_tokens_match_hand_computed_oracle(data, fitted):
    x = data["bridge"]
    p = x[..., :3]
    s = np.linalg.norm(p, axis=-1)
    high = max(np.quantile(np.linalg.norm(d[..., :3], axis=-1), 0.99) for d in data.values())
    tok = fitted["DSD-BIN"].encode(x, dataset="bridge").reshape(40, T, 9)
    s_tok = np.clip(np.floor((np.clip(2 * s / high - 1, -1, 1) + 1) * 128), 0, 255)
    n_tok = np.clip(np.floor((p / s[..., None] + 1) * 128), 0, 255)
    assert np.array_equal(tok[..., 0], s_tok)
    assert np.array_equal(tok[..., 3:6], n_tok)


def test_round_trips(data, fitted):
    x = data["bridge"]
    for name in ("BIN", "DSD-BIN"):
        back = fitted[name].decode(fitted[name].encode(x, dataset="bridge"), dataset="bridge")
        assert np.array_equal(back[..., 6], x[..., 6])  # binary gripper decodes exactly
        inside = np.abs(x[..., :3]) < 0.01
        assert np.abs(back[..., :3] - x[..., :3])[inside].max() < 0.003
    for name in ("BEAST", "DSD-BEAST", "FAST", "DSD-FAST"):
        back = fitted[name].decode(fitted[name].encode(x, dataset="bridge"), dataset="bridge")
        assert back.shape == x.shape and np.isfinite(back).all()


def test_same_physical_action_gets_the_same_dsd_tokens_under_both_datasets(data, fitted):
    x = data["bridge"]
    for name in ("DSD-BIN", "DSD-BEAST"):
        assert np.array_equal(fitted[name].encode(x, dataset="bridge"), fitted[name].encode(x, dataset="viola"))
    assert not np.array_equal(fitted["BIN"].encode(x, dataset="bridge"), fitted["BIN"].encode(x, dataset="viola"))


def test_target_specific_decoding_uses_the_target_statistics(data, fitted):
    codec = fitted["BIN"]
    tokens = codec.encode(data["bridge"], dataset="bridge")
    viola = DatasetStatistics.from_actions(data["viola"].reshape(-1, 7), "viola")
    assert np.array_equal(codec.decode(tokens, dataset=viola), codec.decode(tokens, dataset="viola"))
    assert not np.allclose(codec.decode(tokens, dataset="viola"), codec.decode(tokens, dataset="bridge"))


def test_per_dataset_dsd_and_add_dataset(data):
    codec = make_codec("DSD-BIN", chunk_len=T, shared=False).fit(data)
    x = data["bridge"][:4]
    a, b = codec.encode(x, dataset="bridge"), codec.encode(x, dataset="viola")
    d = codec.direction_token_mask
    assert np.array_equal(a[:, d], b[:, d]) and not np.array_equal(a[:, ~d], b[:, ~d])
    rng = np.random.default_rng(5)
    codec.add_dataset(DatasetStatistics.from_actions(make_chunks(rng, 5, 0.02).reshape(-1, 7), "new"))
    assert codec.decode(a, dataset="new").shape == x.shape


def test_save_load_reproduces_identical_tokens(data, fitted, tmp_path):
    x = data["viola"][:10]
    for name, codec in fitted.items():
        again = codec_from_json(codec.to_json())
        tokens = codec.encode(x, dataset="viola")
        assert np.array_equal(again.encode(x, dataset="viola"), tokens), name
        assert np.array_equal(again.decode(tokens, dataset="bridge"), codec.decode(tokens, dataset="bridge")), name
    path = tmp_path / "codec.json"
    fitted["DSD-BEAST"].to_json(path)
    assert np.array_equal(codec_from_json(path).encode(x, dataset="viola"), fitted["DSD-BEAST"].encode(x, dataset="viola"))
    assert json.loads(path.read_text())["name"] == "DSD-BEAST"


def test_direction_token_masks(fitted):
    dsd = fitted["DSD-BIN"].direction_token_mask.reshape(T, 9)
    assert (dsd[:, 3:] & ~dsd[:, :3].any()).all() and not dsd[:, :3].any()
    raw = fitted["BIN"].direction_token_mask.reshape(T, 7)
    assert raw[:, :6].all() and not raw[:, 6].any()
    beast = fitted["DSD-BEAST"].direction_token_mask.reshape(10, 9)
    assert beast[:, 3:].all() and not beast[:, :3].any()


# --- loss weights -------------------------------------------------------------------------------

def hand_chunk(codec, frac_pos, frac_ori):
    """One chunk whose step t moves frac_pos[t] of the s_pos range along x and rotates frac_ori[t] about z."""
    norm = codec.normalizers["*shared*"]
    c = np.zeros((1, T, 7))
    c[0, :, 0] = np.asarray(frac_pos) * norm.high[0]
    c[0, :, 5] = np.asarray(frac_ori) * norm.high[1]
    c[0, :, 6] = 1.0
    return c


def test_dsd_bin_loss_weights_on_a_hand_made_chunk(fitted):
    codec = fitted["DSD-BIN"]
    frac_pos = np.where(np.arange(T) % 2 == 0, 0.0, 0.3)
    frac_pos[1] = 0.004   # below tau = 0.5 %
    frac_pos[3] = 0.006   # above
    frac_ori = np.where(np.arange(T) < 5, 0.001, 0.5)
    w = codec.loss_weights(hand_chunk(codec, frac_pos, frac_ori), tau=0.005, w_min=0.1).reshape(T, 9)
    expect = np.ones((T, 9))
    expect[:, 3:6] = np.where(frac_pos < 0.005, 0.1, 1.0)[:, None]
    expect[:, 6:9] = np.where(frac_ori < 0.005, 0.1, 1.0)[:, None]
    assert np.array_equal(w, expect)
    assert w.shape[0] * w.shape[1] == codec.tokens_per_chunk


def test_dsd_beast_loss_weights_are_the_basis_weighted_mean_of_step_weights(fitted):
    codec = fitted["DSD-BEAST"]
    frac_pos = np.where(np.arange(T) < 10, 0.0, 0.5)
    w = codec.loss_weights(hand_chunk(codec, frac_pos, np.full(T, 0.5)), w_min=0.1).reshape(10, 9)
    basis = BSpline.design_matrix(np.linspace(0, 1, T), clamped_knots(10, 4), 4).toarray()  # oracle
    step = np.where(frac_pos < 0.005, 0.1, 1.0)
    expect = basis.T @ step / basis.sum(0)
    assert np.allclose(w[:, 3:6], expect[:, None])
    assert w[0, 3] == pytest.approx(0.1) and w[-1, 3] == pytest.approx(1.0)
    assert np.array_equal(w[:, :3], np.ones((10, 3))) and np.allclose(w[:, 6:], 1.0)


def test_raw_and_fast_codecs_have_unit_weights(data, fitted):
    for name in ("BIN", "BEAST", "FAST", "DSD-FAST"):
        w = fitted[name].loss_weights(data["bridge"][:2], dataset="bridge")
        assert w.shape == (2, fitted[name].tokens_per_chunk) and (w == 1).all()


# --- decoding near-zero directions -----------------------------------------------------------------

def test_null_direction_falls_back_to_e3_only_at_zero_scale(fitted):
    codec = fitted["DSD-BEAST"]
    y = np.zeros((2, T, 9))
    y[..., 3:9] = 0.5
    y[..., 0] = 0.2
    y[0, 3, 3:6] = 0.0
    y[0, 3, 0] = -1.0            # zero scale and no direction: e3, no motion
    codec._fix_null_directions(y, strict=True)
    assert y[0, 3, 3:6].tolist() == [0, 0, 1] and y[0, 3, 0] == -1
    y[1, 7, 6:9] = 0.0           # rotation axis lost while the angle is not negligible
    with pytest.raises(DecodeError, match=r"1 decoded n_ori directions have norm < 1e-06.*\[\(1, 7\)\]"):
        codec._fix_null_directions(y.copy(), strict=True)
    with pytest.warns(RuntimeWarning, match="zeroed those motions"):
        codec._fix_null_directions(y, strict=False)
    assert y[1, 7, 1] == -1 and y[1, 7, 6:9].tolist() == [0, 0, 1]


# --- errors ----------------------------------------------------------------------------------------

def test_errors(data, fitted):
    with pytest.raises(UnknownNameError, match=r"codec name: expected one of \('BIN'.*received 'BINS'"):
        make_codec("BINS")
    with pytest.raises(NotFittedError, match="call fit"):
        make_codec("DSD-BIN").encode(data["bridge"])
    codec = fitted["BIN"]
    with pytest.raises(ShapeError, match=r"raw_chunk: expected an array shaped \(\.\.\., 20, 7\).*\(2, 19, 7\)"):
        codec.encode(np.zeros((2, 19, 7)), dataset="bridge")
    with pytest.raises(ShapeError, match=r"\(\.\.\., 20, 7\).*received shape \(2, 20, 6\)"):
        codec.encode(np.zeros((2, 20, 6)), dataset="bridge")
    bad = np.zeros((1, T, 7))
    bad[0, 4, 2] = np.nan
    with pytest.raises(NonFiniteError, match=r"first at index \(0, 4, 2\)"):
        codec.encode(bad, dataset="bridge")
    with pytest.raises(TokenError, match=r"expected ids in \[0, 256\), received 1 outside it at \(0, 5\)=256"):
        codec.decode(np.array([[0] * 5 + [256] + [0] * 134]), dataset="bridge")
    with pytest.raises(TokenError, match=r"\(\.\.\., 140\).*received shape \(1, 139\)"):
        codec.decode(np.zeros((1, 139), int), dataset="bridge")
    with pytest.raises(UnknownNameError, match=r"expected one of \['bridge', 'viola'\].*received 'oxe'"):
        codec.encode(data["bridge"], dataset="oxe")
    with pytest.raises(UnknownNameError, match="per-dataset statistics for .*pass dataset="):
        codec.encode(data["bridge"])
    wrong = DatasetStatistics.from_actions(np.zeros((10, 4)), "metaworld", ActionLayout(rotation="none"))
    with pytest.raises(StatisticsError, match="are for 4-D actions, but this codec's raw actions"):
        codec.decode(codec.encode(data["bridge"][:1], dataset="bridge"), dataset=wrong)
    with pytest.raises(StatisticsError, match="are for 4-D actions"):
        fitted["DSD-BIN"].add_dataset(wrong)
    with pytest.raises(UnknownNameError, match="expected format 'dsd-bench-codec'"):
        codec_from_json('{"name": "BIN"}')
    with pytest.raises(TokenError, match="expected fractions in"):
        fitted["DSD-BIN"].loss_weights(data["bridge"], tau=2)
    with pytest.raises(UnknownNameError, match=r"scale_factors: datasets \['x'\]"):
        make_codec("DSD-BIN").fit(data, scale_factors={"x": 2.0})
    with pytest.raises(DecodeError, match="expected 140"):
        fitted["FAST"].decode(np.array([[5, 1] + [0] * 139]), dataset="bridge")


def test_two_arms_and_no_gripper_layouts():
    rng = np.random.default_rng(7)
    two = ActionLayout(arms=2)
    x = rng.normal(0, 0.01, (8, 6, 14))
    x[..., [6, 13]] = 1.0
    codec = make_codec("DSD-BIN", chunk_len=6, layout=two).fit({"a": x})
    assert codec.tokens_per_chunk == 6 * 18
    back = codec.decode(codec.encode(x))
    assert np.abs(back[..., [0, 1, 2, 7, 8, 9]] - x[..., [0, 1, 2, 7, 8, 9]]).max() < 5e-4
    w = codec.loss_weights(np.zeros((1, 6, 14)) + np.array([0.0] * 7 + [0.01] * 7)).reshape(6, 18)
    assert (w[:, 3:9] == 0.1).all() and (w[:, 12:18] == 1).all()   # arm 0 still, arm 1 moving
    bare = ActionLayout(gripper=False)
    y = rng.normal(0, 0.01, (8, 6, 6))
    for name in ("BIN", "DSD-BEAST"):
        c = make_codec(name, chunk_len=6, layout=bare).fit({"a": y})
        assert c.decode(c.encode(y)).shape == y.shape


def test_more_error_paths(data, fitted):
    from dsd_bench.errors import ArgumentTypeError, LayoutError

    with pytest.raises(ArgumentTypeError, match="expected a non-empty mapping"):
        make_codec("BIN").fit([data["bridge"]])
    with pytest.raises(LayoutError, match="expected an ActionLayout or None, received dict"):
        make_codec("BIN", layout={"arms": 1})
    shared_raw = make_codec("BIN", chunk_len=T, shared=True).fit(data)
    assert np.array_equal(shared_raw.encode(data["bridge"][:2], dataset="bridge"),
                          shared_raw.encode(data["bridge"][:2], dataset="viola"))
    with pytest.raises(StatisticsError, match="shares one pooled set of statistics"):
        shared_raw.add_dataset(DatasetStatistics.from_actions(data["bridge"].reshape(-1, 7), "x"))
    with pytest.raises(StatisticsError, match="codec JSON: not valid JSON"):
        codec_from_json("{not json")


# --- raw bounds ------------------------------------------------------------------------------------

# Written by make_codec("BIN", chunk_len=2, layout=ActionLayout(rotation="none")).fit({"toy": OLD_X}).to_json()
# before codecs had a bounds option (so without a "bounds" field); OLD_TOKENS is what it encoded OLD_X to.
OLD_BIN_JSON = (
    '{"format": "dsd-bench-codec", "version": 1, "name": "BIN", "chunk_len": 2, "layout": {"arms": 1, '
    '"rotation": "none", "gripper": true}, "shared": false, "n_bins": 256, "options": {}, "fitted": true, '
    '"datasets": ["toy"], "normalizers": {"toy": {"low": [0.0075, 0.015, 0.03, -1.0], "high": [0.9849999999999999, '
    '1.9699999999999998, 3.9399999999999995, 1.0], "mask": [true, true, true, false], "constant": [false, false, '
    'false, false]}}, "tokenizer": {"type": "uniform_bins", "n_bins": 256, "low": [-1.0, -1.0, -1.0, '
    '-1.003921568627451], "high": [1.0, 1.0, 1.0, 1.003921568627451], "chunk_len": 2, "dim": 4}}')
OLD_X = np.array([[[0, 0, 0, 1], [1, 2, 4, -1]], [[0.5, 1, 2, 1], [0.25, 0.5, 1, -1]]])
OLD_TOKENS = [[0, 0, 0, 255, 255, 255, 255, 0], [128, 128, 128, 255, 63, 63, 63, 0]]


def with_outliers(data):
    out = {name: x.copy() for name, x in data.items()}
    out["bridge"][3, 7, :6] += 0.2    # far outside q01..q99 of either dataset
    out["viola"][5, 2, :6] -= 0.3
    return out


def test_minmax_bounds_cover_every_fitted_value(data):
    spiky = with_outliers(data)
    for name in ("BIN[minmax]", "BEAST[minmax]", "FAST[minmax]"):
        codec = make_codec(name, chunk_len=T).fit(spiky)
        for ds, x in spiky.items():
            lo, hi = x.reshape(-1, 7).min(0)[:6], x.reshape(-1, 7).max(0)[:6]
            unclipped = 2 * (x[..., :6] - lo) / (hi - lo + 1e-8) - 1
            assert np.array_equal(codec.normalize(x, dataset=ds)[..., :6], unclipped), (name, ds)
            assert unclipped.min() == -1 and unclipped.max() < 1
    pooled = np.concatenate([x.reshape(-1, 7) for x in spiky.values()])
    shared = make_codec("BIN[minmax]", chunk_len=T, shared=True).fit(spiky)
    assert shared.normalizers["*shared*"].to_dict()["high"][:6] == pooled.max(0).tolist()[:6]
    half_bin = {ds: (x.reshape(-1, 7).max(0) - x.reshape(-1, 7).min(0) + 1e-8)[:6] / 512 for ds, x in spiky.items()}
    for name, covers in (("BIN[minmax]", True), ("BIN", False)):   # q99 clips the outliers: the check can fail
        codec = make_codec(name, chunk_len=T).fit(spiky)
        for ds, x in spiky.items():
            err = np.abs(codec.decode(codec.encode(x, dataset=ds), dataset=ds) - x)[..., :6]
            assert (err <= half_bin[ds] * (1 + 1e-9)).all() == covers, (name, ds)


def test_default_bounds_are_openvla_q99_and_unchanged(data, fitted):
    x = data["viola"]
    for name in ("BIN", "BEAST", "FAST"):
        assert (fitted[name].name, fitted[name].bounds) == (name, (0.01, 0.99))
        for codec in (make_codec(f"{name}[q99]", chunk_len=T), make_codec(name, chunk_len=T, bounds=(0.01, 0.99)),
                      make_codec(name, chunk_len=T, bounds="q99")):
            assert codec.name == name
            assert np.array_equal(codec.fit(data).encode(x, dataset="viola"), fitted[name].encode(x, dataset="viola"))
    assert fitted["DSD-BIN"].bounds is None and fitted["DSD-BIN"].name == "DSD-BIN"


def test_old_codec_json_without_bounds_loads_as_default():
    assert "bounds" not in json.loads(OLD_BIN_JSON)
    old = codec_from_json(OLD_BIN_JSON)
    assert (old.name, old.bounds) == ("BIN", (0.01, 0.99))
    assert old.encode(OLD_X).tolist() == OLD_TOKENS
    refit = make_codec("BIN", chunk_len=2, layout=ActionLayout(rotation="none")).fit({"toy": OLD_X})
    assert json.loads(refit.to_json()) == {**json.loads(OLD_BIN_JSON), "bounds": [0.01, 0.99]}


@pytest.mark.parametrize("bounds, name", [
    ((0.01, 0.99), "BIN"), ((0.0, 1.0), "BIN[minmax]"), ((0.001, 0.999), "BIN[q999]"),
    ((0.05, 0.95), "BIN[q0.05-0.95]"), ((0.0, 0.9), "BIN[q0-0.9]"),
])
def test_bounds_name_round_trip(bounds, name):
    assert make_codec("BIN", bounds=bounds).name == name
    assert (make_codec(name).name, make_codec(name).bounds) == (name, bounds)
    assert parse_codec_name(name) == ("BIN", {} if name == "BIN" else {"bounds": bounds})
    assert is_codec_name(name)
    for family in ("BEAST", "FAST"):
        assert make_codec(name.replace("BIN", family)).bounds == bounds


def test_bounds_names_are_canonical():
    assert make_codec("BIN[q0.001-0.999]").name == "BIN[q999]"
    assert make_codec("FAST[q0-1]").name == "FAST[minmax]"
    assert make_codec("BEAST[q99]").name == "BEAST"
    assert make_codec("BIN", bounds="q0.2-0.8").bounds == (0.2, 0.8)
    assert make_codec("BIN[minmax]", bounds=(0, 1)).name == "BIN[minmax]"   # the same bounds twice is fine


def test_bounds_json_round_trip(data, tmp_path):
    x = data["viola"][:10]
    for name in ("BIN[minmax]", "BEAST[q999]", "FAST[q0.05-0.95]"):
        codec = make_codec(name, chunk_len=T).fit(data)
        path = tmp_path / "codec.json"
        codec.to_json(path)
        assert json.loads(path.read_text())["bounds"] == list(codec.bounds)
        again = codec_from_json(path)
        assert (again.name, again.bounds) == (name, codec.bounds)
        assert np.array_equal(again.encode(x, dataset="viola"), codec.encode(x, dataset="viola")), name
    assert json.loads(make_codec("DSD-BIN").to_json())["bounds"] is None


def test_bounds_with_target_statistics(data):
    codec = make_codec("BIN[q999]", chunk_len=T).fit(data)
    tokens = codec.encode(data["bridge"], dataset="bridge")
    flat = data["viola"].reshape(-1, 7)
    viola = DatasetStatistics.from_actions(flat, "viola", quantiles=codec.bounds)
    assert np.array_equal(codec.decode(tokens, dataset=viola), codec.decode(tokens, dataset="viola"))
    assert codec.normalizers["viola"].low[0] == np.quantile(flat[:, 0], 0.001)
    with pytest.raises(StatisticsError, match=r"expected action quantiles \['q0.001', 'q0.999'\].*"
                                              r"quantiles=\(0.001, 0.999\)"):
        codec.decode(tokens, dataset=DatasetStatistics.from_actions(flat, "viola"))
    minmax = make_codec("BIN[minmax]", chunk_len=T).fit(data)   # min/max are in every statistics block
    minmax.add_dataset(DatasetStatistics.from_actions(flat, "new"))
    assert minmax.normalizers["new"].high.tolist()[:6] == flat.max(0).tolist()[:6]


@pytest.mark.parametrize("make, err, match", [
    (lambda: make_codec("BIN", bounds=(0.5, 0.5)), OutOfRangeError,
     r"bounds: expected quantile fractions 0 <= q_lo < q_hi <= 1, received \(0.5, 0.5\)"),
    (lambda: make_codec("BIN", bounds=(-0.1, 0.9)), OutOfRangeError, r"0 <= q_lo < q_hi <= 1, received \(-0.1, 0.9\)"),
    (lambda: make_codec("BIN", bounds=(0.1, 1.5)), OutOfRangeError, r"received \(0.1, 1.5\)"),
    (lambda: make_codec("BIN", bounds=(float("nan"), 0.9)), OutOfRangeError, r"received \(nan, 0.9\)"),
    (lambda: make_codec("BIN[q0.9-0.1]"), OutOfRangeError, r"received \(0.9, 0.1\)"),
    (lambda: make_codec("BIN", bounds=0.99), ArgumentTypeError,
     r"bounds: expected a pair \(q_lo, q_hi\) of quantile fractions, received 0.99"),
    (lambda: make_codec("BIN", bounds=(0.1, 0.5, 0.9)), ArgumentTypeError, r"received \(0.1, 0.5, 0.9\)"),
    (lambda: make_codec("BIN", bounds="q98"), UnknownNameError,
     r"bounds: expected one of \['minmax', 'q99', 'q999'\] or 'q<q_lo>-<q_hi>' \(e.g. 'q0.05-0.95'\), "
     r"received 'q98'"),
    (lambda: make_codec("BIN[foo]"), UnknownNameError, r"bounds: expected one of .*received 'foo'"),
    (lambda: make_codec("BIN[q0.1-0.5-0.9]"), UnknownNameError, r"received 'q0.1-0.5-0.9'"),
    (lambda: make_codec("BIN[minmax"), UnknownNameError,
     r"codec name: expected one of \('BIN'.*such as 'BIN\[minmax\]', received 'BIN\[minmax'"),
    (lambda: make_codec("BINS[minmax]"), UnknownNameError, r"received 'BINS\[minmax\]'"),
    (lambda: make_codec("DSD-BIN[minmax]"), UnknownNameError,
     r"DSD codecs take no bounds .*expected 'DSD-BIN', received 'DSD-BIN\[minmax\]'"),
    (lambda: make_codec("DSD-BEAST", bounds=(0, 1)), ArgumentTypeError,
     r"bounds: DSD-BEAST normalizes only its scale channels .* takes no bounds; expected None, received \(0, 1\)"),
    (lambda: make_codec("BIN[minmax]", bounds=(0.01, 0.99)), UnknownNameError,
     r"codec name 'BIN\[minmax\]' means bounds=\(0.0, 1.0\), but bounds=\(0.01, 0.99\) was passed"),
    (lambda: parse_codec_name(3), UnknownNameError, r"codec name: expected a string .*received int"),
])
def test_bounds_errors(make, err, match):
    with pytest.raises(err, match=match):
        make()


def test_is_codec_name():
    assert all(is_codec_name(n) for n in CODEC_NAMES)
    assert not any(is_codec_name(n) for n in ("BINS", "BIN[", "BIN[foo]", "BIN[q0.9-0.1]", "DSD-BIN[minmax]", 3, None))
