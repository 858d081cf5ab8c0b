"""Robustness perturbations of the LIBERO-style and Bridge-like envs: axes, levels and their seeded streams.

A perturbation is the env option ``perturb={AXIS: LEVEL, ...}`` (``gym.make(id, perturb={"layout": 2})``;
``dsd-bench run --perturb layout:2``). Level 0 is no perturbation (the unperturbed env, bit for bit); levels 1-3
grow in strength. What each level means physically:

=============  ==========================================================================  ======  ======  =======
axis           what changes (per episode unless said)                                      1       2       3
=============  ==========================================================================  ======  ======  =======
layout         every object standing on the table moved by this distance in a random        3 cm    5 cm    8 cm
               direction from its initial state (an object stacked on it moves along;
               those on fixtures stay); beyond the 50 states' +-1.5 cm jitter
robot-init     each arm joint of the start pose offset, uniform in +-this                  0.05    0.10    0.20
                                                                                            rad     rad     rad
distractor     extra objects (the suite's kinds, not the task's own; fixed per task and     1       2       3
               level) placed collision-free on the table; shown in ``objects``' empty slots
language       the instruction replaced by the level's paraphrase (fixed per task,         light   synon.  new
               :mod:`dsd_bench.envs.paraphrases`); the original never reaches the obs                        words
obs-noise      Gaussian noise on every observed state channel, std = this fraction of      1 %     2 %     3.5 %
               the channel's spread (:data:`CHANNEL_SPREAD`: 1, 2, 3.5 mm on positions),
               and on camera images (std 3, 6, 12 gray levels), every step
camera         the fixed camera (``agentview``, Bridge's ``3rd_view``) moved by this and    2 cm,   5 cm,   10 cm,
               turned by this, random directions (image observations)                       2 deg   5 deg   10 deg
lighting       the scene light moved by this (LIBERO-style), every light's intensity       0.2 m,  0.5 m,  1.0 m,
               scaled by a log-uniform factor within this (image observations)              x1.25   x1.5    x2
dynamics       each object's mass (and inertia), and the friction of every surface (one    x1.25   x1.5    x2
               factor: MuJoCo takes the larger of two surfaces'), log-uniform within
action-noise   Gaussian noise on the commanded translation / rotation of every step         1 mm,   2 mm,   4 mm,
               (gripper untouched; the rotation noise is kept small: the goal integrates    0.002   0.005   0.01
               it, and a policy that steers only the yaw never takes back a roll drift)     rad     rad     rad
=============  ==========================================================================  ======  ======  =======

Inference latency is not an axis here: it is the harness's ``--latency`` (:mod:`dsd_bench.harness.timing`).
``DSD/Bridge-v0`` takes every axis but ``distractor`` (its ``objects`` observation has no free slot); its
``lighting`` scales the head light only (its scene has no other light).

**Pairing.** Every axis draws from a stream of its own, ``numpy.random.default_rng([PERTURB_SEED, seed, k,
code])`` (:func:`axis_rng`: ``seed`` the ``reset`` seed, ``k`` the resets since it was given, ``code`` the axis'
index in :data:`AXES`), and never from ``env.np_random``: episode ``e`` of a perturbed run starts from the same
initial state and seed as episode ``e`` of its control, and one axis draws the same values whichever others
are on. A draw that leaves the task infeasible (an object in a fixture or another object, off the reachable
table, the arm in contact) is drawn again from the axis' stream, up to :data:`MAX_DRAWS` times, then
:class:`InfeasiblePerturbationError`: the check runs when the episode's scene is built, before its first step.

This module is plain data and checks (no :mod:`mujoco`); :mod:`dsd_bench.envs.perturb_scene` applies them.

>>> check_perturb(["layout:2", "dynamics:1"])
{'layout': 2, 'dynamics': 1}
>>> check_perturb({"camera": 0}), perturb_args({"layout": 2, "dynamics": 1})
({}, ['layout:2', 'dynamics:1'])
>>> check_perturb("layot:1")
Traceback (most recent call last):
...
dsd_bench.errors.UnknownNameError: perturb: unknown axis 'layot'; expected one of ['layout', 'robot-init', 'distractor', 'language', 'obs-noise', 'camera', 'lighting', 'dynamics', 'action-noise']
"""

from __future__ import annotations

import numbers

import numpy as np

from dsd_bench.errors import ArgumentTypeError, DSDBenchError, OutOfRangeError, UnknownNameError

__all__ = ["AXES", "LEVELS", "ENV_AXES", "PERTURB_SEED", "MAX_DRAWS", "InfeasiblePerturbationError",
           "check_perturb", "parse_perturb_arg", "perturb_args", "axis_rng", "EpisodeStreams", "LAYOUT_SHIFT",
           "ROBOT_INIT", "DISTRACTORS", "OBS_NOISE", "IMAGE_NOISE", "CHANNEL_SPREAD", "CAMERA_SHIFT", "LIGHTING",
           "DYNAMICS", "ACTION_NOISE"]

AXES = ("layout", "robot-init", "distractor", "language", "obs-noise", "camera", "lighting", "dynamics",
        "action-noise")
LEVELS = (0, 1, 2, 3)
#: Base word of every perturbation stream (:func:`axis_rng`).
PERTURB_SEED = 20261223
#: Draws of one axis before a reset gives up with :class:`InfeasiblePerturbationError`.
MAX_DRAWS = 200

# -- what each level means (index = level) ---------------------------------------------------------------------
LAYOUT_SHIFT = (0.0, 0.03, 0.05, 0.08)
"""layout: distance (m) each table-standing object moves from its initial state"""
ROBOT_INIT = (0.0, 0.05, 0.10, 0.20)
"""robot-init: half-width (rad) of the uniform offset of each arm joint"""
DISTRACTORS = (0, 1, 2, 3)
"""distractor: extra objects on the table"""
OBS_NOISE = (0.0, 0.01, 0.02, 0.035)
"""obs-noise: noise std as a fraction of each channel's :data:`CHANNEL_SPREAD`"""
IMAGE_NOISE = (0.0, 3.0, 6.0, 12.0)
"""obs-noise: noise std on camera images (gray levels of 255)"""
CHANNEL_SPREAD = {"position": 0.1, "angle": 1.0, "opening": 0.08, "quaternion": 1.0, "slide": 0.15, "hinge": 1.3}
"""obs-noise: the spread of each kind of observed channel (m, rad, m, unit quaternion components, drawer m,
knob / door rad): tcp and object positions, tcp RPY, finger opening, object quaternions, fixture joints"""
CAMERA_SHIFT = ((0.0, 0.0), (0.02, 2.0), (0.05, 5.0), (0.10, 10.0))
"""camera: (translation m, rotation degrees) of the fixed camera"""
LIGHTING = ((0.0, 1.0), (0.2, 1.25), (0.5, 1.5), (1.0, 2.0))
"""lighting: (light translation m, largest intensity factor F: log-uniform in [1/F, F])"""
DYNAMICS = (1.0, 1.25, 1.5, 2.0)
"""dynamics: largest factor F of each object's mass and of the surfaces' friction (log-uniform in [1/F, F])"""
ACTION_NOISE = ((0.0, 0.0), (0.001, 0.002), (0.002, 0.005), (0.004, 0.01))
"""action-noise: (translation std m, rotation std rad) added to each commanded step"""

_LIBERO_IDS = ("DSD/LIBERO-Spatial-v0", "DSD/LIBERO-Object-v0", "DSD/LIBERO-Goal-v0", "DSD/LIBERO-Long-v0",
               "DSD/LIBERO-Long-v1")
#: env id -> the axes it takes (an env not listed takes none).
ENV_AXES = {**{env_id: AXES for env_id in _LIBERO_IDS},
            "DSD/Bridge-v0": tuple(a for a in AXES if a != "distractor")}


class InfeasiblePerturbationError(DSDBenchError, ValueError):
    """No draw of a perturbation within :data:`MAX_DRAWS` leaves the episode's task feasible."""


def _level(axis: str, level) -> int:
    if isinstance(level, bool) or not isinstance(level, numbers.Integral) or level not in LEVELS:
        raise OutOfRangeError(f"perturb: {axis}: expected a level in 0..3, received {level!r}")
    return int(level)


def parse_perturb_arg(text: str) -> tuple[str, int]:
    """``(axis, level)`` of one ``--perturb AXIS:LEVEL``.

    >>> parse_perturb_arg("robot-init:3")
    ('robot-init', 3)
    """
    if not isinstance(text, str):
        raise ArgumentTypeError(f"perturb: expected AXIS:LEVEL strings (e.g. layout:2), received {text!r}")
    axis, sep, level = text.partition(":")
    if not sep or not level.strip().isdigit():
        raise ArgumentTypeError(f"perturb: expected AXIS:LEVEL with LEVEL in 0..3 (e.g. layout:2), received {text!r}")
    return axis.strip(), int(level)


def check_perturb(value, env_id: str | None = None) -> dict:
    """The canonical ``{axis: level}`` of a perturbation: axes in :data:`AXES` order, level-0 axes dropped.

    ``value``: ``None``, a dict ``{axis: level}``, an ``"AXIS:LEVEL"`` string, or a sequence of them (or of
    ``(axis, level)`` pairs). ``env_id``: the env that plays it (its axes, :data:`ENV_AXES`, are checked).
    """
    if value is None:
        return {}
    if isinstance(value, str):
        value = [value]
    if isinstance(value, dict):
        pairs = list(value.items())
    elif isinstance(value, (list, tuple)):
        pairs = [parse_perturb_arg(v) if isinstance(v, str) else tuple(v) if isinstance(v, (list, tuple)) else v
                 for v in value]
    else:
        raise ArgumentTypeError(f"perturb: expected a dict {{axis: level}} or AXIS:LEVEL strings, received "
                                f"{type(value).__name__} {value!r}")
    levels = {}
    for pair in pairs:
        if not (isinstance(pair, tuple) and len(pair) == 2):
            raise ArgumentTypeError(f"perturb: expected (axis, level) pairs, received {pair!r}")
        axis, level = pair
        if axis not in AXES:
            raise UnknownNameError(f"perturb: unknown axis {axis!r}; expected one of {list(AXES)}")
        if axis in levels:
            raise UnknownNameError(f"perturb: axis {axis!r} given twice; expected each axis once")
        levels[axis] = _level(axis, level)
    if env_id is not None:
        allowed = ENV_AXES.get(env_id, ())
        wrong = [a for a, lv in levels.items() if lv and a not in allowed]
        if wrong:
            raise UnknownNameError(f"perturb: {env_id} has no axis {wrong[0]!r}; expected one of {list(allowed)}"
                                   if allowed else f"perturb: {env_id} takes no perturbation; expected none "
                                   f"(the LIBERO-style and Bridge-like envs take them), received {wrong}")
    return {a: levels[a] for a in AXES if levels.get(a)}


def perturb_args(levels: dict) -> list[str]:
    """The ``AXIS:LEVEL`` strings of a canonical perturbation (:func:`check_perturb` reads them back)."""
    return [f"{axis}:{level}" for axis, level in check_perturb(levels).items()]


def axis_rng(axis: str, seed: int, k: int = 0) -> np.random.Generator:
    """The stream of ``axis`` in the ``k``-th reset since ``reset(seed=seed)``.

    >>> float(axis_rng("layout", 7).random()) == float(axis_rng("layout", 7).random()) != float(axis_rng("camera", 7).random())
    True
    """
    return np.random.default_rng([PERTURB_SEED, int(seed), int(k), AXES.index(axis)])


class EpisodeStreams:
    """Each reset's per-axis streams: :func:`axis_rng` of the last ``reset`` seed and the resets since it (a
    first reset without a seed takes one from the OS, never from the env's ``np_random``)."""

    def __init__(self):
        self.seed, self.k = None, -1

    def reset(self, seed: int | None) -> None:
        if seed is not None:
            self.seed, self.k = int(seed), 0
        elif self.seed is None:
            self.seed, self.k = int(np.random.SeedSequence().generate_state(1)[0]), 0
        else:
            self.k += 1

    def rng(self, axis: str) -> np.random.Generator:
        return axis_rng(axis, self.seed, self.k)
