"""Scripted policies for the LIBERO-style suites, composed from primitives that read the observation.

Each task's plan comes from its goal (:data:`PLANNERS`, one map from predicate to
primitives): ``On``/``In`` with a graspable object -> :func:`pick` then :func:`place`
(a plate is pushed instead, :func:`push`), ``Open`` -> :func:`open_drawer`, ``Close``
(``Closed``) -> :func:`close_drawer`, ``TurnOn`` -> :func:`turn_knob`; the fixtures and goals
of ``DSD/LIBERO-Long-v1`` (LIBERO-10) get theirs from :mod:`dsd_bench.experts.libero_long`
first. Primitives are generators
(``obs = yield action``): every phase change is decided from the current observation
(tcp position from ``obs["state"]``, object poses and fixture joints from
``obs["objects"]``), as Meta-World's scripted policies do; :func:`pick` re-grasps when
the observation shows the object was not lifted.

The harness builds them with no arguments (one class per suite, e.g.
:class:`LiberoSpatialScriptedPolicy`); ``reset(task)`` reads ``task.task_id``.

>>> import gymnasium as gym
>>> import dsd_bench
>>> from dsd_bench.experts.protocol import TaskInfo
>>> env = gym.make("DSD/LIBERO-Goal-v0", task_id=7, obs_mode="state")   # turn on the stove
>>> policy = LiberoGoalScriptedPolicy()
>>> policy.reset(TaskInfo("libero-goal", 7, "turn on the stove", seed=0))
>>> obs, info = env.reset(options={"init_state": 0})
>>> for t in range(300):
...     obs, reward, terminated, truncated, info = env.step(policy.act(obs)[0])
...     if terminated or truncated:
...         break
>>> info["is_success"]
True
"""

from __future__ import annotations

import numpy as np

from dsd_bench import _libm
from dsd_bench.envs.manipulation import (CABINET_POS, HANDLE_OFFSET, HANDLE_Z, RACK_H, RACK_POS, STOVE_H, STOVE_POS,
                                         cabinet_height, drawer_front_x, drawer_z, knob_pos)
from dsd_bench._exact import norm

__all__ = ["ScriptedLiberoPolicy", "LiberoSpatialScriptedPolicy", "LiberoObjectScriptedPolicy",
           "LiberoGoalScriptedPolicy", "LiberoLongScriptedPolicy", "PLANNERS", "plan", "grasp_height"]

_SPEED = 0.02  # m per step
_CARRY_SPEED = 0.012  # m per step while holding an object (gentler accelerations)
_DRAWER_IDX = {"top_drawer": 0, "middle_drawer": 1, "bottom_drawer": 2}


class _View:
    """Named access to an observation for one task."""

    def __init__(self, spec):
        self.spec = spec
        self.index = {o.name: i for i, o in enumerate(spec.objects)}
        self.obs = None
        self.yaw_goal = 0.0  # gripper yaw every primitive steers towards (rad)
        self.suite = None  # the policy's suite (the LIBERO-10 primitives apply to "long")

    @property
    def tcp(self) -> np.ndarray:
        return np.asarray(self.obs["state"][:3], float)

    @property
    def opening(self) -> float:
        return float(self.obs["state"][6])

    def point(self, name, height: float) -> np.ndarray:
        """The point ``height`` up the object's own vertical axis from its bottom centre (tilts with it)."""
        i = self.index[name]
        q = np.asarray(self.obs["objects"][7 * i + 3:7 * i + 7], float)
        w, x, y, z = q / max(norm(q), 1e-9)
        axis = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        p = self.pos(name) + height * axis
        p[2] = max(p[2], 0.015)
        return p

    def pos(self, name) -> np.ndarray:
        i = self.index[name]
        return np.asarray(self.obs["objects"][7 * i:7 * i + 3], float)

    def yaw(self, name) -> float:
        """The object's rotation about the vertical (rad), from its quaternion."""
        i = self.index[name]
        w, x, y, z = (float(q) for q in self.obs["objects"][7 * i + 3:7 * i + 7])
        return float(_libm.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))

    @property
    def tcp_yaw(self) -> float:
        return float(self.obs["state"][5])

    def drawer(self, name) -> float:
        return float(self.obs["objects"][7 * 8 + _DRAWER_IDX[name]])

    def knob(self) -> float:
        return float(self.obs["objects"][7 * 8 + 3])


def _action(dp, g, v: _View | None = None):
    a = np.zeros(7)
    a[:3] = dp
    if v is not None:  # steer the gripper's yaw towards the current goal
        a[5] = np.clip(_wrap(v.yaw_goal - v.tcp_yaw), -0.15, 0.15)
    a[6] = g
    return a


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def move_to(v: _View, target, g: float, tol: float = 0.005, speed: float = _SPEED, max_steps: int = 80,
            abort=None):
    """Straight-line reach of ``target`` (a point or a function of the view), gripper held at ``g``.

    The speed ramps up by 4 mm/step per step (no jerk that shakes a held object loose).
    Returns False (at once) when ``abort(view)`` becomes true, else True."""
    for k in range(max_steps):
        if abort is not None and abort(v):
            return False
        goal = np.asarray(target(v) if callable(target) else target, float)
        e = goal - v.tcp
        n = norm(e)
        if n < tol and abs(_wrap(v.yaw_goal - v.tcp_yaw)) < 0.03:
            return True
        yield _action(e * min(1.0, min(speed, 0.004 * (k + 1)) / n), g, v)
    return True


def wait(v: _View, g: float, steps: int):
    for _ in range(steps):
        yield _action(np.zeros(3), g, v)


def travel(v: _View, xy, z_safe: float, g: float, speed: float = _SPEED, abort=None):
    """Rise to ``z_safe`` (if lower), move across at that height, above ``xy``; False if aborted."""
    if v.tcp[2] < z_safe - 0.02:
        tcp = v.tcp
        if not (yield from move_to(v, [tcp[0], tcp[1], z_safe], g, tol=0.01, speed=speed, abort=abort)):
            return False
    return (yield from move_to(v, lambda v: [*(xy(v) if callable(xy) else xy), z_safe], g, tol=0.008,
                               speed=speed, abort=abort))


def grasp_height(obj) -> float:
    """Tcp height above the object's bottom for a grasp (m)."""
    h = obj.height
    if obj.kind == "bowl":
        return 0.018
    if obj.kind == "bottle":  # on the wide body (up to 0.75 h), the hand (4.8 cm above the tcp) clear of the top
        return max(0.45 * h, h - 0.042)
    if obj.kind == "ramekin":
        return 0.015
    return float(np.clip(max(0.65 * h, h - 0.042), 0.015, h - 0.01))  # above the centre of mass: the object hangs, never tips


def pick(v: _View, name: str, attempts: int = 3, gz: float | None = None, turn: float = 0.0):
    """Reach above ``name``, descend open, close, lift; retry if the object did not come up.

    ``gz``: the tcp's height above the object's bottom at the grasp (default :func:`grasp_height`); ``turn``:
    the hand's yaw from the pads-on-faces alignment (``pi / 2``: a box by its other pair of faces)."""
    obj = v.spec.object(name)
    gz = grasp_height(obj) if gz is None else gz
    period = np.pi if obj.kind == "box" and obj.size[0] != obj.size[1] else np.pi / 2
    for _ in range(attempts):
        yaw = v.yaw(name)
        v.yaw_goal = yaw - period * np.round(yaw / period) + turn  # align the pads with the object's faces
        z0 = v.pos(name)[2]
        z_safe = max(0.22, z0 + obj.height + 0.08)
        yield from wait(v, -1.0, 3)
        yield from travel(v, lambda v: v.point(name, gz)[:2], z_safe, -1.0)
        yield from move_to(v, lambda v: v.point(name, gz) + [0, 0, 0.03], -1.0, tol=0.004)
        yield from move_to(v, lambda v: v.point(name, gz), -1.0, tol=0.003, speed=0.01)
        yield from wait(v, 1.0, 8)
        yield from move_to(v, lambda v: [*v.tcp[:2], z0 + gz + 0.06], 1.0, tol=0.01, speed=_CARRY_SPEED)
        if holding(v, name) and v.pos(name)[2] > z0 + 0.03:
            return True
        yield from wait(v, -1.0, 4)
    return False


def holding(v: _View, name: str, gz: float | None = None) -> bool:
    """Whether the observation shows ``name`` between the fingers (grasped ``gz`` up, default :func:`grasp_height`)."""
    gz = grasp_height(v.spec.object(name)) if gz is None else gz
    return bool(norm(v.point(name, gz) - v.tcp) < 0.03 and v.opening > 0.01)


def place(v: _View, name: str, target, carry: float = 0.30, gz: float | None = None):
    """Carry ``name`` (held, grasped ``gz`` up) so that *it* ends above ``target(v) -> (xy, bottom z)``, lower,
    release, retreat.

    Returns False if the object is dropped on the way (the caller picks it up again)."""
    def tcp_xy(v):
        xy, _ = target(v)
        return np.asarray(xy) + (v.tcp[:2] - v.pos(name)[:2])  # compensate the in-hand offset

    def low(v):
        xy, z = target(v)
        return [*tcp_xy(v), z + (v.tcp[2] - v.pos(name)[2])]

    _, zt = target(v)
    z_carry = max(carry, zt + (v.tcp[2] - v.pos(name)[2]) + 0.05)
    dropped = lambda v: not holding(v, name, gz)  # noqa: E731
    if not (yield from travel(v, tcp_xy, z_carry, 1.0, speed=_CARRY_SPEED, abort=dropped)):
        return False
    if not (yield from move_to(v, low, 1.0, tol=0.005, speed=0.015, abort=dropped)):
        return False
    yield from wait(v, -1.0, 6)
    tcp = v.tcp
    yield from move_to(v, [tcp[0], tcp[1], tcp[2] + 0.08], -1.0, tol=0.01)
    return True


def push(v: _View, name: str, goal_xy, radius: float, tol: float = 0.012):
    """Push ``name`` (on the table) with the closed gripper until its centre is within ``tol`` of ``goal_xy``."""
    v.yaw_goal = 0.0
    goal_xy = np.asarray(goal_xy, float)

    def behind(v, depth):
        p = v.pos(name)[:2]
        d = goal_xy - p
        d /= max(norm(d), 1e-9)
        return p - d * (radius + 0.02) + d * depth

    yield from travel(v, lambda v: behind(v, 0.0), 0.12, 1.0)
    yield from move_to(v, lambda v: [*behind(v, 0.0), 0.012], 1.0, tol=0.006)
    for _ in range(120):
        p = v.pos(name)[:2]
        if norm(goal_xy - p) < tol:
            break
        tgt = np.array([*behind(v, 0.03), 0.012])
        e = tgt - v.tcp
        yield _action(e * min(1.0, 0.012 / max(norm(e), 1e-9)), 1.0, v)
    tcp = v.tcp
    yield from move_to(v, [tcp[0], tcp[1], 0.12], 1.0, tol=0.01)


def open_drawer(v: _View, drawer: str, target: float = 0.14):
    """Hook the closed fingers behind the drawer's handle bar and pull it out."""
    v.yaw_goal = 0.0
    hz = drawer_z(drawer) + HANDLE_Z
    y = CABINET_POS[1]
    front = lambda v: drawer_front_x() - v.drawer(drawer)  # noqa: E731
    yield from travel(v, lambda v: [front(v) - 0.028, y], max(0.3, hz + 0.12), 1.0)
    yield from move_to(v, lambda v: [front(v) - 0.028, y, hz], 1.0, tol=0.005)
    yield from move_to(v, [drawer_front_x() - target - 0.028 - 0.012, y, hz], 1.0, tol=0.006, speed=0.012)
    tcp = v.tcp
    yield from move_to(v, [tcp[0], tcp[1], max(0.3, hz + 0.12)], 1.0, tol=0.01)


def close_drawer(v: _View, drawer: str):
    """Push the drawer's handle bar back to closed."""
    v.yaw_goal = 0.0
    hz = drawer_z(drawer) + HANDLE_Z
    y = CABINET_POS[1]
    bar = lambda v: drawer_front_x() - v.drawer(drawer) - HANDLE_OFFSET  # noqa: E731
    yield from travel(v, lambda v: [bar(v) - 0.035, y], max(0.3, hz + 0.12), 1.0)
    yield from move_to(v, lambda v: [bar(v) - 0.035, y, hz], 1.0, tol=0.005)
    yield from move_to(v, [drawer_front_x() - HANDLE_OFFSET - 0.012, y, hz], 1.0, tol=0.005, speed=0.012)
    tcp = v.tcp
    yield from move_to(v, [tcp[0] - 0.04, tcp[1], hz], 1.0, tol=0.01)
    yield from move_to(v, [tcp[0] - 0.04, tcp[1], max(0.3, hz + 0.12)], 1.0, tol=0.01)


def turn_knob(v: _View):
    """Push the stove knob's lever forward (it turns the knob past the on threshold)."""
    v.yaw_goal = 0.0
    k = knob_pos()
    y = k[1] + 0.045
    z = k[2] + 0.03
    yield from travel(v, [k[0] - 0.035, y], 0.15, 1.0)
    yield from move_to(v, [k[0] - 0.035, y, z], 1.0, tol=0.005)
    yield from move_to(v, [k[0] + 0.04, y, z], 1.0, tol=0.006, speed=0.01)
    yield from move_to(v, [k[0] - 0.02, y, z], 1.0, tol=0.01)
    yield from move_to(v, [k[0] - 0.02, y, 0.2], 1.0, tol=0.01)


# -- targets and the predicate -> primitives map -------------------------------------------------
_SURFACES = {"cabinet_top": (lambda: CABINET_POS + [-0.02, 0.0], cabinet_height),
             "stove_burner": (lambda: STOVE_POS, lambda: STOVE_H),
             "rack": (lambda: RACK_POS, lambda: RACK_H)}


def _on_target(spec, a, b):
    if b in _SURFACES:
        xy, z = _SURFACES[b]
        return lambda v: (xy(), z() + 0.006)
    tb = spec.object(b)
    return lambda v: (v.pos(b)[:2], v.pos(b)[2] + tb.height + 0.006)


def _in_target(spec, a, b):
    if b in _DRAWER_IDX:
        return lambda v: ([drawer_front_x() - v.drawer(b) + 0.05, CABINET_POS[1]], drawer_z(b) + 0.012)
    tb = spec.object(b)
    if tb.kind != "basket":
        return lambda v: (v.pos(b)[:2], v.pos(b)[2] + tb.height + 0.015)
    spot = tb.size[0] * 0.5  # four spots in the basket: take the one farthest from what is already there
    offsets = np.array([[spot, spot], [spot, -spot], [-spot, spot], [-spot, -spot]])
    others = [o.name for o in spec.objects if o.name not in (a, b)]
    choice = {}

    def target(v):
        if "xy" not in choice:  # chosen once, when the object is about to be carried there
            centre = v.pos(b)[:2]
            near = [v.pos(o)[:2] for o in others if np.all(np.abs(v.pos(o)[:2] - centre) < tb.size[0])]
            gaps = [min([norm(centre + d - p) for p in near], default=1.0) for d in offsets]
            choice["xy"] = offsets[int(np.argmax(gaps))]
        return v.pos(b)[:2] + choice["xy"], v.pos(b)[2] + tb.height + 0.015

    return target


def _pick_place(target_fn):
    def planner(v, spec, a, b):
        if spec.object(a).kind == "plate":  # too wide for the gripper: push it
            goal = {"stove_front": STOVE_POS + [-0.22, 0.0]}.get(b)
            yield from push(v, a, goal if goal is not None else target_fn(spec, a, b)(v)[0], spec.object(a).size[0])
            return
        for _ in range(3):  # re-pick after a drop
            if not (yield from pick(v, a)):
                return
            if (yield from place(v, a, target_fn(spec, a, b))):
                return
    return planner


#: Goal predicate name -> planner ``(view, spec, *args)`` generator.
PLANNERS = {
    "On": _pick_place(_on_target),
    "In": _pick_place(_in_target),
    "Open": lambda v, spec, d: open_drawer(v, d),
    "Close": lambda v, spec, d: close_drawer(v, d),
    "Closed": lambda v, spec, d: close_drawer(v, d),
    "TurnOn": lambda v, spec, s: turn_knob(v),
}


def plan(v: _View, spec):
    """The whole task: each goal predicate's primitives in the goal's order, ``Close`` ones last (a drawer is
    filled before it is shut), then stand still (gripper open). The fixtures and goals LIBERO-10 adds get their
    primitives from :func:`dsd_bench.experts.libero_long.special_planner`."""
    from dsd_bench.experts.libero_long import special_planner  # it builds on this module's primitives

    for pred in sorted(spec.goal, key=lambda p: p[0] in ("Close", "Closed")):
        special = special_planner(v, spec, pred)
        yield from (special if special is not None else PLANNERS[pred[0]](v, spec, *pred[1:]))
    while True:
        yield _action(np.zeros(3), -1.0, v)


class ScriptedLiberoPolicy:
    """Harness policy (``reset(task)``, ``act(obs) -> (1, 7)``) for one suite's tasks (``obs_mode="state"`` suffices)."""

    name = "scripted"
    suite = "spatial"

    def __init__(self, suite: str | None = None):
        if suite is not None:
            self.suite = suite
        self._gen = None

    def reset(self, task) -> None:
        from dsd_bench.envs.libero_style import get_task

        self.spec = get_task(self.suite, task.task_id)
        self._view = _View(self.spec)
        self._view.suite = self.suite
        self._gen = None

    def act(self, observation) -> np.ndarray:
        self._view.obs = observation
        if self._gen is None:
            self._gen = plan(self._view, self.spec)
        return next(self._gen)[None]


class LiberoSpatialScriptedPolicy(ScriptedLiberoPolicy):
    suite = "spatial"


class LiberoObjectScriptedPolicy(ScriptedLiberoPolicy):
    suite = "object"


class LiberoGoalScriptedPolicy(ScriptedLiberoPolicy):
    suite = "goal"


class LiberoLongScriptedPolicy(ScriptedLiberoPolicy):
    """``DSD/LIBERO-Long-v1`` (LIBERO-10); the deprecated Long-v0's tasks: ``ScriptedLiberoPolicy("long-v0")``."""

    suite = "long"
