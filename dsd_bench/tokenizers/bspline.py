"""``BSplineTokenizer`` (BEAST): a chunk as the quantized control points of a clamped B-spline.

* Basis: clamped uniform B-spline of degree ``p`` (default 4) with ``n`` control
  points (default 10): knots ``p`` zeros, ``linspace(0, 1, n - p + 1)``, ``p`` ones;
  Cox-de Boor over the time grid ``linspace(0, 1, T)`` (``T`` = ``chunk_len``,
  default 20). Channels listed in ``gripper_dims`` use a degree-0
  (piecewise-constant) spline over ``n`` equal pieces instead.
* Fit: ridge least squares (``reg = 1e-9``) through a pseudo-inverse ``P`` ``(n, T)``
  computed once, so all control points of a batch are one matmul
  ``P @ chunk -> (..., n, D)``.
* Quantization: each control point ``(k, d)`` in 256 equal-width bins (see
  :mod:`~dsd_bench.tokenizers.base`) within bounds ``low[k, d] .. high[k, d]``
  fitted once by :meth:`~BSplineTokenizer.fit` (min and max over the training
  chunks) and then **frozen**: ``encode`` never widens them, it clips control
  points outside them. ``fixed_bounds`` pins the bounds of chosen channels
  (the DSD codecs pin direction channels to ``[-1, 1]``).
* Token order: control-point-major, token ``k * D + d`` is control point ``k`` of
  channel ``d`` (all channels of control point 0, then control point 1, ...);
  ``n * D`` tokens per chunk.

Because the basis is non-negative and sums to one at every step, the decoded
chunk is within half a bin (``max (high - low) / 512``) of the fitted spline; a
chunk that *is* such a spline is fitted exactly. With the defaults, sinusoids of
up to one period per 20-step chunk in ``[-1, 1]`` come back within 0.01 (tested).

>>> import numpy as np
>>> from dsd_bench.tokenizers import BSplineTokenizer
>>> tok = BSplineTokenizer(n_ctrl=5, degree=3, chunk_len=10)
>>> t = np.linspace(0, 1, 10)
>>> chunks = np.stack([np.stack([np.sin(t + a), np.cos(2 * t + a)], -1) for a in (0.0, 0.5, 1.0)])
>>> tok.fit(chunks).encode(chunks).shape          # 5 control points x 2 channels
(3, 10)
>>> bool(np.abs(tok.decode(tok.encode(chunks)) - chunks).max() < 0.02)
True
"""

from __future__ import annotations

import numpy as np

from dsd_bench.errors import NotFittedError, ShapeError, StatisticsError
from dsd_bench.tokenizers.base import ChunkTokenizer, bin_centers, check_chunk, check_tokens, quantize

__all__ = ["BSplineTokenizer", "bspline_basis", "clamped_knots"]

_MIN_WIDTH = 1e-8


def clamped_knots(n_ctrl: int, degree: int) -> np.ndarray:
    """``degree`` zeros, ``linspace(0, 1, n_ctrl - degree + 1)``, ``degree`` ones (length ``n_ctrl + degree + 1``).

    >>> clamped_knots(5, 2)
    array([0.        , 0.        , 0.        , 0.33333333, 0.66666667,
           1.        , 1.        , 1.        ])
    """
    return np.concatenate([np.zeros(degree), np.linspace(0, 1, n_ctrl - degree + 1), np.ones(degree)])


def bspline_basis(t: np.ndarray, knots: np.ndarray, degree: int) -> np.ndarray:
    """Cox-de Boor basis ``(len(t), len(knots) - degree - 1)`` at points ``t`` in ``[0, 1]``.

    Intervals are half-open ``[k_i, k_{i+1})`` except the last non-empty one,
    which also holds ``t = 1``; ``0 / 0`` terms are 0.

    >>> bspline_basis(np.array([0.0, 0.5, 1.0]), clamped_knots(3, 2), 2)
    array([[1.  , 0.  , 0.  ],
           [0.25, 0.5 , 0.25],
           [0.  , 0.  , 1.  ]])
    """
    t = np.asarray(t, dtype=np.float64)[:, None]
    k = np.asarray(knots, dtype=np.float64)
    left, right = k[:-1], k[1:]
    b = ((t >= left) & (t < right)).astype(np.float64)
    last = np.flatnonzero(left < right)[-1]
    b[t[:, 0] >= right[last], last] = 1.0
    for p in range(1, degree + 1):
        d1 = k[p:-1] - k[:-p - 1]
        d2 = k[p + 1:] - k[1:-p]
        a = np.divide(t - k[:-p - 1], d1, out=np.zeros((t.shape[0], d1.shape[0])), where=d1 > 0)
        c = np.divide(k[p + 1:] - t, d2, out=np.zeros((t.shape[0], d2.shape[0])), where=d2 > 0)
        b = a * b[:, :-1] + c * b[:, 1:]
    return b


class BSplineTokenizer(ChunkTokenizer):
    """BEAST: ``n_ctrl`` quantized B-spline control points per channel; ``n_ctrl * D`` tokens per chunk.

    ``gripper_dims``: channels fitted with the degree-0 spline (piecewise-constant
    over ``n_ctrl`` equal pieces: each control point is the mean of the steps of
    its piece). ``fixed_bounds``: ``{channel: (low, high)}`` bounds that
    :meth:`fit` does not estimate.
    """

    type_name = "bspline"
    ordinal = True  # ids are the bins of each control point, in increasing order

    def __init__(self, n_ctrl: int = 10, degree: int = 4, chunk_len: int = 20, n_bins: int = 256,
                 gripper_dims=(), fixed_bounds=None, reg: float = 1e-9, dim: int | None = None):
        for name, v, lo in (("n_ctrl", n_ctrl, 1), ("degree", degree, 0), ("chunk_len", chunk_len, 1),
                            ("n_bins", n_bins, 1)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ShapeError(f"{name}: expected an integer >= {lo}, received {v!r}")
        if degree >= n_ctrl:
            raise ShapeError(f"degree: expected degree < n_ctrl ({n_ctrl}), received {degree}")
        if n_ctrl > chunk_len:
            raise ShapeError(f"n_ctrl: expected at most chunk_len ({chunk_len}) control points (more cannot be "
                             f"fitted from {chunk_len} steps), received {n_ctrl}")
        self.n_ctrl, self.degree, self.chunk_len, self.n_bins = int(n_ctrl), int(degree), int(chunk_len), int(n_bins)
        self.reg = float(reg)
        self.gripper_dims = tuple(sorted(int(g) for g in gripper_dims))
        self.fixed_bounds = {int(k): (float(v[0]), float(v[1])) for k, v in (fixed_bounds or {}).items()}
        for k, (lo, hi) in self.fixed_bounds.items():
            if not hi > lo:
                raise StatisticsError(f"fixed_bounds[{k}]: expected low < high, received ({lo}, {hi})")
        self.dim = None if dim is None else int(dim)
        if self.dim is not None:
            self._check_channels(self.dim)
        self.low: np.ndarray | None = None
        self.high: np.ndarray | None = None
        grid = np.linspace(0, 1, self.chunk_len)
        self.basis = bspline_basis(grid, clamped_knots(self.n_ctrl, self.degree), self.degree)
        self.gripper_basis = bspline_basis(grid, np.linspace(0, 1, self.n_ctrl + 1), 0)
        self.pinv = self._pinv(self.basis)
        self.gripper_pinv = self._pinv(self.gripper_basis)

    def _pinv(self, b: np.ndarray) -> np.ndarray:
        """Ridge pseudo-inverse ``(B^T B + reg I)^-1 B^T`` ``(n, T)``."""
        return np.linalg.solve(b.T @ b + self.reg * np.eye(b.shape[1]), b.T)

    def _check_channels(self, dim: int) -> None:
        bad = [g for g in (*self.gripper_dims, *self.fixed_bounds) if not 0 <= g < dim]
        if bad:
            raise ShapeError(f"gripper_dims/fixed_bounds: channels {bad} do not exist in {dim}-D chunks "
                             f"(expected indices in [0, {dim}))")

    @property
    def vocab_size(self) -> int:
        """``n_bins`` (256): one shared id range for every control point."""
        return self.n_bins

    @property
    def fitted(self) -> bool:
        return self.low is not None

    def tokens_per_chunk(self, chunk_len: int | None = None, dim: int | None = None) -> int:
        """``n_ctrl * D`` (``chunk_len`` must be this tokenizer's)."""
        t, d = self._shape(chunk_len, dim)
        if t != self.chunk_len:
            raise ShapeError(f"chunk_len: this tokenizer's basis is for {self.chunk_len} steps, received {t}")
        return self.n_ctrl * d

    def control_points(self, chunk) -> np.ndarray:
        """Least-squares control points ``(..., n_ctrl, D)`` of chunks ``(..., T, D)`` (one batched matmul)."""
        x = check_chunk(chunk, self.chunk_len, self.dim)
        if self.dim is None:
            self._check_channels(x.shape[-1])
        ctrl = np.matmul(self.pinv, x)
        if self.gripper_dims:
            g = list(self.gripper_dims)
            ctrl[..., g] = np.matmul(self.gripper_pinv, x[..., g])
        return ctrl

    def curve(self, ctrl) -> np.ndarray:
        """The spline ``(..., T, D)`` of control points ``(..., n_ctrl, D)``."""
        ctrl = np.asarray(ctrl, dtype=np.float64)
        out = np.matmul(self.basis, ctrl)
        if self.gripper_dims:
            g = list(self.gripper_dims)
            out[..., g] = np.matmul(self.gripper_basis, ctrl[..., g])
        return out

    def fit(self, chunks) -> "BSplineTokenizer":
        """Fit the per-control-point bounds ``(n_ctrl, D)`` on ``chunks`` ``(N, T, D)``, once.

        ``low``/``high`` are the min/max of the fitted control points (channels in
        ``fixed_bounds`` take those); a bound of zero width is widened by 1e-8 on
        each side. They stay fixed until ``fit`` is called again.
        """
        x = check_chunk(chunks, self.chunk_len, self.dim, "chunks")
        self._check_channels(x.shape[-1])
        ctrl = self.control_points(x).reshape(-1, self.n_ctrl, x.shape[-1])
        if ctrl.shape[0] == 0:
            raise StatisticsError(f"chunks: expected at least one chunk to fit bounds on, received shape {x.shape}")
        low, high = ctrl.min(0), ctrl.max(0)
        for k, (lo, hi) in self.fixed_bounds.items():
            low[:, k], high[:, k] = lo, hi
        narrow = high - low < _MIN_WIDTH
        low[narrow] -= _MIN_WIDTH
        high[narrow] += _MIN_WIDTH
        self.dim, self.low, self.high = x.shape[-1], low, high
        return self

    def _need_fit(self):
        if self.low is None:
            raise NotFittedError("BSplineTokenizer: the control-point bounds are not fitted; call fit(chunks) first")

    def encode(self, chunk) -> np.ndarray:
        """Chunks ``(..., T, D)`` -> tokens ``(..., n_ctrl * D)`` (control-point-major; clipped to the bounds)."""
        self._need_fit()
        ctrl = self.control_points(chunk)
        tok = quantize(ctrl, self.low, self.high, self.n_bins)
        return tok.reshape(ctrl.shape[:-2] + (self.n_ctrl * self.dim,))

    def decode_control_points(self, tokens) -> np.ndarray:
        """Tokens ``(..., n_ctrl * D)`` -> dequantized control points ``(..., n_ctrl, D)``."""
        self._need_fit()
        tok = check_tokens(tokens, self.n_bins, self.n_ctrl * self.dim)
        tok = tok.reshape(tok.shape[:-1] + (self.n_ctrl, self.dim))
        return bin_centers(tok, self.low, self.high, self.n_bins)

    def decode(self, tokens) -> np.ndarray:
        """Tokens ``(..., n_ctrl * D)`` -> chunks ``(..., T, D)``."""
        return self.curve(self.decode_control_points(tokens))

    def control_point_weights(self) -> np.ndarray:
        """``(n_ctrl, T)``: how much each step counts for each control point (rows sum to 1).

        ``basis[t, k] / sum_t basis[t, k]``: used to map per-step loss weights onto
        control-point tokens (a basis-weighted mean over the steps the control
        point shapes).
        """
        b = self.basis.T
        return b / b.sum(1, keepdims=True)

    def to_dict(self) -> dict:
        return {"type": self.type_name, "n_ctrl": self.n_ctrl, "degree": self.degree, "chunk_len": self.chunk_len,
                "n_bins": self.n_bins, "gripper_dims": list(self.gripper_dims), "reg": self.reg, "dim": self.dim,
                "fixed_bounds": {str(k): list(v) for k, v in self.fixed_bounds.items()},
                "low": None if self.low is None else self.low.tolist(),
                "high": None if self.high is None else self.high.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "BSplineTokenizer":
        cls._check_type(d)
        tok = cls(d["n_ctrl"], d["degree"], d["chunk_len"], d["n_bins"], d.get("gripper_dims", ()),
                  {int(k): v for k, v in d.get("fixed_bounds", {}).items()}, d.get("reg", 1e-9), d.get("dim"))
        if d.get("low") is not None:
            low, high = np.asarray(d["low"], float), np.asarray(d["high"], float)
            want = (tok.n_ctrl, tok.dim)
            if low.shape != want or high.shape != want:
                raise StatisticsError(f"bspline bounds: expected shape {want}, received {low.shape} and {high.shape}")
            tok.low, tok.high = low, high
        return tok
