"""``ResidualVQTokenizer``: residual vector quantization of a learned chunk latent (SoundStream, MiniVLA).

Each latent vector (``code_dim`` values) is quantized greedily by ``n_codebooks``
codebooks of ``codebook_size`` entries, one per residual level
(:func:`residual_quantize`): level ``r`` picks the entry nearest (squared Euclidean
distance, ties to the smallest id) to what the earlier levels left, and subtracts
it. The vector's tokens are those ``n_codebooks`` ids, coarse first; the decoder
sees their sum. Every position shares ids ``0 .. codebook_size - 1`` (a position's
codebook follows from its index: token ``k * n_codebooks + r`` of a group is
level ``r`` of its latent ``k``).

Training: the straight-through estimator, the codebook loss
``|sg(residual) - entry|^2`` and ``0.25 |residual - sg(entry)|^2`` of commitment
per level; the codebooks start as distinct encoder outputs (their residuals) of
random training chunks, and an entry no minibatch used over a twentieth of the
steps is moved onto a random residual of the current minibatch (until 80 % of the
steps). See :mod:`~dsd_bench.tokenizers.learned` for the networks and the rest.

>>> import numpy as np
>>> books = np.array([[[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.0], [0.0, 0.5]]])   # 2 levels x 2 entries x 2 values
>>> ids = residual_quantize(np.array([[0.9, 0.6]]), books); ids
array([[1, 1]])
>>> residual_dequantize(ids, books)
array([[1. , 0.5]])
"""

from __future__ import annotations

import numpy as np

from dsd_bench.errors import ShapeError
from dsd_bench.tokenizers.learned import LearnedTokenizer, _int

__all__ = ["ResidualVQTokenizer", "residual_quantize", "residual_dequantize"]

COMMITMENT = 0.25


def residual_quantize(z: np.ndarray, codebooks: np.ndarray) -> np.ndarray:
    """Vectors ``(n, d)`` -> ids ``(n, R)`` with codebooks ``(R, K, d)`` (greedy, coarse to fine)."""
    res = np.array(z, dtype=np.float64)
    ids = np.empty((res.shape[0], codebooks.shape[0]), dtype=np.int64)
    for r, book in enumerate(codebooks):
        dist = (book * book).sum(-1) - 2 * res @ book.T  # |res|^2 is the same for every entry
        ids[:, r] = dist.argmin(-1)
        res -= book[ids[:, r]]
    return ids


def residual_dequantize(ids: np.ndarray, codebooks: np.ndarray) -> np.ndarray:
    """Ids ``(..., R)`` -> the sum of their entries ``(..., d)``."""
    return sum(codebooks[r][ids[..., r]] for r in range(codebooks.shape[0]))


class ResidualVQTokenizer(LearnedTokenizer):
    """``n_codebooks`` residual codebooks of ``codebook_size`` entries over ``n_latent`` learned vectors per group.

    Tokens per chunk: ``sum(n_latent) * n_codebooks``; ``vocab_size = codebook_size``.
    The other options are :class:`~dsd_bench.tokenizers.learned.LearnedTokenizer`'s.

    >>> tok = ResidualVQTokenizer(chunk_len=4, dim=3, n_latent=2, n_codebooks=3, codebook_size=16)
    >>> tok.vocab_size, tok.tokens_per_chunk(), tok.weight_shapes()["group0.codebooks"]
    (16, 6, (3, 16, 16))
    """

    type_name = "rvq"
    _QUANTIZER = ("codebook_size", "n_codebooks", "code_dim")

    def __init__(self, chunk_len: int = 20, dim: int | None = None, groups=None, n_latent=2, codebook_size: int = 256,
                 n_codebooks: int = 4, code_dim: int = 16, **options):
        self.codebook_size = _int("codebook_size", codebook_size, 2)
        self.n_codebooks = _int("n_codebooks", n_codebooks, 1)
        self.code_dim = _int("code_dim", code_dim, 1)
        super().__init__(chunk_len, dim, groups, n_latent, **options)

    @property
    def latent_dim(self) -> int:
        """``code_dim``."""
        return self.code_dim

    @property
    def tokens_per_latent(self) -> int:
        """``n_codebooks``: one token per residual level."""
        return self.n_codebooks

    @property
    def vocab_size(self) -> int:
        """``codebook_size``."""
        return self.codebook_size

    def codebooks(self, group: int = 0) -> np.ndarray:
        """The codebooks ``(n_codebooks, codebook_size, code_dim)`` of channel group ``group``."""
        self._need_fit()
        key = f"group{group}.codebooks"
        if key not in self._w64:
            raise ShapeError(f"group: expected one of 0..{len(self.group_token_slices()) - 1}, received {group!r}")
        return self._w64[key]

    def _quantizer_config(self) -> dict:
        return {"codebook_size": self.codebook_size, "n_codebooks": self.n_codebooks, "code_dim": self.code_dim}

    def _extra_shapes(self, group: int) -> dict:
        return {f"group{group}.codebooks": (self.n_codebooks, self.codebook_size, self.code_dim)}

    def _quantize(self, z: np.ndarray, group: int) -> np.ndarray:
        n, k, d = z.shape
        return residual_quantize(z.reshape(n * k, d), self.codebooks(group)).reshape(n, k * self.n_codebooks)

    def _dequantize(self, ids: np.ndarray, group: int) -> np.ndarray:
        n = ids.shape[0]
        return residual_dequantize(ids.reshape(n, -1, self.n_codebooks), self.codebooks(group))
