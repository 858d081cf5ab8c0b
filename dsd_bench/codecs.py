"""Named action codecs: representation (raw | DSD) + normalizer + tokenizer, chunk <-> tokens.

=========  ==============  ==========================================  =====================
name       representation  normalizer                                  tokenizer
=========  ==============  ==========================================  =====================
BIN        raw             :class:`~dsd_bench.actions.PercentileNormalizer`  uniform bins
DSD-BIN    DSD             :class:`~dsd_bench.actions.ScaleNormalizer`       uniform bins
BEAST      raw             percentile                                  B-spline (BEAST)
DSD-BEAST  DSD             scale                                       B-spline (BEAST)
FAST       raw             percentile                                  DCT + BPE (FAST)
DSD-FAST   DSD             scale                                       DCT + BPE (FAST)
=========  ==============  ==========================================  =====================

**Normalization.** Raw codecs use OpenVLA's ``BOUNDS_Q99`` per dataset
(``shared=False``, the default; ``shared=True`` pools all datasets into one set
of statistics); the gripper is masked out and passes unchanged. DSD codecs
normalize only the scale channels (``s_pos``, ``s_ori``) of physical magnitudes,
with one set of parameters shared by all datasets (``shared=True``, the default,
for co-training) or one per dataset (``shared=False``, target-specific); the
direction channels keep their fixed bounds ``[-1, 1]`` and are never normalized.
``decode(tokens, dataset=name)`` denormalizes with that dataset's statistics
(target-specific denormalization); ``dataset`` may also be a
:class:`~dsd_bench.actions.DatasetStatistics` of a new target.

**Token order** (one flat ``(..., L)`` int64 array per chunk; ``D`` is 7 raw or 9
DSD channels per arm, in :attr:`ActionLayout.raw_names` / ``dsd_names`` order):

* BIN, DSD-BIN: time-major, token ``t * D + c`` is channel ``c`` at step ``t``
  (``L = T * D``: 140 / 180 at ``T = 20``); vocabulary ``n_bins`` (256).
* BEAST, DSD-BEAST: control-point-major, token ``k * D + c`` is control point ``k``
  of channel ``c`` (``L = n_ctrl * D``: 70 / 90); vocabulary 256.
* FAST, DSD-FAST: BPE ids of the frequency-major DCT coefficient bytes, then one
  ``<eos>`` (id 1), then ``<pad>`` (id 0) up to ``L = T * D + 1`` (141 / 181);
  vocabulary as trained (1024 by default). A policy head predicts ``L``
  positions over ``vocab_size`` ids and stops at ``<eos>``.

**Gripper** (it keeps its original encoding, as in the paper: the raw gripper
value, never normalized, is tokenized the same way in a codec and its DSD
counterpart):

* BIN, DSD-BIN: ``n_bins`` equal-width bins whose first and last *centres* are the
  smallest and largest gripper value seen by :meth:`Codec.fit` over all datasets,
  i.e. the range ``[g_min - w/2, g_max + w/2]`` with ``w = (g_max - g_min) / (n_bins - 1)``:
  a binary gripper (``-1/+1`` or ``0/1``) decodes exactly; other values within
  ``w / 2``; values outside are clipped. (A constant gripper gets ``g +- 1``.)
* BEAST, DSD-BEAST: a degree-0 (piecewise-constant) spline over ``n_ctrl`` equal
  pieces; each control point (the mean of its piece's steps) in 256 bins within
  the bounds fitted once by :meth:`Codec.fit`.
* FAST, DSD-FAST: one more channel of the DCT, as in upstream FAST.

**Decoding DSD.** Decoded scales are clipped to ``[-1, 1]`` (a magnitude is never
negative), then denormalized, then :func:`~dsd_bench.actions.dsd_to_raw`
renormalizes each decoded direction. BEAST and FAST can decode a direction of
near-zero norm (``< 1e-6``): it becomes ``e3`` with zero motion when its decoded
scale lies in the lowest bin (normalized ``<= -1 + 2 / n_bins``, a negligible
motion); otherwise :class:`~dsd_bench.errors.DecodeError` names the positions
(``strict=False`` zeroes those motions and warns instead).

>>> import numpy as np
>>> from dsd_bench.codecs import make_codec
>>> rng = np.random.default_rng(0)
>>> def chunks(speed):
...     a = rng.normal(0, speed, (50, 20, 7)); a[..., 6] = np.sign(a[..., 6]); return a
>>> data = {"bridge": chunks(0.01), "viola": chunks(0.03)}
>>> codec = make_codec("DSD-BIN", chunk_len=20).fit(data)
>>> codec.vocab_size, codec.tokens_per_chunk
(256, 180)
>>> tokens = codec.encode(data["bridge"][:2], dataset="bridge")
>>> tokens.shape
(2, 180)
>>> back = codec.decode(tokens, dataset="viola")
>>> back.shape
(2, 20, 7)
>>> np.array_equal(back[..., 6], data["bridge"][:2, :, 6])      # the gripper decodes exactly
True
"""

from __future__ import annotations

import json
import os
import warnings
from typing import Mapping

import numpy as np

from dsd_bench.actions import ActionLayout, DatasetStatistics, PercentileNormalizer, ScaleNormalizer
from dsd_bench.actions.dsd import MIN_DIRECTION_NORM, dsd_to_raw, raw_to_dsd
from dsd_bench.errors import (ArgumentTypeError, DecodeError, LayoutError, NotFittedError, StatisticsError,
                              TokenError, UnknownNameError)
from dsd_bench.tokenizers import BSplineTokenizer, FASTTokenizer, UniformBinTokenizer, tokenizer_from_dict
from dsd_bench.tokenizers.base import check_chunk

__all__ = ["CODEC_NAMES", "Codec", "make_codec", "codec_from_json"]

CODEC_NAMES = ("BIN", "DSD-BIN", "BEAST", "DSD-BEAST", "FAST", "DSD-FAST")
_FORMAT = "dsd-bench-codec"
_SHARED = "*shared*"


class Codec:
    """One named pipeline; build it with :func:`make_codec` (see the module docstring).

    ``n_ctrl`` / ``degree`` (BEAST) default to ``min(10, chunk_len)`` and
    ``min(4, n_ctrl - 1)``; ``scale`` / ``vocab_size`` (FAST) to 10 and 1024.
    """

    def __init__(self, name: str, chunk_len: int = 20, layout: ActionLayout | None = None, *,
                 shared: bool | None = None, n_bins: int = 256, n_ctrl: int | None = None,
                 degree: int | None = None, scale: float = 10.0, vocab_size: int = 1024):
        if name not in CODEC_NAMES:
            raise UnknownNameError(f"codec name: expected one of {CODEC_NAMES}, received {name!r}")
        if layout is not None and not isinstance(layout, ActionLayout):
            raise LayoutError(f"layout: expected an ActionLayout or None, received {type(layout).__name__}")
        self.name = name
        self.representation = "dsd" if name.startswith("DSD-") else "raw"
        self.family = name.split("-")[-1]
        self.chunk_len = int(chunk_len)
        self.layout = layout if layout is not None else ActionLayout()
        self.shared = (self.representation == "dsd") if shared is None else bool(shared)
        self.n_bins = int(n_bins)
        lay = self.layout
        is_dsd = self.representation == "dsd"
        self.dim = lay.dsd_dim if is_dsd else lay.raw_dim
        self.channel_names = lay.dsd_names if is_dsd else lay.raw_names
        self.gripper_index = lay.dsd_gripper_index if is_dsd else lay.raw_gripper_index
        # Channels whose tokens carry the direction of motion (DSD: n_pos/n_ori; raw: translation + rotation).
        self.direction_index = lay.dsd_direction_index if is_dsd else np.setdiff1d(
            np.arange(self.dim), self.gripper_index)
        self.options: dict = {}
        if self.family == "BEAST":
            n_ctrl = min(10, self.chunk_len) if n_ctrl is None else int(n_ctrl)
            degree = min(4, n_ctrl - 1) if degree is None else int(degree)
            self.options = {"n_ctrl": n_ctrl, "degree": degree}
            fixed = {int(i): (-1.0, 1.0) for i in self.direction_index} if is_dsd else {}
            self.tokenizer = BSplineTokenizer(n_ctrl, degree, self.chunk_len, self.n_bins,
                                              gripper_dims=self.gripper_index.tolist(), fixed_bounds=fixed)
        elif self.family == "FAST":
            self.options = {"scale": float(scale), "vocab_size": int(vocab_size)}
            self.tokenizer = FASTTokenizer(scale, vocab_size, self.chunk_len, self.dim)
        else:
            self.tokenizer = self._bin_tokenizer(np.full(len(self.gripper_index), -1.0),
                                                 np.full(len(self.gripper_index), 1.0))
        self.normalizers: dict[str, object] = {}
        self.datasets: list[str] = []
        self.fitted = False

    # --- construction helpers -----------------------------------------------------------------
    def _bin_tokenizer(self, g_min: np.ndarray, g_max: np.ndarray) -> UniformBinTokenizer:
        low, high = np.full(self.dim, -1.0), np.full(self.dim, 1.0)
        same = g_max - g_min <= 0
        g_min, g_max = np.where(same, g_min - 1, g_min), np.where(same, g_max + 1, g_max)
        half = (g_max - g_min) / (self.n_bins - 1) / 2 if self.n_bins > 1 else (g_max - g_min) / 2
        low[self.gripper_index], high[self.gripper_index] = g_min - half, g_max + half
        return UniformBinTokenizer(self.n_bins, low, high, self.chunk_len, self.dim)

    def _normalizer_from_stats(self, stats: DatasetStatistics):
        stats.check_dim(self.layout.raw_dim, f"this codec's raw actions ({self.layout!r})")
        if self.representation == "raw":
            return PercentileNormalizer.from_statistics(stats)
        if self.shared:
            shared = self.normalizers[_SHARED]
            factors = {**shared.factors, stats.name: stats.dsd_scale["factor"]}
            return ScaleNormalizer(shared.high, shared.low, self.layout, factors)
        return ScaleNormalizer.from_statistics(stats, self.layout)

    # --- fitting ---------------------------------------------------------------------------------
    def fit(self, raw_actions_by_dataset: Mapping[str, object], scale_factors: Mapping[str, object] | None = None
            ) -> "Codec":
        """Compute statistics and fit the tokenizer on raw chunks ``{dataset: (N, T, raw_dim)}``.

        ``scale_factors`` maps a dataset to the factor from its stored to physical
        units (DSD scale statistics; default 1). The tokenizer (BIN gripper range,
        BEAST bounds, FAST BPE) is fitted once on all datasets' normalized chunks.
        """
        if not isinstance(raw_actions_by_dataset, Mapping) or not raw_actions_by_dataset:
            raise ArgumentTypeError("raw_actions_by_dataset: expected a non-empty mapping {dataset name: raw chunks "
                                    f"(N, {self.chunk_len}, {self.layout.raw_dim})}}, received "
                                    f"{type(raw_actions_by_dataset).__name__}")
        factors = dict(scale_factors or {})
        unknown = sorted(set(factors) - set(raw_actions_by_dataset))
        if unknown:
            raise UnknownNameError(f"scale_factors: datasets {unknown} are not among {sorted(raw_actions_by_dataset)}")
        chunks = {name: check_chunk(a, self.chunk_len, self.layout.raw_dim, f"chunks[{name!r}]")
                  for name, a in raw_actions_by_dataset.items()}
        stats = {name: DatasetStatistics.from_actions(a.reshape(-1, a.shape[-1]), name, self.layout,
                                                      scale_factor=factors.get(name, 1.0))
                 for name, a in chunks.items()}
        self.normalizers = {}
        if self.representation == "raw" and self.shared:
            pooled = DatasetStatistics.from_actions(
                np.concatenate([a.reshape(-1, a.shape[-1]) for a in chunks.values()]), _SHARED, self.layout)
            self.normalizers[_SHARED] = PercentileNormalizer.from_statistics(pooled)
        elif self.representation == "dsd" and self.shared:
            self.normalizers[_SHARED] = ScaleNormalizer.from_statistics(list(stats.values()), self.layout)
        else:
            self.normalizers = {name: self._normalizer_from_stats(s) for name, s in stats.items()}
        self.datasets = list(chunks)
        self.fitted = True
        normalized = np.concatenate([self._normalize(a, name).reshape(-1, self.chunk_len, self.dim)
                                     for name, a in chunks.items()])
        if self.family == "BIN":
            grip = normalized[..., self.gripper_index]
            self.tokenizer = self._bin_tokenizer(grip.min(axis=(0, 1)), grip.max(axis=(0, 1)))
        else:
            self.tokenizer.fit(normalized)
        return self

    def add_dataset(self, stats: DatasetStatistics) -> "Codec":
        """Register a target dataset's statistics for :meth:`decode` (and :meth:`encode`) by its name.

        Raises :class:`~dsd_bench.errors.StatisticsError` when they are for another action dimension.
        """
        self._need_fit()
        norm = self._normalizer_from_stats(stats)
        if self.shared and self.representation == "dsd":
            self.normalizers[_SHARED] = norm
        elif self.shared:
            raise StatisticsError("add_dataset: this raw codec shares one pooled set of statistics (shared=True); "
                                  "a dataset's own statistics would change its token meaning")
        else:
            self.normalizers[stats.name] = norm
        if stats.name not in self.datasets:
            self.datasets.append(stats.name)
        return self

    def _need_fit(self):
        if not self.fitted:
            raise NotFittedError(f"codec {self.name}: no statistics yet; call fit({{dataset: chunks}}) first")

    def _resolve(self, dataset):
        """``(normalizer, dataset name or None)`` for ``dataset`` (a name, None or DatasetStatistics)."""
        self._need_fit()
        if isinstance(dataset, DatasetStatistics):
            return self._normalizer_from_stats(dataset), dataset.name
        if dataset is None and len(self.datasets) == 1:
            dataset = self.datasets[0]
        if dataset is not None and dataset not in self.datasets:
            raise UnknownNameError(f"dataset: expected one of {self.datasets} (or a DatasetStatistics), "
                                   f"received {dataset!r}")
        if self.shared:
            return self.normalizers[_SHARED], dataset
        if dataset is None:
            raise UnknownNameError(f"dataset: codec {self.name} has per-dataset statistics for {self.datasets}; "
                                   "pass dataset=")
        return self.normalizers[dataset], dataset

    def _normalize(self, raw: np.ndarray, dataset) -> np.ndarray:
        norm, name = self._resolve(dataset)
        if self.representation == "raw":
            return norm.normalize(raw)
        return norm.normalize(raw_to_dsd(raw, self.layout), dataset=name)

    # --- public API ------------------------------------------------------------------------------
    @property
    def vocab_size(self) -> int:
        """Number of distinct token ids the policy head predicts."""
        return self.tokenizer.vocab_size

    @property
    def tokens_per_chunk(self) -> int:
        """Token positions per chunk (FAST: the padded width ``T * D + 1``)."""
        return self.tokenizer.tokens_per_chunk(self.chunk_len, self.dim)

    @property
    def token_channels(self) -> np.ndarray | None:
        """Channel of each token position ``(L,)`` (None for FAST, whose BPE tokens mix channels)."""
        if self.family == "FAST":
            return None
        steps = self.chunk_len if self.family == "BIN" else self.options["n_ctrl"]
        return np.tile(np.arange(self.dim), steps)

    @property
    def direction_token_mask(self) -> np.ndarray:
        """``(L,)`` True where a token carries the direction of motion.

        DSD: the ``n_pos``/``n_ori`` tokens; raw: translation and rotation tokens
        (direction and magnitude are entangled there); FAST: every position.
        """
        channels = self.token_channels
        if channels is None:
            return np.ones(self.tokens_per_chunk, bool)
        return np.isin(channels, self.direction_index)

    def normalize(self, raw_chunk, dataset=None) -> np.ndarray:
        """Raw chunks ``(..., T, raw_dim)`` -> the normalized chunks ``(..., T, D)`` the tokenizer sees."""
        x = check_chunk(raw_chunk, self.chunk_len, self.layout.raw_dim, "raw_chunk")
        return self._normalize(x, dataset)

    def encode(self, raw_chunk, dataset=None) -> np.ndarray:
        """Raw chunks ``(..., T, raw_dim)`` -> tokens ``(..., L)`` with ``dataset``'s statistics."""
        return self.tokenizer.encode(self.normalize(raw_chunk, dataset))

    def decode(self, tokens, dataset=None, strict: bool = True) -> np.ndarray:
        """Tokens ``(..., L)`` -> raw chunks ``(..., T, raw_dim)``, denormalized with ``dataset``'s statistics.

        ``strict=False`` (FAST, DSD codecs) repairs malformed FAST sequences and
        zero-norm decoded directions, with a warning, instead of raising.
        """
        norm, name = self._resolve(dataset)
        if self.family == "FAST":
            y = self.tokenizer.decode(tokens, strict=strict)
        else:
            y = self.tokenizer.decode(tokens)
        if self.representation == "raw":
            return norm.denormalize(y)
        y = np.array(y, dtype=np.float64)
        scale_idx = self.layout.dsd_scale_index
        y[..., scale_idx] = np.clip(y[..., scale_idx], -1, 1)
        self._fix_null_directions(y, strict)
        return dsd_to_raw(norm.denormalize(y, dataset=name), self.layout)

    def _direction_groups(self):
        """``[(scale channel, [3 direction channels]), ...]`` per arm, from the DSD channel names."""
        names = self.layout.dsd_names
        groups = []
        for s in self.layout.dsd_scale_index:
            stem = names[s].replace("s_pos", "n_pos").replace("s_ori", "n_ori")
            groups.append((int(s), [names.index(f"{stem}.{a}") for a in "xyz"]))
        return groups

    def _fix_null_directions(self, y: np.ndarray, strict: bool) -> None:
        zero_scale = -1 + 2 / self.n_bins
        for s, dirs in self._direction_groups():
            norm = np.linalg.norm(y[..., dirs], axis=-1)
            null = norm < MIN_DIRECTION_NORM
            if not null.any():
                continue
            moving = null & (y[..., s] > zero_scale)
            if moving.any():
                where = [tuple(int(i) for i in w) for w in np.argwhere(moving)[:5]]
                msg = (f"decode: {int(moving.sum())} decoded {self.channel_names[dirs[0]][:-2]} directions have norm "
                       f"< {MIN_DIRECTION_NORM:g} while their scale is not negligible (normalized > {zero_scale:.4f}), "
                       f"at (..., step) {where}; expected a direction for a moving step")
                if strict:
                    raise DecodeError(msg + " (decode(..., strict=False) zeroes those motions)")
                warnings.warn(msg + "; zeroed those motions", RuntimeWarning, stacklevel=3)
            sub = y[..., dirs]
            sub[null] = (0.0, 0.0, 1.0)
            y[..., dirs] = sub
            y[..., s] = np.where(null, -1.0, y[..., s])

    def loss_weights(self, raw_chunk, tau: float = 0.005, w_min: float = 0.1, dataset=None) -> np.ndarray:
        """Per-token loss weights ``(..., L)``, shaped like ``encode(raw_chunk)``.

        A direction/axis token whose scale is below ``tau`` (a fraction of the
        normalizer's full scale range ``[low, high]``; 0.5 % by default) gets
        ``w_min``; every other token gets 1. Raw and FAST codecs have no
        direction tokens: all ones. DSD-BEAST maps the per-step weights ``m[t]``
        onto control point ``k`` as their basis-weighted mean
        ``sum_t B[t, k] m[t] / sum_t B[t, k]`` (:meth:`BSplineTokenizer.control_point_weights`):
        ``w_min`` when every step the control point shapes is below ``tau``, 1
        when none is, in between otherwise.
        """
        if not (0 <= tau <= 1) or not (0 <= w_min <= 1):
            raise TokenError(f"tau, w_min: expected fractions in [0, 1], received tau={tau!r}, w_min={w_min!r}")
        x = check_chunk(raw_chunk, self.chunk_len, self.layout.raw_dim, "raw_chunk")
        lead = x.shape[:-2]
        if self.representation == "raw" or self.family == "FAST":
            self._need_fit()
            return np.ones(lead + (self.tokens_per_chunk,))
        y = self._normalize(x, dataset)
        steps = np.ones(y.shape)
        for s, dirs in self._direction_groups():
            small = (y[..., s] + 1) / 2 < tau
            steps[..., dirs] = np.where(small, w_min, 1.0)[..., None]
        if self.family == "BEAST":
            dirs = self.direction_index
            ctrl = np.ones(lead + (self.options["n_ctrl"], self.dim))
            ctrl[..., dirs] = np.matmul(self.tokenizer.control_point_weights(), steps[..., dirs])
            steps = ctrl
        return steps.reshape(lead + (-1,))

    # --- serialization ---------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"format": _FORMAT, "version": 1, "name": self.name, "chunk_len": self.chunk_len,
                "layout": self.layout.to_dict(), "shared": self.shared, "n_bins": self.n_bins,
                "options": self.options, "fitted": self.fitted, "datasets": self.datasets,
                "normalizers": {k: v.to_dict() for k, v in self.normalizers.items()},
                "tokenizer": self.tokenizer.to_dict()}

    def to_json(self, path=None) -> str:
        """The codec as JSON (statistics and fitted tokenizer included); also written to ``path`` if given."""
        text = json.dumps(self.to_dict())
        if path is not None:
            with open(path, "w") as f:
                f.write(text)
        return text

    def __repr__(self) -> str:
        return (f"Codec({self.name!r}, chunk_len={self.chunk_len}, layout={self.layout!r}, shared={self.shared}, "
                f"fitted={self.fitted})")


def make_codec(name: str, chunk_len: int = 20, layout: ActionLayout | None = None, **options) -> Codec:
    """Build an unfitted codec by name (one of :data:`CODEC_NAMES`); 7-D single-arm actions by default.

    ``options``: ``shared``, ``n_bins`` (all), ``n_ctrl``, ``degree`` (BEAST),
    ``scale``, ``vocab_size`` (FAST).

    >>> from dsd_bench.actions import ActionLayout
    >>> make_codec("BIN", chunk_len=5, layout=ActionLayout(rotation="none")).tokens_per_chunk
    20
    """
    return Codec(name, chunk_len, layout, **options)


def codec_from_json(source) -> Codec:
    """Rebuild a codec from :meth:`Codec.to_json` output (a JSON string, a dict, or a path).

    The rebuilt codec produces identical tokens and decodes identically.
    """
    if isinstance(source, os.PathLike) or (isinstance(source, str) and not source.lstrip().startswith("{")):
        with open(source) as f:
            source = f.read()
    try:
        d = json.loads(source) if isinstance(source, str) else dict(source)
    except (json.JSONDecodeError, TypeError, ValueError) as exc:
        raise StatisticsError(f"codec JSON: not valid JSON ({exc})") from exc
    if d.get("format") != _FORMAT:
        raise UnknownNameError(f"codec JSON: expected format {_FORMAT!r}, received {d.get('format')!r}")
    codec = Codec(d["name"], d["chunk_len"], ActionLayout.from_dict(d["layout"]), shared=d["shared"],
                  n_bins=d["n_bins"], **d.get("options", {}))
    codec.tokenizer = tokenizer_from_dict(d["tokenizer"])
    norm_cls = ScaleNormalizer if codec.representation == "dsd" else PercentileNormalizer
    codec.normalizers = {k: norm_cls.from_dict(v) for k, v in d.get("normalizers", {}).items()}
    codec.datasets = list(d.get("datasets", []))
    codec.fitted = bool(d.get("fitted"))
    return codec
