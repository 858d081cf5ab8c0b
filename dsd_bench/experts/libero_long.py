"""Scripted primitives for the fixtures and goals LIBERO-10 (``DSD/LIBERO-Long-v1``) adds.

:func:`special_planner` is consulted by :func:`dsd_bench.experts.libero.plan` for each
goal predicate before the generic map (:data:`~dsd_bench.experts.libero.PLANNERS`); it
returns ``None`` for everything the v0 suites contain, so their plans are unchanged:

* ``In(mug, "microwave_heating")`` -> :func:`into_microwave`: a *tilted* grasp (the
  fingers pointing 57 degrees from the vertical towards the oven, closing along x:
  this arm's wrist tilts sideways, not forwards), the mug slid in low through the
  front, released, the hand backed out;
* ``Close("microwave")`` -> :func:`close_door`: the hand, pointing down and turned
  parallel to the door, sweeps the door's outer face round the hinge to closed;
* ``Close(drawer)`` of the white cabinet -> :func:`push_drawer_flush`: the tilted hand
  pushes the drawer's face flush (a hand pointing down cannot: its wrist would meet the
  drawer above); ``In(obj, drawer)`` places into the open part of the drawer;
* ``In(book, "caddy_<side>")`` -> pick, turn the object to the compartment's long axis
  while carrying it, lower it in;
* ``On(obj, <table region>)`` -> pick with the hand turned across (its long side along x,
  clear of what stands beside the region), set down at the region's centre;
* several ``On(., "stove_burner")`` -> each pot to its own spot on the burner;
* ``TurnOn(stove)`` when the knob already reads on -> nothing to do;
* in ``DSD/LIBERO-Long-v1`` (``view.suite == "long"``), every other pick and place grasps
  cans and mugs lower (:func:`grasp_height_v1`) and turns the hand while carrying them so
  that the fingers close across the direction of travel (a can carried far along the
  closing axis slides down between the pads); a drop where the object was going is not
  picked up again.

Every phase reads the observation (tcp pose from ``obs["state"]``, object poses and the
door angle from ``obs["objects"]``).

>>> import gymnasium as gym
>>> import dsd_bench
>>> from dsd_bench.experts.libero import LiberoLongScriptedPolicy
>>> from dsd_bench.experts.protocol import TaskInfo
>>> env = gym.make("DSD/LIBERO-Long-v1", task_id=5, obs_mode="state")   # the book into the caddy
>>> policy = LiberoLongScriptedPolicy()
>>> policy.reset(TaskInfo("libero-long", 5, "", seed=0))
>>> obs, info = env.reset(options={"init_state": 0})
>>> for t in range(520):
...     obs, reward, terminated, truncated, info = env.step(policy.act(obs)[0])
...     if terminated or truncated:
...         break
>>> info["is_success"]
True
"""

from __future__ import annotations

import numpy as np

from dsd_bench import _libm
from dsd_bench.actions.rotations import matrix_to_rpy, rpy_to_matrix
from dsd_bench.envs.core.caddy import CADDY_BASE, CADDY_POS, back_slot_centre
from dsd_bench.envs.core.cabinet import CABINETS, drawer_face, drawer_z
from dsd_bench.envs.core.microwave import (MICROWAVE_DOOR_T, MICROWAVE_FLOOR, cavity_centre, door_direction,
                                           door_hinge_pos, door_outer_normal, front_normal, front_offset)
from dsd_bench._exact import matmul, norm
from dsd_bench.envs.manipulation import REGIONS, STOVE_H, STOVE_POS, TURN_ON_THRESHOLD
from dsd_bench.experts.libero import (_CARRY_SPEED, _action, _in_target, _on_target, _View, _wrap, grasp_height,
                                     move_to, pick, place, travel)

__all__ = ["special_planner", "into_microwave", "close_door", "push_drawer_flush", "grasp_height_v1", "TILT"]

#: Tilt of the hand for the sideways primitives (rad from the vertical).
TILT = 1.0
_DOOR_SLOT = 7 * 8 + 4  # obs["objects"] index of the microwave door angle (Long-v1)
#: Spots on the burner (offsets from its centre, m) for the 1st, 2nd, ... pot when several go there.
_BURNER_SPOTS = ((0.03, -0.03), (-0.025, 0.035))
#: The caddy's compartments: (centre offset from the caddy's centre, the long axis's yaw).
_CADDY = {"back": (None, np.pi / 2), "front": ((-0.03, 0.0), np.pi / 2), "left": ((0.0, -0.12), 0.0),
          "right": ((0.0, 0.12), 0.0)}


def _tilted(direction) -> np.ndarray:
    """Hand orientation: fingers tilted by :data:`TILT` towards the world xy unit ``direction``, closing across it."""
    yaw = _libm.arctan2(direction[1], direction[0])  # +y -> Rx(TILT) Rz(-pi/2)
    return matmul(matmul(rpy_to_matrix(np.array([0.0, 0.0, yaw - np.pi / 2])), rpy_to_matrix(np.array([TILT, 0.0, 0.0]))),
                  rpy_to_matrix(np.array([0.0, 0.0, -np.pi / 2])))


def _pose_action(v: _View, dp, g: float, rot) -> np.ndarray:
    a = _action(dp, g)
    cur = rpy_to_matrix(np.asarray(v.obs["state"][3:6], float))
    a[3:6] = np.clip(matrix_to_rpy(matmul(rot, cur.T)), -0.12, 0.12)
    return a


def move_pose(v: _View, target, rot, g: float, tol: float = 0.005, speed: float = 0.015, max_steps: int = 90):
    """As :func:`~dsd_bench.experts.libero.move_to`, steering the whole hand orientation to ``rot``."""
    for k in range(max_steps):
        goal = np.asarray(target(v) if callable(target) else target, float)
        e = goal - v.tcp
        n = norm(e)
        cur = rpy_to_matrix(np.asarray(v.obs["state"][3:6], float))
        if n < tol and norm(matrix_to_rpy(matmul(rot, cur.T))) < 0.03:
            return True
        yield _pose_action(v, e * min(1.0, min(speed, 0.004 * (k + 1)) / max(n, 1e-9)), g, rot)
    return True


def _untilt(v: _View, g: float = -1.0, z: float = 0.22):
    """Rise to ``z`` while turning the hand back to pointing down (yaw ``v.yaw_goal``)."""
    tcp = v.tcp
    yield from move_pose(v, [tcp[0], tcp[1], max(z, tcp[2])], rpy_to_matrix(np.array([0.0, 0.0, v.yaw_goal])), g,
                         tol=0.01, speed=0.02)


# -- the microwave ---------------------------------------------------------------------------------
def _door(v: _View) -> float:
    return float(v.obs["objects"][_DOOR_SLOT])


def into_microwave(v: _View, name: str, attempts: int = 3):
    """Tilted grasp of ``name`` (a mug on the table), slide it into the cavity, release, back out."""
    inward = -front_normal()  # into the cavity
    rot = _tilted(inward)
    grip = lambda v: v.pos(name) + np.r_[0.02 * inward, 0.025]  # noqa: E731  (tcp relative to the mug)
    for _ in range(attempts):
        z0 = v.pos(name)[2]
        v.yaw_goal = 0.0
        yield from travel(v, lambda v: v.pos(name)[:2] - 0.02 * inward, 0.22, -1.0)
        yield from move_pose(v, lambda v: [*(grip(v)[:2]), 0.22], rot, -1.0, tol=0.01, speed=0.02)
        yield from move_pose(v, lambda v: grip(v) + [0, 0, 0.04], rot, -1.0, tol=0.006)
        yield from move_pose(v, grip, rot, -1.0, tol=0.004, speed=0.01)
        for _ in range(8):
            yield _pose_action(v, np.zeros(3), 1.0, rot)
        yield from move_pose(v, [*v.tcp[:2], v.tcp[2] + 0.02], rot, 1.0, tol=0.006, speed=_CARRY_SPEED)
        if v.pos(name)[2] > z0 + 0.01 and norm(grip(v) - v.tcp) < 0.03:
            break
        yield from move_pose(v, [*v.tcp[:2], 0.15], rot, -1.0, tol=0.01)
    else:
        return
    offset = v.tcp - v.pos(name)  # in the hand
    centre = cavity_centre()
    lift = MICROWAVE_FLOOR + 0.025 + offset[2]  # the mug's bottom 2.5 cm above the cavity floor
    outside = centre + inward * (-front_offset(centre) - 0.05)  # the mug 5 cm in front of the opening
    inside = centre + inward * (-front_offset(centre) + 0.045)  # ... 4.5 cm inside it
    yield from move_pose(v, [*v.tcp[:2], max(v.tcp[2], lift)], rot, 1.0, tol=0.008, speed=_CARRY_SPEED)
    yield from move_pose(v, [*(outside + offset[:2]), lift], rot, 1.0, tol=0.006, speed=_CARRY_SPEED)
    yield from move_pose(v, [*(inside + offset[:2]), lift], rot, 1.0, tol=0.005, speed=0.01)
    yield from move_pose(v, [*v.tcp[:2], MICROWAVE_FLOOR + 0.004 + offset[2]], rot, 1.0, tol=0.004, speed=0.006)
    for _ in range(8):
        yield _pose_action(v, np.zeros(3), -1.0, rot)
    back = v.tcp[:2] - inward * 0.12
    yield from move_pose(v, [*back, v.tcp[2]], rot, -1.0, tol=0.01, speed=0.012)
    yield from _untilt(v)


def close_door(v: _View, radius: float = 0.13):
    """Sweep the door's outer face round the hinge (hand pointing down, turned parallel to the door) to closed.

    ``radius``: where on the door the hand presses (m from the hinge; the hand's 18 cm long side then stays
    clear of the door's handle)."""
    hinge = door_hinge_pos()
    press = MICROWAVE_DOOR_T / 2 + 0.025 - 0.008  # the hand box's half thickness, 8 mm into the door

    def at(angle, c):
        return hinge + radius * door_direction(angle) + c * door_outer_normal(angle)

    theta = _door(v)
    d = door_direction(theta)
    branch = _wrap(_libm.arctan2(d[1], d[0]) - np.pi / 2 - theta)  # yaw = angle + branch keeps the hand along the door
    branch -= np.pi * np.round((theta + branch) / np.pi)  # the turn nearest to yaw 0 at the start

    v.yaw_goal = theta + branch
    yield from travel(v, at(theta, 0.08), 0.25, 1.0)
    yield from move_to(v, [*at(theta, 0.07), 0.07], 1.0, tol=0.006)
    done = 0
    for _ in range(220):
        theta = _door(v)
        done = done + 1 if theta <= 0.002 else 0
        if done >= 4:
            break
        cmd = max(theta - 0.15, -0.06)
        v.yaw_goal = max(cmd, 0.0) + branch
        e = np.array([*at(cmd, press), 0.07]) - v.tcp
        yield _action(e * min(1.0, 0.015 / max(norm(e), 1e-9)), 1.0, v)
    away = at(0.0, 0.10)
    yield from move_to(v, [*away, 0.07], 1.0, tol=0.01)
    yield from move_to(v, [*away, 0.25], 1.0, tol=0.01)


# -- the white cabinet -----------------------------------------------------------------------------
def _opening(v: _View, drawer: str) -> float:
    return v.drawer(drawer)


def push_drawer_flush(v: _View, drawer: str, style):
    """Push ``drawer`` closed with the fingers tilted towards the cabinet, pressing low on its face."""
    face, normal = drawer_face(style)
    rot = _tilted(-normal)
    z = drawer_z(drawer, style) + 0.045
    start = lambda v: face + normal * (_opening(v, drawer) + 0.09)  # noqa: E731
    v.yaw_goal = 0.0
    yield from travel(v, start, 0.25, 1.0)
    yield from move_pose(v, lambda v: [*start(v), 0.25], rot, 1.0, tol=0.01, speed=0.02)
    yield from move_pose(v, lambda v: [*start(v), z], rot, 1.0, tol=0.006)
    for _ in range(60):
        if _opening(v, drawer) <= 0.003:
            break
        e = np.array([*(face - normal * 0.01), z]) - v.tcp
        yield _pose_action(v, e * min(1.0, 0.012 / max(norm(e), 1e-9)), 1.0, rot)
    back = v.tcp[:2] + normal * 0.10
    yield from move_pose(v, [*back, z], rot, 1.0, tol=0.01, speed=0.015)
    yield from _untilt(v, 1.0)


def _drawer_target(style, drawer):
    face, normal = drawer_face(style)
    return lambda v: (face + normal * (_opening(v, drawer) - 0.075), drawer_z(drawer, style) + 0.012)


# -- pick and place with a turn, spots --------------------------------------------------------------
def grasp_height_v1(obj) -> float:
    """Long-v1's grasp height: cans and mugs lower than :func:`~dsd_bench.experts.libero.grasp_height` (4 cm and
    more of pad on them: they slide down less when carried far), the hand's underside still clear of the top."""
    if obj.kind in ("can", "mug"):
        return float(max(0.4 * obj.height, obj.height - 0.044))
    return grasp_height(obj)


def _pick_place_turned(v: _View, name: str, target, object_yaw=None, grasp_turn: float = 0.0, across=False,
                       arrived=None):
    """Pick ``name`` (the hand ``grasp_turn`` from the pads-on-faces yaw); while carrying, turn the hand so the
    object's yaw becomes ``object_yaw`` (mod pi), or (``across``, cans and mugs only: a box turned in the hand
    slips out) so the fingers close across the way to the target; place it at ``target(v) -> (xy, z)``. Re-picks
    after a drop, unless ``arrived(v)`` (default: within 3 cm of the target, below its height): it fell where it
    was going."""
    obj = v.spec.object(name)
    gz = grasp_height_v1(obj)
    across = across and obj.kind in ("can", "mug")
    if arrived is None:
        def arrived(v):
            xy, z = target(v)
            return bool(norm(v.pos(name)[:2] - np.asarray(xy)) < 0.03 and v.pos(name)[2] < z)
    for _ in range(3):
        if not (yield from pick(v, name, gz=gz, turn=grasp_turn)):
            return
        if object_yaw is not None:
            turn = (object_yaw - v.yaw(name) + np.pi / 2) % np.pi - np.pi / 2
        elif across:
            way = np.asarray(target(v)[0], float) - v.pos(name)[:2]
            turn = (_libm.arctan2(way[1], way[0]) - v.tcp_yaw + np.pi / 2) % np.pi - np.pi / 2
        else:
            turn = 0.0
        v.yaw_goal = _wrap(v.yaw_goal + turn)
        if (yield from place(v, name, target, gz=gz)) or arrived(v):
            return  # placed, or dropped where it was going: picking it up again would only disturb it


def special_planner(v: _View, spec, pred):
    """A generator for ``pred`` if it needs a primitive of this module, else ``None`` (see the module doc)."""
    kind, *args = pred
    if kind in ("Close", "Closed") and args[0] == "microwave":
        return close_door(v)
    if kind in ("Close", "Closed") and "white_cabinet" in spec.fixtures:
        return push_drawer_flush(v, args[0], CABINETS["white_cabinet"])
    if kind == "TurnOn" and v.knob() >= TURN_ON_THRESHOLD + 0.1:
        return iter(())
    if kind not in ("On", "In"):
        return None
    a, b = args
    if b == "microwave_heating":
        return into_microwave(v, a)
    if kind == "In" and b in ("top_drawer", "middle_drawer", "bottom_drawer") and "white_cabinet" in spec.fixtures:
        return _pick_place_turned(v, a, _drawer_target(CABINETS["white_cabinet"], b))
    if b.startswith("caddy_") and b in REGIONS:
        offset, long_yaw = _CADDY[b[len("caddy_"):]]
        xy = back_slot_centre() if offset is None else CADDY_POS + offset
        return _pick_place_turned(v, a, lambda v: (xy, CADDY_BASE + 0.006), object_yaw=long_yaw)
    if b in spec.regions:  # a table region: the hand's long side along x, clear of what stands beside it
        x, y, _, _ = spec.regions[b]
        return _pick_place_turned(v, a, lambda v: ((x, y), 0.006), grasp_turn=np.pi / 2)
    if b == "stove_burner":
        pots = [p[1] for p in spec.goal if p[0] == "On" and p[2] == "stove_burner"]
        if len(pots) > 1:
            xy = STOVE_POS + _BURNER_SPOTS[pots.index(a) % len(_BURNER_SPOTS)]
            return _pick_place_turned(v, a, lambda v: (xy, STOVE_H + 0.006), across=True)
    if v.suite == "long" and spec.object(a).kind != "plate":
        target = (_on_target if kind == "On" else _in_target)(spec, a, b)
        arrived = None
        if b in {o.name for o in spec.objects} and spec.object(b).kind in ("basket", "bowl"):  # anywhere in it
            inner = spec.object(b).size[0] - 0.01
            arrived = lambda v: bool(np.all(np.abs(v.pos(a)[:2] - v.pos(b)[:2]) < inner)  # noqa: E731
                                     and v.pos(a)[2] < v.pos(b)[2] + spec.object(b).height)
        return _pick_place_turned(v, a, target, across=True, arrived=arrived)
    return None
