"""FASTTokenizer: DCT against scipy, padding convention, BPE compression, typed decode errors, save/load."""

import json

import numpy as np
import pytest
import scipy.fft

from dsd_bench.errors import DecodeError, NotFittedError, TokenError
from dsd_bench.tokenizers import FASTTokenizer, tokenizer_from_dict
from dsd_bench.tokenizers.fast import EOS_ID, PAD_ID, dct_matrix

T, D = 20, 7


def smooth_chunks(n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, T)[None, :, None]
    return 0.8 * np.sin(2 * np.pi * t * rng.uniform(0.1, 0.6, (n, 1, D)) + rng.uniform(0, 6.3, (n, 1, D)))


@pytest.fixture(scope="module")
def fitted():
    x = smooth_chunks(400)
    return FASTTokenizer().fit(x), x


def test_dct_matrix_is_scipy_orthonormal_dct_ii():
    x = np.random.default_rng(0).normal(size=(T, D))
    assert np.allclose(dct_matrix(T) @ x, scipy.fft.dct(x, type=2, axis=0, norm="ortho"))
    assert np.allclose(dct_matrix(T).T @ (dct_matrix(T) @ x), x)


def test_round_trip_is_the_rounded_dct_inverse(fitted):
    tok, x = fitted
    back = tok.decode(tok.encode(x[:50]))
    coeff = np.rint(scipy.fft.dct(x[:50], axis=1, norm="ortho") * 10) / 10  # oracle
    assert np.allclose(back, scipy.fft.idct(coeff, axis=1, norm="ortho"), atol=1e-12)
    # rounding error e per coefficient <= 0.05; orthonormality bounds each value by |e|_2 <= 0.05 sqrt(T)
    assert np.abs(back - x[:50]).max() <= 0.05 * np.sqrt(T)


def test_padding_convention_and_compression(fitted):
    tok, x = fitted
    tokens = tok.encode(x[:100])
    assert tokens.shape == (100, T * D + 1) == (100, tok.tokens_per_chunk())
    lengths = tok.sequence_lengths(tokens)
    rows = np.arange(100)
    assert (tokens[rows, lengths] == EOS_ID).all()
    after = np.arange(tokens.shape[1])[None] > lengths[:, None]
    assert (tokens[after] == PAD_ID).all()
    content = np.arange(tokens.shape[1])[None] < lengths[:, None]
    assert (tokens[content] > EOS_ID).all() and (tokens < tok.vocab_size).all()
    assert lengths.mean() < 0.6 * T * D  # BPE merges compress the coefficient bytes
    assert tok.vocab_size > 2 + tok.n_values  # merges were learned (HF BpeTrainer)
    short = tok.encode(x[:3], pad_to="longest")
    assert short.shape[1] == lengths[:3].max() + 1
    assert np.array_equal(tok.decode(short), tok.decode(tokens[:3]))


def test_truncated_sequence_raises_with_expected_and_actual_counts(fitted):
    tok, x = fitted
    tokens = tok.encode(x[:3])
    cut = tokens.copy()
    cut[1, 2:] = PAD_ID
    with pytest.raises(DecodeError, match=r"1 of 3 sequences do not hold T \* D = 140 DCT coefficients "
                                          r"\(T=20, D=7\): sequence 1: decoded \d+ coefficients, expected 140"):
        tok.decode(cut)


def test_garbage_sequence_raises_and_never_returns_zeros(fitted):
    tok, _ = fitted
    rng = np.random.default_rng(9)
    garbage = rng.integers(2, tok.vocab_size, (4, T * D + 1))  # every piece is >= 1 byte: > 140 coefficients
    with pytest.raises(DecodeError, match=r"4 of 4 sequences.*sequence 0: decoded \d+ coefficients, expected 140"):
        tok.decode(garbage)


def test_non_strict_decode_repairs_and_says_how_many(fitted):
    tok, x = fitted
    tokens = tok.encode(x[:3])
    tokens[0, 1:] = PAD_ID
    tokens[2] = np.random.default_rng(1).integers(2, tok.vocab_size, T * D + 1)
    with pytest.warns(RuntimeWarning, match="repaired 2 of 3 sequences"):
        out, repaired = tok.decode(tokens, strict=False, return_repaired=True)
    assert repaired.tolist() == [True, False, True]
    assert out.shape == (3, T, D) and np.isfinite(out).all()
    assert np.allclose(out[1], tok.decode(tok.encode(x[1:2]))[0])


def test_save_load_reproduces_tokens(fitted):
    tok, x = fitted
    again = tokenizer_from_dict(json.loads(json.dumps(tok.to_dict())))
    assert np.array_equal(again.encode(x), tok.encode(x))
    assert np.array_equal(again.decode(tok.encode(x[:5])), tok.decode(tok.encode(x[:5])))


def test_out_of_range_coefficients_clip_into_the_fitted_alphabet(fitted):
    tok, _ = fitted
    big = np.full((1, T, D), 5.0)  # DC coefficient far beyond the fitted range
    assert np.isfinite(tok.decode(tok.encode(big))).all()


def test_errors(fitted):
    tok, x = fitted
    with pytest.raises(NotFittedError, match="call fit"):
        FASTTokenizer().encode(x[:1])
    with pytest.raises(NotFittedError, match="call fit"):
        FASTTokenizer().vocab_size
    with pytest.raises(TokenError, match=r"expected ids in \[0, \d+\), received 1 outside it at \(0, 0\)=99999"):
        tok.decode(np.array([[99999, 1]]))
    with pytest.raises(TokenError, match="coefficients span .* more than the 256 bytes"):
        FASTTokenizer(scale=1000).fit(x[:10])
    with pytest.raises(TokenError, match="vocab_size: expected at least"):
        FASTTokenizer(vocab_size=5).fit(x[:10])
    with pytest.raises(TokenError, match="scale: expected a positive finite number"):
        FASTTokenizer(scale=0)
    with pytest.raises(TokenError, match="more than pad_to=3"):
        tok.encode(x[:2], pad_to=3)


def test_parameter_errors():
    from dsd_bench.errors import ShapeError, UnknownNameError
    with pytest.raises(TokenError, match="vocab_size: expected an integer >= 3, received 2"):
        FASTTokenizer(vocab_size=2)
    with pytest.raises(ShapeError, match="at least one chunk to train on"):
        FASTTokenizer().fit(np.zeros((0, T, D)))
    with pytest.raises(UnknownNameError, match="expected type 'fast', received 'bspline'"):
        FASTTokenizer.from_dict({"type": "bspline"})
