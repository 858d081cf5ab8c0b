"""A desk caddy with four compartments, as MuJoCo primitives (LIBERO-10's STUDY_SCENE1).

The caddy is a fixed tray, 34 cm long (along y) and 14 cm deep (along x), on the
table at :data:`CADDY_POS`, divided like LIBERO's ``desk_caddy``: a square
compartment at each end (``left`` at -y, ``right`` at +y, as the agentview camera sees
them), and between them a narrow **back** slot (5.4 cm wide, away from the robot:
books stand in it) and a lower **front** compartment. Walls are 6 mm thick and 5.5 cm
high (the front compartment's front wall 3.5 cm).

Regions (box sites, LIBERO's ``<side>_contain_region``): ``region_caddy_back``,
``region_caddy_front``, ``region_caddy_left``, ``region_caddy_right``.

Importing this module imports nothing heavy.

>>> xml, excludes = caddy_xml()
>>> xml.count("region_caddy_"), excludes, round(float(back_slot_centre()[0]), 3)
(4, [], 0.498)
"""

from __future__ import annotations

import numpy as np

from dsd_bench.envs.core.cabinet import FIX_CONTACT

__all__ = ["CADDY_POS", "CADDY_BASE", "CADDY_WALL_H", "BACK_SLOT", "caddy_xml", "back_slot_centre"]

CADDY_POS = np.array([0.46, -0.18])
_HX, _HY = 0.07, 0.17
CADDY_BASE = 0.01  # the compartments' floor height
CADDY_WALL_H = 0.055  # wall height above the floor
_T = 0.006
_MID = 0.07  # the middle section spans y in [-_MID, _MID]
_DIVIDER_X = 0.01  # the wall between the front compartment and the back slot
#: The back slot's inside, in the caddy frame: (x_min, x_max, y half length).
BACK_SLOT = (_DIVIDER_X + _T / 2, _HX - _T, _MID - _T / 2)
_RGBA = "0.42 0.3 0.2 1"


def back_slot_centre() -> np.ndarray:
    """World (x, y) of the back slot's centre."""
    x0, x1, _ = BACK_SLOT
    return np.array([CADDY_POS[0] + (x0 + x1) / 2, CADDY_POS[1]])


def caddy_xml() -> tuple[str, list[str]]:
    """MJCF of the caddy body (no joints, so no exclusions)."""
    cx, cy = CADDY_POS
    hx, hy, t, fc, c = _HX, _HY, _T, FIX_CONTACT, _RGBA
    zb, h = CADDY_BASE, CADDY_WALL_H
    h_front = 0.035

    def wall(x, y, sx, sy, height):
        return (f'<geom type="box" size="{sx} {sy} {height / 2}" pos="{x} {y} {zb + height / 2}" rgba="{c}" '
                f'{fc}/>')

    g = [f'<body name="caddy" pos="{cx} {cy} 0">',
         f'<geom type="box" size="{hx} {hy} {zb / 2}" pos="0 0 {zb / 2}" rgba="{c}" {fc}/>',
         wall(hx - t / 2, 0, t / 2, hy, h),  # back
         wall(0, hy - t / 2, hx, t / 2, h), wall(0, -hy + t / 2, hx, t / 2, h),  # the two ends
         wall(0, _MID, hx, t / 2, h), wall(0, -_MID, hx, t / 2, h),  # the middle section's sides
         wall(_DIVIDER_X, 0, t / 2, _MID, h),  # between the front compartment and the back slot
         wall(-hx + t / 2, 0, t / 2, _MID, h_front)]  # the front compartment's (lower) front
    for s in (1, -1):  # the end compartments' fronts
        g.append(wall(-hx + t / 2, s * (hy + _MID) / 2, t / 2, (hy - _MID) / 2, h))
    x0, x1, ly = BACK_SLOT
    end_w = (hy - _MID) / 2 - t
    regions = {"back": ((x0 + x1) / 2, 0, (x1 - x0) / 2, ly, h),
               "front": ((-hx + t + _DIVIDER_X - t / 2) / 2, 0, (_DIVIDER_X - t / 2 + hx - t) / 2, ly, h_front),
               "left": (0, -(hy + _MID) / 2, hx - t, end_w, h),
               "right": (0, (hy + _MID) / 2, hx - t, end_w, h)}
    for name, (x, y, sx, sy, height) in regions.items():
        g.append(f'<site name="region_caddy_{name}" type="box" size="{sx} {sy} {height / 2 + 0.01}" '
                 f'pos="{x} {y} {zb + height / 2 - 0.01}" rgba="0 0 0 0"/>')
    g.append("</body>")
    return "\n".join(g), []
