"""Normalizers that map actions to ``[-1, 1]`` before tokenization, each with an exact inverse.

* :class:`PercentileNormalizer`: OpenVLA's ``BOUNDS_Q99`` on raw actions,
  ``clip(2 (x - q01) / (q99 - q01 + 1e-8) - 1, -1, 1)`` where ``mask`` is true
  (the gripper is masked out and passes unchanged); channels whose ``min == max``
  map to 0. Unlike upstream, the inverse uses the same ``+ 1e-8`` so that
  ``denormalize(normalize(x)) == x`` for every ``x`` inside ``[q01, q99]``
  (and a normalized +1 maps back to ``q99 + 1e-8``). Other quantile bounds
  ``(q_lo, q_hi)`` replace ``q01``/``q99`` (:meth:`PercentileNormalizer.from_statistics`);
  ``(0, 1)`` is min/max, which clips no value of the dataset.
* :class:`ScaleNormalizer`: for DSD actions, normalizes only the scale channels
  (``s_pos``, ``s_ori``) of *physical* magnitudes (stored scale times a
  per-dataset multiplicative factor) from ``[low, high]`` to ``[-1, 1]``.
  Direction channels already lie in ``[-1, 1]`` and are never touched; the
  gripper passes unchanged.

>>> import numpy as np
>>> from dsd_bench.actions import PercentileNormalizer
>>> norm = PercentileNormalizer(low=[-1.0, 0.0], high=[1.0, 2.0])
>>> norm.normalize(np.array([0.5, 2.0])).round(6)
array([0.5, 1. ])
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from dsd_bench.actions._checks import as_float_array, check_finite, check_last_dim
from dsd_bench.actions.layout import ActionLayout
from dsd_bench.actions.statistics import quantile_key
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, StatisticsError, UnknownNameError

__all__ = ["PercentileNormalizer", "ScaleNormalizer", "OPENVLA_EPS", "BOUNDS_Q99", "check_bounds"]

OPENVLA_EPS = 1e-8
BOUNDS_Q99 = (0.01, 0.99)


def check_bounds(bounds, name: str = "bounds") -> tuple[float, float]:
    """``bounds`` as a pair of floats ``(q_lo, q_hi)``, checked ``0 <= q_lo < q_hi <= 1``.

    >>> check_bounds([0, 1])
    (0.0, 1.0)
    """
    try:
        q_lo, q_hi = (float(q) for q in bounds)
    except (TypeError, ValueError):
        raise ArgumentTypeError(f"{name}: expected a pair (q_lo, q_hi) of quantile fractions, "
                                f"received {bounds!r}") from None
    if not 0 <= q_lo < q_hi <= 1:
        raise OutOfRangeError(f"{name}: expected quantile fractions 0 <= q_lo < q_hi <= 1, received {bounds!r}")
    return q_lo, q_hi


def _vector(x, name: str, dim: int | None = None) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 1 or (dim is not None and arr.shape[0] != dim):
        want = f"({dim},)" if dim is not None else "a 1-D array"
        raise StatisticsError(f"{name}: expected shape {want}, received shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise StatisticsError(f"{name}: expected finite values, received {arr.tolist()}")
    return arr


class PercentileNormalizer:
    """OpenVLA ``BOUNDS_Q99`` normalization of raw actions ``(..., D)``.

    ``constant`` marks channels whose dataset ``min == max``; they normalize to 0
    and denormalize to ``low``. Build one from statistics with :meth:`from_statistics`.

    >>> n = PercentileNormalizer(low=[0.0, 0.0], high=[2.0, 1.0], mask=[True, False])
    >>> y = n.normalize([1.0, 0.7]); y.round(6) + 0.0
    array([0. , 0.7])
    >>> n.denormalize(y).round(12)
    array([1. , 0.7])
    """

    def __init__(self, low, high, mask=None, constant=None):
        self.low = _vector(low, "low")
        dim = self.low.shape[0]
        self.high = _vector(high, "high", dim)
        if np.any(self.high < self.low):
            bad = np.flatnonzero(self.high < self.low).tolist()
            raise StatisticsError(f"high: expected high >= low in every channel, received high < low at {bad}")
        self.mask = np.ones(dim, bool) if mask is None else np.asarray(mask, bool)
        self.constant = np.zeros(dim, bool) if constant is None else np.asarray(constant, bool)
        for name in ("mask", "constant"):
            if getattr(self, name).shape != (dim,):
                raise StatisticsError(f"{name}: expected shape ({dim},), received {getattr(self, name).shape}")
        self._width = self.high - self.low + OPENVLA_EPS

    @property
    def dim(self) -> int:
        return self.low.shape[0]

    @classmethod
    def from_statistics(cls, stats, bounds=BOUNDS_Q99) -> "PercentileNormalizer":
        """From a :class:`~dsd_bench.actions.DatasetStatistics` (quantiles, mask, min == max).

        ``bounds = (q_lo, q_hi)``: the quantile fractions used as ``low``/``high``;
        ``(0.01, 0.99)`` (``q01``/``q99``) by default, ``(0, 1)`` for min/max. Other
        quantiles must have been computed with ``from_actions(..., quantiles=bounds)``.
        """
        keys = [quantile_key(q) for q in check_bounds(bounds)]
        a = stats.action
        missing = [k for k in keys if k not in a]
        if missing:
            raise StatisticsError(f"statistics {stats.name!r}: expected action quantiles {keys} for bounds={bounds!r}, "
                                  f"missing {missing}; compute them with DatasetStatistics.from_actions(..., "
                                  f"quantiles={tuple(bounds)!r})")
        return cls(a[keys[0]], a[keys[1]], mask=a["mask"], constant=np.asarray(a["min"]) == np.asarray(a["max"]))

    def _check(self, x, name):
        arr = as_float_array(x, name)
        check_last_dim(arr, self.dim, name, "the dimension of these statistics")
        check_finite(arr, name)
        return arr

    def normalize(self, actions) -> np.ndarray:
        """Raw ``(..., D)`` -> normalized ``(..., D)``; masked channels clipped to ``[-1, 1]``."""
        x = self._check(actions, "actions")
        t = x.dtype.type
        y = np.clip(t(2) * (x - self.low.astype(x.dtype)) / self._width.astype(x.dtype) - t(1), -1, 1)
        y = np.where(self.mask, y, x)
        return np.where(self.constant, t(0), y).astype(x.dtype, copy=False)

    def denormalize(self, normalized) -> np.ndarray:
        """Normalized ``(..., D)`` -> raw; exact inverse of :meth:`normalize` inside ``[q01, q99]``."""
        y = self._check(normalized, "normalized")
        t = y.dtype.type
        x = t(0.5) * (y + t(1)) * self._width.astype(y.dtype) + self.low.astype(y.dtype)
        x = np.where(self.mask, x, y)
        return np.where(self.constant, self.low.astype(y.dtype), x).astype(y.dtype, copy=False)

    def to_dict(self) -> dict:
        return {"low": self.low.tolist(), "high": self.high.tolist(), "mask": self.mask.tolist(),
                "constant": self.constant.tolist()}

    @classmethod
    def from_dict(cls, d: Mapping) -> "PercentileNormalizer":
        return cls(d["low"], d["high"], d.get("mask"), d.get("constant"))


class ScaleNormalizer:
    """Normalizes the scale channels of DSD actions ``(..., layout.dsd_dim)`` to ``[-1, 1]``.

    ``high`` (and ``low``, default 0) hold one physical bound per scale channel,
    in the order of ``layout.dsd_scale_index`` (``s_pos``, ``s_ori`` per arm).
    ``factors`` maps a dataset name to the multiplicative factor from its
    *stored* scale to physical units (a scalar, or one per scale channel):
    ``physical = factor * stored``. One instance with shared bounds serves
    co-training; build a target-specific one for fine-tuning.

    >>> import numpy as np
    >>> from dsd_bench.actions import ScaleNormalizer, raw_to_dsd
    >>> n = ScaleNormalizer(high=[0.1, 0.5], factors={"cm_dataset": 0.01})
    >>> d = raw_to_dsd(np.array([3.0, 0.0, 4.0, 0.0, 0.0, 0.0, 1.0]))  # stored in cm
    >>> n.normalize(d, dataset="cm_dataset")[:3].round(6) + 0.0
    array([ 0., -1.,  1.])
    """

    def __init__(self, high, low=None, layout: ActionLayout | None = None,
                 factors: Mapping[str, object] | None = None):
        self.layout = layout if layout is not None else ActionLayout()
        self.scale_index = self.layout.dsd_scale_index
        n = self.scale_index.shape[0]
        self.high = _vector(high, "high", n)
        self.low = np.zeros(n) if low is None else _vector(low, "low", n)
        if np.any(self.high <= self.low):
            bad = np.flatnonzero(self.high <= self.low).tolist()
            raise StatisticsError(f"high: expected high > low for every scale channel, received high <= low at {bad}")
        self.factors = {}
        for name, f in (factors or {}).items():
            arr = np.broadcast_to(np.asarray(f, dtype=np.float64), (n,)).copy()
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise StatisticsError(f"factors[{name!r}]: expected positive finite factors, received {arr.tolist()}")
            self.factors[name] = arr

    @classmethod
    def from_statistics(cls, stats, layout: ActionLayout | None = None, percentile: str = "q99") -> "ScaleNormalizer":
        """Shared bounds over one or more :class:`~dsd_bench.actions.DatasetStatistics`.

        ``low = 0`` and ``high`` = the largest physical ``percentile`` of each
        scale channel across the datasets, so no dataset's typical motion clips.
        Each dataset's factor is recorded under its name.
        """
        stats = [stats] if not isinstance(stats, (list, tuple)) else list(stats)
        if not stats:
            raise StatisticsError("stats: expected at least one DatasetStatistics, received none")
        for s in stats:
            if s.dsd_scale is None:
                raise StatisticsError(f"stats {s.name!r}: has no DSD scale statistics (compute them with from_actions)")
        layout = layout if layout is not None else stats[0].layout
        high = np.max([np.asarray(s.dsd_scale[percentile], float) for s in stats], axis=0)
        high = np.where(high > 0, high, 1.0)
        return cls(high, layout=layout, factors={s.name: s.dsd_scale["factor"] for s in stats})

    def _factor(self, dataset, dtype):
        if dataset is None:
            return np.ones(self.scale_index.shape[0], dtype)
        if dataset not in self.factors:
            raise UnknownNameError(f"dataset: expected one of {sorted(self.factors)}, received {dataset!r}")
        return self.factors[dataset].astype(dtype)

    def _check(self, x, name):
        arr = as_float_array(x, name)
        check_last_dim(arr, self.layout.dsd_dim, name, f"DSD actions of {self.layout!r}")
        check_finite(arr, name)
        return arr

    def normalize(self, dsd, dataset: str | None = None) -> np.ndarray:
        """DSD in ``dataset``'s stored units -> DSD with scales in ``[-1, 1]`` (clipped)."""
        d = self._check(dsd, "dsd")
        t = d.dtype.type
        out = d.copy()
        s = d[..., self.scale_index] * self._factor(dataset, d.dtype)
        lo, hi = self.low.astype(d.dtype), self.high.astype(d.dtype)
        out[..., self.scale_index] = np.clip(t(2) * (s - lo) / (hi - lo) - t(1), -1, 1)
        return out

    def denormalize(self, normalized, dataset: str | None = None) -> np.ndarray:
        """Inverse of :meth:`normalize`: scales back to physical, then to ``dataset``'s stored units."""
        d = self._check(normalized, "normalized")
        t = d.dtype.type
        out = d.copy()
        lo, hi = self.low.astype(d.dtype), self.high.astype(d.dtype)
        s = t(0.5) * (d[..., self.scale_index] + t(1)) * (hi - lo) + lo
        out[..., self.scale_index] = s / self._factor(dataset, d.dtype)
        return out

    def denormalize_list(self, normalized: list, dataset: str | None = None) -> list:
        """:meth:`denormalize` for one action given as a list of floats (the per-env-step path)."""
        factor = self._factor(dataset, np.float64).tolist()
        out = list(normalized)
        for k, i in enumerate(self.scale_index.tolist()):
            lo, hi = float(self.low[k]), float(self.high[k])
            out[i] = (0.5 * (out[i] + 1.0) * (hi - lo) + lo) / factor[k]
        return out

    def to_dict(self) -> dict:
        return {"high": self.high.tolist(), "low": self.low.tolist(), "layout": self.layout.to_dict(),
                "factors": {k: v.tolist() for k, v in self.factors.items()}}

    @classmethod
    def from_dict(cls, d: Mapping) -> "ScaleNormalizer":
        return cls(d["high"], d.get("low"), ActionLayout.from_dict(d.get("layout", {})), d.get("factors"))
