"""Cabinets with three drawers, as MuJoCo primitives: the wooden cabinet (v0 suites) and the white one (Long-v1).

A cabinet is a fixed carcass (base, top, back and side panels) opening towards the
robot (-x), with three drawers ``top_drawer``/``middle_drawer``/``bottom_drawer`` on
slide joints ``<drawer>_slide`` (0 = closed, positive = pulled out towards the robot),
each with a hook handle bar in front of its face. Regions (box sites): ``region_<drawer>``
(a drawer's inside, moving with it) and ``region_cabinet_top``. Both styles use these
names, so a scene holds at most one cabinet.

* :data:`WOODEN` (``"cabinet"``): LIBERO's wooden cabinet of the Spatial and Goal
  scenes, facing the robot; hook handles 6.5 cm proud of the faces, 16 cm travel. Its
  geometry is that of the v0 suites, unchanged.
* :data:`WHITE` (``"white_cabinet"``): LIBERO-10's KITCHEN_SCENE4 cabinet, made so that
  the **bottom drawer is reachable**: it faces the table's centre (-y) from the robot's
  left, its drawers run 22 cm deep and have flush faces with recessed grips (nothing
  proud of the faces). An open bottom drawer then leaves a strip of ~14 cm clear above
  it, wide enough for the hand and wrist to lower a bowl into it, and a hand tilted
  towards the cabinet can push the drawer flush (the arm's wrist cannot reach a face
  under another one while pointing straight down).

Importing this module imports nothing heavy.

>>> xml, excludes = cabinet_xml(WHITE)
>>> xml.count('type="slide"'), round(drawer_z("bottom_drawer", WHITE), 3)
(3, 0.018)
>>> centre, normal = drawer_face(WHITE)
>>> [round(float(v), 3) + 0.0 for v in centre], [round(float(v), 3) + 0.0 for v in normal]
([0.5, 0.18], [0.0, -1.0])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CabinetStyle", "WOODEN", "WHITE", "CABINETS", "DRAWERS", "cabinet_xml", "drawer_z", "cabinet_height",
           "drawer_front_x", "drawer_face", "handle_z", "FIX_CONTACT"]

DRAWERS = ("top_drawer", "middle_drawer", "bottom_drawer")
#: Contact parameters of every fixture geom (collides with the arm and the objects).
FIX_CONTACT = 'contype="1" conaffinity="3" condim="4" friction="1.0 0.02 0.001" solref="0.01 1"'


@dataclass(frozen=True)
class CabinetStyle:
    """Geometry of one cabinet (m): carcass centre ``pos`` (x, y) and half extents ``hx`` (depth) / ``hy``
    (width), each drawer's height ``drawer_h``, base thickness, drawer ``travel``, handle bar offset in front of
    the face (0: a recessed grip, nothing proud of the face) and its half span, colours (RGBA strings), and
    ``yaw`` (rad): the carcass's rotation about z (0: the drawers open towards -x, the robot)."""

    pos: tuple
    hx: float
    hy: float
    drawer_h: float
    base: float
    travel: float
    handle_offset: float
    handle_span: float
    body_rgba: str
    front_rgba: str
    handle_rgba: str = "0.8 0.8 0.82 1"
    yaw: float = 0.0


WOODEN = CabinetStyle(pos=(0.70, 0.30), hx=0.10, hy=0.12, drawer_h=0.08, base=0.01, travel=0.16,
                      handle_offset=0.065, handle_span=0.097, body_rgba="0.55 0.38 0.22 1",
                      front_rgba="0.62 0.44 0.27 1")
WHITE = CabinetStyle(pos=(0.50, 0.30), hx=0.12, hy=0.13, drawer_h=0.09, base=0.01, travel=0.22,
                     handle_offset=0.0, handle_span=0.09, body_rgba="0.9 0.9 0.88 1",
                     front_rgba="0.96 0.96 0.94 1", handle_rgba="0.35 0.35 0.38 1", yaw=float(np.pi / 2))
#: Fixture name -> style.
CABINETS = {"cabinet": WOODEN, "white_cabinet": WHITE}


def drawer_z(name: str, style: CabinetStyle = WOODEN) -> float:
    """Height (m) of a drawer's floor."""
    i = 2 - DRAWERS.index(name)  # bottom drawer = 0
    return style.base + i * style.drawer_h + 0.008


def cabinet_height(style: CabinetStyle = WOODEN) -> float:
    return style.base + 3 * style.drawer_h + 0.01


def drawer_front_x(style: CabinetStyle = WOODEN) -> float:
    """x of a closed drawer's front face (towards the robot) of a cabinet with ``yaw = 0``."""
    return float(style.pos[0] - style.hx)


def drawer_face(style: CabinetStyle = WOODEN) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y) of the closed drawers' face centre and the face's outward unit normal (the opening
    direction)."""
    c, s = np.cos(style.yaw), np.sin(style.yaw)
    normal = np.array([-c, -s])
    return np.asarray(style.pos, float) + style.hx * normal, normal


def handle_z(style: CabinetStyle = WOODEN) -> float:
    """Height of a handle bar above its drawer's floor body (m)."""
    return style.drawer_h / 2 - 0.012


def cabinet_xml(style: CabinetStyle = WOODEN) -> tuple[str, list[str]]:
    """MJCF of the cabinet body (with its drawers) and its ``<exclude>`` pairs."""
    cx, cy = style.pos
    hx, hy, dh, base = style.hx, style.hy, style.drawer_h, style.base
    top = cabinet_height(style)
    wood, fc = style.body_rgba, FIX_CONTACT
    t = 0.008
    turn = f' euler="0 0 {style.yaw}"' if style.yaw else ""
    g = [f'<body name="cabinet" pos="{cx} {cy} 0"{turn}>',
         f'<geom type="box" size="{hx} {hy} {base / 2}" pos="0 0 {base / 2}" rgba="{wood}" {fc}/>',
         f'<geom type="box" size="{hx} {hy} {t / 2}" pos="0 0 {top - t / 2}" rgba="{wood}" {fc}/>',
         f'<geom type="box" size="{t / 2} {hy} {top / 2}" pos="{hx - t / 2} 0 {top / 2}" rgba="{wood}" {fc}/>']
    for s in (1, -1):
        g.append(f'<geom type="box" size="{hx} {t / 2} {top / 2}" pos="0 {s * (hy - t / 2)} {top / 2}" rgba="{wood}" {fc}/>')
    g.append(f'<site name="region_cabinet_top" type="box" size="{hx - 0.02} {hy - 0.02} 0.005" pos="0 0 {top}" rgba="0 0 0 0"/>')
    excludes = []
    dhx, dhy = hx - 0.012, hy - 0.012
    off, span, hrgba = style.handle_offset, style.handle_span, style.handle_rgba
    for name in DRAWERS:
        z0 = drawer_z(name, style)
        wall = dh - 0.03
        g.append(f'<body name="{name}" pos="0 0 {z0}">')
        g.append(f'<joint name="{name}_slide" type="slide" axis="-1 0 0" range="0 {style.travel}" damping="8" '
                 f'frictionloss="0.5" armature="0.2"/>')
        g.append(f'<geom type="box" size="{dhx} {dhy} 0.004" pos="0 0 0" mass="0.5" rgba="{wood}" {fc}/>')
        g.append(f'<geom name="{name}_front" type="box" size="0.006 {hy} {dh / 2 - 0.004}" pos="{-hx + 0.006} 0 {dh / 2 - 0.012}" '
                 f'mass="0.2" rgba="{style.front_rgba}" {fc}/>')
        g.append(f'<geom type="box" size="0.004 {dhy} {wall / 2}" pos="{dhx} 0 {wall / 2}" mass="0.1" rgba="{wood}" {fc}/>')
        for s in (1, -1):
            g.append(f'<geom type="box" size="{dhx} 0.004 {wall / 2}" pos="0 {s * dhy} {wall / 2}" mass="0.1" rgba="{wood}" {fc}/>')
        hz = handle_z(style)
        if off:  # hook handle: a bar along y, in front of the face, on two posts
            g.append(f'<geom name="{name}_handle" type="capsule" fromto="{-hx - off} {-span} {hz} {-hx - off} {span} {hz}" size="0.006" '
                     f'mass="0.05" rgba="{hrgba}" {fc}/>')
            for s in (1, -1):
                g.append(f'<geom type="box" size="{off / 2} 0.005 0.005" pos="{-hx - off / 2} {s * span} {hz}" mass="0.02" '
                         f'rgba="{hrgba}" {fc}/>')
        else:  # a recessed grip near the face's top edge: drawn only
            g.append(f'<geom type="box" size="0.001 {span} 0.004" pos="{-hx - 0.001} 0 {dh - 0.03}" rgba="{hrgba}" '
                     'contype="0" conaffinity="0" mass="0"/>')
        g.append(f'<site name="region_{name}" type="box" size="{dhx - 0.01} {dhy - 0.01} {wall / 2 + 0.01}" '
                 f'pos="0 0 {wall / 2 + 0.004}" rgba="0 0 0 0"/>')
        g.append("</body>")
        excludes.append(f'<exclude body1="cabinet" body2="{name}"/>')
    for a, b in ((0, 1), (1, 2), (0, 2)):
        excludes.append(f'<exclude body1="{DRAWERS[a]}" body2="{DRAWERS[b]}"/>')
    g.append("</body>")
    return "\n".join(g), excludes
