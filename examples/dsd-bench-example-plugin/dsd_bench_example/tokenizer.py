"""LEGENDRE: a normalized action chunk as the binned coefficients of a Legendre-polynomial fit over time.

Each channel of a chunk ``(T, D)`` (values in ``[-1, 1]``, as dsd-bench's normalizers give them) is fitted by
least squares with the Legendre polynomials ``P_0 .. P_K`` on ``T`` equally spaced times in ``[-1, 1]``:
``c = P x`` with ``P = pinv(V)``, ``V[i, j] = P_j(t_i)``. Each coefficient is quantized into ``n_bins`` equal-width
bins on ``[-r_j, r_j]``, where ``r_j = sum_i |P[j, i]|`` is the largest ``|c_j|`` any chunk inside ``[-1, 1]``
can have: the bounds follow from ``T`` and ``K`` alone, never from data, so the tokens of two datasets mean the
same. Tokens are coefficient-major (all channels of ``c_0``, then of ``c_1``, ...): ``(K + 1) D`` per chunk,
against ``T D`` for uniform binning. Ids are bins in increasing order, so median decoding applies (``ordinal``).

Unlike BEAST's B-splines (local support, one control point per knot span), the basis is global and
orthogonal in the continuous limit: ``c_0`` is the chunk's mean, ``c_1`` its trend, the rest its curvature.

>>> import numpy as np
>>> tok = LegendreTokenizer(chunk_len=20, dim=2, degree=3).fit(np.zeros((1, 20, 2)))
>>> t = np.linspace(-1, 1, 20)
>>> chunk = np.stack([0.5 * t, 0.2 - 0.3 * t ** 2], axis=-1)   # inside the span of P_0..P_3
>>> tokens = tok.encode(chunk)
>>> tokens.shape, tok.vocab_size, tok.tokens_per_chunk()
((8,), 256, 8)
>>> bool(np.abs(tok.decode(tokens) - chunk).max() < 0.02)
True
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import legendre

from dsd_bench.errors import OutOfRangeError
from dsd_bench.tokenizers.base import ChunkTokenizer, bin_centers, check_chunk, check_tokens, quantize

__all__ = ["LegendreTokenizer"]


class LegendreTokenizer(ChunkTokenizer):
    """Binned Legendre coefficients of each channel (module docstring). ``degree``: ``K``; ``n_bins``: bins per
    coefficient. Built by dsd-bench's codecs as ``LegendreTokenizer(chunk_len=T, dim=D, **options)``."""

    type_name = "example_legendre"
    ordinal = True

    def __init__(self, chunk_len: int | None = None, dim: int | None = None, degree: int = 5, n_bins: int = 256):
        for name, value, low in (("degree", degree, 0), ("n_bins", n_bins, 2)):
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise OutOfRangeError(f"LegendreTokenizer: {name}: expected an integer >= {low}, received {value!r}")
        if chunk_len is not None and degree >= chunk_len:
            raise OutOfRangeError(f"LegendreTokenizer: degree: expected < chunk_len ({chunk_len}) so that the fit is "
                                  f"determined, received {degree}")
        self.chunk_len, self.dim, self.degree, self.n_bins = chunk_len, dim, degree, n_bins
        self._projection = self._basis = self._radius = None
        if chunk_len is not None:
            self._build()

    def _build(self) -> None:
        times = np.linspace(-1.0, 1.0, self.chunk_len)
        self._basis = legendre.legvander(times, self.degree)            # (T, K + 1)
        self._projection = np.linalg.pinv(self._basis)                   # (K + 1, T)
        self._radius = np.abs(self._projection).sum(axis=1)[:, None]     # (K + 1, 1): max |c_j| for |x| <= 1

    @property
    def vocab_size(self) -> int:
        return self.n_bins

    def tokens_per_chunk(self, chunk_len: int | None = None, dim: int | None = None) -> int:
        _, d = self._shape(chunk_len, dim)
        return (self.degree + 1) * d

    def fit(self, chunks) -> "LegendreTokenizer":
        """Nothing is learned: records ``T`` and ``D`` (the bounds follow from them)."""
        arr = check_chunk(chunks, self.chunk_len, self.dim, "chunks")
        if self.chunk_len is None:
            self.chunk_len = arr.shape[-2]
            self._build()
        self.dim = arr.shape[-1]
        return self

    def encode(self, chunk) -> np.ndarray:
        self._shape(None, None)
        x = np.clip(check_chunk(chunk, self.chunk_len, self.dim), -1.0, 1.0)
        coefficients = np.einsum("kt,...td->...kd", self._projection, x)   # einsum: no BLAS, the same sums anywhere
        ids = quantize(coefficients, -self._radius, self._radius, self.n_bins)
        return ids.reshape(*x.shape[:-2], -1)

    def decode(self, tokens) -> np.ndarray:
        ids = check_tokens(tokens, self.n_bins, self.tokens_per_chunk())
        coefficients = bin_centers(ids.reshape(*ids.shape[:-1], self.degree + 1, self.dim), -self._radius,
                                   self._radius, self.n_bins)
        return np.einsum("tk,...kd->...td", self._basis, coefficients)

    def token_channels(self, chunk_len: int | None = None, dim: int | None = None) -> np.ndarray:
        _, d = self._shape(chunk_len, dim)
        return np.tile(np.arange(d), self.degree + 1)

    def to_dict(self) -> dict:
        return {"type": self.type_name, "chunk_len": self.chunk_len, "dim": self.dim, "degree": self.degree,
                "n_bins": self.n_bins}

    @classmethod
    def from_dict(cls, d: dict) -> "LegendreTokenizer":
        cls._check_type(d)
        return cls(d["chunk_len"], d["dim"], d["degree"], d["n_bins"])
