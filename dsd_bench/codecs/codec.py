"""The :class:`Codec` class: one named pipeline (representation, normalizer, tokenizer); see dsd_bench.codecs."""

from __future__ import annotations

import json
import warnings
from typing import Mapping

import numpy as np

from dsd_bench.actions import ActionLayout, DatasetStatistics, PercentileNormalizer, ScaleNormalizer
from dsd_bench.actions.dsd import MIN_DIRECTION_NORM, dsd_to_raw, raw_to_dsd
from dsd_bench.actions.normalizers import BOUNDS_Q99
from dsd_bench.codecs.dsd_options import DSD_OPTIONS, check_dsd_options, dsd_options_label, hold_still_directions
from dsd_bench.codecs.families import BeastFamily, LEARNED_DEFAULTS, LEARNED_FAMILIES, family_for
from dsd_bench.codecs.names import bounds_label, parse_bounds, parse_codec_name, tokenizer_of
from dsd_bench.errors import (ArgumentTypeError, DecodeError, LayoutError, NotFittedError, ShapeError,
                              StatisticsError, TokenError, UnknownNameError)
from dsd_bench.tokenizers.base import check_chunk

__all__ = ["Codec", "LEARNED_FAMILIES", "LEARNED_DEFAULTS"]

FORMAT = "dsd-bench-codec"  # the "format" field of the codec JSON
SHARED = "*shared*"  # the normalizers key of the statistics all datasets share


class Codec:
    """One named pipeline; build it with :func:`make_codec` (see the module docstring).

    ``n_ctrl`` / ``degree`` (BEAST) default to ``min(10, chunk_len)`` and
    ``min(4, n_ctrl - 1)``; ``scale`` / ``vocab_size`` (FAST) to 10 and 1024;
    ``learned`` (FSQ, VQ only) takes the options of :data:`LEARNED_DEFAULTS`.
    ``bounds`` (raw codecs; ``None`` for DSD ones) is ``(q_lo, q_hi)``, and
    ``name`` shows it (``"BIN[minmax]"``); ``base_name`` is the name without it.
    ``family`` is the tokenizer's registered name (``"BIN"`` for ``DSD-BIN``), and
    ``codec_family`` the :class:`~dsd_bench.codecs.families.CodecFamily` the codec
    delegates its tokenizer-specific steps to; a plugin tokenizer's codec passes
    the remaining keyword options to the tokenizer's factory (see there).
    ``null_direction`` / ``direction_bounds`` (DSD codecs; the name's ``[hold]`` /
    ``[fitdir]``): see :mod:`~dsd_bench.codecs.dsd_options`; ``dsd_options`` holds the
    non-default ones, which ``options`` (the codec JSON) records too.
    """

    def __init__(self, name: str, chunk_len: int = 20, layout: ActionLayout | None = None, *,
                 shared: bool | None = None, bounds=None, n_bins: int = 256, n_ctrl: int | None = None,
                 degree: int | None = None, scale: float = 10.0, vocab_size: int = 1024,
                 null_direction: str | None = None, direction_bounds: str | None = None, **learned):
        base, named = parse_codec_name(name)
        if layout is not None and not isinstance(layout, ActionLayout):
            raise LayoutError(f"layout: expected an ActionLayout or None, received {type(layout).__name__}")
        self.base_name = base
        self.representation = "dsd" if base.startswith("DSD-") else "raw"
        self.family = tokenizer_of(base)
        self.codec_family = family_for(self.family)
        self.bounds = None
        if self.representation == "dsd" and bounds is not None:
            raise ArgumentTypeError(f"bounds: {base} normalizes only its scale channels (between 0 and the shared "
                                    f"q99 of the magnitude) and takes no bounds; expected None, received {bounds!r}")
        if self.representation == "raw":
            self.bounds = named.get("bounds", BOUNDS_Q99) if bounds is None else parse_bounds(bounds)
            if named.get("bounds", self.bounds) != self.bounds:
                raise UnknownNameError(f"bounds: codec name {name!r} means bounds={named['bounds']}, but "
                                       f"bounds={bounds!r} was passed; expected one of them, or the same bounds")
        self.dsd_options = self._dsd_options(base, name, named, {"null_direction": null_direction,
                                                                 "direction_bounds": direction_bounds})
        self.name = base + (bounds_label(self.bounds) if self.bounds else dsd_options_label(self.dsd_options))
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
        params = {"n_ctrl": n_ctrl, "degree": degree, "scale": scale, "vocab_size": vocab_size}
        self.tokenizer, self.options = self.codec_family.build(self, params, learned)
        self.options = {**self.options, **self.dsd_options}
        self.normalizers: dict[str, object] = {}
        self.datasets: list[str] = []
        self.fitted = False

    # --- construction helpers -----------------------------------------------------------------
    def _dsd_options(self, base: str, name: str, named: dict, passed: dict) -> dict:
        """The non-default DSD options, from the name's brackets and the keywords (which must agree)."""
        from_name = {k: named[k] for k in DSD_OPTIONS if k in named}
        clash = {k: (v, passed[k]) for k, v in from_name.items() if passed[k] is not None and passed[k] != v}
        if clash:
            raise UnknownNameError(f"codec name {name!r} means {', '.join(f'{k}={v!r}' for k, (v, _) in clash.items())}"
                                   f", but {', '.join(f'{k}={p!r}' for k, (_, p) in clash.items())} was passed; "
                                   "expected one of them, or the same value")
        merged = {k: passed[k] if passed[k] is not None else from_name.get(k) for k in DSD_OPTIONS}
        return check_dsd_options(merged, dsd=self.representation == "dsd",
                                 beast=isinstance(self.codec_family, BeastFamily), base=base)

    def _normalizer_from_stats(self, stats: DatasetStatistics):
        stats.check_dim(self.layout.raw_dim, f"this codec's raw actions ({self.layout!r})")
        if self.representation == "raw":
            return PercentileNormalizer.from_statistics(stats, self.bounds)
        if self.shared:
            shared = self.normalizers[SHARED]
            factors = {**shared.factors, stats.name: stats.dsd_scale["factor"]}
            return ScaleNormalizer(shared.high, shared.low, self.layout, factors)
        return ScaleNormalizer.from_statistics(stats, self.layout)

    # --- fitting ---------------------------------------------------------------------------------
    def fit(self, raw_actions_by_dataset: Mapping[str, object], scale_factors: Mapping[str, object] | None = None
            ) -> "Codec":
        """Compute statistics and fit the tokenizer on raw chunks ``{dataset: (N, T, raw_dim)}``.

        ``scale_factors`` maps a dataset to the factor from its stored to physical
        units (DSD scale statistics; default 1). Raw codecs take each dataset's
        ``bounds`` quantiles here. The tokenizer (BIN gripper range, BEAST bounds,
        FAST BPE) is fitted once on all datasets' normalized chunks.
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
        quantiles = self.bounds or ()
        stats = {name: DatasetStatistics.from_actions(a.reshape(-1, a.shape[-1]), name, self.layout,
                                                      scale_factor=factors.get(name, 1.0), quantiles=quantiles)
                 for name, a in chunks.items()}
        self.normalizers = {}
        if self.representation == "raw" and self.shared:
            pooled = DatasetStatistics.from_actions(
                np.concatenate([a.reshape(-1, a.shape[-1]) for a in chunks.values()]), SHARED, self.layout,
                quantiles=quantiles)
            self.normalizers[SHARED] = PercentileNormalizer.from_statistics(pooled, self.bounds)
        elif self.representation == "dsd" and self.shared:
            self.normalizers[SHARED] = ScaleNormalizer.from_statistics(list(stats.values()), self.layout)
        else:
            self.normalizers = {name: self._normalizer_from_stats(s) for name, s in stats.items()}
        self.datasets = list(chunks)
        self.fitted = True
        normalized = np.concatenate([self._normalize(a, name).reshape(-1, self.chunk_len, self.dim)
                                     for name, a in chunks.items()])
        self.tokenizer = self.codec_family.fit(self, normalized)
        return self

    def add_dataset(self, stats: DatasetStatistics) -> "Codec":
        """Register a target dataset's statistics for :meth:`decode` (and :meth:`encode`) by its name.

        Raises :class:`~dsd_bench.errors.StatisticsError` when they are for another action dimension
        or lack this codec's ``bounds`` quantiles (``from_actions(..., quantiles=codec.bounds)``).
        """
        self._need_fit()
        norm = self._normalizer_from_stats(stats)
        if self.shared and self.representation == "dsd":
            self.normalizers[SHARED] = norm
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
            return self.normalizers[SHARED], dataset
        if dataset is None:
            raise UnknownNameError(f"dataset: codec {self.name} has per-dataset statistics for {self.datasets}; "
                                   "pass dataset=")
        return self.normalizers[dataset], dataset

    def _normalize(self, raw: np.ndarray, dataset) -> np.ndarray:
        norm, name = self._resolve(dataset)
        if self.representation == "raw":
            return norm.normalize(raw)
        dsd = raw_to_dsd(raw, self.layout)
        y = norm.normalize(dsd, dataset=name)
        if self.dsd_options.get("null_direction") == "hold":
            groups = self._direction_groups()
            y = hold_still_directions(y, groups, dsd[..., [s for s, _ in groups]] == 0)
        return y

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
        """Channel of each token position ``(L,)`` (None for FAST, FSQ and VQ, whose tokens mix channels and steps)."""
        return self.codec_family.token_channels(self)

    @property
    def direction_token_mask(self) -> np.ndarray:
        """``(L,)`` True where a token carries the direction of motion.

        DSD: the ``n_pos``/``n_ori`` tokens; raw: translation and rotation tokens
        (direction and magnitude are entangled there); FAST and the unsplit learned
        codecs: every position; split DSD-FSQ / DSD-VQ: the direction group's tokens.
        """
        return self.codec_family.direction_token_mask(self)

    def steps_to_tokens(self, step_values) -> np.ndarray:
        """Per-step values ``(..., T)`` (e.g. 1 for a chunk's real steps, 0 for padding) -> per-token ``(..., L)``.

        BIN: each token gets its step's value; BEAST: each control point the
        basis-weighted mean over the steps it shapes; FAST, FSQ, VQ (tokens mix
        steps): all ones; a plugin: its step's value if the tokenizer defines
        ``token_steps``, else all ones.

        >>> from dsd_bench.codecs import make_codec
        >>> make_codec("BIN", chunk_len=2).steps_to_tokens(np.array([1.0, 0.0])).reshape(2, 7)[:, 0]
        array([1., 0.])
        """
        v = np.asarray(step_values, np.float64)
        if v.ndim < 1 or v.shape[-1] != self.chunk_len:
            raise ShapeError(f"step_values: expected (..., {self.chunk_len}) one value per chunk step, received "
                             f"shape {v.shape}")
        return self.codec_family.steps_to_tokens(self, v)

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
        y = self.codec_family.decode(self, tokens, strict)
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
        direction tokens: all ones, and so do FSQ and VQ (every token shapes every
        step). DSD-BEAST maps the per-step weights ``m[t]``
        onto control point ``k`` as their basis-weighted mean
        ``sum_t B[t, k] m[t] / sum_t B[t, k]`` (:meth:`BSplineTokenizer.control_point_weights`):
        ``w_min`` when every step the control point shapes is below ``tau``, 1
        when none is, in between otherwise.
        """
        if not (0 <= tau <= 1) or not (0 <= w_min <= 1):
            raise TokenError(f"tau, w_min: expected fractions in [0, 1], received tau={tau!r}, w_min={w_min!r}")
        x = check_chunk(raw_chunk, self.chunk_len, self.layout.raw_dim, "raw_chunk")
        if self.representation == "raw":
            self._need_fit()
            return np.ones(x.shape[:-2] + (self.tokens_per_chunk,))
        return self.codec_family.loss_weights(self, x, tau, w_min, dataset)

    def _step_weights(self, x: np.ndarray, tau: float, w_min: float, dataset) -> np.ndarray:
        """DSD: per-step, per-channel weights ``(..., T, D)``: ``w_min`` on the directions of small motions."""
        y = self._normalize(x, dataset)
        steps = np.ones(y.shape)
        for s, dirs in self._direction_groups():
            small = (y[..., s] + 1) / 2 < tau
            steps[..., dirs] = np.where(small, w_min, 1.0)[..., None]
        return steps

    # --- serialization ---------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"format": FORMAT, "version": 1, "name": self.name, "chunk_len": self.chunk_len,
                "layout": self.layout.to_dict(), "shared": self.shared, "bounds": self.bounds, "n_bins": self.n_bins,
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
