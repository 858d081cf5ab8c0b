"""UniformBinTokenizer: half-bin round trip, true B centres, clipping, token order, errors, save/load."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dsd_bench.errors import NonFiniteError, NotFittedError, ShapeError, StatisticsError, TokenError, UnknownNameError
from dsd_bench.tokenizers import UniformBinTokenizer, tokenizer_from_dict


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (3, 4, 2), elements=st.floats(-1, 1)), st.sampled_from([2, 7, 256, 1000]))
def test_round_trip_within_half_a_bin(x, n_bins):
    tok = UniformBinTokenizer(n_bins)
    back = tok.decode(tok.encode(x), dim=2)
    assert np.all(np.abs(back - x) <= (2 / n_bins) / 2 * (1 + 1e-12))


def test_tokens_match_brute_force_nearest_centre():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (50, 5, 3))
    tok = UniformBinTokenizer(16)
    centres = -1 + (np.arange(16) + 0.5) * 2 / 16
    oracle = np.abs(x[..., None] - centres).argmin(-1).reshape(50, 15)
    assert np.array_equal(tok.encode(x), oracle)


def test_all_b_ids_are_used_and_each_has_its_own_centre():
    tok = UniformBinTokenizer(256)
    x = np.linspace(-1, 1, 100_001).reshape(-1, 1, 1)
    ids = tok.encode(x).ravel()
    assert np.array_equal(np.unique(ids), np.arange(256))  # not OpenVLA's 255
    assert np.unique(tok.decode(np.arange(256)[:, None], dim=1)).shape == (256,)


def test_out_of_range_values_are_clipped_into_the_end_bins():
    tok = UniformBinTokenizer(8, low=0.0, high=4.0)
    assert tok.encode(np.array([[[-3.0], [4.0], [99.0]]])).tolist() == [[0, 7, 7]]


def test_per_channel_ranges_and_time_major_order():
    tok = UniformBinTokenizer(4, low=[-1.0, 0.0], high=[1.0, 8.0])
    chunk = np.array([[[-0.9, 7.9], [0.9, 0.1]]])  # (1, T=2, D=2)
    assert tok.encode(chunk).tolist() == [[0, 3, 3, 0]]  # (t0,d0), (t0,d1), (t1,d0), (t1,d1)
    assert np.allclose(tok.decode(tok.encode(chunk)), [[[-0.75, 7.0], [0.75, 1.0]]])


def test_float32_input_and_leading_axes():
    tok = UniformBinTokenizer(chunk_len=3, dim=2)
    x = np.random.default_rng(1).uniform(-1, 1, (2, 5, 3, 2))
    assert np.array_equal(tok.encode(x.astype(np.float32)), tok.encode(x))
    assert tok.encode(x).shape == (2, 5, 6) and tok.decode(tok.encode(x)).shape == x.shape


def test_fit_records_shape_and_tokens_per_chunk():
    tok = UniformBinTokenizer().fit(np.zeros((4, 20, 7)))
    assert (tok.chunk_len, tok.dim, tok.tokens_per_chunk(), tok.vocab_size) == (20, 7, 140, 256)


def test_save_load_identity():
    tok = UniformBinTokenizer(100, low=[-1.0, -2.0], high=[1.0, 3.0], chunk_len=4)
    x = np.random.default_rng(2).uniform(-2, 3, (10, 4, 2))
    again = tokenizer_from_dict(json.loads(json.dumps(tok.to_dict())))
    assert np.array_equal(again.encode(x), tok.encode(x))


def test_errors_name_shapes_and_positions():
    tok = UniformBinTokenizer(chunk_len=2, dim=3)
    with pytest.raises(ShapeError, match=r"expected an array shaped \(\.\.\., 2, 3\).*received shape \(4, 3, 3\)"):
        tok.encode(np.zeros((4, 3, 3)))
    with pytest.raises(ShapeError, match=r"\(\.\.\., 2, 3\).*received shape \(1, 2, 4\)"):
        tok.encode(np.zeros((1, 2, 4)))
    bad = np.zeros((1, 2, 3))
    bad[0, 1, 2] = np.nan
    with pytest.raises(NonFiniteError, match=r"first at index \(0, 1, 2\)"):
        tok.encode(bad)
    with pytest.raises(TokenError, match=r"expected ids in \[0, 256\), received 2 outside it at \(0, 1\)=256, \(0, 4\)=-1"):
        tok.decode(np.array([[0, 256, 0, 0, -1, 0]]))
    with pytest.raises(TokenError, match=r"expected an array shaped \(\.\.\., 6\).*received shape \(1, 5\)"):
        tok.decode(np.zeros((1, 5), int))
    with pytest.raises(TokenError, match="expected an integer array, received dtype float64"):
        tok.decode(np.zeros((1, 6)))
    with pytest.raises(NotFittedError, match="dimension are unknown"):
        UniformBinTokenizer().decode(np.zeros((1, 6), int))
    with pytest.raises(TokenError, match="multiple of dim=4"):
        UniformBinTokenizer().decode(np.zeros((1, 6), int), dim=4)
    with pytest.raises(StatisticsError, match="high > low"):
        UniformBinTokenizer(low=1.0, high=1.0)
    with pytest.raises(TokenError, match="n_bins: expected a positive integer, received 0"):
        UniformBinTokenizer(0)
    with pytest.raises(ShapeError, match=r"dim: expected 2 \(one entry per low/high\), received 3"):
        UniformBinTokenizer(low=[0.0, 0.0], high=[1.0, 1.0], dim=3)
    with pytest.raises(UnknownNameError, match="tokenizer type: expected one of"):
        tokenizer_from_dict({"type": "nope"})
    with pytest.raises(UnknownNameError, match="expected type 'uniform_bins', received 'bspline'"):
        UniformBinTokenizer.from_dict({"type": "bspline"})
