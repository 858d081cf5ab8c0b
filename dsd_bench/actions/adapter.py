"""The action adapter: an env's native delta-EEF convention as an ``ActionLayout`` plus a linear map.

dsd-bench's *raw physical* action per arm is ``(dx, dy, dz)`` in metres, a
rotation increment in radians (``"rpy"``, ``"rotvec"`` or none) and a gripper
command with **-1 = open, +1 = close** (robosuite/LIBERO convention). An
:class:`ActionAdapter` maps it to the env's native action vector,

    ``native = gain * raw + offset``  (per channel), then clipped to the native box,

and back. It needs only :mod:`dsd_bench.actions`, so an env can carry its own
(``action_adapter``); the adapters of known third-party envs and
:func:`~dsd_bench.wrappers.adapters.adapter_for`, which finds them, live in
:mod:`dsd_bench.wrappers.adapters` (which re-exports :class:`ActionAdapter`).

Clipping (``clip="direction"``, the default) scales the translation (and a
rotation-vector rotation) uniformly until it fits the native box, so the
commanded *direction* survives; ``clip="box"`` clips each channel on its own,
as most envs do internally.

>>> import numpy as np
>>> from dsd_bench.actions.adapter import ActionAdapter
>>> from dsd_bench.actions import ActionLayout
>>> fetch_like = ActionAdapter.linear("fetch-like", ActionLayout(rotation="none"),
...     units=[0.05, 0.05, 0.05, 1.0], gripper_sign=-1.0)
>>> fetch_like.to_native(np.array([0.1, 0.0, 0.025, 1.0]))   # 10 cm > 5 cm: scaled, direction kept
array([ 1.  ,  0.  ,  0.25, -1.  ])
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dsd_bench.actions.layout import ActionLayout
from dsd_bench.errors import AdapterError, ShapeError

__all__ = ["ActionAdapter"]


@dataclass(frozen=True)
class ActionAdapter:
    """Linear map between raw physical actions (``layout``) and an env's native actions.

    ``gain``/``offset``: one entry per raw channel (``native = gain * raw + offset``);
    ``low``/``high``: the native box. Build with :meth:`linear` for the usual
    "units per unit action" description.
    """

    name: str
    layout: ActionLayout
    gain: np.ndarray
    offset: np.ndarray
    low: np.ndarray
    high: np.ndarray
    clip: str = "direction"
    _groups: tuple = field(init=False, repr=False, compare=False)
    _scalar: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        dim = self.layout.raw_dim
        for attr in ("gain", "offset", "low", "high"):
            arr = np.asarray(getattr(self, attr), dtype=np.float64).reshape(-1)
            if arr.shape != (dim,) or not np.isfinite(arr).all():
                raise AdapterError(f"adapter {self.name!r}: {attr} must hold {dim} finite values "
                                   f"(one per raw channel of {self.layout}), received {arr.tolist()}")
            object.__setattr__(self, attr, arr)
        if np.any(self.gain == 0):
            raise AdapterError(f"adapter {self.name!r}: gain must be non-zero, received {self.gain.tolist()}")
        if self.clip not in ("direction", "box"):
            raise AdapterError(f"adapter {self.name!r}: clip must be 'direction' or 'box', received {self.clip!r}")
        groups, r = [], 0
        for spec in self.layout.specs:
            groups.append(np.arange(r, r + 3))
            if spec.rotation == "rotvec":
                groups.append(np.arange(r + 3, r + 6))
            r += spec.raw_dim
        object.__setattr__(self, "_groups", tuple(groups))
        centre, half = 0.5 * (self.low + self.high), 0.5 * (self.high - self.low)
        object.__setattr__(self, "_scalar", (self.gain.tolist(), self.offset.tolist(), self.low.tolist(),
                                             self.high.tolist(), centre.tolist(), half.tolist(),
                                             [g.tolist() for g in groups]))

    @classmethod
    def linear(cls, name: str, layout: ActionLayout, units, gripper_sign: float = 1.0, gripper_offset: float = 0.0,
               low=-1.0, high=1.0, clip: str = "direction") -> "ActionAdapter":
        """Adapter for ``native = raw / units`` on motion channels; gripper ``native = sign * g + offset``.

        ``units``: physical units per unit of native action, one per raw channel
        (the gripper entries are ignored).
        """
        units = np.asarray(units, dtype=np.float64)
        if units.shape != (layout.raw_dim,):
            raise AdapterError(f"adapter {name!r}: units must have {layout.raw_dim} entries, received {units.shape}")
        if np.any(units == 0):
            raise AdapterError(f"adapter {name!r}: units must be non-zero, received {units.tolist()}")
        gain, offset = 1.0 / units, np.zeros(layout.raw_dim)
        g = layout.raw_gripper_index
        gain[g], offset[g] = gripper_sign, gripper_offset
        dim = layout.raw_dim
        return cls(name, layout, gain, offset, np.broadcast_to(low, (dim,)), np.broadcast_to(high, (dim,)), clip)

    @classmethod
    def identity(cls, layout: ActionLayout, low, high, name: str = "identity") -> "ActionAdapter":
        """Native actions *are* raw physical actions (this package's envs)."""
        dim = layout.raw_dim
        return cls(name, layout, np.ones(dim), np.zeros(dim), np.broadcast_to(low, (dim,)),
                   np.broadcast_to(high, (dim,)), "direction")

    def to_native(self, raw) -> np.ndarray:
        """Raw physical ``(..., raw_dim)`` -> native ``(..., raw_dim)``, clipped to the native box."""
        raw = np.asarray(raw, dtype=np.float64)
        if raw.shape[-1:] != (self.layout.raw_dim,):
            raise ShapeError(f"raw: expected shape (..., {self.layout.raw_dim}) for adapter {self.name!r}, "
                             f"received {raw.shape}")
        if raw.ndim == 1:
            return np.array(self.to_native_list(raw.tolist()))
        native = raw * self.gain + self.offset
        if self.clip == "direction":
            centre = 0.5 * (self.low + self.high)
            half = 0.5 * (self.high - self.low)
            for idx in self._groups:
                dev = np.abs(native[..., idx] - centre[idx]) / half[idx]
                shrink = 1.0 / np.maximum(dev.max(axis=-1, keepdims=True), 1.0)
                native[..., idx] = centre[idx] + (native[..., idx] - centre[idx]) * shrink
        return np.clip(native, self.low, self.high)

    def to_native_list(self, raw: list) -> list:
        """:meth:`to_native` for one action as a list of floats (the per-env-step path, no numpy overhead)."""
        gain, offset, low, high, centre, half, groups = self._scalar
        native = [r * g + o for r, g, o in zip(raw, gain, offset)]
        if self.clip == "direction":
            for idx in groups:
                dev = max(abs(native[i] - centre[i]) / half[i] for i in idx)
                if dev > 1.0:
                    for i in idx:
                        native[i] = centre[i] + (native[i] - centre[i]) / dev
        return [min(max(x, lo), hi) for x, lo, hi in zip(native, low, high)]

    def to_raw(self, native) -> np.ndarray:
        """Native ``(..., raw_dim)`` -> raw physical (the exact inverse of the linear map, no clipping)."""
        native = np.asarray(native, dtype=np.float64)
        return (native - self.offset) / self.gain

    def raw_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The native box expressed in raw physical units (per channel, low <= high)."""
        a, b = self.to_raw(self.low), self.to_raw(self.high)
        return np.minimum(a, b), np.maximum(a, b)

    def max_scales(self) -> np.ndarray:
        """Largest physical ``s_pos`` / ``s_ori`` per arm the env can execute (DSD scale bounds)."""
        lo, hi = self.raw_bounds()
        reach = np.maximum(np.abs(lo), np.abs(hi))
        out, r = [], 0
        for spec in self.layout.specs:
            out.append(float(np.linalg.norm(reach[r:r + 3])))
            if spec.rotation == "rpy":
                out.append(float(np.pi))
            elif spec.rotation == "rotvec":
                out.append(float(min(np.pi, np.linalg.norm(reach[r + 3:r + 6]))))
            r += spec.raw_dim
        return np.array(out)
