"""Scripted expert for ``DSD/LightTrack-v0``: closed-loop tracking of the reference path.

:class:`LightTrackScriptedPolicy` follows the policy protocol
(:mod:`dsd_bench.experts.protocol`: ``reset(task)``, ``act(observation)`` returning a
one-step raw action chunk). It tracks a path given in metres as offsets from the
marker's start - by default the nominal shape, or :func:`demo_mean_path`, the
pointwise mean of the demos' arc-length-resampled 3-D paths - with the demo
generator's :class:`~dsd_bench.experts.tracker.PathTracer` (without operator
variation unless a style is given, then seeded from the episode seed; a style's
speed profile applies too: ``style=OperatorStyle(profile="corners")`` slows into the
path's corners, its turns sharper than 30 degrees - the shape's vertices, and the
rounded corners of :func:`demo_mean_path`).

:func:`dsd_bench.harness.lighttrack.evaluate_lighttrack` runs it and scores each rollout's
image-plane path against the demos' reference path.

>>> import numpy as np
>>> from dsd_bench.experts.protocol import TaskInfo
>>> policy = LightTrackScriptedPolicy(speed=0.01)
>>> policy.reset(TaskInfo("lighttrack", 0, "trace", seed=0))
>>> state = np.array([0.45, 0.0, 0.45, 0.0, 0.0, 0.0, 0.08], np.float32)
>>> np.round(policy.act({"state": state}), 4) + 0.0   # first step: down and right, along the first side
array([[ 0.    ,  0.0051, -0.0086,  0.    ,  0.    ,  0.    , -1.    ]])
"""

from __future__ import annotations

import numpy as np

from dsd_bench.experts.tracker import OperatorStyle, PathTracer

__all__ = ["LightTrackScriptedPolicy", "demo_mean_path"]


def demo_mean_path(demos, n: int = 256) -> np.ndarray:
    """``(n, 3)`` pointwise mean of the demos' arc-length-resampled 3-D paths, as offsets from each start (m)."""
    from dsd_bench.metrics.path import resample_arc_length

    return np.mean([resample_arc_length(d.marker_pos - d.marker_pos[0], n) for d in demos], axis=0)


class LightTrackScriptedPolicy:
    """Closed-loop tracking of ``path`` (offsets from the start, m; default: the nominal shape)."""

    name = "scripted"

    def __init__(self, shape: str = "triangle", speed: float = 0.01, path=None, style: OperatorStyle | None = None):
        from dsd_bench.envs.light_track import shape_path

        self.path = shape_path(shape, np.zeros(3)) if path is None else np.asarray(path, float)
        self.speed, self.style = float(speed), style
        self._tracer = None

    def reset(self, task) -> None:
        rng = np.random.default_rng(task.seed) if self.style is not None else None
        self._tracer = PathTracer(self.path, self.speed, style=self.style, rng=rng)
        self._started = False

    def act(self, observation) -> np.ndarray:
        state = np.asarray(observation["state"], np.float64)
        if not self._started:
            self._tracer.reset(state[:3])
            self._started = True
        return self._tracer(state)[None]
