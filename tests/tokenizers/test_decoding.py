"""Decodings of per-position distributions: argmax, median, expectation, sample (against brute-force oracles)."""

import numpy as np
import pytest

from dsd_bench.codecs import CODEC_NAMES, make_codec
from dsd_bench.errors import NonFiniteError, OutOfRangeError, ShapeError, UnknownNameError
from dsd_bench.tokenizers import BSplineTokenizer, FASTTokenizer, UniformBinTokenizer, tokenizer_from_dict
from dsd_bench.tokenizers.decoding import (DECODINGS, DecodingError, check_decoding, decode_tokens, is_ordinal,
                                           token_probabilities)


def random_logits(rng, shape, zero_fraction=0.3):
    """Logits with a share of ids at probability 0 (-inf), at least one finite per position."""
    logits = rng.normal(0, 2, shape)
    zero = rng.random(shape) < zero_fraction
    zero[..., rng.integers(shape[-1])] = False
    logits[zero] = -np.inf
    return logits


def loop_probabilities(row):
    """Softmax of one position by an explicit loop (independent of the module's vectorized one)."""
    top = max(row)
    w = [0.0 if x == -np.inf else float(np.exp(x - top)) for x in row]
    s = sum(w)
    return [x / s for x in w]


def test_argmax_is_the_most_likely_id_and_the_smallest_on_ties():
    rng = np.random.default_rng(0)
    logits = random_logits(rng, (4, 7, 11))
    np.testing.assert_array_equal(decode_tokens(logits, "argmax"), logits.argmax(-1))
    assert decode_tokens(np.zeros((1, 1, 5)), "argmax").tolist() == [[0]]
    assert decode_tokens(logits, "argmax").dtype == np.int64


def test_median_matches_a_cumulative_loop_and_minimizes_absolute_deviation():
    rng = np.random.default_rng(1)
    logits = random_logits(rng, (40, 25, 9))
    got = decode_tokens(logits, "median")
    assert got.shape == (40, 25)
    ids = np.arange(9)
    checked = 0
    for b in range(40):
        for pos in range(25):
            p = loop_probabilities(logits[b, pos])
            acc, want = 0.0, None
            for i, pi in enumerate(p):
                acc += pi
                if abs(acc - 0.5) < 1e-9:   # a near-tie: floating order decides; skip it
                    want = -1
                    break
                if acc >= 0.5:
                    want = i
                    break
            if want == -1:
                continue
            checked += 1
            assert got[b, pos] == want, (b, pos, p)
            assert p[want] > 0
            # the median minimizes the expected absolute deviation E|i - m| (brute force over m)
            cost = [sum(pi * abs(i - m) for i, pi in enumerate(p)) for m in ids]
            assert cost[want] <= min(cost) + 1e-12
    assert checked > 990


def test_expectation_is_the_rounded_mean_id_and_minimizes_squared_error():
    rng = np.random.default_rng(2)
    logits = random_logits(rng, (40, 25, 9))
    got = decode_tokens(logits, "expectation")
    checked = 0
    for b in range(40):
        for pos in range(25):
            p = loop_probabilities(logits[b, pos])
            mean = sum(i * pi for i, pi in enumerate(p))
            if abs(mean - np.floor(mean) - 0.5) < 1e-9:
                continue
            checked += 1
            assert got[b, pos] == int(np.floor(mean + 0.5))
            # sum p (i - m)^2 = Var + (E - m)^2: the nearest id to E minimizes it over the ids
            cost = [sum(pi * (i - m) ** 2 for i, pi in enumerate(p)) for m in range(9)]
            assert got[b, pos] == int(np.argmin(cost))
    assert checked > 990


def test_exact_ties_median_takes_the_smaller_id_expectation_rounds_halves_up():
    inf = -np.inf
    logits = np.array([[[0.0, 0.0, inf, inf],      # p = 1/2, 1/2: cdf reaches 1/2 at id 0; mean 0.5
                        [0.0, inf, inf, 0.0],      # 1/2 at 0 and 3: median 0; mean 1.5 -> 2
                        [0.0, inf, 0.0, 0.0],      # thirds at 0, 2, 3: median 2; mean 5/3 -> 2
                        [inf, inf, 0.0, inf]]])    # one id: every decoding gives it
    assert decode_tokens(logits, "median").tolist() == [[0, 0, 2, 2]]
    assert decode_tokens(logits, "expectation").tolist() == [[1, 2, 2, 2]]
    assert decode_tokens(logits, "argmax").tolist() == [[0, 0, 0, 2]]


def test_expectation_decodes_to_the_bin_nearest_the_expected_centre():
    """The documented meaning: bin centres are affine in the id, so the decoded value is within w/2 of E[centre]."""
    rng = np.random.default_rng(3)
    tok = UniformBinTokenizer(n_bins=16, low=-2.0, high=3.0, chunk_len=1, dim=1)
    logits = random_logits(rng, (200, 1, 16))
    p = token_probabilities(logits)
    centres = tok.decode(np.arange(16)[:, None], dim=1)[:, 0, 0]
    expected_centre = (p * centres).sum(-1)[:, 0]
    decoded = tok.decode(decode_tokens(logits, "expectation"), dim=1)[:, 0, 0]
    assert np.abs(decoded - expected_centre).max() <= tok.bin_width / 2 + 1e-12


def test_low_temperature_concentrates_every_decoding_on_the_argmax():
    rng = np.random.default_rng(4)
    logits = rng.normal(0, 1, (3, 30, 12))
    best = logits.argmax(-1)
    for method in ("median", "expectation", "sample"):
        got = decode_tokens(logits, method, temperature=1e-4, rng=np.random.default_rng(0))
        np.testing.assert_array_equal(got, best)


def test_batched_over_any_leading_axes():
    rng = np.random.default_rng(5)
    logits = random_logits(rng, (2, 3, 5, 6))
    for method in ("argmax", "median", "expectation"):
        got = decode_tokens(logits, method)
        assert got.shape == (2, 3, 5)
        np.testing.assert_array_equal(got.reshape(6, 5), decode_tokens(logits.reshape(6, 5, 6), method))


def test_sample_is_reproducible_per_seed_and_differs_across_seeds():
    rng = np.random.default_rng(6)
    logits = rng.normal(0, 1, (2, 50, 8))
    a = decode_tokens(logits, "sample", rng=np.random.default_rng(11))
    b = decode_tokens(logits, "sample", rng=np.random.default_rng(11))
    c = decode_tokens(logits, "sample", rng=np.random.default_rng(12))
    np.testing.assert_array_equal(a, b)
    assert (a != c).any()


def test_sample_on_a_degenerate_distribution_is_exact():
    logits = np.full((1, 300, 5), -np.inf)
    logits[0, :, 3] = 0.7
    assert (decode_tokens(logits, "sample", rng=np.random.default_rng(0)) == 3).all()


def test_sample_frequencies_follow_softmax_of_logits_over_temperature():
    p = np.array([0.1, 0.0, 0.2, 0.3, 0.4])
    logits = np.log(p, where=p > 0, out=np.full(5, -np.inf))
    n = 40_000
    for t in (1.0, 2.0):
        want = token_probabilities(logits[None], temperature=t)[0]
        draws = decode_tokens(np.broadcast_to(logits, (n, 5)), "sample", temperature=t, rng=np.random.default_rng(7))
        freq = np.bincount(draws, minlength=5) / n
        assert freq[1] == 0                                     # never an id of probability 0
        sigma = np.sqrt(want * (1 - want) / n)
        assert (np.abs(freq - want) <= 5 * sigma + 1e-12).all(), (t, freq, want)
        # a loose chi-square: 3 degrees of freedom, far below the 1e-6 tail (~30)
        keep = want > 0
        chi2 = (((freq - want) ** 2)[keep] / want[keep]).sum() * n
        assert chi2 < 30, chi2
    assert token_probabilities(logits[None], temperature=2.0)[0, 4] < 0.4   # a higher temperature flattens


def test_n_valid_excludes_ids_per_position():
    rng = np.random.default_rng(8)
    logits = rng.normal(0, 1, (4, 3, 10))
    logits[..., 6:] += 10.0                          # the excluded ids would win otherwise
    for method in ("argmax", "median", "expectation"):
        np.testing.assert_array_equal(decode_tokens(logits, method, n_valid=6), decode_tokens(logits[..., :6], method))
    per_position = np.array([2, 6, 10])
    got = decode_tokens(logits, "sample", n_valid=per_position, rng=np.random.default_rng(0))
    assert (got < per_position).all()
    with pytest.raises(OutOfRangeError, match=r"n_valid: expected integers in \[1, V=10\], received 11"):
        decode_tokens(logits, "argmax", n_valid=11)
    with pytest.raises(ShapeError, match=r"n_valid: expected an int or an array broadcastable to logits.shape\[:-1\]"):
        decode_tokens(logits, "argmax", n_valid=np.array([2, 3]))


@pytest.mark.parametrize("name", CODEC_NAMES)
def test_only_bin_tokenizers_are_ordinal(name):
    codec = make_codec(name, chunk_len=4)
    ordinal = name.split("-")[-1] in ("BIN", "BEAST")
    assert is_ordinal(codec) is ordinal and is_ordinal(codec.tokenizer) is ordinal
    assert type(tokenizer_from_dict(codec.tokenizer.to_dict())).ordinal is ordinal
    for method in DECODINGS:
        if ordinal or method in ("argmax", "sample"):
            assert check_decoding(method, codec) == method


@pytest.mark.parametrize("name", ["FAST", "DSD-FAST"])
@pytest.mark.parametrize("method", ["median", "expectation"])
def test_fast_refuses_ordinal_decodings(name, method):
    with pytest.raises(DecodingError, match=rf"decode: codec '{name}' has non-ordinal tokens \(FASTTokenizer ids are "
                                            rf"not bins in order\), so '{method}' does not apply; expected one of "
                                            r"\('argmax', 'sample'\)"):
        check_decoding(method, make_codec(name, chunk_len=4))
    with pytest.raises(DecodingError, match=rf"these tokens has non-ordinal tokens, so '{method}' does not apply"):
        decode_tokens(np.zeros((1, 2, 3)), method, ordinal=False)
    assert decode_tokens(np.zeros((1, 2, 3)), "argmax", ordinal=False).shape == (1, 2)


def test_tokenizer_ordinal_attributes():
    assert UniformBinTokenizer.ordinal and BSplineTokenizer.ordinal and not FASTTokenizer.ordinal
    assert not is_ordinal(object())   # unknown tokenizers are treated as non-ordinal


def test_unknown_decoding_lists_the_known_ones():
    match = r"decode: expected one of \('argmax', 'median', 'expectation', 'sample'\), received 'mode'"
    with pytest.raises(UnknownNameError, match=match):
        check_decoding("mode")
    with pytest.raises(UnknownNameError, match=match):
        decode_tokens(np.zeros((1, 1, 2)), "mode")
    with pytest.raises(UnknownNameError, match=r"received None"):
        check_decoding(None)


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "warm", True])
def test_bad_temperatures(bad):
    with pytest.raises(OutOfRangeError, match=r"temperature: expected a finite number > 0, received"):
        check_decoding("sample", temperature=bad)


def test_argmax_refuses_a_temperature_it_would_ignore():
    with pytest.raises(DecodingError, match=r"temperature: argmax does not depend on it, expected 1.0, received 0.5"):
        decode_tokens(np.zeros((1, 1, 2)), "argmax", temperature=0.5)


def test_bad_logits_and_missing_generator():
    with pytest.raises(NonFiniteError, match=r"logits: expected finite values or -inf .* 1 NaN/\+inf entries "
                                             r"\(first at index \(0, 1, 0\)\)"):
        decode_tokens(np.array([[[0.0, 1.0], [np.nan, 0.0]]]), "median")
    with pytest.raises(NonFiniteError, match=r"position \(0, 1\) has only -inf"):
        decode_tokens(np.array([[[0.0, 1.0], [-np.inf, -np.inf]]]), "argmax")
    with pytest.raises(ShapeError, match=r"logits: expected a real array shaped \(..., L, V\)"):
        decode_tokens(np.float64(1.0), "argmax")
    with pytest.raises(DecodingError, match=r"rng: decode='sample' needs a numpy.random.Generator .* received "
                                            r"NoneType"):
        decode_tokens(np.zeros((1, 1, 2)), "sample")
