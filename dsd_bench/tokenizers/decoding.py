"""Decoding: per-position categorical distributions ``logits (..., L, V)`` -> tokens ``(..., L)``.

A token policy such as the reference VLA predicts, in one parallel pass, one
categorical distribution ``p = softmax(logits / temperature)`` per token position.
How a token is read from each distribution is a choice that can move a study's
result, so it is named (:data:`DECODINGS`), validated by :func:`check_decoding` and
recorded with every run:

* ``"argmax"``: the most likely id (ties: the smallest id). Deterministic and
  independent of ``temperature``, which must then stay 1.
* ``"median"``: the smallest id whose cumulative probability reaches one half,
  ``min {i : sum_{j <= i} p_j >= 1/2}`` (ordinal codecs only).
* ``"expectation"``: the expected id ``E[i] = sum_i i p_i`` rounded to the nearest
  id, halves rounding up (``floor(E[i] + 1/2)``; ordinal codecs only). The ids are
  equal-width bins whose centres ``low + (i + 1/2) w`` are affine in ``i``, so
  ``centre(E[i])`` *is* the probability-weighted mean of the bin centres; rounding
  picks the bin whose centre is nearest to it (within ``w / 2``).
* ``"sample"``: one draw per position from ``p`` by inverse CDF (one uniform from the
  given :class:`numpy.random.Generator` per position): same generator state, same
  tokens. Policies seed that generator from the episode seed at ``reset``.

``temperature`` (> 0) divides the logits for ``median``, ``expectation`` and
``sample``. Probabilities are computed in float64 after subtracting each position's
maximum logit.

**Ordinal and non-ordinal codecs.** ``median`` and ``expectation`` read an *order*
of the ids, which only bin tokenizers have: BIN (:class:`UniformBinTokenizer`) and
BEAST (:class:`BSplineTokenizer`) ids are quantization bins in increasing order
(``ordinal = True``); FAST's BPE ids (:class:`FASTTokenizer`) are byte-pair merges
with no order (``ordinal = False``), so only ``argmax`` and ``sample`` apply to them.
:func:`is_ordinal` reads the tokenizer's ``ordinal`` attribute (a codec's through
``codec.tokenizer``).

**Vocabulary.** For BIN and BEAST the model's vocabulary is the codec's
(``codec.vocab_size == n_bins``; the reference VLA's head has exactly that many
outputs): every position shares ids ``0 .. n_bins - 1``, all of them bins, with no
special ids. A model whose vocabulary is larger (ids shared with text, special
tokens) must hand in only the bins' logits - slice
``logits[..., offset:offset + n_bins]`` and add ``offset`` to the tokens - or pass
``n_valid``: the number of valid ids (an int, or one per position broadcastable to
``logits.shape[:-1]``), ids ``>= n_valid`` get probability 0 for every decoding.

>>> import numpy as np
>>> p = np.array([[[0.4, 0.0, 0.0, 0.15, 0.45]]])      # (B=1, L=1, V=5): bimodal
>>> logits = np.log(p, where=p > 0, out=np.full(p.shape, -np.inf))
>>> [int(decode_tokens(logits, m)[0, 0]) for m in ("argmax", "median", "expectation")]
[4, 3, 2]
>>> rng = np.random.default_rng(0)
>>> draws = decode_tokens(np.repeat(logits, 1000, axis=1), "sample", rng=rng)
>>> sorted(set(draws.ravel().tolist()))                # never an id of probability 0
[0, 3, 4]
>>> decode_tokens(logits, "mode")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
dsd_bench.errors.UnknownNameError: decode: expected one of ('argmax', 'median', ...), received 'mode'
"""

from __future__ import annotations

import numpy as np

from dsd_bench.errors import DSDBenchError, NonFiniteError, OutOfRangeError, ShapeError, UnknownNameError

__all__ = ["DECODINGS", "ORDINAL_DECODINGS", "NOT_APPLICABLE", "DecodingError", "check_decoding",
           "check_temperature", "decode_tokens", "is_ordinal", "token_probabilities"]

DECODINGS = ("argmax", "median", "expectation", "sample")
"""The decoding names, the first the default."""
ORDINAL_DECODINGS = ("median", "expectation")
"""The decodings that read the order of the ids (bin tokenizers only)."""
NOT_APPLICABLE = "n/a"
"""What a run records as its decoding when the policy emits no tokens (scripted, random)."""


class DecodingError(DSDBenchError, ValueError):
    """A decoding that does not apply: an ordinal decoding on a non-ordinal codec, a temperature with
    ``argmax``, a decoding asked of a policy that decodes no tokens, or sampling without a generator."""


def is_ordinal(codec_or_tokenizer) -> bool:
    """Whether the ids of a tokenizer (or of a codec's ``tokenizer``) are bins in increasing order.

    Reads the tokenizer's ``ordinal`` attribute; an object without one counts as non-ordinal.

    >>> from dsd_bench.tokenizers import FASTTokenizer, UniformBinTokenizer
    >>> is_ordinal(UniformBinTokenizer()), is_ordinal(FASTTokenizer())
    (True, False)
    """
    tok = getattr(codec_or_tokenizer, "tokenizer", codec_or_tokenizer)
    return bool(getattr(tok, "ordinal", False))


def check_temperature(temperature) -> float:
    """``temperature`` as a float; raises :class:`~dsd_bench.errors.OutOfRangeError` unless finite and > 0."""
    try:
        t = float(temperature)
    except (TypeError, ValueError):
        t = float("nan")
    if isinstance(temperature, bool) or not np.isfinite(t) or t <= 0:
        raise OutOfRangeError(f"temperature: expected a finite number > 0, received {temperature!r}")
    return t


def _name(codec_or_tokenizer) -> str:
    name = getattr(codec_or_tokenizer, "name", None)
    return repr(name) if isinstance(name, str) else type(getattr(codec_or_tokenizer, "tokenizer",
                                                                 codec_or_tokenizer)).__name__


def check_decoding(method, codec=None, *, ordinal: bool | None = None, temperature=1.0) -> str:
    """Validate a decoding name (and that it applies to ``codec`` and ``temperature``); return it.

    ``codec``: a codec or tokenizer whose ordinality (:func:`is_ordinal`) decides
    whether ``median``/``expectation`` apply; ``ordinal`` states it directly instead.
    Raises :class:`~dsd_bench.errors.UnknownNameError` for an unknown name and
    :class:`DecodingError` for a decoding that does not apply.

    >>> from dsd_bench.codecs import make_codec
    >>> check_decoding("median", make_codec("BIN"))
    'median'
    >>> check_decoding("median", make_codec("FAST"))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    dsd_bench.tokenizers.decoding.DecodingError: decode: codec 'FAST' has non-ordinal tokens ... so 'median' does not
    apply; expected one of ('argmax', 'sample')
    """
    if not isinstance(method, str) or method not in DECODINGS:
        raise UnknownNameError(f"decode: expected one of {DECODINGS}, received {method!r}")
    t = check_temperature(temperature)
    if method == "argmax" and t != 1.0:
        raise DecodingError(f"temperature: argmax does not depend on it, expected 1.0, received {temperature!r} "
                            "(it applies to 'median', 'expectation' and 'sample')")
    if ordinal is None and codec is not None:
        ordinal = is_ordinal(codec)
    if ordinal is False and method in ORDINAL_DECODINGS:
        tok = getattr(codec, "tokenizer", codec)
        what = f"codec {_name(codec)}" if codec is not None else "these tokens"
        kind = f" ({type(tok).__name__} ids are not bins in order)" if codec is not None else ""
        allowed = tuple(m for m in DECODINGS if m not in ORDINAL_DECODINGS)
        raise DecodingError(f"decode: {what} has non-ordinal tokens{kind}, so {method!r} does not apply; "
                            f"expected one of {allowed}")
    return method


def _check_logits(logits) -> np.ndarray:
    arr = np.asarray(logits)
    if arr.dtype.kind not in "fiu" or arr.ndim < 1 or arr.shape[-1] < 1:
        raise ShapeError(f"logits: expected a real array shaped (..., L, V) with V >= 1, received dtype "
                         f"{arr.dtype} and shape {arr.shape}")
    arr = arr.astype(np.float64, copy=False)
    if np.isnan(arr).any() or np.isposinf(arr).any():
        bad = np.argwhere(np.isnan(arr) | np.isposinf(arr))
        raise NonFiniteError(f"logits: expected finite values or -inf (probability 0), received {len(bad)} NaN/+inf "
                             f"entries (first at index {tuple(int(i) for i in bad[0])})")
    return arr


def _mask(arr: np.ndarray, n_valid) -> np.ndarray:
    if n_valid is None:
        return arr
    n = np.asarray(n_valid)
    if n.dtype.kind not in "iu" or np.any(n < 1) or np.any(n > arr.shape[-1]):
        raise OutOfRangeError(f"n_valid: expected integers in [1, V={arr.shape[-1]}], received {n_valid!r}")
    try:
        invalid = np.arange(arr.shape[-1]) >= np.broadcast_to(n, arr.shape[:-1])[..., None]
    except ValueError:
        raise ShapeError(f"n_valid: expected an int or an array broadcastable to logits.shape[:-1] = "
                         f"{arr.shape[:-1]}, received shape {n.shape}") from None
    return np.where(invalid, -np.inf, arr)


def token_probabilities(logits, *, temperature=1.0, n_valid=None) -> np.ndarray:
    """``softmax(logits / temperature)`` over the last axis, float64 (ids ``>= n_valid`` get 0).

    >>> token_probabilities(np.log([[1.0, 3.0]]))
    array([[0.25, 0.75]])
    """
    arr = _mask(_check_logits(logits), n_valid)
    w = _weights(arr, check_temperature(temperature))
    return w / w.sum(-1, keepdims=True)


def _weights(arr: np.ndarray, t: float) -> np.ndarray:
    """Unnormalized probabilities ``exp((logits - max) / t)``; a position with every logit -inf raises."""
    top = arr.max(-1, keepdims=True)
    if np.isneginf(top).any():
        where = tuple(int(i) for i in np.argwhere(np.isneginf(top[..., 0]))[0])
        raise NonFiniteError(f"logits: expected at least one finite logit per position, position {where} has "
                             "only -inf (no id has a probability)")
    return np.exp((arr - top) / t)


def decode_tokens(logits, method: str = "argmax", *, ordinal: bool = True, temperature=1.0, rng=None,
                  n_valid=None) -> np.ndarray:
    """Tokens ``(..., L)`` int64 from per-position logits ``(..., L, V)`` by ``method`` (one of :data:`DECODINGS`).

    Batched: one vectorized pass over all leading axes. ``ordinal``: whether the ids
    are bins in order (:func:`is_ordinal` of the codec); ``median``/``expectation``
    raise :class:`DecodingError` when it is False. ``rng``: the
    :class:`numpy.random.Generator` that ``sample`` draws from (required there; one
    ``rng.random(logits.shape[:-1])`` call). ``n_valid``: see the module docstring.
    ``logits`` may hold ``-inf`` (probability 0), not NaN or ``+inf``.

    >>> logits = np.log([[[0.2, 0.2, 0.6], [0.6, 0.2, 0.2]]])        # (1, 2, 3)
    >>> decode_tokens(logits, "argmax"), decode_tokens(logits, "median"), decode_tokens(logits, "expectation")
    (array([[2, 0]]), array([[2, 0]]), array([[1, 1]]))
    >>> a = decode_tokens(logits, "sample", rng=np.random.default_rng(7))
    >>> bool((a == decode_tokens(logits, "sample", rng=np.random.default_rng(7))).all())   # same seed, same tokens
    True
    >>> decode_tokens(logits, "argmax", n_valid=2)            # ids >= 2 excluded
    array([[0, 0]])
    """
    check_decoding(method, ordinal=ordinal, temperature=temperature)
    arr = _mask(_check_logits(logits), n_valid)
    if method == "argmax":
        if np.isneginf(arr.max(-1)).any():
            _weights(arr, 1.0)  # raises, naming the position
        return arr.argmax(-1).astype(np.int64)
    if method == "sample" and not isinstance(rng, np.random.Generator):
        raise DecodingError(f"rng: decode='sample' needs a numpy.random.Generator (seeded from the episode seed), "
                            f"received {type(rng).__name__}")
    w = _weights(arr, check_temperature(temperature))
    last = arr.shape[-1] - 1
    if method == "expectation":
        expected = (w * np.arange(arr.shape[-1])).sum(-1) / w.sum(-1)
        return np.clip(np.floor(expected + 0.5), 0, last).astype(np.int64)
    cdf = np.cumsum(w, -1)
    total = cdf[..., -1]
    if method == "median":
        # smallest i with cdf[i] >= total / 2 (halving is exact, so ties at one half are exact too)
        return np.minimum((cdf < 0.5 * total[..., None]).sum(-1), last).astype(np.int64)
    # sample: the first i with cdf[i] > u * total skips ids of probability 0; the cap guards the
    # rounding of u * total up to total (u < 1) onto the last id of nonzero probability.
    u = rng.random(arr.shape[:-1])
    idx = (cdf <= (u * total)[..., None]).sum(-1)
    last_nonzero = last - (w[..., ::-1] > 0).argmax(-1)
    return np.minimum(idx, last_nonzero).astype(np.int64)
