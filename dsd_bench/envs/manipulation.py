"""Shared tabletop manipulation core: primitive objects, articulated fixtures, scene MJCF, predicates.

A scene is the core arm (:mod:`dsd_bench.envs.core.arm`, fingers colliding) on a
table whose top is the plane ``z = 0`` (the arm's base stands on it), plus

* **objects** - free bodies made of MuJoCo primitives, each with its body origin at
  the centre of its *bottom* face (so a resting object has ``z = 0``); see
  :data:`OBJECT_KINDS`: ``bowl`` (thin-walled, holds small things), ``basket``
  (a large thin-walled box), ``plate``, ``box``, ``can``, ``bottle``, ``ramekin``,
  ``mug`` (a can with a handle drawn on) and ``pan`` (a frying pan with a handle);
* **fixtures** - bodies fixed to the table, at fixed poses (:data:`FIXTURES`):
  ``cabinet`` (LIBERO's wooden cabinet: three drawers ``top_drawer``/``middle_drawer``/
  ``bottom_drawer`` on slide joints, opening towards the robot, a hook handle each, a
  flat top) or ``white_cabinet`` (the same drawers, deeper, with a reachable bottom
  drawer; :mod:`dsd_bench.envs.core.cabinet`), ``stove`` (a burner plate and a knob
  lever on a hinge), ``rack`` (a railed shelf), ``microwave`` (a hinged door;
  :mod:`dsd_bench.envs.core.microwave`) and ``caddy`` (a desk caddy with four
  compartments; :mod:`dsd_bench.envs.core.caddy`).

Named **regions** are box sites ``region_<name>`` (:data:`REGIONS`): the cabinet
top, each drawer's inside, the stove burner, the area in front of the stove, the
rack top, the microwave's cavity and roof, the caddy's compartments. A task can add
**table regions** of its own (``scene_xml(..., regions={name: (x, y, hx, hy)})``, as
BDDL's ``<table>_<name>_region``). Objects also act as regions (``In(a, "basket")``).
Left and right are as the ``agentview`` camera sees the table (right = +y), as in
LIBERO's instructions.

Grasps hold by contact and friction only (no welds): the finger pads and every
object use ``condim=4`` (torsional friction), sliding friction 1.5 (pads) / 1.0
(objects), elliptic friction cones with ``impratio=10``; cans, mugs and bottles
collide as square prisms (a cylinder between flat pads gets one wandering contact
point and squirts out) and look like cylinders; bowl and basket walls are 6 mm thick.
:class:`~dsd_bench.envs.libero_style.LiberoStyleEnv` stiffens the finger servos
(800 N/m, ~19 N squeeze) and rate-limits their targets (8 mm per control step) so a
closing finger never tunnels through a wall.

Predicates (:class:`Predicates`), after LIBERO's BDDL predicates:

* ``On(a, b)``: ``a`` touches ``b``, ``a``'s bottom is above ``b``'s bottom and
  their xy distance is < 0.03 m (``b`` an object); for a region ``b``: ``a`` touches
  the region's body (the table, for a table region) and ``a``'s xy lies inside the
  region box;
* ``In(a, b)``: ``a`` touches ``b`` (or the region's body) and ``a``'s centre lies
  inside ``b``'s inner box (a region's box);
* ``Open(d)``: a drawer is out by >= 0.08 m, the microwave door open by >= 1.3 rad;
  ``Close(d)`` (v0 spelling ``Closed``): a drawer out by <= 0.01 m, the door open by
  <= 0.005 rad;
* ``TurnOn(stove)``: the knob is turned by >= 0.5 rad.

Importing this module does not import :mod:`mujoco` (task specs are plain data);
:class:`Predicates` needs a compiled model.

>>> import mujoco
>>> xml = scene_xml([ObjectSpec("bowl", "bowl"), ObjectSpec("plate", "plate")], ("cabinet",))
>>> model = mujoco.MjModel.from_xml_string(xml)
>>> [model.joint(j).name for j in range(9, model.njnt)]
['top_drawer_slide', 'middle_drawer_slide', 'bottom_drawer_slide', 'bowl_joint', 'plate_joint']
"""

from __future__ import annotations

import functools
import numbers
from dataclasses import dataclass, field

import numpy as np

from dsd_bench.envs.core.arm import scene_xml as arm_scene_xml
from dsd_bench.envs.core.caddy import caddy_xml
from dsd_bench.envs.core.cabinet import (CABINETS, DRAWERS, FIX_CONTACT, WOODEN, cabinet_height, cabinet_xml,
                                         drawer_front_x, drawer_z, handle_z)
from dsd_bench.envs.core.microwave import DOOR_CLOSED_THRESHOLD, DOOR_OPEN_THRESHOLD, microwave_xml
from dsd_bench.errors import UnknownNameError

__all__ = ["OBJECT_KINDS", "FIXTURES", "REGIONS", "DRAWERS", "ObjectSpec", "scene_xml", "Predicates",
           "OPEN_THRESHOLD", "CLOSED_THRESHOLD", "TURN_ON_THRESHOLD", "ON_XY_TOLERANCE", "DOOR_OPEN_THRESHOLD",
           "DOOR_CLOSED_THRESHOLD", "check_table_regions", "drawer_z", "cabinet_height", "drawer_front_x"]

ON_XY_TOLERANCE = 0.03
OPEN_THRESHOLD = 0.08
CLOSED_THRESHOLD = 0.01
TURN_ON_THRESHOLD = 0.5

#: Object kinds: default size (see each builder) and mass (kg). ``size`` meanings:
#: bowl/basket ``(half width, height)``; plate ``(radius, height)``; box ``(hx, hy, height)``;
#: can/bottle/ramekin/mug/pan ``(radius, height)`` (a mug's handle is drawn only; a pan's 9 cm handle,
#: along its +x, collides).
OBJECT_KINDS: dict[str, dict] = {
    "bowl": {"size": (0.03, 0.035), "mass": 0.12},
    "basket": {"size": (0.085, 0.07), "mass": 0.6},
    "plate": {"size": (0.065, 0.012), "mass": 0.2},
    "box": {"size": (0.025, 0.02, 0.05), "mass": 0.12},
    "can": {"size": (0.025, 0.07), "mass": 0.15},
    "bottle": {"size": (0.02, 0.12), "mass": 0.15},
    "ramekin": {"size": (0.028, 0.03), "mass": 0.15},
    "mug": {"size": (0.026, 0.065), "mass": 0.15},
    "pan": {"size": (0.07, 0.03), "mass": 0.4},
}
_WALL = 0.006
_OBJ_CONTACT = 'contype="1" conaffinity="3" condim="4" friction="1.0 0.02 0.001" solref="0.01 1" solimp="0.95 0.99 0.001"'


@dataclass(frozen=True)
class ObjectSpec:
    """One free object: ``name`` (unique), ``kind`` (:data:`OBJECT_KINDS`), ``size`` (kind default if None), ``rgba``."""

    name: str
    kind: str
    size: tuple | None = None
    rgba: tuple = (0.6, 0.6, 0.6, 1.0)

    def __post_init__(self):
        if self.kind not in OBJECT_KINDS:
            raise UnknownNameError(f"ObjectSpec.kind: expected one of {sorted(OBJECT_KINDS)}, received {self.kind!r}")
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise UnknownNameError(f"ObjectSpec.name: expected an identifier, received {self.name!r}")
        if self.size is None:
            object.__setattr__(self, "size", tuple(OBJECT_KINDS[self.kind]["size"]))
        if len(self.size) != len(OBJECT_KINDS[self.kind]["size"]):
            raise UnknownNameError(f"ObjectSpec.size: expected {len(OBJECT_KINDS[self.kind]['size'])} numbers "
                                   f"for kind {self.kind!r}, received {self.size!r}")

    @property
    def height(self) -> float:
        return float(self.size[-1])

    @property
    def half_width(self) -> float:
        """Half of the object's extent across the gripper's closing direction (world y at yaw 0)."""
        return float(self.size[1] if self.kind == "box" else self.size[0])

    def inner_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(centre offset from the body origin, half extents) of the volume ``In(., self)`` accepts."""
        if self.kind in ("bowl", "basket"):
            hw, h = self.size
            return np.array([0, 0, h / 2 + 0.01]), np.array([hw - _WALL, hw - _WALL, h / 2 + 0.01])
        hx = self.size[0]
        return np.array([0, 0, self.height]), np.array([hx, hx, self.height])


def _walled(name, hw, h, rgba, mass):
    """A box of thin walls: a floor and four walls (bowls, the basket)."""
    c = " ".join(map(str, rgba))
    m = mass / 5
    t = _WALL
    g = [f'<geom type="box" size="{hw} {hw} {t / 2}" pos="0 0 {t / 2}" mass="{m}" rgba="{c}" {_OBJ_CONTACT}/>']
    for sx, sy, ex, ey in ((1, 0, t / 2, hw), (-1, 0, t / 2, hw), (0, 1, hw, t / 2), (0, -1, hw, t / 2)):
        g.append(f'<geom type="box" size="{ex} {ey} {(h - t) / 2}" pos="{sx * (hw - t / 2)} {sy * (hw - t / 2)} {(h + t) / 2}" '
                 f'mass="{m}" rgba="{c}" {_OBJ_CONTACT}/>')
    return g


def _object_xml(o: ObjectSpec, index: int = 0) -> str:
    c = " ".join(map(str, o.rgba))
    mass = OBJECT_KINDS[o.kind]["mass"]
    s = o.size
    if o.kind in ("bowl", "basket"):
        geoms = _walled(o.name, s[0], s[1], o.rgba, mass)
    elif o.kind == "box":
        geoms = [f'<geom type="box" size="{s[0]} {s[1]} {s[2] / 2}" pos="0 0 {s[2] / 2}" mass="{mass}" rgba="{c}" {_OBJ_CONTACT}/>']
    elif o.kind in ("bottle", "can", "mug"):
        # box colliders (exact box-box contacts: a cylinder between flat pads gets one jumping contact
        # point and squirts out), cylinders for the eye
        r, h = s
        vis = 'contype="0" conaffinity="0" mass="0"'
        if o.kind in ("can", "mug"):
            geoms = [f'<geom type="box" size="{r * 0.94} {r * 0.94} {h / 2}" pos="0 0 {h / 2}" mass="{mass}" rgba="{c}" group="3" {_OBJ_CONTACT}/>',
                     f'<geom type="cylinder" size="{r} {h / 2}" pos="0 0 {h / 2}" rgba="{c}" {vis}/>']
            if o.kind == "mug":  # the handle, drawn only (it never gets between the fingers)
                geoms += [f'<geom type="capsule" fromto="{r + 0.012} 0 {h * 0.3} {r + 0.012} 0 {h * 0.75}" size="0.005" rgba="{c}" {vis}/>']
                geoms += [f'<geom type="capsule" fromto="{r - 0.002} 0 {z} {r + 0.012} 0 {z}" size="0.005" rgba="{c}" {vis}/>'
                          for z in (h * 0.3, h * 0.75)]
        else:
            geoms = [f'<geom type="box" size="{r * 0.94} {r * 0.94} {h * 0.375}" pos="0 0 {h * 0.375}" mass="{mass * 0.8}" rgba="{c}" group="3" {_OBJ_CONTACT}/>',
                     f'<geom type="box" size="{r * 0.5} {r * 0.5} {h * 0.125}" pos="0 0 {h * 0.875}" mass="{mass * 0.2}" rgba="{c}" group="3" {_OBJ_CONTACT}/>',
                     f'<geom type="cylinder" size="{r} {h * 0.375}" pos="0 0 {h * 0.375}" rgba="{c}" {vis}/>',
                     f'<geom type="cylinder" size="{r * 0.55} {h * 0.125}" pos="0 0 {h * 0.875}" rgba="{c}" {vis}/>']
    elif o.kind == "pan":  # a flat cylinder and its handle
        r, h = s
        geoms = [f'<geom type="cylinder" size="{r} {h / 2}" pos="0 0 {h / 2}" mass="{mass * 0.8}" rgba="{c}" {_OBJ_CONTACT}/>',
                 f'<geom type="box" size="0.045 0.01 0.006" pos="{r + 0.045} 0 {h * 0.8}" mass="{mass * 0.2}" rgba="0.1 0.1 0.1 1" '
                 f'{_OBJ_CONTACT}/>']
    else:  # plate, ramekin: cylinders
        geoms = [f'<geom type="cylinder" size="{s[0]} {s[1] / 2}" pos="0 0 {s[1] / 2}" mass="{mass}" rgba="{c}" {_OBJ_CONTACT}/>']
    return (f'<body name="{o.name}" pos="{-1 - 0.3 * index} 0 0">'
            f'<freejoint name="{o.name}_joint"/>' + "".join(geoms) + "</body>")


# -- fixtures (fixed poses; x forward from the robot base, y left) ---------------------------------
CABINET_POS = np.array(WOODEN.pos)
STOVE_POS = np.array([0.60, -0.28])
RACK_POS = np.array([0.72, -0.02])
HANDLE_OFFSET = WOODEN.handle_offset  # handle bar in front of the drawer face (m)
HANDLE_Z = handle_z(WOODEN)  # handle height above the drawer floor body
_FIX_CONTACT = FIX_CONTACT


STOVE_H = 0.03
KNOB_LEVER = 0.06


def knob_pos() -> np.ndarray:
    """World position of the knob hinge (its lever points along +y at angle 0)."""
    return np.array([STOVE_POS[0] - 0.115, STOVE_POS[1] - 0.04, STOVE_H])


def _stove_xml() -> tuple[str, list[str]]:
    sx, sy = STOVE_POS
    k = knob_pos()
    g = [f'<body name="stove" pos="{sx} {sy} 0">',
         f'<geom type="box" size="0.09 0.09 {STOVE_H / 2}" pos="0 0 {STOVE_H / 2}" rgba="0.15 0.15 0.16 1" {_FIX_CONTACT}/>',
         f'<geom type="cylinder" size="0.055 0.002" pos="0 0 {STOVE_H}" rgba="0.35 0.1 0.08 1" contype="0" conaffinity="0"/>',
         f'<site name="region_stove_burner" type="box" size="0.06 0.06 0.01" pos="0 0 {STOVE_H}" rgba="0 0 0 0"/>',
         '<site name="region_stove_front" type="box" size="0.05 0.07 0.02" pos="-0.22 0.0 0.01" rgba="0 0 0 0"/>',
         "</body>",
         f'<body name="stove_knob" pos="{k[0]} {k[1]} {k[2]}">',
         '<joint name="stove_knob_hinge" type="hinge" axis="0 0 -1" range="0 1.3" damping="0.3" frictionloss="0.05"/>',
         '<geom type="cylinder" size="0.012 0.02" pos="0 0 0.02" mass="0.05" rgba="0.8 0.8 0.8 1" '
         f'{_FIX_CONTACT}/>',
         f'<geom type="box" size="0.006 {KNOB_LEVER / 2} 0.02" pos="0 {KNOB_LEVER / 2} 0.025" mass="0.02" rgba="0.85 0.2 0.1 1" '
         f'{_FIX_CONTACT}/>',
         "</body>"]
    return "\n".join(g), ['<exclude body1="stove" body2="stove_knob"/>']


RACK_H = 0.06


def _rack_xml() -> tuple[str, list[str]]:
    rx, ry = RACK_POS
    c = "0.45 0.45 0.5 1"
    g = [f'<body name="rack" pos="{rx} {ry} 0">',
         f'<geom type="box" size="0.06 0.09 {RACK_H / 2}" pos="0 0 {RACK_H / 2}" rgba="{c}" {_FIX_CONTACT}/>',
         f'<geom type="capsule" fromto="0.06 -0.09 {RACK_H + 0.02} 0.06 0.09 {RACK_H + 0.02}" size="0.005" rgba="{c}" {_FIX_CONTACT}/>',
         f'<site name="region_rack" type="box" size="0.05 0.08 0.01" pos="0 0 {RACK_H}" rgba="0 0 0 0"/>',
         "</body>"]
    return "\n".join(g), []


#: Fixture name -> MJCF builder.
FIXTURES = {"cabinet": functools.partial(cabinet_xml, CABINETS["cabinet"]), "stove": _stove_xml, "rack": _rack_xml,
            "white_cabinet": functools.partial(cabinet_xml, CABINETS["white_cabinet"]), "microwave": microwave_xml,
            "caddy": caddy_xml}
_CABINET_REGIONS = ("cabinet_top",) + DRAWERS
#: Region name -> the fixtures that hold it (both cabinets have the same drawers).
REGIONS = {**{r: tuple(CABINETS) for r in _CABINET_REGIONS}, "stove_burner": ("stove",), "stove_front": ("stove",),
           "rack": ("rack",), "microwave_heating": ("microwave",), "microwave_top": ("microwave",),
           **{f"caddy_{side}": ("caddy",) for side in ("back", "front", "left", "right")}}
_REGION_BODY = {"cabinet_top": "cabinet", **{d: d for d in DRAWERS}, "stove_burner": "stove", "stove_front": None,
                "rack": "rack", "microwave_heating": "microwave", "microwave_top": "microwave",
                **{f"caddy_{side}": "caddy" for side in ("back", "front", "left", "right")}}
#: Fixtures that may not share a scene (same body names).
_EXCLUSIVE = (tuple(CABINETS),)

_SCENE = """
<light name="key" pos="1.0 -0.8 1.8" dir="-0.4 0.4 -0.8" diffuse="0.55 0.55 0.55" castshadow="false"/>
<camera name="agentview" pos="1.35 0 0.75" xyaxes="0 1 0 -0.5 0 0.87" fovy="45"/>
"""


def check_table_regions(regions, taken=()) -> dict:
    """Validate table regions ``{name: (x, y, hx, hy)}`` (centre and half extents, m); returns them as floats.

    >>> check_table_regions({"plate_right": (0.57, 0.10, 0.05, 0.05)})
    {'plate_right': (0.57, 0.1, 0.05, 0.05)}
    """
    out = {}
    for name, box in dict(regions or {}).items():
        if not isinstance(name, str) or not name.isidentifier() or name in REGIONS or name in taken:
            raise UnknownNameError(f"regions: expected a new identifier (not a fixture region or object), "
                                   f"received {name!r}")
        box = tuple(box) if isinstance(box, (tuple, list)) else (box,)
        if len(box) != 4 or not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in box) \
                or not (box[2] > 0 and box[3] > 0):
            raise UnknownNameError(f"regions[{name!r}]: expected (x, y, hx, hy) with hx, hy > 0 (m), "
                                   f"received {box!r}")
        out[name] = tuple(float(v) for v in box)
    return out


def scene_xml(objects, fixtures=(), *, regions=None, offscreen=(640, 480), timestep: float = 0.005) -> str:
    """MJCF of the arm, ``objects`` (:class:`ObjectSpec` s), ``fixtures`` (names in :data:`FIXTURES`), table
    ``regions`` (:func:`check_table_regions`) and cameras ``agentview`` (in front of the table, facing the robot)
    and ``wrist`` (on the hand)."""
    body, excludes = [_SCENE], []
    for f in fixtures:
        if f not in FIXTURES:
            raise UnknownNameError(f"fixtures: expected names in {sorted(FIXTURES)}, received {f!r}")
        xml, ex = FIXTURES[f]()
        body.append(xml)
        excludes += ex
    for group in _EXCLUSIVE:
        if len(set(fixtures) & set(group)) > 1:
            raise UnknownNameError(f"fixtures: expected at most one of {list(group)}, received {list(fixtures)}")
    for name, (x, y, hx, hy) in check_table_regions(regions).items():
        body.append(f'<site name="region_{name}" type="box" size="{hx} {hy} 0.005" pos="{x} {y} 0.005" '
                    'rgba="0 0 0 0"/>')
    body += [_object_xml(o, i) for i, o in enumerate(objects)]
    extra = "<contact>" + "".join(excludes) + "</contact>" if excludes else ""
    return arm_scene_xml("\n".join(body), offscreen=offscreen, timestep=timestep, arm_collisions=True,
                         wrist_camera=True, extra=extra,
                         option='cone="elliptic" impratio="10"')


def _box_contains(point, center, rot, half, dims=3) -> bool:
    """Whether ``point`` lies in the box ``center``, ``rot`` (3x3), ``half`` extents (the first ``dims`` axes)."""
    from dsd_bench.envs.core._step_kernels import box_contains

    return box_contains(np.asarray(point, float), center, rot, half, dims)


@dataclass
class Predicates:
    """State-based goal predicates over a compiled scene (``objects``: the :class:`ObjectSpec` s in it).

    Table regions are the scene's sites ``region_<name>`` that no fixture owns (:func:`scene_xml`'s
    ``regions``); their body is the table (the world body)."""

    model: "mujoco.MjModel"  # noqa: F821
    data: "mujoco.MjData"  # noqa: F821
    objects: dict = field(default_factory=dict)

    def __post_init__(self):
        import mujoco

        m = self.model
        self.objects = {o.name: o for o in self.objects} if not isinstance(self.objects, dict) else self.objects
        self._body = {"table": 0}
        for name in list(self.objects) + [r for r in _REGION_BODY.values() if r] + ["stove_knob", "microwave_door"]:
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            if bid >= 0:
                self._body[name] = bid
        sites = [m.site(i).name for i in range(m.nsite)]
        self._owner = {r: _REGION_BODY[r] for r in REGIONS if f"region_{r}" in sites}
        self._owner.update({n[7:]: "table" for n in sites if n.startswith("region_") and n[7:] not in REGIONS})
        # name -> id lookups made once (the predicates run after every step)
        self._region_site = {n[7:]: i for i, n in enumerate(sites) if n.startswith("region_")}
        self._joint_qpos = {m.joint(j).name: int(m.jnt_qposadr[j]) for j in range(m.njnt)}
        self._fns = {"On": self.on, "In": self.inside, "Open": self.open, "Close": self.closed,
                     "Closed": self.closed, "TurnOn": self.turned_on}
        from dsd_bench.envs.core import _step_kernels

        self._kernels = _step_kernels
        self._bound = self._xpos = None

    # -- helpers --------------------------------------------------------------------
    def _check(self, name, kinds=("object", "region")):
        if "object" in kinds and name in self.objects:
            return "object"
        if "region" in kinds and name in self._owner:
            return "region"
        valid = (sorted(self.objects) if "object" in kinds else []) + (list(self._owner) if "region" in kinds else [])
        raise UnknownNameError(f"predicate argument: expected one of {valid}, received {name!r}")

    def pos(self, name) -> np.ndarray:
        """Body ``name``'s origin (world, m): a live view into ``data.xpos``."""
        if self.data is not self._bound:  # views made once per data (another MjData assigned: made again)
            self._bound, self._xpos = self.data, self.data.xpos
        return self._xpos[self._body[name]]

    def touching(self, a: str, b: str) -> bool:
        """Whether any geom of body ``a`` touches any geom of body ``b`` (``"table"``: the world body)."""
        d = self.data
        if d.ncon == 0:
            return False
        return bool(self._kernels.touching(d.contact.geom, self.model.geom_bodyid, self._body[a], self._body[b]))

    def _region(self, name):
        sid = self._region_site[name]
        return self.data.site_xpos[sid], self.data.site_xmat[sid].reshape(3, 3), self.model.site_size[sid]

    # -- predicates -----------------------------------------------------------------
    def on(self, a: str, b: str) -> bool:
        self._check(a, ("object",))
        pa = self.pos(a)
        if self._check(b) == "object":
            pb = self.pos(b)  # the cheap tests first; the contact scan last
            return bool(pa[2] > pb[2] and self._kernels.distance_xy(pa, pb) < ON_XY_TOLERANCE and self.touching(a, b))
        center, rot, half = self._region(b)
        owner = self._owner[b]
        if not (pa[2] >= center[2] - 0.01 and _box_contains(pa, center, rot, half, dims=2)):
            return False
        return owner is None or self.touching(a, owner)

    def inside(self, a: str, b: str) -> bool:
        self._check(a, ("object",))
        pa = self.pos(a)
        if self._check(b) == "object":
            offset, half = self.objects[b].inner_box()
            rot = self.data.xmat[self._body[b]].reshape(3, 3)
            center = self.pos(b) + self._kernels.rotate(rot, offset)
            return bool(_box_contains(pa, center, rot, half) and self.touching(a, b))
        center, rot, half = self._region(b)
        owner = self._owner[b]
        return bool(_box_contains(pa, center, rot, half) and (owner is None or self.touching(a, owner)))

    def _openables(self) -> list[str]:
        return [d for d in DRAWERS if d in self._body] + (["microwave"] if "microwave_door" in self._body else [])

    def drawer_opening(self, drawer: str) -> float:
        """How far ``drawer`` is out (m); for ``"microwave"``, the door's angle (rad)."""
        if drawer not in self._openables():
            raise UnknownNameError(f"Open/Close: expected one of {self._openables()}, received {drawer!r}")
        joint = "microwave_door_hinge" if drawer == "microwave" else f"{drawer}_slide"
        return float(self.data.qpos[self._joint_qpos[joint]])

    def open(self, drawer: str) -> bool:
        limit = DOOR_OPEN_THRESHOLD if drawer == "microwave" else OPEN_THRESHOLD
        return self.drawer_opening(drawer) >= limit

    def closed(self, drawer: str) -> bool:
        limit = DOOR_CLOSED_THRESHOLD if drawer == "microwave" else CLOSED_THRESHOLD
        return self.drawer_opening(drawer) <= limit

    def knob_angle(self) -> float:
        if "stove_knob" not in self._body:
            raise UnknownNameError("TurnOn: this scene has no stove")
        return float(self.data.qpos[self._joint_qpos["stove_knob_hinge"]])

    def turned_on(self, stove: str = "stove") -> bool:
        if stove != "stove":
            raise UnknownNameError(f"TurnOn: expected 'stove', received {stove!r}")
        return self.knob_angle() >= TURN_ON_THRESHOLD

    def evaluate(self, predicate: tuple) -> bool:
        """Evaluate ``("On", a, b)``, ``("In", a, b)``, ``("Open", d)``, ``("Close", d)`` (or ``"Closed"``),
        ``("TurnOn", "stove")``."""
        name, *args = predicate
        fn = self._fns.get(name)
        if fn is None:
            raise UnknownNameError(f"predicate: expected one of {sorted(self._fns)}, received {name!r}")
        return fn(*args)
