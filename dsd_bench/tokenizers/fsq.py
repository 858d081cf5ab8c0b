"""``FSQTokenizer``: finite scalar quantization (Mentzer et al., 2023) of a learned chunk latent.

Each latent vector has ``len(levels)`` values; value ``i`` is bounded to ``levels[i]``
integers and rounded (:func:`fsq_digits`):

* ``half = (L - 1) (1 + 1e-3) / 2``, ``offset = 1/2`` for even ``L`` (else 0),
  ``bounded = tanh(z + atanh(offset / half)) half - offset``, ``digit = round(bounded) + L // 2``
  (round half to even), a digit in ``0 .. L - 1``;
* the id of a vector is its digits in mixed radix, the first value least
  significant: ``id = sum_i digit_i prod_{j < i} L_j``; ``vocab_size = prod(levels)``;
* the decoder sees ``(digit - L // 2) / (L // 2)`` (in ``[-1, 1]``).

Rounding each bounded value to its nearest integer is the nearest point of the
grid, so an id is the grid point closest to the bounded latent (tested by brute
force). During training the rounding passes gradients straight through. With the
default ``levels = (8, 5, 5, 5)`` (1000 ids, as in the FSQ paper) and ``n_latent = 8``,
a 20-step chunk is 8 tokens. See :mod:`~dsd_bench.tokenizers.learned` for the
networks, the fit and the serialization.

>>> import numpy as np
>>> from dsd_bench.tokenizers import FSQTokenizer
>>> fsq_digits(np.array([[-9.0, 0.0, 0.4, 9.0]]), (8, 5, 5, 5))          # saturated low, centre, one up, saturated high
array([[0, 2, 3, 4]])
>>> digits_to_ids(np.array([[7, 4, 4, 4]]), (8, 5, 5, 5)), ids_to_digits(np.array([999]), (8, 5, 5, 5))
(array([999]), array([[7, 4, 4, 4]]))
>>> tok = FSQTokenizer(chunk_len=4, dim=2, n_latent=2, levels=(5, 3))
>>> tok.vocab_size, tok.tokens_per_chunk()
(15, 2)
"""

from __future__ import annotations

import numpy as np

from dsd_bench.errors import ShapeError
from dsd_bench.tokenizers.learned import LearnedTokenizer

__all__ = ["FSQTokenizer", "fsq_bound", "fsq_digits", "digits_to_ids", "ids_to_digits", "digits_to_codes"]

FSQ_EPS = 1e-3


def _constants(levels):
    lv = np.asarray(levels, dtype=np.float64)
    half = (lv - 1) * (1 + FSQ_EPS) / 2
    offset = np.where(lv % 2 == 0, 0.5, 0.0)
    return lv, half, offset, np.arctanh(offset / half)


def fsq_bound(z: np.ndarray, levels) -> np.ndarray:
    """``tanh(z + shift) * half - offset`` per value (the last axis has ``len(levels)`` values)."""
    _, half, offset, shift = _constants(levels)
    return np.tanh(z + shift) * half - offset


def fsq_digits(z: np.ndarray, levels) -> np.ndarray:
    """Latents ``(..., len(levels))`` -> digits ``(..., len(levels))``, digit ``i`` in ``0 .. levels[i] - 1``."""
    lv = np.asarray(levels, dtype=np.int64)
    return np.clip(np.rint(fsq_bound(z, levels)).astype(np.int64) + lv // 2, 0, lv - 1)


def _basis(levels) -> np.ndarray:
    return np.cumprod([1, *levels[:-1]]).astype(np.int64)


def digits_to_ids(digits: np.ndarray, levels) -> np.ndarray:
    """Digits ``(..., len(levels))`` -> ids ``(...)`` (mixed radix, the first digit least significant)."""
    return (np.asarray(digits, dtype=np.int64) * _basis(levels)).sum(-1)


def ids_to_digits(ids: np.ndarray, levels) -> np.ndarray:
    """Ids ``(...)`` -> digits ``(..., len(levels))``; inverse of :func:`digits_to_ids`."""
    return (np.asarray(ids, dtype=np.int64)[..., None] // _basis(levels)) % np.asarray(levels, dtype=np.int64)


def digits_to_codes(digits: np.ndarray, levels) -> np.ndarray:
    """Digits -> the decoder's input values ``(digit - L // 2) / (L // 2)``."""
    half_width = np.asarray(levels, dtype=np.int64) // 2
    return (digits - half_width) / half_width


class FSQTokenizer(LearnedTokenizer):
    """Finite scalar quantization of ``n_latent`` learned vectors per group; one token per vector.

    ``levels``: integers per latent value (each >= 2); ``vocab_size = prod(levels)``.
    The other options are :class:`~dsd_bench.tokenizers.learned.LearnedTokenizer`'s.
    """

    type_name = "fsq"
    _QUANTIZER = ("levels",)

    def __init__(self, chunk_len: int = 20, dim: int | None = None, groups=None, n_latent=8, levels=(8, 5, 5, 5),
                 **options):
        lv = tuple(levels) if isinstance(levels, (list, tuple)) else None
        if not lv or any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 2 for v in lv):
            raise ShapeError(f"levels: expected a non-empty list of integers >= 2, received {levels!r}")
        self.levels = tuple(int(v) for v in lv)
        super().__init__(chunk_len, dim, groups, n_latent, **options)

    @property
    def latent_dim(self) -> int:
        """``len(levels)``."""
        return len(self.levels)

    @property
    def tokens_per_latent(self) -> int:
        return 1

    @property
    def vocab_size(self) -> int:
        """``prod(levels)``."""
        return int(np.prod(self.levels))

    def _quantizer_config(self) -> dict:
        return {"levels": list(self.levels)}

    def _quantize(self, z: np.ndarray, group: int) -> np.ndarray:
        return digits_to_ids(fsq_digits(z, self.levels), self.levels)

    def _dequantize(self, ids: np.ndarray, group: int) -> np.ndarray:
        return digits_to_codes(ids_to_digits(ids, self.levels), self.levels)
