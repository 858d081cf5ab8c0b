"""Dataset statistics in the schema of OpenVLA's ``dataset_statistics.json``.

A file maps dataset names to blocks::

    {"bridge": {"action": {"mean", "std", "max", "min", "q01", "q99", "mask"},
                "num_transitions": N, "num_trajectories": M,
                "dsd_scale": {"names", "factor", "mean", "std", "max", "min", "q01", "q99"},
                "layout": {"arms", "rotation", "gripper"}}}

``action`` and the counts are exactly OpenVLA's; ``dsd_scale`` (statistics of the
*physical* DSD scales, i.e. stored scale times ``factor``) and ``layout`` are
dsd-bench's additions. Files without them (upstream OpenVLA files) load too.
``from_actions(..., quantiles=(0.001, 0.999))`` adds further action quantiles
under :func:`quantile_key` names (``"q0.001"``, ``"q0.999"``: the fraction, unlike
OpenVLA's percent ``q01``/``q99``), for the raw codecs' ``bounds`` option.

>>> import numpy as np
>>> from dsd_bench.actions import DatasetStatistics
>>> rng = np.random.default_rng(0)
>>> stats = DatasetStatistics.from_actions(rng.normal(0, 0.01, (1000, 7)), name="toy")
>>> stats.action["mask"]
[True, True, True, True, True, True, False]
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsd_bench._io import write_json_atomic
from dsd_bench.actions._checks import as_float_array, check_finite, check_last_dim
from dsd_bench.actions.dsd import raw_to_dsd
from dsd_bench.actions.layout import ActionLayout
from dsd_bench.errors import OutOfRangeError, StatisticsError, UnknownNameError

__all__ = ["DatasetStatistics", "load_statistics", "save_statistics", "quantile_key"]

_KEYS = ("mean", "std", "max", "min", "q01", "q99")
_QUANTILE_KEYS = {0.0: "min", 0.01: "q01", 0.99: "q99", 1.0: "max"}


def quantile_key(q: float) -> str:
    """The statistics key that holds quantile ``q`` (a fraction in ``[0, 1]``).

    >>> [quantile_key(q) for q in (0.0, 0.01, 0.99, 1.0, 0.001, 0.95)]
    ['min', 'q01', 'q99', 'max', 'q0.001', 'q0.95']
    """
    q = float(q)
    return _QUANTILE_KEYS.get(q, "q" + np.format_float_positional(q, trim="-"))


def _summary(x: np.ndarray) -> dict:
    return {
        "mean": x.mean(0).tolist(), "std": x.std(0).tolist(), "max": x.max(0).tolist(),
        "min": x.min(0).tolist(), "q01": np.quantile(x, 0.01, axis=0).tolist(),
        "q99": np.quantile(x, 0.99, axis=0).tolist(),
    }


@dataclass
class DatasetStatistics:
    """Per-dataset action statistics (OpenVLA schema plus DSD scale statistics)."""

    name: str
    action: dict
    num_transitions: int
    num_trajectories: int | None = None
    dsd_scale: dict | None = None
    layout: ActionLayout = field(default_factory=ActionLayout)
    proprio: dict | None = None

    @property
    def dim(self) -> int:
        return len(self.action["q01"])

    @classmethod
    def from_actions(cls, actions, name: str, layout: ActionLayout | None = None, mask=None,
                     num_trajectories: int | None = None, scale_factor=1.0, proprio=None,
                     quantiles=()) -> "DatasetStatistics":
        """Statistics of ``actions`` shaped ``(..., layout.raw_dim)`` (all leading axes pooled).

        ``mask`` defaults to True everywhere but the gripper channels.
        ``scale_factor`` converts stored scales to physical units (scalar or one
        per scale channel) for the DSD scale statistics. ``quantiles``: further
        action quantiles (fractions in ``[0, 1]``) to store under :func:`quantile_key`.
        """
        layout = layout if layout is not None else ActionLayout()
        a = as_float_array(actions, "actions")
        check_last_dim(a, layout.raw_dim, "actions", f"raw actions of {layout!r}")
        check_finite(a, "actions")
        flat = a.reshape(-1, layout.raw_dim).astype(np.float64)
        if flat.shape[0] == 0:
            raise StatisticsError(f"actions: expected at least one action, received shape {a.shape}")
        if mask is None:
            mask = np.ones(layout.raw_dim, bool)
            mask[layout.raw_gripper_index] = False
        mask = np.asarray(mask, bool)
        if mask.shape != (layout.raw_dim,):
            raise StatisticsError(f"mask: expected shape ({layout.raw_dim},), received {mask.shape}")
        action = _summary(flat)
        for q in quantiles:
            if not 0 <= q <= 1:
                raise OutOfRangeError(f"quantiles: expected fractions in [0, 1], received {tuple(quantiles)!r}")
            action.setdefault(quantile_key(q), np.quantile(flat, q, axis=0).tolist())
        action["mask"] = mask.tolist()
        n_scales = layout.dsd_scale_index.shape[0]
        factor = np.broadcast_to(np.asarray(scale_factor, float), (n_scales,))
        scales = raw_to_dsd(flat, layout)[:, layout.dsd_scale_index] * factor
        dsd_scale = _summary(scales)
        dsd_scale["names"] = [layout.dsd_names[i] for i in layout.dsd_scale_index]
        dsd_scale["factor"] = factor.tolist()
        prop = None
        if proprio is not None:
            p = as_float_array(proprio, "proprio")
            check_finite(p, "proprio")
            prop = _summary(p.reshape(-1, p.shape[-1]).astype(np.float64))
        return cls(name=name, action=action, num_transitions=int(flat.shape[0]),
                   num_trajectories=num_trajectories, dsd_scale=dsd_scale, layout=layout, proprio=prop)

    def check_dim(self, dim: int, what: str = "actions") -> None:
        """Raise if these statistics are not for ``dim``-dimensional actions."""
        if self.dim != dim:
            raise StatisticsError(
                f"statistics {self.name!r}: are for {self.dim}-D actions, but {what} are {dim}-D"
            )

    def to_block(self) -> dict:
        block = {"action": self.action, "num_transitions": self.num_transitions,
                 "num_trajectories": self.num_trajectories, "layout": self.layout.to_dict()}
        if self.dsd_scale is not None:
            block["dsd_scale"] = self.dsd_scale
        if self.proprio is not None:
            block["proprio"] = self.proprio
        return block

    @classmethod
    def from_block(cls, name: str, block: dict) -> "DatasetStatistics":
        try:
            action = dict(block["action"])
            missing = [k for k in _KEYS if k not in action]
            if missing:
                raise StatisticsError(f"statistics {name!r}: action block lacks {missing}")
            dim = len(action["q01"])
            for k in _KEYS:
                if len(action[k]) != dim:
                    raise StatisticsError(
                        f"statistics {name!r}: action.{k} has {len(action[k])} entries, expected {dim}")
            action.setdefault("mask", [True] * dim)
            layout = ActionLayout.from_dict(block["layout"]) if "layout" in block else _guess_layout(dim)
            return cls(name=name, action=action, num_transitions=int(block.get("num_transitions", 0)),
                       num_trajectories=block.get("num_trajectories"), dsd_scale=block.get("dsd_scale"),
                       layout=layout, proprio=block.get("proprio"))
        except (KeyError, TypeError) as exc:
            raise StatisticsError(f"statistics {name!r}: malformed block ({exc!r})") from exc

    def to_json(self, path) -> None:
        """Write ``{name: block}`` to ``path`` (atomically)."""
        save_statistics(path, [self])

    @classmethod
    def from_json(cls, path, name: str | None = None) -> "DatasetStatistics":
        """Read one dataset's statistics; ``name`` may be omitted when the file holds one."""
        all_stats = load_statistics(path)
        if name is None:
            if len(all_stats) != 1:
                raise UnknownNameError(f"{path}: holds {sorted(all_stats)}; pass name= to choose one")
            return next(iter(all_stats.values()))
        if name not in all_stats:
            raise UnknownNameError(f"name: expected one of {sorted(all_stats)} in {path}, received {name!r}")
        return all_stats[name]


def _guess_layout(dim: int) -> ActionLayout:
    guesses = {7: ActionLayout(), 4: ActionLayout(rotation="none"), 14: ActionLayout(arms=2)}
    if dim not in guesses:
        raise StatisticsError(f"statistics: no layout stored and none can be guessed for {dim}-D actions")
    return guesses[dim]


def save_statistics(path, stats) -> None:
    """Write several :class:`DatasetStatistics` into one JSON file keyed by name (atomic rename)."""
    write_json_atomic(path, {s.name: s.to_block() for s in stats})


def load_statistics(path) -> dict[str, DatasetStatistics]:
    """Read a statistics JSON file into ``{name: DatasetStatistics}``."""
    try:
        with open(path) as f:
            data = json.load(f)
    except json.JSONDecodeError as exc:
        raise StatisticsError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise StatisticsError(f"{path}: expected a JSON object keyed by dataset name, received {type(data).__name__}")
    return {name: DatasetStatistics.from_block(name, block) for name, block in data.items()}
