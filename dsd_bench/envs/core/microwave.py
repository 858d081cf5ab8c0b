"""A microwave oven with a hinged door, as MuJoCo primitives (LIBERO-10's KITCHEN_SCENE6).

The oven is a fixed box standing on the table at :data:`MICROWAVE_POS`, on the robot's
left, its open front facing the table's centre (-y): a floor slab 2 cm thick, a
ceiling, a back and a side wall, and a control panel block at its end nearer the
robot. The cavity is 25 cm wide, 25 cm deep and 14 cm tall. The door (body
``microwave_door``, 2 cm thick, with a handle bar near its free end) hangs on the hinge
``microwave_door_hinge`` at the cavity's far front corner; the angle is 0 when closed
and grows as the door swings open towards the table's centre (up to 2.1 rad). As in
LIBERO the door is open when the angle is >= 1.3 rad (:data:`DOOR_OPEN_THRESHOLD`) and
closed when it is <= 0.005 rad (:data:`DOOR_CLOSED_THRESHOLD`; LIBERO: ``qpos > -0.005``).
The oven faces sideways because this arm's wrist can tilt the fingers sideways, into the
cavity, but not forwards.

Regions (box sites): ``region_microwave_heating`` (the cavity; LIBERO's
``heating_region``) and ``region_microwave_top`` (its roof; ``top_side``).

Importing this module imports nothing heavy.

>>> xml, excludes = microwave_xml()
>>> 'name="microwave_door_hinge"' in xml, excludes
(True, ['<exclude body1="microwave" body2="microwave_door"/>'])
>>> [round(float(v), 3) for v in door_hinge_pos()], round(MICROWAVE_DOOR_WIDTH, 3)
([0.685, 0.17], 0.26)
>>> [round(float(v), 3) + 0.0 for v in door_direction(0.0)], [round(float(v), 3) + 0.0 for v in front_normal()]
([-1.0, 0.0], [0.0, -1.0])
"""

from __future__ import annotations

import numpy as np

from dsd_bench._exact import dot, matmul
from dsd_bench.envs.core.cabinet import FIX_CONTACT

__all__ = ["MICROWAVE_POS", "MICROWAVE_YAW", "MICROWAVE_H", "MICROWAVE_FLOOR", "MICROWAVE_DOOR_WIDTH",
           "MICROWAVE_DOOR_T", "DOOR_OPEN_THRESHOLD", "DOOR_CLOSED_THRESHOLD", "microwave_xml", "door_hinge_pos",
           "door_direction", "door_outer_normal", "cavity_centre", "front_normal", "front_offset"]

MICROWAVE_POS = np.array([0.52, 0.30])
MICROWAVE_YAW = np.pi / 2  # the body frame's -x (the oven's front) points to world -y
_HX, _HY = 0.13, 0.165  # half depth (body x), half width (body y)
MICROWAVE_H = 0.18
MICROWAVE_FLOOR = 0.02  # the cavity floor's height
_CEIL, _WALL, _PANEL = 0.02, 0.01, 0.07
MICROWAVE_DOOR_T = 0.02
MICROWAVE_DOOR_WIDTH = 2 * _HY - _PANEL  # covers the cavity and the side wall
DOOR_OPEN_THRESHOLD = 1.3
DOOR_CLOSED_THRESHOLD = 0.005
_BODY, _DARK = "0.82 0.82 0.84 1", "0.12 0.12 0.14 1"
_ROT = np.array([[np.cos(MICROWAVE_YAW), -np.sin(MICROWAVE_YAW)], [np.sin(MICROWAVE_YAW), np.cos(MICROWAVE_YAW)]])


def _world(local_xy) -> np.ndarray:
    return MICROWAVE_POS + matmul(_ROT, local_xy)


def front_normal() -> np.ndarray:
    """The front's outward unit normal (world xy): the way out of the cavity."""
    return matmul(_ROT, [-1.0, 0.0])


def front_offset(xy) -> float:
    """How far the world point ``xy`` lies inside the front plane (m; negative: in front of the oven)."""
    return float(-dot(np.asarray(xy, float) - _world([-_HX, 0.0]), front_normal()))


def door_hinge_pos() -> np.ndarray:
    """World (x, y) of the door's hinge axis."""
    return _world([-_HX, -_HY])


def door_direction(angle: float) -> np.ndarray:
    """World unit vector from the hinge along the door at hinge ``angle`` (rad)."""
    return matmul(_ROT, [-np.sin(angle), np.cos(angle)])


def door_outer_normal(angle: float) -> np.ndarray:
    """World unit normal of the door's outer face (the face a closing push presses) at ``angle``."""
    return matmul(_ROT, [-np.cos(angle), -np.sin(angle)])


def cavity_centre() -> np.ndarray:
    """World (x, y) of the cavity's centre."""
    return _world([-_WALL / 2, (_WALL - _PANEL) / 2])


def microwave_xml() -> tuple[str, list[str]]:
    """MJCF of the oven body and its door, and the ``<exclude>`` between them."""
    mx, my = MICROWAVE_POS
    hx, hy, h, fc = _HX, _HY, MICROWAVE_H, FIX_CONTACT
    floor, ceil, wall, panel = MICROWAVE_FLOOR, _CEIL, _WALL, _PANEL
    inner_h = h - floor - ceil
    cy = (wall - panel) / 2  # cavity centre (y) in the body frame
    cw = hy - (panel + wall) / 2  # cavity half width
    g = [f'<body name="microwave" pos="{mx} {my} 0" euler="0 0 {MICROWAVE_YAW}">',
         f'<geom type="box" size="{hx} {hy} {floor / 2}" pos="0 0 {floor / 2}" rgba="{_BODY}" {fc}/>',
         f'<geom type="box" size="{hx} {hy} {ceil / 2}" pos="0 0 {h - ceil / 2}" rgba="{_BODY}" {fc}/>',
         f'<geom type="box" size="{wall / 2} {hy} {inner_h / 2}" pos="{hx - wall / 2} 0 {floor + inner_h / 2}" '
         f'rgba="{_BODY}" {fc}/>',
         f'<geom type="box" size="{hx} {wall / 2} {inner_h / 2}" pos="0 {-hy + wall / 2} {floor + inner_h / 2}" '
         f'rgba="{_BODY}" {fc}/>',
         f'<geom type="box" size="{hx} {panel / 2} {inner_h / 2}" pos="0 {hy - panel / 2} {floor + inner_h / 2}" '
         f'rgba="{_BODY}" {fc}/>',
         f'<geom type="box" size="0.002 {panel / 2 - 0.01} 0.03" pos="{-hx - 0.002} {hy - panel / 2} {h * 0.6}" '
         f'rgba="{_DARK}" contype="0" conaffinity="0"/>',  # the control panel's display
         f'<site name="region_microwave_heating" type="box" size="{hx - wall / 2 - 0.01} {cw - 0.01} {inner_h / 2 + 0.005}" '
         f'pos="{-wall / 2} {cy} {floor + inner_h / 2 - 0.005}" rgba="0 0 0 0"/>',
         f'<site name="region_microwave_top" type="box" size="{hx - 0.02} {hy - 0.02} 0.005" pos="0 0 {h}" '
         'rgba="0 0 0 0"/>']
    t, width = MICROWAVE_DOOR_T, MICROWAVE_DOOR_WIDTH
    dz = (h - 0.01) / 2  # the door spans z = 0.005 .. h - 0.005 (its top 1 cm under the roof's edge)
    g += [f'<body name="microwave_door" pos="{-hx} {-hy} 0.005">',
          '<joint name="microwave_door_hinge" type="hinge" axis="0 0 1" range="0 2.1" damping="0.4" '
          'frictionloss="0.05" armature="0.01"/>',
          f'<geom name="microwave_door_panel" type="box" size="{t / 2} {width / 2} {dz}" pos="{-t / 2} {width / 2} {dz}" '
          f'mass="0.3" rgba="{_BODY}" {fc}/>',
          f'<geom type="box" size="0.002 {width / 2 - 0.04} {dz - 0.025}" pos="{-t - 0.002} {width / 2 - 0.01} {dz}" '
          f'rgba="{_DARK}" contype="0" conaffinity="0"/>',  # window
          f'<geom name="microwave_door_handle" type="capsule" fromto="{-t - 0.018} {width - 0.02} 0.03 '
          f'{-t - 0.018} {width - 0.02} {2 * dz - 0.03}" size="0.006" mass="0.02" rgba="0.6 0.6 0.62 1" {fc}/>']
    for z in (0.03, 2 * dz - 0.03):
        g.append(f'<geom type="box" size="0.009 0.005 0.005" pos="{-t - 0.009} {width - 0.02} {z}" mass="0.01" '
                 f'rgba="0.6 0.6 0.62 1" {fc}/>')
    g.append("</body></body>")
    return "\n".join(g), ['<exclude body1="microwave" body2="microwave_door"/>']
