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

from dsd_bench.errors import ArgumentTypeError, ShapeError

__all__ = ["OperatorStyle", "PathTracer"]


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
        keep = np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9  # drop repeated points
        if not keep.any():
            raise ShapeError(f"path: expected at least two distinct points, received {len(path)} equal ones")
        self.path = np.concatenate([path[:1], path[1:][keep]])
        seg = np.diff(self.path, axis=0)
        self._seg_len = np.linalg.norm(seg, axis=1)
        self._seg_dir = seg / self._seg_len[:, None]
        self._cum = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        self.length = float(self._cum[-1])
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
            u = float(np.clip(rel @ self._seg_dir[j], 0.0, self._seg_len[j]))
            d = float(np.linalg.norm(rel - u * self._seg_dir[j]))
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
        taper = np.sin(np.pi * frac)  # zero offset at the start and the end
        v = self._lat[:, 0] * np.sin(2 * np.pi * self._lat[:, 1] * frac + self._lat[:, 2]) * taper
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
                1.0 + amp * np.sin(2 * np.pi * freq * frac + phase))
            # never run further ahead of the measured progress than two steps
            self.command = min(self.command + v, self.progress + 2 * self.speed, self.length)
        target = self.point(self.command) + self._offset(self.command)
        delta = target - pos
        n = np.linalg.norm(delta)
        action[:3] = delta * (min(1.0, self.max_step / n) if n > 0 else 0.0)
        frac = self.command / self.length
        rpy_target = self._rot[:, 0] * np.sin(2 * np.pi * self._rot[:, 1] * frac + self._rot[:, 2]) * np.sin(
            np.pi * frac)  # zeros without a style: hold the start orientation
        action[3:6] = np.clip(rpy_target - rpy, -0.05, 0.05)
        return action

    @property
    def done(self) -> bool:
        """True once the commanded progress has reached the path's end."""
        return self.command >= self.length
