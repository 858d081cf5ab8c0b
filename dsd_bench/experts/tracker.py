"""A closed-loop path tracker with operator-like variation, for scripted demonstrations.

:class:`PathTracer` reads its phase from the observation: it projects the measured
tcp position onto the path (progress only moves forward), advances a commanded
progress by the current speed, and commands the raw delta
``(target - measured position, rpy_target - measured rpy, g)`` per step, clipped to
``max_step``. With an :class:`OperatorStyle` and a ``numpy.random.Generator`` each
repetition differs like a human operator's: a reaction delay, per-segment speed
factors and a slow speed wobble (timing), a smooth lateral offset across the path
(in the plane and out of it), and a smooth orientation wobble so the rotation
channels of the actions carry signal. Without a style it tracks the path exactly.

**Speed profiles** (:data:`PROFILES`, ``OperatorStyle(profile=...)``, a recorded
option of the demo generator): ``"constant"`` (the default) traces the path at the
nominal speed throughout, up to the jitter and wobble above. ``"corners"`` slows
down into every corner and speeds up after it, as a human operator does: the
commanded speed is multiplied by :func:`corner_speed_factor` of the arc-length
distance ``d`` from the commanded point to the nearest corner, the nearest upcoming
or previous one - ``min_fraction`` at a corner, rising smoothly (a smoothstep in
``d / radius``) to 1 at ``radius`` along the path. The corners are the path's ends
and every point where it turns by more than :data:`CORNER_ANGLE`; each repetition
draws its own ``min_fraction`` and ``radius`` (``OperatorStyle.corner_min_fraction``,
``corner_radius``, each times ``uniform(1 - corner_jitter, 1 + corner_jitter)``) after
all the other draws, so a ``"corners"`` demo shares its delay, jitter, wobble and
offsets with the ``"constant"`` demo of the same seed, and ``"constant"`` demos are
the same as before the option existed.

>>> import numpy as np
>>> path = np.array([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0]])      # 10 cm along +y
>>> tracer = PathTracer(path, speed=0.01)
>>> state = np.zeros(7)                                       # x y z roll pitch yaw opening
>>> tracer.reset(state[:3])
>>> np.round(tracer(state), 4)
array([ 0.  ,  0.01,  0.  ,  0.  ,  0.  ,  0.  , -1.  ])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsd_bench import _libm
from dsd_bench.envs.core.options import check_choice, check_positive
from dsd_bench._exact import dot, norm
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, ShapeError

__all__ = ["PROFILES", "CORNER_ANGLE", "OperatorStyle", "PathTracer", "corner_speed_factor", "path_corners"]

#: The speed profiles of :class:`OperatorStyle`; the first is the default.
PROFILES = ("constant", "corners")
#: A path point where the direction turns by more than this (rad, 30 degrees) is a corner.
CORNER_ANGLE = float(np.deg2rad(30.0))


def corner_speed_factor(s, corners, min_fraction: float = 0.3, radius: float = 0.04) -> np.ndarray:
    """Speed factor at arc length(s) ``s`` (m) of the ``"corners"`` profile: ``min_fraction`` at a corner.

    With ``d`` the distance (along the path) from ``s`` to the nearest of ``corners``
    (arc lengths, m) and ``x = min(d / radius, 1)``, the factor is
    ``min_fraction + (1 - min_fraction) * (3 x^2 - 2 x^3)``: smooth (zero slope at the
    corner and at ``radius``), 1 from ``radius`` on.

    >>> corner_speed_factor([0.0, 0.01, 0.02, 0.04, 0.1, 0.19], corners=[0.0, 0.2]).round(3)
    array([0.3  , 0.409, 0.65 , 1.   , 1.   , 0.409])
    """
    s = np.asarray(s, float)
    d = np.min(np.abs(s[..., None] - np.asarray(corners, float)), axis=-1)
    x = np.clip(d / radius, 0.0, 1.0)
    return min_fraction + (1.0 - min_fraction) * x * x * (3.0 - 2.0 * x)


def path_corners(path, angle: float = CORNER_ANGLE) -> np.ndarray:
    """Arc lengths (m) of the corners of polyline ``path`` ``(n, 3)``: its ends and every turn sharper than ``angle``.

    >>> path_corners([[0, 0, 0], [0, 0.1, 0], [0, 0.2, 0], [0, 0.2, -0.1]])   # straight through 0.1, turns at 0.2
    array([0. , 0.2, 0.3])
    """
    path = np.asarray(path, float)
    seg = np.diff(path, axis=0)
    length = norm(seg)
    keep = length > 1e-9
    seg, length = seg[keep], length[keep]
    cum = np.concatenate([[0.0], np.cumsum(length)])
    unit = seg / length[:, None]
    turn = _libm.arccos(np.clip((unit[:-1] * unit[1:]).sum(axis=1), -1.0, 1.0))
    return np.concatenate([[0.0], cum[1:-1][turn > angle], [cum[-1]]])


@dataclass(frozen=True)
class OperatorStyle:
    """How much one scripted repetition varies (all smooth in time or arc length)."""

    speed_jitter: float = 0.08
    """Standard deviation of the per-segment speed factor (relative, clipped to +-2 sigma)."""
    speed_wobble: float = 0.12
    """Amplitude of a slow sinusoidal speed modulation (relative)."""
    max_delay: int = 3
    """Largest reaction delay before the first motion (control steps, uniform)."""
    lateral_noise: float = 0.0015
    """Amplitude of the smooth offset across the path (m), in the plane and out of it."""
    orientation_noise: float = 0.04
    """Amplitude of the smooth orientation wobble around the start orientation (rad)."""
    profile: str = "constant"
    """Speed profile along the path, one of :data:`PROFILES`: ``"constant"`` or ``"corners"`` (slow into corners)."""
    corner_min_fraction: float = 0.3
    """``"corners"``: the speed at a corner, as a fraction of the nominal speed (0 < f <= 1)."""
    corner_radius: float = 0.04
    """``"corners"``: arc length (m) from a corner at which the nominal speed is reached again."""
    corner_jitter: float = 0.2
    """``"corners"``: per-repetition relative variation of the two above (uniform, +-; 0 <= j < 1)."""

    def __post_init__(self):
        check_choice(self.profile, "profile", PROFILES)
        check_positive(self.corner_radius, "corner_radius")
        if not 0 < self.corner_min_fraction <= 1:
            raise OutOfRangeError(f"corner_min_fraction: expected a fraction in (0, 1], "
                                  f"received {self.corner_min_fraction}")
        if not 0 <= self.corner_jitter < 1:
            raise OutOfRangeError(f"corner_jitter: expected a fraction in [0, 1), received {self.corner_jitter}")


class PathTracer:
    """Pure-pursuit tracking of ``path`` (``(n, 3)`` offsets from the start, m) at ``speed`` m/step.

    Call :meth:`reset` with the start position, then once per step with the observed
    state ``(x, y, z, roll, pitch, yaw, opening)``; returns a raw 7-D action.
    """

    def __init__(self, path, speed: float, *, style: OperatorStyle | None = None,
                 rng: np.random.Generator | None = None, max_step: float | None = None, gripper: float = -1.0):
        path = np.asarray(path, float)
        if path.ndim != 2 or path.shape[1] != 3 or len(path) < 2:
            raise ShapeError(f"path: expected shape (n >= 2, 3), received {path.shape}")
        if style is not None and rng is None:
            raise ArgumentTypeError("rng: expected a numpy.random.Generator with a style, received None")
        keep = norm(np.diff(path, axis=0)) > 1e-9  # drop repeated points
        if not keep.any():
            raise ShapeError(f"path: expected at least two distinct points, received {len(path)} equal ones")
        self.path = np.concatenate([path[:1], path[1:][keep]])
        seg = np.diff(self.path, axis=0)
        self._seg_len = norm(seg)
        self._seg_dir = seg / self._seg_len[:, None]
        self._cum = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        self.length = float(self._cum[-1])
        self.corners = path_corners(self.path)
        self.speed = float(speed)
        self.max_step = 2.0 * self.speed if max_step is None else float(max_step)
        self.gripper = float(gripper)
        self.style, self.rng = style, rng
        self.reset(np.zeros(3))

    def reset(self, start) -> None:
        """Start a repetition at ``start`` (world m); draws this repetition's style."""
        self.start = np.asarray(start, float).copy()
        self.t = 0
        self.progress = 0.0  # measured progress along the path (m)
        self.command = 0.0  # commanded progress (m)
        n = len(self._seg_len)
        st = self.style
        if st is None:
            self._factors, self._delay = np.ones(n), 0
            self._wobble = (0.0, 1.0, 0.0)
            self._lat = np.zeros((0, 4))
            self._rot = np.zeros((3, 3))
            self._corner = None
            return
        r = self.rng
        self._factors = 1.0 + np.clip(r.normal(0, st.speed_jitter, n), -2 * st.speed_jitter, 2 * st.speed_jitter)
        self._delay = int(r.integers(0, st.max_delay + 1))
        self._wobble = (st.speed_wobble, r.uniform(0.6, 1.4), r.uniform(0, 2 * np.pi))
        # lateral offset: 2 sinusoids in arc length per axis (x: out of plane, n: in plane across)
        self._lat = np.column_stack([r.uniform(-1, 1, 4) * st.lateral_noise, r.uniform(1.5, 5.0, 4),
                                     r.uniform(0, 2 * np.pi, 4), [0, 0, 1, 1]])
        # orientation wobble per rpy channel: amplitude, cycles per path, phase
        self._rot = np.column_stack([r.uniform(0.5, 1.0, 3) * st.orientation_noise, r.uniform(0.5, 2.0, 3),
                                     r.uniform(0, 2 * np.pi, 3)])
        self._corner = None  # (min_fraction, radius); drawn last so the other draws match the constant profile
        if st.profile == "corners":
            j = st.corner_jitter
            self._corner = (min(1.0, st.corner_min_fraction * r.uniform(1 - j, 1 + j)),
                            st.corner_radius * r.uniform(1 - j, 1 + j))

    @property
    def profile(self) -> str:
        """The speed profile (:data:`PROFILES`) this tracer runs: its style's, ``"constant"`` without one."""
        return "constant" if self.style is None else self.style.profile

    def speed_factor(self, s) -> np.ndarray:
        """This repetition's profile factor at arc length(s) ``s`` (m): :func:`corner_speed_factor` or ones."""
        if self._corner is None:
            return np.ones(np.shape(s))
        return corner_speed_factor(s, self.corners, *self._corner)

    def point(self, s: float) -> np.ndarray:
        """World position of arc length ``s`` (m) along the path, without style offsets."""
        s = min(max(s, 0.0), self.length)
        i = min(int(np.searchsorted(self._cum, s, side="right")) - 1, len(self._seg_len) - 1)
        return self.start + self.path[i] + self._seg_dir[i] * (s - self._cum[i])

    def _segment(self, s: float) -> int:
        return min(int(np.searchsorted(self._cum, min(s, self.length), side="right")) - 1, len(self._seg_len) - 1)

    def _project(self, pos: np.ndarray) -> float:
        """Arc length of the point of the current or next segment nearest ``pos`` (>= progress)."""
        i = self._segment(self.progress)
        best, best_s = np.inf, self.progress
        for j in (i, min(i + 1, len(self._seg_len) - 1)):
            rel = pos - self.start - self.path[j]
            u = float(np.clip(dot(rel, self._seg_dir[j]), 0.0, self._seg_len[j]))
            d = float(norm(rel - u * self._seg_dir[j]))
            if d < best:
                best, best_s = d, self._cum[j] + u
        return max(self.progress, best_s)

    def _offset(self, s: float) -> np.ndarray:
        if not len(self._lat):
            return np.zeros(3)
        i = self._segment(s)
        d = self._seg_dir[i]
        across = np.array([0.0, -d[2], d[1]])  # in the y-z plane, perpendicular to the segment
        frac = s / self.length
        taper = _libm.sin(np.pi * frac)  # zero offset at the start and the end
        v = self._lat[:, 0] * _libm.sin(2 * np.pi * self._lat[:, 1] * frac + self._lat[:, 2]) * taper
        return np.array([1.0, 0, 0]) * (v[0] + v[1]) + across * (v[2] + v[3])

    def __call__(self, state) -> np.ndarray:
        state = np.asarray(state, float)
        if state.shape != (7,):
            raise ShapeError(f"state: expected shape (7,) (x, y, z, roll, pitch, yaw, opening), "
                             f"received {state.shape}")
        pos, rpy = state[:3], state[3:6]
        self.t += 1
        action = np.zeros(7)
        action[6] = self.gripper
        self.progress = self._project(pos)
        if self.t > self._delay:
            amp, freq, phase = self._wobble
            frac = self.command / self.length
            v = self.speed * self._factors[self._segment(self.command)] * (
                1.0 + amp * _libm.sin(2 * np.pi * freq * frac + phase))
            if self._corner is not None:
                v *= float(corner_speed_factor(self.command, self.corners, *self._corner))
            # never run further ahead of the measured progress than two steps
            self.command = min(self.command + v, self.progress + 2 * self.speed, self.length)
        target = self.point(self.command) + self._offset(self.command)
        delta = target - pos
        n = norm(delta)
        action[:3] = delta * (min(1.0, self.max_step / n) if n > 0 else 0.0)
        frac = self.command / self.length
        rpy_target = self._rot[:, 0] * _libm.sin(2 * np.pi * self._rot[:, 1] * frac + self._rot[:, 2]) * _libm.sin(
            np.pi * frac)  # zeros without a style: hold the start orientation
        action[3:6] = np.clip(rpy_target - rpy, -0.05, 0.05)
        return action

    @property
    def done(self) -> bool:
        """True once the commanded progress has reached the path's end."""
        return self.command >= self.length
