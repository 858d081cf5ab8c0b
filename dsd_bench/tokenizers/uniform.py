"""``UniformBinTokenizer``: every value of a chunk in ``B`` equal-width bins (OpenVLA's BIN, fixed).

Bins: ``B`` (default 256) equal-width bins on ``[low, high]`` (default ``[-1, 1]``)
with ``B`` centres; bin ``i`` covers ``[low + i w, low + (i + 1) w)``,
``w = (high - low) / B``, and decodes to its centre. Unlike OpenVLA's
``np.digitize`` against ``linspace(-1, 1, 256)`` (255 usable centres, the top edge
folded into the last one), every id in ``[0, B)`` is used and
``|decode(encode(x)) - x| <= w / 2`` for every ``x`` inside the range.
Values outside ``[low, high]`` are **clipped** into the first or last bin (their
error is then ``w / 2`` plus the distance to the range).

``low`` and ``high`` may be vectors with one entry per channel (the codecs give
the gripper its own range). Token order is time-major: for a chunk ``(T, D)``,
token ``t * D + d`` is channel ``d`` at step ``t``; ``T * D`` tokens per chunk.

>>> import numpy as np
>>> from dsd_bench.tokenizers import UniformBinTokenizer
>>> tok = UniformBinTokenizer(n_bins=256)
>>> chunk = np.array([[[-1.0, 0.0], [0.5, 1.0]]])        # (1, T=2, D=2)
>>> tok.encode(chunk)
array([[  0, 128, 192, 255]])
>>> tok.decode(tok.encode(chunk), dim=2)
array([[[-0.99609375,  0.00390625],
        [ 0.50390625,  0.99609375]]])
"""

from __future__ import annotations

import numpy as np

from dsd_bench.errors import NonFiniteError, ShapeError, StatisticsError, TokenError
from dsd_bench.tokenizers.base import ChunkTokenizer, TOKEN_DTYPE, check_chunk, check_tokens

__all__ = ["UniformBinTokenizer"]

_BLOCK_ROWS = 4096


class UniformBinTokenizer(ChunkTokenizer):
    """``B`` equal-width bins per value; ``T * D`` time-major tokens per chunk.

    ``chunk_len`` and ``dim`` are optional: when given (or recorded by
    :meth:`fit`, which learns nothing else) ``encode`` checks them and ``decode``
    knows the output shape. Per-channel ``low``/``high`` fix ``dim``.
    """

    type_name = "uniform_bins"
    ordinal = True  # ids are the bins in increasing order

    def __init__(self, n_bins: int = 256, low=-1.0, high=1.0, chunk_len: int | None = None,
                 dim: int | None = None):
        if isinstance(n_bins, bool) or not isinstance(n_bins, (int, np.integer)) or n_bins < 1:
            raise TokenError(f"n_bins: expected a positive integer, received {n_bins!r}")
        self.n_bins = int(n_bins)
        lo, hi = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        if lo.ndim > 1 or hi.ndim > 1 or (lo.ndim == 1 and hi.ndim == 1 and lo.shape != hi.shape):
            raise StatisticsError(f"low/high: expected scalars or vectors of one length, received shapes "
                                  f"{lo.shape} and {hi.shape}")
        lo, hi = np.broadcast_arrays(lo, hi)
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or np.any(hi <= lo):
            raise StatisticsError(f"low/high: expected finite bounds with high > low, received low={lo.tolist()}, "
                                  f"high={hi.tolist()}")
        per_channel = lo.ndim == 1
        if per_channel and dim is not None and int(dim) != lo.shape[0]:
            raise ShapeError(f"dim: expected {lo.shape[0]} (one entry per low/high), received {dim}")
        self.low, self.high = lo.copy(), hi.copy()
        self.chunk_len = None if chunk_len is None else int(chunk_len)
        self.dim = lo.shape[0] if per_channel else (None if dim is None else int(dim))
        self._scale = self.n_bins / (self.high - self.low)
        self._offset = -self.low * self._scale
        self._width = (self.high - self.low) / self.n_bins
        self._first_center = self.low + 0.5 * self._width

    @property
    def vocab_size(self) -> int:
        """``n_bins``: ids ``0 .. n_bins - 1``."""
        return self.n_bins

    @property
    def bin_width(self) -> np.ndarray:
        """``(high - low) / n_bins`` (a scalar, or one per channel)."""
        return self._width

    def tokens_per_chunk(self, chunk_len: int | None = None, dim: int | None = None) -> int:
        """``T * D``."""
        t, d = self._shape(chunk_len, dim)
        return t * d

    def fit(self, chunks) -> "UniformBinTokenizer":
        """Record ``T`` and ``D`` of ``chunks`` ``(N, T, D)``; the bins themselves are fixed."""
        arr = check_chunk(chunks, self.chunk_len, self.dim, "chunks")
        self.chunk_len, self.dim = arr.shape[-2], arr.shape[-1]
        return self

    def _tiled(self, dim: int, dtype) -> tuple[np.ndarray, ...]:
        """``(scale, offset, width, first_centre)`` tiled over one block of ``_BLOCK_ROWS`` rows (cached).

        Flat, full-length operands keep numpy's inner loops long: broadcasting a
        ``(D,)`` vector over ``(n, D)`` runs an inner loop of length ``D`` and is
        several times slower.
        """
        key = (dim, np.dtype(dtype).str)
        cache = self.__dict__.setdefault("_tile_cache", {})
        if key not in cache:
            def tile(v):
                return np.tile(np.broadcast_to(v, (dim,)).astype(dtype), _BLOCK_ROWS)
            cache[key] = tuple(tile(v) for v in (self._scale, self._offset, self._width, self._first_center))
        return cache[key]

    def encode(self, chunk) -> np.ndarray:
        """``(..., T, D)`` -> ``(..., T * D)`` int64 bin ids (time-major; out-of-range values clipped)."""
        x = np.asarray(chunk)
        if (x.dtype != np.float32 and x.dtype != np.float64) or x.ndim < 2 or (
                self.chunk_len is not None and x.shape[-2] != self.chunk_len) or (
                self.dim is not None and x.shape[-1] != self.dim):
            x = check_chunk(x, self.chunk_len, self.dim)  # converts, or raises with the message
        d = x.shape[-1]
        flat_in = np.ascontiguousarray(x).reshape(-1)
        out = np.empty(flat_in.shape, dtype=TOKEN_DTYPE)
        scale, offset, _, _ = self._tiled(d, x.dtype)
        step = scale.shape[0]
        buf = np.empty(min(step, flat_in.shape[0]), dtype=x.dtype)
        top = self.n_bins - 1
        for start in range(0, flat_in.shape[0], step):  # cache-sized blocks, not a loop per action
            rows = flat_in[start:start + step]
            m = rows.shape[0]
            b = buf[:m]
            np.multiply(rows, scale[:m], out=b)
            b += offset[:m]
            # NaN and inf survive the sum, so one reduction checks the block's finiteness.
            if not np.isfinite(b.sum()):
                check_chunk(x, None, None)
                raise NonFiniteError("chunk: the scaled values overflowed to inf")  # pragma: no cover
            # Clip before the cast: truncation of a non-negative number is its floor.
            # (maximum/minimum with out= are faster than np.clip in numpy 1.x.)
            np.maximum(b, 0, out=b)
            np.minimum(b, top, out=b)
            out[start:start + step] = b
        return out.reshape(x.shape[:-2] + (x.shape[-2] * d,))

    def decode(self, tokens, dim: int | None = None) -> np.ndarray:
        """``(..., T * D)`` ids -> ``(..., T, D)`` bin centres (float64).

        ``dim`` is needed unless it was given to the constructor or recorded by :meth:`fit`.
        """
        d = self.dim if dim is None else int(dim)
        if d is None:
            self._shape(self.chunk_len, None)  # raises NotFittedError
        length = None if self.chunk_len is None else self.chunk_len * d
        tok = check_tokens(tokens, self.n_bins, length)
        if tok.shape[-1] % d:
            raise TokenError(f"tokens: expected a multiple of dim={d} tokens per chunk, received {tok.shape[-1]}")
        flat = np.ascontiguousarray(tok).reshape(-1)
        out = np.empty(flat.shape, dtype=np.float64)
        _, _, width, first = self._tiled(d, np.float64)
        step = width.shape[0]
        for start in range(0, flat.shape[0], step):
            o = out[start:start + step]
            m = o.shape[0]
            o[...] = flat[start:start + step]
            o *= width[:m]
            o += first[:m]
        return out.reshape(tok.shape[:-1] + (tok.shape[-1] // d, d))

    def to_dict(self) -> dict:
        return {"type": self.type_name, "n_bins": self.n_bins, "low": self.low.tolist(),
                "high": self.high.tolist(), "chunk_len": self.chunk_len, "dim": self.dim}

    @classmethod
    def from_dict(cls, d: dict) -> "UniformBinTokenizer":
        cls._check_type(d)
        return cls(d["n_bins"], d["low"], d["high"], d.get("chunk_len"), d.get("dim"))
