"""Action adapters: an env's native delta-EEF convention as an ``ActionLayout`` plus a linear map.

dsd-bench's *raw physical* action per arm is ``(dx, dy, dz)`` in metres, a
rotation increment in radians (``"rpy"``, ``"rotvec"`` or none) and a gripper
command with **-1 = open, +1 = close** (robosuite/LIBERO convention). An
:class:`ActionAdapter` maps it to the env's native action vector,

    ``native = gain * raw + offset``  (per channel), then clipped to the native box,

and back. The wrappers only ever talk to adapters, never to a specific env.
Known envs (this package's, robosuite 1.5 with an OSC_POSE arm controller,
Meta-World v3, Gymnasium-Robotics Fetch v4) are found by :func:`adapter_for`;
for anything else, build an :class:`ActionAdapter` and pass it as
``adapter=``.

Clipping (``clip="direction"``, the default) scales the translation (and a
rotation-vector rotation) uniformly until it fits the native box, so the
commanded *direction* survives; ``clip="box"`` clips each channel on its own,
as most envs do internally.

>>> import numpy as np
>>> from dsd_bench.wrappers.adapters import ActionAdapter
>>> from dsd_bench.actions import ActionLayout
>>> fetch_like = ActionAdapter.linear("fetch-like", ActionLayout(rotation="none"),
...     units=[0.05, 0.05, 0.05, 1.0], gripper_sign=-1.0)
>>> fetch_like.to_native(np.array([0.1, 0.0, 0.025, 1.0]))   # 10 cm > 5 cm: scaled, direction kept
array([ 1.  ,  0.  ,  0.25, -1.  ])
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dsd_bench.actions import ActionLayout
from dsd_bench.errors import AdapterError, ShapeError

__all__ = ["ActionAdapter", "adapter_for", "dsd_bench_adapter", "robosuite_adapter", "metaworld_adapter",
           "fetch_adapter"]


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


def robosuite_adapter(env) -> ActionAdapter:
    """robosuite 1.5 ``GymWrapper`` env, single-arm, OSC_POSE arm controller (axis-angle deltas).

    Reads ``output_max`` / ``input_max`` from the arm controller (defaults 0.05 m and
    0.5 rad per unit input); gripper -1 open, +1 close.
    """
    rs_env = getattr(env, "env", env)
    robots = getattr(rs_env, "robots", None)
    if not robots or len(robots) != 1:
        raise AdapterError("robosuite env: expected a single-robot env; pass adapter=ActionAdapter(...) for others")
    controllers = getattr(robots[0], "part_controllers", {})
    arm = [c for k, c in controllers.items() if "gripper" not in k]
    if len(arm) != 1 or type(arm[0]).__name__ != "OperationalSpaceController" or len(arm[0].output_max) != 6:
        kinds = {k: type(c).__name__ for k, c in controllers.items()}
        raise AdapterError(f"robosuite env: expected one OSC_POSE arm controller (6 outputs), received {kinds}; "
                           "make the env with load_composite_controller_config(controller='BASIC') or pass adapter=")
    out_max = np.asarray(arm[0].output_max, float) / np.asarray(arm[0].input_max, float)
    if env.action_space.shape != (7,):
        raise AdapterError(f"robosuite env: expected a 7-D action (6 OSC_POSE + 1 gripper), received "
                           f"{env.action_space.shape}")
    return ActionAdapter.linear("robosuite-osc-pose", ActionLayout(rotation="rotvec"), units=list(out_max) + [1.0],
                                low=env.action_space.low, high=env.action_space.high)


def metaworld_adapter(env) -> ActionAdapter:
    """Meta-World v3: 4-D ``xyz * action_scale`` (1/100 m by default) + gripper (+1 closes)."""
    scale = float(getattr(env.unwrapped, "action_scale", 1.0 / 100))
    return ActionAdapter.linear("metaworld-v3", ActionLayout(rotation="none"), units=[scale] * 3 + [1.0],
                                low=env.action_space.low, high=env.action_space.high)


def fetch_adapter(env) -> ActionAdapter:
    """Gymnasium-Robotics Fetch v4: 4-D ``xyz * 0.05 m`` + gripper (positive opens, so the sign flips)."""
    return ActionAdapter.linear("fetch-v4", ActionLayout(rotation="none"), units=[0.05] * 3 + [1.0],
                                gripper_sign=-1.0, low=env.action_space.low, high=env.action_space.high)


def dsd_bench_adapter(env) -> ActionAdapter:
    """This package's envs: the native action *is* the raw physical action (7-D RPY per arm + gripper)."""
    space = env.action_space
    dim = space.shape[0] if len(space.shape) == 1 else -1
    if dim % 7:
        raise AdapterError(f"{type(env.unwrapped).__name__}: expected a (7k,)-D raw action space, received {space}")
    return ActionAdapter.identity(ActionLayout(arms=dim // 7), space.low, space.high, name=env.unwrapped.spec.id
                                  if env.unwrapped.spec is not None else type(env.unwrapped).__name__)


_KNOWN = (
    ("dsd_bench.envs", dsd_bench_adapter),
    ("robosuite", robosuite_adapter),
    ("metaworld", metaworld_adapter),
    ("gymnasium_robotics.envs.fetch", fetch_adapter),
)


def adapter_for(env) -> ActionAdapter:
    """The adapter of a known env, or an :class:`~dsd_bench.errors.AdapterError` saying how to pass one.

    This package's envs provide their own through an ``action_adapter`` attribute.
    """
    base = env.unwrapped
    own = getattr(base, "action_adapter", None)
    if isinstance(own, ActionAdapter):
        return own
    module = type(base).__module__
    for prefix, make in _KNOWN:
        if module == prefix or module.startswith(prefix + "."):
            return make(env)
    raise AdapterError(
        f"no known action adapter for {type(base).__name__} (module {module!r}, action space {env.action_space}); "
        "known: this package's envs, robosuite (OSC_POSE), Meta-World v3, Gymnasium-Robotics Fetch. Describe your "
        "env with adapter=ActionAdapter.linear(name, ActionLayout(...), units=[...]) and pass it to the wrapper"
    )


def bridge_v2_adapter() -> ActionAdapter:
    """Bridge V2 / SimplerEnv-WidowX convention: ``(dx, dy, dz)`` m, ``(roll, pitch, yaw)`` rad, gripper in
    ``[0, 1]`` with **1 = open** (dsd-bench's -1 open / +1 close maps as ``native = 0.5 - 0.5 g``).

    The native box is +-0.05 m and +-0.5 rad per step (``DSD/Bridge-v0``'s bounds), gripper ``[0, 1]``.

    >>> import numpy as np
    >>> a = bridge_v2_adapter()
    >>> a.to_native(np.array([0.01, 0.0, -0.02, 0.0, 0.0, 0.1, -1.0])).tolist()   # open
    [0.01, 0.0, -0.02, 0.0, 0.0, 0.1, 1.0]
    >>> float(a.to_native(np.array([0, 0, 0, 0, 0, 0, 1.0]))[6])                    # closed
    0.0
    """
    low = np.array([-0.05] * 3 + [-0.5] * 3 + [0.0])
    high = np.array([0.05] * 3 + [0.5] * 3 + [1.0])
    return ActionAdapter.linear("bridge-v2", ActionLayout(rotation="rpy"), units=[1.0] * 7, gripper_sign=-0.5,
                                gripper_offset=0.5, low=low, high=high)


__all__.append("bridge_v2_adapter")
