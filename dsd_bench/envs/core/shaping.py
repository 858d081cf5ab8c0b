"""Potential-based reward shaping (Ng, Harada and Russell, 1999) for ``reward_type="dense"``.

An env with ``reward_type="dense"`` returns ``sparse + (phi(s_t) - phi(s_{t-1}))``
(:func:`shaped_reward`), with a potential ``phi`` in ``[0, 1]`` computed after the
reset and after every step. The shaping terms telescope: over an episode they sum
to ``phi(s_T) - phi(s_0)``, so loitering or going back and forth earns nothing.
The potentials here are pure numpy functions; each env gathers their inputs.

>>> import numpy as np
>>> phis = [0.0, 0.4, 0.3, 0.9]                     # an episode's potentials, the reset's first
>>> rewards = [shaped_reward(0.0, b, a) for a, b in zip(phis, phis[1:])]
>>> bool(np.isclose(sum(rewards), phis[-1] - phis[0]))
True
"""

from __future__ import annotations

import numpy as np

from dsd_bench import _exact
from dsd_bench.errors import ShapeError

__all__ = ["REWARD_TYPES", "DISTANCE_SCALE", "shaped_reward", "distance_potential", "reach_place_potential",
           "fraction_potential", "closed_polyline_potential"]

#: The choices of the envs' ``reward_type`` (Gymnasium-Robotics' Fetch names); the first is the default.
REWARD_TYPES = ("sparse", "dense")
#: ``scale`` of :func:`distance_potential` (1/m): the potential is 0.5 at ``atanh(0.5) / 10`` (5.5 cm).
DISTANCE_SCALE = 10.0


def shaped_reward(sparse: float, phi: float, phi_before: float) -> float:
    """The dense reward of one step: ``sparse + (phi - phi_before)``.

    >>> shaped_reward(1.0, 0.75, 0.5)
    1.25
    """
    return float(sparse) + (float(phi) - float(phi_before))


def distance_potential(a, b, scale: float = DISTANCE_SCALE) -> float:
    """``1 - tanh(scale * |a - b|)``: 1 where the points meet, towards 0 far apart.

    >>> distance_potential([0, 0, 0], [0, 0, 0]), round(distance_potential([0, 0, 0], [0.1, 0, 0]), 4)
    (1.0, 0.2384)
    """
    return float(1.0 - np.tanh(scale * _exact.norm(np.asarray(a, float) - np.asarray(b, float))))


def reach_place_potential(tcp, obj, target, scale: float = DISTANCE_SCALE) -> float:
    """``(reach + 2 * place) / 3`` of a pick-and-place: ``reach`` the gripper (``tcp``) to the object
    (``obj``), ``place`` the object at ``target`` (each a :func:`distance_potential`; points in m).

    >>> reach_place_potential([0, 0, 0], [0, 0, 0], [0, 0, 0])
    1.0
    >>> round(reach_place_potential([0.1, 0, 0], [0, 0, 0], [0, 0.2, 0]), 4)   # 0.2384 / 3 + 2 * 0.0360 / 3
    0.1035
    """
    return (distance_potential(tcp, obj, scale) + 2.0 * distance_potential(obj, target, scale)) / 3.0


def fraction_potential(value: float, threshold: float) -> float:
    """``clip(value / threshold, 0, 1)``: how far a joint is towards the ``threshold`` at which it counts.

    >>> fraction_potential(0.04, 0.08), fraction_potential(0.2, 0.08), fraction_potential(-0.01, 0.08)
    (0.5, 1.0, 0.0)
    """
    return float(np.clip(float(value) / float(threshold), 0.0, 1.0))


def closed_polyline_potential(pos, path, target: int) -> float:
    """``clip(1 - remaining / lap, 0, 1)`` of a point heading along a closed polyline.

    ``path`` is the ``(n + 1, 3)`` closed polyline (its last row repeats the first),
    ``target`` the index in ``1..n`` of the vertex the point heads for; ``remaining``
    is the distance from ``pos`` to that vertex plus the lengths of the segments after
    it, ``lap`` the whole polyline's length. 0 at the start heading for vertex 1, 1
    back at the start heading for the last row (the start).

    >>> import numpy as np
    >>> square = np.array([[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1], [0, 0, 0]], float)
    >>> closed_polyline_potential(square[0], square, 1), closed_polyline_potential([0, 1, 0.5], square, 2)
    (0.0, 0.375)
    >>> closed_polyline_potential(square[0], square, 4)
    1.0
    """
    path = np.asarray(path, float)
    if path.ndim != 2 or len(path) < 3 or not 1 <= target < len(path):
        raise ShapeError(f"closed_polyline_potential: expected an (n + 1, d) path with n >= 2 and a target in "
                         f"1..{len(path) - 1}, received shape {path.shape} and target {target!r}")
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    remaining = float(_exact.norm(np.asarray(pos, float) - path[target])) + float(seg[target:].sum())
    return float(np.clip(1.0 - remaining / float(seg.sum()), 0.0, 1.0))
