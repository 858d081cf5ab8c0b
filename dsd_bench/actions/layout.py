"""``ActionLayout``: what the numbers of a raw delta end-effector action vector mean.

A raw action is the concatenation, arm by arm, of

* a translation ``(dx, dy, dz)`` in metres,
* a rotation increment: ``"rpy"`` (roll, pitch, yaw in radians with
  ``R = Rz(yaw) Ry(pitch) Rx(roll)``, as in the paper), ``"rotvec"`` (axis * angle,
  as robosuite's OSC_POSE), or ``"none"`` (translation-only envs such as
  Meta-World and Fetch),
* optionally a gripper command ``g`` (copied through unchanged).

Its DSD counterpart holds, per arm and in the paper's order,
``(s_pos, [s_ori], [g], n_pos[3], [n_ori[3]])``: 9 numbers for a full arm,
5 for a translation-only arm with gripper.

>>> from dsd_bench.actions import ActionLayout
>>> layout = ActionLayout(arms=2)
>>> layout.raw_dim, layout.dsd_dim
(14, 18)
>>> ActionLayout(rotation="none").dsd_names
('s_pos', 'g', 'n_pos.x', 'n_pos.y', 'n_pos.z')
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dsd_bench.errors import LayoutError

ROTATIONS = ("rpy", "rotvec", "none")
_ROTATION_UNITS = {"rpy": "rad (roll, pitch, yaw: R = Rz Ry Rx)", "rotvec": "rad (rotation vector: axis x angle)"}


@dataclass(frozen=True)
class ArmSpec:
    """One arm's part of an action: rotation convention and whether a gripper channel follows."""

    rotation: str = "rpy"
    gripper: bool = True

    @property
    def has_rotation(self) -> bool:
        return self.rotation != "none"

    @property
    def raw_dim(self) -> int:
        return 3 + 3 * self.has_rotation + int(self.gripper)

    @property
    def dsd_dim(self) -> int:
        return 4 + 4 * self.has_rotation + int(self.gripper)

    def raw_names(self) -> tuple[str, ...]:
        names = ["dx", "dy", "dz"]
        if self.rotation == "rpy":
            names += ["roll", "pitch", "yaw"]
        elif self.rotation == "rotvec":
            names += ["rx", "ry", "rz"]
        if self.gripper:
            names.append("g")
        return tuple(names)

    def dsd_names(self) -> tuple[str, ...]:
        names = ["s_pos"]
        if self.has_rotation:
            names.append("s_ori")
        if self.gripper:
            names.append("g")
        names += ["n_pos.x", "n_pos.y", "n_pos.z"]
        if self.has_rotation:
            names += ["n_ori.x", "n_ori.y", "n_ori.z"]
        return tuple(names)


def _per_arm(value, arms: int, name: str, kind, kind_name: str) -> tuple:
    values = tuple(value) if isinstance(value, (list, tuple)) else (value,) * arms
    if len(values) != arms:
        raise LayoutError(f"{name}: expected one entry per arm ({arms}), received {len(values)}: {value!r}")
    for v in values:
        if not isinstance(v, kind):
            raise LayoutError(f"{name}: expected {kind_name} or a tuple of them, received {value!r}")
    return values


@dataclass(frozen=True)
class ActionLayout:
    """Describes a raw action vector of ``arms`` concatenated arms.

    ``rotation`` and ``gripper`` apply to every arm, or give one entry per arm.
    """

    arms: int = 1
    rotation: str | tuple[str, ...] = "rpy"
    gripper: bool | tuple[bool, ...] = True
    specs: tuple[ArmSpec, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if isinstance(self.arms, bool) or not isinstance(self.arms, (int, np.integer)) or self.arms < 1:
            raise LayoutError(f"arms: expected a positive integer, received {self.arms!r}")
        rotations = _per_arm(self.rotation, int(self.arms), "rotation", str, "str")
        grippers = _per_arm(self.gripper, int(self.arms), "gripper", (bool, np.bool_), "bool")
        for r in rotations:
            if r not in ROTATIONS:
                raise LayoutError(f"rotation: expected one of {ROTATIONS}, received {r!r}")
        object.__setattr__(self, "arms", int(self.arms))
        object.__setattr__(self, "rotation", rotations[0] if len(set(rotations)) == 1 else rotations)
        object.__setattr__(self, "gripper", grippers[0] if len(set(grippers)) == 1 else grippers)
        object.__setattr__(self, "specs", tuple(ArmSpec(r, bool(g)) for r, g in zip(rotations, grippers)))

    @property
    def raw_dim(self) -> int:
        """Length of the raw action vector."""
        return sum(s.raw_dim for s in self.specs)

    @property
    def dsd_dim(self) -> int:
        """Length of the DSD action vector."""
        return sum(s.dsd_dim for s in self.specs)

    @property
    def units(self) -> str:
        """The raw vector's units in words, per arm when the arms differ.

        >>> ActionLayout().units
        'm, rad (roll, pitch, yaw: R = Rz Ry Rx), gripper -1 open / +1 close'
        >>> ActionLayout(2, rotation=("rotvec", "none"), gripper=(True, False)).units
        'arm0: m, rad (rotation vector: axis x angle), gripper -1 open / +1 close; arm1: m'
        """
        parts = [", ".join(["m", *([_ROTATION_UNITS[s.rotation]] if s.has_rotation else []),
                            *(["gripper -1 open / +1 close"] if s.gripper else [])]) for s in self.specs]
        if len(set(parts)) == 1:
            return parts[0]
        return "; ".join(f"arm{i}: {p}" for i, p in enumerate(parts))

    def _names(self, attr: str) -> tuple[str, ...]:
        out = []
        for i, spec in enumerate(self.specs):
            prefix = f"arm{i}." if self.arms > 1 else ""
            out += [prefix + n for n in getattr(spec, attr)()]
        return tuple(out)

    @property
    def raw_names(self) -> tuple[str, ...]:
        """Channel names of the raw vector, e.g. ``('dx', ..., 'g')``."""
        return self._names("raw_names")

    @property
    def dsd_names(self) -> tuple[str, ...]:
        """Channel names of the DSD vector, e.g. ``('s_pos', 's_ori', 'g', 'n_pos.x', ...)``."""
        return self._names("dsd_names")

    def _index(self, names: tuple[str, ...], kinds: tuple[str, ...]) -> np.ndarray:
        """Positions whose channel kind (the name without arm prefix and component) is in ``kinds``."""
        prefix_len = len("armN.") if self.arms > 1 else 0
        return np.array([i for i, n in enumerate(names) if n[prefix_len:].split(".")[0] in kinds], dtype=np.intp)

    @property
    def dsd_scale_index(self) -> np.ndarray:
        """Positions of ``s_pos`` / ``s_ori`` channels in the DSD vector."""
        return self._index(self.dsd_names, ("s_pos", "s_ori"))

    @property
    def dsd_direction_index(self) -> np.ndarray:
        """Positions of the unit-vector components (``n_pos``, ``n_ori``) in the DSD vector."""
        return self._index(self.dsd_names, ("n_pos", "n_ori"))

    @property
    def dsd_gripper_index(self) -> np.ndarray:
        """Positions of gripper channels in the DSD vector."""
        return self._index(self.dsd_names, ("g",))

    @property
    def raw_gripper_index(self) -> np.ndarray:
        """Positions of gripper channels in the raw vector."""
        return self._index(self.raw_names, ("g",))

    def to_dict(self) -> dict:
        """JSON-ready description; inverse of :meth:`from_dict`."""
        rot = self.rotation if isinstance(self.rotation, str) else list(self.rotation)
        grip = self.gripper if isinstance(self.gripper, bool) else list(self.gripper)
        return {"arms": self.arms, "rotation": rot, "gripper": grip}

    @classmethod
    def from_dict(cls, d: dict) -> "ActionLayout":
        try:
            rot, grip = d.get("rotation", "rpy"), d.get("gripper", True)
            return cls(arms=d.get("arms", 1), rotation=tuple(rot) if isinstance(rot, list) else rot,
                       gripper=tuple(grip) if isinstance(grip, list) else grip)
        except AttributeError as exc:
            raise LayoutError(f"layout: expected a dict with arms/rotation/gripper, received {d!r}") from exc
