"""``ActionSpec``: the conventions an action vector follows, declared by a suite and, optionally, by a policy.

A suite declares what its env's ``step`` consumes; a policy may declare what its ``act`` returns. The harness
compares the two before the first episode (:func:`compare_specs`), because the same seven numbers read under
another convention give a silently wrong episode: axis-angle read as Euler angles (openvla #236), a gripper whose
sign is flipped, a delta read as an absolute pose.

The fields (``None``: not declared; a policy's undeclared fields are taken to be the suite's):

=================  ==========================================================================================
``frame``          what the translation and rotation axes are: ``"world"``, ``"base"`` (the robot base) or
                   ``"tcp"`` (the end effector's own axes)
``mode``           ``"delta"`` (an increment per control step) or ``"absolute"`` (a target pose)
``rotation``       ``"rpy"`` (roll, pitch, yaw with ``R = Rz(yaw) Ry(pitch) Rx(roll)``: extrinsic x-y-z, as
                   Bridge V2 and dsd-bench's envs), ``"rpy-intrinsic"`` (``R = Rx(a) Ry(b) Rz(c)``: intrinsic
                   x-y-z), ``"rotvec"`` (axis x angle, as robosuite's OSC_POSE and LIBERO) or ``"none"``
``gripper``        ``(open, closed)``: the command that opens and the one that closes (range and sign in one:
                   dsd-bench and LIBERO ``(-1, 1)``, Bridge V2 ``(1, 0)``), or ``"none"`` (no gripper channel)
``position_unit``  metres per unit of the translation channels (1: metres, 0.01: cm, 0.05: LIBERO's normalized
                   OSC input); ``"m"``, ``"cm"``, ``"mm"`` are accepted
``rotation_unit``  radians per unit of the rotation channels (1: radians; ``"rad"``, ``"deg"`` are accepted)
``control_hz``     control steps per second
``chunk``          the most steps of one chunk played open loop: a suite's limit, a policy's longest chunk
``arms``           arms concatenated in the vector, each ``(dx, dy, dz, [rotation], [gripper])``
=================  ==========================================================================================

A mismatch of ``rotation`` (between two rotation formats), ``gripper`` (between two ``(open, closed)`` pairs),
``position_unit`` or ``rotation_unit`` is **convertible**: :class:`ActionConversion` maps the policy's actions to
the suite's. Any other mismatch (frame, mode, control rate, chunk, arms, a missing rotation or gripper) is not.

>>> suite = ActionSpec("world", "delta", "rpy", (-1.0, 1.0), 1.0, 1.0, control_hz=20, arms=1)
>>> policy = ActionSpec(rotation="rotvec", gripper=(1.0, 0.0))
>>> [(m.field, m.convertible) for m in compare_specs(policy, suite)]
[('rotation', True), ('gripper', True)]
>>> convert = ActionConversion(policy, suite)
>>> convert(np.array([[0.01, 0.0, 0.0, 0.0, 0.0, np.pi / 2, 1.0]])).round(6) + 0.0   # rotvec, open (1)
array([[ 0.01    ,  0.      ,  0.      ,  0.      ,  0.      ,  1.570796, -1.      ]])
>>> compare_specs(ActionSpec(control_hz=5), suite)[0].describe()
'control_hz=5.0 (suite: 20.0)'
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from dsd_bench.actions.layout import ActionLayout
from dsd_bench.actions.rotations import matrix_to_rotvec, matrix_to_rpy, rotvec_to_matrix, rpy_to_matrix
from dsd_bench.errors import ArgumentTypeError, LayoutError, ShapeError, UnknownNameError

__all__ = ["ActionSpec", "SpecMismatch", "ActionConversion", "compare_specs", "FRAMES", "MODES", "ROTATIONS",
           "CONVERTIBLE", "POSITION_UNITS", "ROTATION_UNITS"]

FRAMES = ("world", "base", "tcp")
MODES = ("delta", "absolute")
ROTATIONS = ("rpy", "rpy-intrinsic", "rotvec", "none")
POSITION_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
ROTATION_UNITS = {"rad": 1.0, "deg": math.pi / 180}
CONVERTIBLE = ("rotation", "gripper", "position_unit", "rotation_unit")
"""the fields whose mismatch :class:`ActionConversion` converts (rotation and gripper only between two declared
formats: not to or from ``"none"``)"""


def _choice(name: str, value, choices) -> str | None:
    if value is not None and value not in choices:
        raise UnknownNameError(f"action spec: {name}: expected one of {list(choices)} or None, received {value!r}")
    return value


def _positive(name: str, value, named: dict | None = None) -> float | None:
    if value is None:
        return None
    if isinstance(value, str) and named is not None:
        if value not in named:
            raise UnknownNameError(f"action spec: {name}: expected a positive number or one of {list(named)}, "
                                   f"received {value!r}")
        return named[value]
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value) or value <= 0:
        raise ArgumentTypeError(f"action spec: {name}: expected a positive finite number or None, received "
                                f"{value!r}")
    return float(value)


def _count(name: str, value) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ArgumentTypeError(f"action spec: {name}: expected an integer >= 1 or None, received {value!r}")
    return int(value)


def _gripper(value):
    if value is None or value == "none":
        return value
    try:
        pair = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        pair = ()
    if len(pair) != 2 or not all(math.isfinite(v) for v in pair) or pair[0] == pair[1]:
        raise ArgumentTypeError(f"action spec: gripper: expected (open, closed), two different finite numbers, "
                                f"'none' (no gripper channel) or None, received {value!r}")
    return pair


@dataclass(frozen=True)
class ActionSpec:
    """The conventions of an action vector (see the module docstring); every field ``None`` declares nothing.

    >>> ActionSpec(rotation="rotvec", position_unit="cm").declared()
    {'rotation': 'rotvec', 'position_unit': 0.01}
    >>> ActionSpec.from_dict(ActionSpec(gripper=(1, 0)).to_dict()) == ActionSpec(gripper=(1.0, 0.0))
    True
    """

    frame: str | None = None
    mode: str | None = None
    rotation: str | None = None
    gripper: tuple | str | None = None
    position_unit: float | str | None = None
    rotation_unit: float | str | None = None
    control_hz: float | None = None
    chunk: int | None = None
    arms: int | None = None

    def __post_init__(self):
        values = {"frame": _choice("frame", self.frame, FRAMES), "mode": _choice("mode", self.mode, MODES),
                  "rotation": _choice("rotation", self.rotation, ROTATIONS), "gripper": _gripper(self.gripper),
                  "position_unit": _positive("position_unit", self.position_unit, POSITION_UNITS),
                  "rotation_unit": _positive("rotation_unit", self.rotation_unit, ROTATION_UNITS),
                  "control_hz": _positive("control_hz", self.control_hz),
                  "chunk": _count("chunk", self.chunk), "arms": _count("arms", self.arms)}
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def declared(self) -> dict:
        """The declared fields, in field order."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}

    def filled(self, other: "ActionSpec") -> "ActionSpec":
        """This spec with its undeclared fields taken from ``other``."""
        return ActionSpec(**{**other.declared(), **self.declared()})

    @property
    def layout(self) -> ActionLayout:
        """The :class:`~dsd_bench.actions.layout.ActionLayout` of the vector (needs ``arms``, ``rotation``, ``gripper``).

        >>> ActionSpec(rotation="rotvec", gripper="none", arms=2).layout.raw_dim
        12
        """
        missing = [n for n in ("arms", "rotation", "gripper") if getattr(self, n) is None]
        if missing:
            raise LayoutError(f"action spec: the vector's layout needs {missing} declared, received {self.declared()}")
        rotation = "rotvec" if self.rotation == "rotvec" else "none" if self.rotation == "none" else "rpy"
        return ActionLayout(self.arms, rotation=rotation, gripper=self.gripper != "none")

    def to_dict(self) -> dict:
        """JSON-ready: every field, ``gripper`` as a list (inverse of :meth:`from_dict`)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        if isinstance(out["gripper"], tuple):
            out["gripper"] = list(out["gripper"])
        return out

    @classmethod
    def from_dict(cls, d) -> "ActionSpec":
        """The spec of :meth:`to_dict`'s dict (missing keys: not declared); an unknown key is refused.

        >>> ActionSpec.from_dict({"rotation": "euler"})
        Traceback (most recent call last):
        ...
        dsd_bench.errors.UnknownNameError: action spec: rotation: expected one of ['rpy', 'rpy-intrinsic', 'rotvec', 'none'] or None, received 'euler'
        """
        names = [f.name for f in fields(cls)]
        if not isinstance(d, dict) or set(d) - set(names):
            got = sorted(set(d) - set(names)) if isinstance(d, dict) else type(d).__name__
            raise ArgumentTypeError(f"action spec: expected a dict with keys among {names}, received {got}")
        return cls(**d)


@dataclass(frozen=True)
class SpecMismatch:
    """One field on which a policy's spec and a suite's differ."""

    field: str
    policy: object
    suite: object
    convertible: bool

    def describe(self) -> str:
        """``field=policy's value (suite: suite's value)``."""
        return f"{self.field}={self.policy!r} (suite: {self.suite!r})"


def _differs(name: str, policy, suite) -> bool:
    if name == "chunk":
        return policy > suite
    if isinstance(policy, float) and isinstance(suite, float):
        return not math.isclose(policy, suite, rel_tol=1e-9, abs_tol=0.0)
    return policy != suite


def compare_specs(policy: ActionSpec, suite: ActionSpec) -> list[SpecMismatch]:
    """The fields both declare and on which they differ (``chunk``: the policy's longer than the suite's limit).

    >>> compare_specs(ActionSpec(chunk=8), ActionSpec(chunk=10)), compare_specs(ActionSpec(), ActionSpec(mode="delta"))
    ([], [])
    >>> compare_specs(ActionSpec(mode="absolute", gripper="none"), ActionSpec(mode="delta", gripper=(-1, 1)))
    ... # doctest: +NORMALIZE_WHITESPACE
    [SpecMismatch(field='mode', policy='absolute', suite='delta', convertible=False),
     SpecMismatch(field='gripper', policy='none', suite=(-1.0, 1.0), convertible=False)]
    """
    for name, spec in (("policy", policy), ("suite", suite)):
        if not isinstance(spec, ActionSpec):
            raise ArgumentTypeError(f"compare_specs: {name}: expected an ActionSpec, received {type(spec).__name__}")
    out = []
    for f in fields(ActionSpec):
        p, s = getattr(policy, f.name), getattr(suite, f.name)
        if p is None or s is None or not _differs(f.name, p, s):
            continue
        convertible = f.name in CONVERTIBLE and "none" not in (p, s)
        out.append(SpecMismatch(f.name, p, s, convertible))
    return out


def _to_matrix(rotation: str, angles: np.ndarray) -> np.ndarray:
    if rotation == "rotvec":
        return rotvec_to_matrix(angles)
    if rotation == "rpy-intrinsic":   # Rx(a) Ry(b) Rz(c) is the transpose of Rz(-c) Ry(-b) Rx(-a)
        return np.swapaxes(rpy_to_matrix(-angles), -1, -2)
    return rpy_to_matrix(angles)


def _from_matrix(rotation: str, matrix: np.ndarray) -> np.ndarray:
    if rotation == "rotvec":
        return matrix_to_rotvec(matrix)
    if rotation == "rpy-intrinsic":
        return -matrix_to_rpy(np.swapaxes(matrix, -1, -2))
    return matrix_to_rpy(matrix)


class ActionConversion:
    """Maps actions in ``source``'s conventions (a policy's) to ``target``'s (a suite's), batched over ``(..., D)``.

    ``source``'s undeclared fields are ``target``'s; ``target`` must declare the layout (``arms``, ``rotation``,
    ``gripper``). Only :data:`CONVERTIBLE` fields may differ. Per arm: translation times ``source.position_unit /
    target.position_unit``; rotation to radians, through the rotation matrix into ``target``'s format (the same
    rotation increment), to ``target``'s unit; gripper by the affine map sending ``source``'s ``(open, closed)``
    onto ``target``'s. A channel that needs no change is copied bit for bit.

    >>> to_cm = ActionConversion(ActionSpec(position_unit="cm"), ActionSpec(rotation="none", gripper="none",
    ...                                                                     arms=1, position_unit="m"))
    >>> to_cm(np.array([2.0, 0.0, -1.0]))
    array([ 0.02,  0.  , -0.01])
    >>> ActionConversion(ActionSpec(mode="absolute"), ActionSpec(mode="delta", rotation="rpy", gripper=(-1, 1), arms=1))
    Traceback (most recent call last):
    ...
    dsd_bench.errors.LayoutError: action conversion: mode='absolute' (suite: 'delta') cannot be converted; expected differences only in ['rotation', 'gripper', 'position_unit', 'rotation_unit']
    """

    def __init__(self, source: ActionSpec, target: ActionSpec):
        self.mismatches = compare_specs(source, target)
        fixed = [m for m in self.mismatches if not m.convertible]
        if fixed:
            raise LayoutError(f"action conversion: {', '.join(m.describe() for m in fixed)} cannot be converted; "
                              f"expected differences only in {list(CONVERTIBLE)}")
        self.source, self.target = source.filled(target), target
        self.dim = target.layout.raw_dim
        self._steps = []   # (kind, column slice, source value, target value) per channel group that changes
        column, s, t = 0, self.source, target
        for arm in target.layout.specs:
            pos = slice(column, column + 3)
            if s.position_unit != t.position_unit:
                self._steps.append(("scale", pos, s.position_unit, t.position_unit))
            column += 3
            if arm.has_rotation:
                rot = slice(column, column + 3)
                if s.rotation != t.rotation:
                    self._steps.append(("rotation", rot, (s.rotation, s.rotation_unit), (t.rotation, t.rotation_unit)))
                elif s.rotation_unit != t.rotation_unit:
                    self._steps.append(("scale", rot, s.rotation_unit, t.rotation_unit))
                column += 3
            if arm.gripper:
                if s.gripper != t.gripper:
                    self._steps.append(("gripper", slice(column, column + 1), s.gripper, t.gripper))
                column += 1

    def __call__(self, actions) -> np.ndarray:
        """``actions`` ``(..., D)`` in the source conventions -> float64 ``(..., D)`` in the target's."""
        out = np.array(actions, dtype=np.float64)
        if out.ndim == 0 or out.shape[-1] != self.dim:
            raise ShapeError(f"action conversion: expected actions shaped (..., {self.dim}) "
                             f"({self.target.layout.raw_names}), received shape {out.shape}")
        for kind, cols, src, tgt in self._steps:
            x = out[..., cols]
            if kind == "scale":
                out[..., cols] = x * (src / tgt)
            elif kind == "rotation":
                matrix = _to_matrix(src[0], x * src[1])
                out[..., cols] = _from_matrix(tgt[0], matrix) / tgt[1]
            else:
                (so, sc), (to, tc) = src, tgt
                out[..., cols] = to + (x - so) * ((tc - to) / (sc - so))
        return out

    def describe(self) -> list[str]:
        """One ``field=policy's (suite: suite's)`` line per converted field."""
        return [m.describe() for m in self.mismatches]
