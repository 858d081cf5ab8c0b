"""The :class:`Codec` class: one named pipeline (representation, normalizer, tokenizer); see dsd_bench.codecs."""

from __future__ import annotations

import json
import warnings
from typing import Mapping

import numpy as np

from dsd_bench.actions import ActionLayout, DatasetStatistics, PercentileNormalizer, ScaleNormalizer
from dsd_bench.actions.dsd import MIN_DIRECTION_NORM, dsd_to_raw, raw_to_dsd
from dsd_bench.actions.normalizers import BOUNDS_Q99
from dsd_bench.codecs.names import bounds_label, parse_bounds, parse_codec_name
from dsd_bench.errors import (ArgumentTypeError, DecodeError, LayoutError, NotFittedError, StatisticsError,
                              TokenError, UnknownNameError)
from dsd_bench.tokenizers import BSplineTokenizer, FASTTokenizer, FSQTokenizer, ResidualVQTokenizer, UniformBinTokenizer
from dsd_bench.tokenizers.base import check_chunk

__all__ = ["Codec", "LEARNED_FAMILIES", "LEARNED_DEFAULTS"]

FORMAT = "dsd-bench-codec"  # the "format" field of the codec JSON
SHARED = "*shared*"  # the normalizers key of the statistics all datasets share
_COMMON = {"n_latent": 8, "hidden": 256, "steps": 1500, "batch_size": 256, "lr": 3e-3, "seed": 0, "split": None}
#: The options of the learned codecs and their defaults (``split``: None means True for DSD, False for raw).
LEARNED_DEFAULTS = {"FSQ": {**_COMMON, "levels": [8, 5, 5, 5]},
                    "VQ": {**_COMMON, "n_latent": 2, "codebook_size": 256, "n_codebooks": 4, "code_dim": 16}}
LEARNED_FAMILIES = tuple(LEARNED_DEFAULTS)


class Codec:
    """One named pipeline; build it with :func:`make_codec` (see the module docstring).

    ``n_ctrl`` / ``degree`` (BEAST) default to ``min(10, chunk_len)`` and
    ``min(4, n_ctrl - 1)``; ``scale`` / ``vocab_size`` (FAST) to 10 and 1024;
    ``learned`` (FSQ, VQ only) takes the options of :data:`LEARNED_DEFAULTS`.
    ``bounds`` (raw codecs; ``None`` for DSD ones) is ``(q_lo, q_hi)``, and
    ``name`` shows it (``"BIN[minmax]"``); ``base_name`` is the name without it.
    """

    def __init__(self, name: str, chunk_len: int = 20, layout: ActionLayout | None = None, *,
                 shared: bool | None = None, bounds=None, n_bins: int = 256, n_ctrl: int | None = None,
                 degree: int | None = None, scale: float = 10.0, vocab_size: int = 1024, **learned):
        base, named = parse_codec_name(name)
        if layout is not None and not isinstance(layout, ActionLayout):
            raise LayoutError(f"layout: expected an ActionLayout or None, received {type(layout).__name__}")
        self.base_name = base
        self.representation = "dsd" if base.startswith("DSD-") else "raw"
        self.family = base.split("-")[-1]
        self.bounds = None
        if self.representation == "dsd" and bounds is not None:
            raise ArgumentTypeError(f"bounds: {base} normalizes only its scale channels (between 0 and the shared "
                                    f"q99 of the magnitude) and takes no bounds; expected None, received {bounds!r}")
        if self.representation == "raw":
            self.bounds = named.get("bounds", BOUNDS_Q99) if bounds is None else parse_bounds(bounds)
            if named.get("bounds", self.bounds) != self.bounds:
                raise UnknownNameError(f"bounds: codec name {name!r} means bounds={named['bounds']}, but "
                                       f"bounds={bounds!r} was passed; expected one of them, or the same bounds")
        self.name = base + (bounds_label(self.bounds) if self.bounds else "")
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
        elif self.family in LEARNED_FAMILIES:
            self.tokenizer = self._learned_tokenizer(learned)
        else:
            self.tokenizer = self._bin_tokenizer(np.full(len(self.gripper_index), -1.0),
                                                 np.full(len(self.gripper_index), 1.0))
        if learned and self.family not in LEARNED_FAMILIES:
            raise ArgumentTypeError(f"{base}: options {sorted(learned)} apply only to the learned codecs "
                                    f"{', '.join(LEARNED_FAMILIES)} and their DSD variants")
        self.normalizers: dict[str, object] = {}
        self.datasets: list[str] = []
        self.fitted = False

    # --- construction helpers -----------------------------------------------------------------
    def _learned_tokenizer(self, learned: dict):
        """FSQ / VQ: one channel group, or (``split``, DSD only) the scales and gripper apart from the directions,
        each with half of the ``n_latent`` latent vectors (the directions get the odd one)."""
        defaults = LEARNED_DEFAULTS[self.family]
        unknown = sorted(set(learned) - set(defaults))
        if unknown:
            raise ArgumentTypeError(f"{self.base_name}: unknown options {unknown}; expected some of {sorted(defaults)}")
        opts = {**defaults, **learned}
        split = (self.representation == "dsd") if opts["split"] is None else opts["split"]
        if not isinstance(split, bool) or (split and self.representation == "raw"):
            raise ArgumentTypeError(f"split: expected True or False (True only for DSD codecs, whose scales and "
                                    f"directions it separates), received {opts['split']!r} for {self.base_name}")
        opts["split"] = split
        if "levels" in opts:
            opts["levels"] = list(opts["levels"]) if isinstance(opts["levels"], (list, tuple)) else opts["levels"]
        self.options = opts
        kw = {k: v for k, v in opts.items() if k != "split"}
        if split:
            n = kw["n_latent"]
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
                raise ArgumentTypeError(f"n_latent: a split {self.base_name} gives half of its latent vectors to the "
                                        f"scales and half to the directions; expected an integer >= 2, received {n!r}")
            lay = self.layout
            magnitude = sorted(np.concatenate([lay.dsd_scale_index, lay.dsd_gripper_index]).tolist())
            kw["groups"] = [magnitude, self.direction_index.tolist()]
            kw["n_latent"] = [int(n) // 2, int(n) - int(n) // 2]
        cls = FSQTokenizer if self.family == "FSQ" else ResidualVQTokenizer
        return cls(self.chunk_len, self.dim, **kw)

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
        if self.family == "BIN":
            grip = normalized[..., self.gripper_index]
            self.tokenizer = self._bin_tokenizer(grip.min(axis=(0, 1)), grip.max(axis=(0, 1)))
        else:
            self.tokenizer.fit(normalized)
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
        """Channel of each token position ``(L,)`` (None for FAST, FSQ and VQ, whose tokens mix channels and steps)."""
        if self.family == "FAST" or self.family in LEARNED_FAMILIES:
            return None
        steps = self.chunk_len if self.family == "BIN" else self.options["n_ctrl"]
        return np.tile(np.arange(self.dim), steps)

    @property
    def direction_token_mask(self) -> np.ndarray:
        """``(L,)`` True where a token carries the direction of motion.

        DSD: the ``n_pos``/``n_ori`` tokens; raw: translation and rotation tokens
        (direction and magnitude are entangled there); FAST and the unsplit learned
        codecs: every position; split DSD-FSQ / DSD-VQ: the direction group's tokens.
        """
        channels = self.token_channels
        if self.family in LEARNED_FAMILIES and self.options["split"]:
            mask = np.zeros(self.tokens_per_chunk, bool)
            mask[self.tokenizer.group_token_slices()[1]] = True
            return mask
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
        lead = x.shape[:-2]
        if self.representation == "raw" or self.family == "FAST" or self.family in LEARNED_FAMILIES:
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
