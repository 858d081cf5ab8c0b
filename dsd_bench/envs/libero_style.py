"""``DSD/LIBERO-{Spatial,Object,Goal,Long}-v0``: LIBERO-style tabletop suites on the shared manipulation core."""

from __future__ import annotations

import functools
import numbers
import string
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dsd_bench.actions.rotations import matrix_to_rpy, rpy_to_matrix
from dsd_bench.envs.core.controller import DeltaEEFController
from dsd_bench.envs.core.options import EpisodeOverError, check_choice, check_int
from dsd_bench.envs.core.render import CameraRenderer
from dsd_bench.envs.manipulation import (CABINET_POS, DRAWERS, FIXTURES, REGIONS, ObjectSpec, Predicates,
                                         scene_xml)
from dsd_bench.errors import ArgumentTypeError, NonFiniteError, OutOfRangeError, ShapeError, UnknownNameError

import mujoco  # noqa: E402,I001

__all__ = ["LiberoStyleEnv", "TaskSpec", "Placement", "suite_tasks", "SUITE_MAX_STEPS", "suites", "get_task",
           "N_INIT_STATES", "INIT_STATE_SEED", "MAX_OBJECTS", "OBJECTS_DIM", "SpecError"]

N_INIT_STATES = 50
#: Base seed of the fixed initial states: state ``i`` of task ``t`` in suite ``s`` comes from
#: ``numpy.random.default_rng([INIT_STATE_SEED, s, t, i])`` (``s`` = index in :data:`SUITE_MAX_STEPS`).
INIT_STATE_SEED = 20240917
MAX_OBJECTS = 8
OBJECTS_DIM = MAX_OBJECTS * 7 + len(DRAWERS) + 1
INSTRUCTION_CHARSET = frozenset(string.ascii_letters + string.digits + " .,'-")
_PREDICATE_ARITY = {"On": 2, "In": 2, "Open": 1, "Closed": 1, "TurnOn": 1}
_CONTROL_HZ, _TIMESTEP = 20, 0.005
_SUBSTEPS = round(1 / (_CONTROL_HZ * _TIMESTEP))
_MAX_DPOS, _MAX_DROT = 0.05, 0.5
_SETTLE_STEPS = 10
_FINGER_KP = 800.0
_FINGER_RATE = 0.008  # most a finger's servo target moves per control step (m): no tunnelling through walls
_WORKSPACE = ((0.25, -0.45, 0.005), (0.85, 0.45, 0.6))


class SpecError(UnknownNameError):
    """A :class:`TaskSpec` or :class:`Placement` is malformed (the message names the field)."""


@dataclass(frozen=True)
class Placement:
    """Where an object starts: ``xy`` nominal position, uniformly jittered by ``+-jitter`` (m) and
    ``+-yaw`` (rad); ``on``: an object or region to rest on (``xy`` is then an offset from its centre;
    for drawers, from the drawer's front half)."""

    obj: str
    xy: tuple = (0.0, 0.0)
    on: str | None = None
    jitter: float = 0.015
    yaw: float = 0.2

    def __post_init__(self):
        if len(tuple(self.xy)) != 2 or not all(isinstance(v, numbers.Real) for v in self.xy):
            raise SpecError(f"Placement.xy: expected two numbers, received {self.xy!r}")
        if not (isinstance(self.jitter, numbers.Real) and 0 <= self.jitter <= 0.05):
            raise SpecError(f"Placement.jitter: expected a number in [0, 0.05] m, received {self.jitter!r}")


@dataclass(frozen=True)
class TaskSpec:
    """One task as data: scene, initial-state distribution, instruction, goal, step limit.

    ``goal`` is a conjunction of predicates ``("On", a, b)``, ``("In", a, b)``, ``("Open", d)``,
    ``("Closed", d)``, ``("TurnOn", "stove")`` (:class:`~dsd_bench.envs.manipulation.Predicates`);
    ``joints`` sets fixture joints at the start (e.g. ``{"top_drawer_slide": 0.14}``).
    Construction checks every field and names the bad one.
    """

    name: str
    instruction: str
    objects: tuple
    placements: tuple
    goal: tuple
    max_steps: int
    fixtures: tuple = ()
    joints: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.instruction, str) or not self.instruction or set(self.instruction) - INSTRUCTION_CHARSET:
            raise SpecError(f"TaskSpec.instruction: expected a non-empty string of letters, digits and ' .,-', "
                            f"received {self.instruction!r}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, numbers.Integral) or self.max_steps < 1:
            raise SpecError(f"TaskSpec.max_steps: expected a positive integer, received {self.max_steps!r}")
        if not all(isinstance(o, ObjectSpec) for o in self.objects) or not 1 <= len(self.objects) <= MAX_OBJECTS:
            raise SpecError(f"TaskSpec.objects: expected 1..{MAX_OBJECTS} ObjectSpec, received {self.objects!r}")
        names = [o.name for o in self.objects]
        if len(set(names)) != len(names):
            raise SpecError(f"TaskSpec.objects: expected unique names, received {names}")
        for f in self.fixtures:
            if f not in FIXTURES:
                raise SpecError(f"TaskSpec.fixtures: expected names in {sorted(FIXTURES)}, received {f!r}")
        regions = [r for r, f in REGIONS.items() if f in self.fixtures]
        placed = []
        for p in self.placements:
            if not isinstance(p, Placement) or p.obj not in names or p.obj in placed:
                raise SpecError(f"TaskSpec.placements: expected one Placement per object of {names}, received {p!r}")
            if p.on is not None and p.on not in placed and p.on not in regions:
                raise SpecError(f"TaskSpec.placements: {p.obj!r} on {p.on!r}: expected an object placed before it "
                                f"{placed} or a region {regions}")
            placed.append(p.obj)
        if sorted(placed) != sorted(names):
            raise SpecError(f"TaskSpec.placements: expected a placement for each of {names}, received {placed}")
        if not self.goal:
            raise SpecError("TaskSpec.goal: expected at least one predicate, received none")
        drawers = [d for d in DRAWERS if "cabinet" in self.fixtures]
        for pred in self.goal:
            if not isinstance(pred, tuple) or not pred or pred[0] not in _PREDICATE_ARITY \
                    or len(pred) != 1 + _PREDICATE_ARITY[pred[0]]:
                raise SpecError(f"TaskSpec.goal: expected predicates like ('On', a, b), {sorted(_PREDICATE_ARITY)}, "
                                f"received {pred!r}")
            kind, *args = pred
            if kind in ("On", "In"):
                if args[0] not in names or (args[1] not in names and args[1] not in regions):
                    raise SpecError(f"TaskSpec.goal: {pred!r}: expected an object of {names} and an object or "
                                    f"region of {regions}")
            elif kind in ("Open", "Closed") and args[0] not in drawers:
                raise SpecError(f"TaskSpec.goal: {pred!r}: expected a drawer of {drawers}")
            elif kind == "TurnOn" and (args[0] != "stove" or "stove" not in self.fixtures):
                raise SpecError(f"TaskSpec.goal: {pred!r}: expected ('TurnOn', 'stove') in a scene with a stove")
        for j, v in self.joints.items():
            if not isinstance(v, numbers.Real):
                raise SpecError(f"TaskSpec.joints: {j!r}: expected a number, received {v!r}")

    def object(self, name: str) -> ObjectSpec:
        return next(o for o in self.objects if o.name == name)


# -- the four suites ------------------------------------------------------------------------------
BLACK, WHITE, RED = (0.08, 0.08, 0.09, 1), (0.92, 0.92, 0.9, 1), (0.8, 0.15, 0.1, 1)
SUITE_MAX_STEPS = {"spatial": 220, "object": 280, "goal": 300, "long": 520}


def _spatial() -> list[TaskSpec]:
    objs = (ObjectSpec("black_bowl", "bowl", rgba=BLACK), ObjectSpec("other_bowl", "bowl", rgba=BLACK),
            ObjectSpec("plate", "plate", rgba=WHITE), ObjectSpec("ramekin", "ramekin", rgba=(0.85, 0.8, 0.7, 1)),
            ObjectSpec("cookie_box", "box", size=(0.045, 0.045, 0.025), rgba=(0.8, 0.6, 0.2, 1)))
    B, D, P, R, C = (o.name for o in objs)
    layouts = [  # (where the bowl is, placements, joints); neighbours along x (the fingers close along y)
        ("between the plate and the ramekin", [(P, (0.32, 0.0)), (B, (0.45, 0.0)), (R, (0.56, 0.0)),
                                               (C, (0.40, 0.16)), (D, (0.42, -0.15))], {}),
        ("next to the ramekin", [(R, (0.54, 0.06)), (B, (0.43, 0.06)), (P, (0.40, -0.12)), (C, (0.32, 0.16)),
                                 (D, (0.30, 0.0))], {}),
        ("from table center", [(B, (0.42, 0.02)), (P, (0.32, -0.12)), (R, (0.52, 0.14)), (C, (0.31, 0.15)),
                               (D, (0.53, -0.08))], {}),
        ("on the cookie box", [(C, (0.42, 0.06)), (B, (0.0, 0.0), C), (P, (0.42, -0.12)), (R, (0.31, 0.16)),
                               (D, (0.30, -0.02))], {}),
        ("in the top drawer of the wooden cabinet", [(B, (0.0, 0.0), "top_drawer"), (P, (0.44, -0.12)),
                                                     (R, (0.32, 0.10)), (C, (0.32, -0.02)), (D, (0.44, 0.06))],
         {"top_drawer_slide": 0.14}),
        ("on the ramekin", [(R, (0.42, 0.06)), (B, (0.0, 0.0), R), (P, (0.42, -0.12)), (C, (0.31, 0.15)),
                            (D, (0.30, -0.04))], {}),
        ("next to the cookie box", [(C, (0.33, 0.10)), (B, (0.47, 0.10)), (P, (0.42, -0.10)), (R, (0.30, -0.06)),
                                    (D, (0.55, -0.04))], {}),
        ("on the stove", [(B, (0.0, 0.0), "stove_burner"), (P, (0.40, -0.02)), (R, (0.33, 0.15)),
                          (C, (0.46, 0.14)), (D, (0.30, -0.13))], {}),
        ("next to the plate", [(P, (0.32, 0.04)), (B, (0.45, 0.04)), (R, (0.33, -0.12)), (C, (0.42, 0.17)),
                               (D, (0.52, -0.10))], {}),
        ("on the wooden cabinet", [(B, (-0.02, -0.02), "cabinet_top"), (P, (0.42, -0.06)), (R, (0.32, 0.12)),
                                   (C, (0.46, 0.13)), (D, (0.30, -0.12))], {}),
    ]
    out = []
    for i, (where, places, joints) in enumerate(layouts):
        pl = tuple(Placement(p[0], p[1], p[2] if len(p) > 2 else None, jitter=0.0 if len(p) > 2 else 0.015)
                   for p in places)
        out.append(TaskSpec(f"spatial_{i}", f"pick up the black bowl {where} and place it on the plate", objs, pl,
                            (("On", B, P),), SUITE_MAX_STEPS["spatial"], ("cabinet", "stove"), joints))
    return out


#: The Object suite's groceries: name -> (kind, size, rgba).
GROCERIES = {
    "alphabet_soup": ("can", (0.025, 0.07), (0.8, 0.2, 0.15, 1)),
    "cream_cheese": ("box", (0.03, 0.02, 0.035), (0.9, 0.9, 0.95, 1)),
    "salad_dressing": ("bottle", (0.02, 0.12), (0.9, 0.85, 0.5, 1)),
    "bbq_sauce": ("bottle", (0.022, 0.11), (0.35, 0.12, 0.05, 1)),
    "ketchup": ("bottle", (0.021, 0.12), (0.85, 0.05, 0.05, 1)),
    "tomato_sauce": ("can", (0.024, 0.06), (0.75, 0.3, 0.1, 1)),
    "butter": ("box", (0.03, 0.018, 0.03), (0.95, 0.9, 0.4, 1)),
    "milk": ("box", (0.022, 0.022, 0.10), (0.95, 0.95, 0.95, 1)),
    "chocolate_pudding": ("box", (0.025, 0.02, 0.04), (0.4, 0.25, 0.1, 1)),
    "orange_juice": ("box", (0.022, 0.022, 0.11), (1.0, 0.6, 0.1, 1)),
}
_BASKET = ObjectSpec("basket", "basket", rgba=(0.65, 0.5, 0.3, 1))
_SLOTS = ((0.36, 0.06), (0.36, 0.20), (0.50, 0.10), (0.50, 0.24))


def _grocery(name):
    kind, size, rgba = GROCERIES[name]
    return ObjectSpec(name, kind, size, rgba)


def _object() -> list[TaskSpec]:
    names = list(GROCERIES)
    out = []
    for i, target in enumerate(names):
        items = [target] + [names[(i + k) % len(names)] for k in (3, 5, 7)]
        objs = (_BASKET,) + tuple(_grocery(n) for n in items)
        pl = (Placement("basket", (0.46, -0.15), jitter=0.01, yaw=0.0),) + tuple(
            Placement(n, _SLOTS[(i + k) % 4]) for k, n in enumerate(items))
        out.append(TaskSpec(f"object_{i}", f"pick up the {target.replace('_', ' ')} and place it in the basket",
                            objs, pl, (("In", target, "basket"),), SUITE_MAX_STEPS["object"]))
    return out


def _goal() -> list[TaskSpec]:
    objs = (ObjectSpec("bowl", "bowl", rgba=BLACK), ObjectSpec("plate", "plate", rgba=WHITE),
            ObjectSpec("cream_cheese", "box", (0.02, 0.016, 0.03), (0.9, 0.9, 0.95, 1)),
            ObjectSpec("wine_bottle", "bottle", (0.022, 0.13), (0.2, 0.05, 0.1, 1)))
    pl = (Placement("bowl", (0.42, 0.07)), Placement("plate", (0.40, -0.11)),
          Placement("cream_cheese", (0.32, 0.18)), Placement("wine_bottle", (0.52, 0.14)))
    goals = [("open the middle drawer of the cabinet", (("Open", "middle_drawer"),)),
             ("put the bowl on the stove", (("On", "bowl", "stove_burner"),)),
             ("put the wine bottle on top of the cabinet", (("On", "wine_bottle", "cabinet_top"),)),
             ("open the top drawer and put the bowl inside", (("Open", "top_drawer"), ("In", "bowl", "top_drawer"))),
             ("put the bowl on top of the cabinet", (("On", "bowl", "cabinet_top"),)),
             ("push the plate to the front of the stove", (("In", "plate", "stove_front"),)),
             ("put the cream cheese in the bowl", (("In", "cream_cheese", "bowl"),)),
             ("turn on the stove", (("TurnOn", "stove"),)),
             ("put the bowl on the plate", (("On", "bowl", "plate"),)),
             ("put the wine bottle on the rack", (("On", "wine_bottle", "rack"),))]
    return [TaskSpec(f"goal_{i}", text, objs, pl, goal, SUITE_MAX_STEPS["goal"], ("cabinet", "stove", "rack"))
            for i, (text, goal) in enumerate(goals)]


def _long() -> list[TaskSpec]:
    n = SUITE_MAX_STEPS["long"]
    bowl, plate = ObjectSpec("black_bowl", "bowl", rgba=BLACK), ObjectSpec("plate", "plate", rgba=WHITE)
    moka = ObjectSpec("moka_pot", "can", (0.028, 0.08), (0.3, 0.3, 0.32, 1))
    wine = ObjectSpec("wine_bottle", "bottle", (0.022, 0.13), (0.2, 0.05, 0.1, 1))
    mug_w, mug_y = ObjectSpec("white_mug", "can", (0.026, 0.06), WHITE), ObjectSpec("yellow_mug", "can", (0.026, 0.06), (0.95, 0.85, 0.3, 1))
    left_plate, right_plate = ObjectSpec("left_plate", "plate", rgba=WHITE), ObjectSpec("right_plate", "plate", rgba=WHITE)
    g = _grocery
    P = Placement
    basket_pl = P("basket", (0.46, -0.15), jitter=0.01, yaw=0.0)
    return [
        TaskSpec("long_0", "turn on the stove and put the moka pot on it", (moka, bowl),
                 (P("moka_pot", (0.40, -0.06)), P("black_bowl", (0.38, 0.12))),
                 (("TurnOn", "stove"), ("On", "moka_pot", "stove_burner")), n, ("stove",)),
        TaskSpec("long_1", "put the black bowl in the bottom drawer of the cabinet and close it", (bowl, plate),
                 (P("black_bowl", (0.40, 0.06)), P("plate", (0.40, -0.12))),
                 (("In", "black_bowl", "bottom_drawer"), ("Closed", "bottom_drawer")), n, ("cabinet",),
                 {"bottom_drawer_slide": 0.14}),
        TaskSpec("long_2", "put both the alphabet soup and the tomato sauce in the basket",
                 (_BASKET, g("alphabet_soup"), g("tomato_sauce"), g("butter")),
                 (basket_pl, P("alphabet_soup", _SLOTS[0]), P("tomato_sauce", _SLOTS[2]), P("butter", _SLOTS[1])),
                 (("In", "alphabet_soup", "basket"), ("In", "tomato_sauce", "basket")), n),
        TaskSpec("long_3", "put both the cream cheese box and the butter in the basket",
                 (_BASKET, g("cream_cheese"), g("butter"), g("milk")),
                 (basket_pl, P("cream_cheese", _SLOTS[1]), P("butter", _SLOTS[2]), P("milk", _SLOTS[0])),
                 (("In", "cream_cheese", "basket"), ("In", "butter", "basket")), n),
        TaskSpec("long_4", "put both the alphabet soup and the cream cheese box in the basket",
                 (_BASKET, g("alphabet_soup"), g("cream_cheese"), g("ketchup")),
                 (basket_pl, P("alphabet_soup", _SLOTS[2]), P("cream_cheese", _SLOTS[0]), P("ketchup", _SLOTS[3])),
                 (("In", "alphabet_soup", "basket"), ("In", "cream_cheese", "basket")), n),
        TaskSpec("long_5", "put the white mug on the left plate and put the yellow and white mug on the right plate",
                 (mug_w, mug_y, left_plate, right_plate),
                 (P("left_plate", (0.46, 0.14)), P("right_plate", (0.46, -0.14)), P("white_mug", (0.33, -0.04)),
                  P("yellow_mug", (0.34, 0.07))),
                 (("On", "white_mug", "left_plate"), ("On", "yellow_mug", "right_plate")), n),
        TaskSpec("long_6", "put the black bowl on the plate and put the butter in the basket",
                 (_BASKET, bowl, plate, g("butter")),
                 (basket_pl, P("plate", (0.36, 0.06)), P("black_bowl", (0.50, 0.15)), P("butter", (0.34, 0.20))),
                 (("On", "black_bowl", "plate"), ("In", "butter", "basket")), n),
        TaskSpec("long_7", "put the black bowl on the plate and turn on the stove", (bowl, plate),
                 (P("plate", (0.40, -0.06)), P("black_bowl", (0.40, 0.12))),
                 (("On", "black_bowl", "plate"), ("TurnOn", "stove")), n, ("stove",)),
        TaskSpec("long_8", "open the middle drawer of the cabinet and put the wine bottle on the rack", (wine, bowl),
                 (P("wine_bottle", (0.42, -0.02)), P("black_bowl", (0.34, 0.12))),
                 (("Open", "middle_drawer"), ("On", "wine_bottle", "rack")), n, ("cabinet", "rack")),
        TaskSpec("long_9", "put the black bowl on the plate and put the wine bottle on top of the cabinet",
                 (bowl, plate, wine),
                 (P("plate", (0.40, -0.12)), P("black_bowl", (0.36, 0.06)), P("wine_bottle", (0.48, 0.10))),
                 (("On", "black_bowl", "plate"), ("On", "wine_bottle", "cabinet_top")), n, ("cabinet", "stove")),
    ]


@functools.lru_cache(maxsize=None)
def _suite_tasks() -> dict[str, tuple[TaskSpec, ...]]:
    return {"spatial": tuple(_spatial()), "object": tuple(_object()), "goal": tuple(_goal()), "long": tuple(_long())}


def suites() -> dict[str, tuple[str, ...]]:
    """Suite name -> its tasks' instructions (index = ``task_id``).

    >>> s = suites()
    >>> sorted(s), [len(v) for v in s.values()]
    (['goal', 'long', 'object', 'spatial'], [10, 10, 10, 10])
    >>> s["object"][0]
    'pick up the alphabet soup and place it in the basket'
    """
    return {k: tuple(t.instruction for t in v) for k, v in _suite_tasks().items()}


def suite_tasks(suite: str) -> tuple[TaskSpec, ...]:
    """The :class:`TaskSpec` s of ``suite``."""
    check_choice(suite, "suite", SUITE_MAX_STEPS)
    return _suite_tasks()[suite]


def get_task(suite: str, task_id: int) -> TaskSpec:
    """Task ``task_id`` of ``suite``, or an error listing the valid ids."""
    tasks = suite_tasks(suite)
    if isinstance(task_id, bool) or not isinstance(task_id, numbers.Integral) or not 0 <= task_id < len(tasks):
        raise UnknownNameError(f"task_id: expected one of 0..{len(tasks) - 1} for suite {suite!r} "
                               f"({list(suites()[suite])}), received {task_id!r}")
    return tasks[task_id]


# -- scene state --------------------------------------------------------------------------------
class _Scene:
    """Compiled model + data + controller + predicates of one task."""

    def __init__(self, spec: TaskSpec, offscreen=(640, 480)):
        self.spec = spec
        self.model = mujoco.MjModel.from_xml_string(scene_xml(spec.objects, spec.fixtures, offscreen=offscreen,
                                                              timestep=_TIMESTEP))
        self.data = mujoco.MjData(self.model)
        self.controller = DeltaEEFController(self.model, self.data, workspace=_WORKSPACE)
        for a in self.controller.finger_act:  # a firmer squeeze than the core's default (no slip under gravity)
            self.model.actuator_gainprm[a, 0] = _FINGER_KP
            self.model.actuator_biasprm[a, 1] = -_FINGER_KP
        self.predicates = Predicates(self.model, self.data, spec.objects)
        m = self.model
        self.obj_qpos = [m.joint(f"{o.name}_joint").qposadr[0] for o in spec.objects]
        self.fixture_joints = []
        for name in [f"{d}_slide" for d in DRAWERS] + ["stove_knob_hinge"]:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            self.fixture_joints.append(m.jnt_qposadr[jid] if jid >= 0 else -1)

    def objects_vector(self) -> np.ndarray:
        out = np.zeros(OBJECTS_DIM, np.float32)
        q = self.data.qpos
        for i, a in enumerate(self.obj_qpos):
            out[7 * i:7 * i + 7] = q[a:a + 7]
        for k, a in enumerate(self.fixture_joints):
            if a >= 0:
                out[7 * MAX_OBJECTS + k] = q[a]
        return out

    def _surface(self, on: str, placed: dict):
        """(centre xy, surface z, rotation) of what an object is placed on."""
        d = self.data
        if on in placed:
            o = self.spec.object(on)
            pos = placed[on]
            return pos[:2], pos[2] + o.height, np.eye(3)
        sid = self.model.site(f"region_{on}").id
        c, size = d.site_xpos[sid], self.model.site_size[sid]
        if on in DRAWERS:  # the drawer's front half (outside the carcass when the drawer is open)
            return np.array([c[0] - size[0] * 0.5, c[1]]), c[2] - size[2] + 0.01, np.eye(3)
        return c[:2].copy(), c[2], np.eye(3)

    def sample_state(self, rng: np.random.Generator) -> np.ndarray:
        """Sample the placements, let the objects settle with the arm at home; returns qpos."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.controller.reset_to_home()
        for name, v in self.spec.joints.items():
            d.qpos[m.joint(name).qposadr[0]] = v
        mujoco.mj_forward(m, d)
        placed: dict[str, np.ndarray] = {}
        radius = {o.name: float(np.hypot(o.size[0], o.half_width)) if o.kind == "box" else
                  float(o.size[0] * (1.42 if o.kind in ("bowl", "basket") else 1.0)) for o in self.spec.objects}
        for p in self.spec.placements:
            for _ in range(100):
                xy = np.asarray(p.xy, float) + rng.uniform(-p.jitter, p.jitter, 2)
                yaw = rng.uniform(-p.yaw, p.yaw)
                z = 0.0
                if p.on is not None:
                    c, z, _ = self._surface(p.on, placed)
                    xy = c + xy
                    break
                if all(np.linalg.norm(xy - placed[o][:2]) > radius[o] + radius[p.obj] + 0.005
                       for o in placed if self._on_table(o)):
                    break
            else:  # pragma: no cover - the layouts leave room
                raise OutOfRangeError(f"init state: no free spot for {p.obj!r} near {p.xy}")
            placed[p.obj] = np.array([xy[0], xy[1], z + 0.001])
            a = self.obj_qpos[self.spec.objects.index(self.spec.object(p.obj))]
            d.qpos[a:a + 3] = placed[p.obj]
            d.qpos[a + 3:a + 7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
            mujoco.mj_forward(m, d)
        self._placements_on = {p.obj: p.on for p in self.spec.placements}
        d.qvel[:] = 0
        for _ in range(_SETTLE_STEPS):
            self.controller.apply(np.zeros(3), np.eye(3), -1.0)
            mujoco.mj_step(m, d, nstep=_SUBSTEPS)
        return d.qpos.copy()

    def _on_table(self, name):
        return next(p.on for p in self.spec.placements if p.obj == name) is None

    def set_state(self, qpos: np.ndarray) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        self.controller.set_joints(qpos[self.controller.qpos_idx], gripper=-1.0)

    def success(self) -> bool:
        return all(self.predicates.evaluate(p) for p in self.spec.goal)


_SUITE_INDEX = {s: i for i, s in enumerate(SUITE_MAX_STEPS)}


@functools.lru_cache(maxsize=64)
def init_states(suite: str, task_id: int) -> np.ndarray:
    """``(50, nq)`` fixed initial ``qpos`` of a task, regenerated deterministically (see :data:`INIT_STATE_SEED`)."""
    spec = get_task(suite, task_id)
    scene = _Scene(spec)
    out = [scene.sample_state(np.random.default_rng([INIT_STATE_SEED, _SUITE_INDEX[suite], task_id, i]))
           for i in range(N_INIT_STATES)]
    out = np.array(out)
    out.setflags(write=False)
    return out


class LiberoStyleEnv(gym.Env):
    """LIBERO-style tabletop manipulation: four suites of ten language-conditioned tasks.

    ## Description

    The 7-DoF Franka-like arm of :mod:`dsd_bench.envs.core` (MuJoCo primitives, parallel
    gripper) works at a table (the plane ``z = 0``) with primitive objects (bowls, a basket,
    plates, boxes, cans, bottles) and articulated fixtures (a cabinet with three drawers,
    a stove with a knob, a rack) from :mod:`dsd_bench.envs.manipulation`. Grasps hold by
    contact and friction only. Tasks are data (:class:`TaskSpec`), modelled on LIBERO's
    lists (:func:`suites`):

    * ``DSD/LIBERO-Spatial-v0``: "pick up the black bowl <where> and place it on the
      plate" from ten layouts (two identical black bowls; the layout says which);
    * ``DSD/LIBERO-Object-v0``: pick one of ten groceries and place it in the basket;
    * ``DSD/LIBERO-Goal-v0``: ten goals in one scene (drawers, stove, rack, bowl, plate,
      cream cheese, wine bottle);
    * ``DSD/LIBERO-Long-v0``: ten two-stage tasks.

    ## Action Space

    ``Box((7,), float64)``, LightTrack's raw delta-EEF action at 20 Hz:
    ``(dx, dy, dz)`` world-frame tcp translation (m, +-0.05), ``(roll, pitch, yaw)`` a
    rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)`` about world axes at the tcp (rad, +-0.5),
    ``g`` gripper -1 open .. +1 closed. Clipped to the bounds; the
    :class:`~dsd_bench.envs.core.controller.DeltaEEFController` (DLS IK, joint servos,
    10 substeps of 5 ms) executes it.

    ## Observation Space

    A ``Dict``:

    * ``"agentview"``, ``"wrist"`` (``obs_mode="image"``, the default):
      ``Box(0, 255, (height, width, 3), uint8)`` (default 128 x 128, shadows off);
      ``cameras`` selects which of the two are rendered;
    * ``"state"``: ``Box((7,), float32)``, the proprioceptive ``(x, y, z, roll, pitch,
      yaw, opening)`` (as in LightTrack);
    * ``"objects"``: ``Box((60,), float32)``: for each of the task's objects in
      ``spec.objects`` order (up to 8 slots, zeros beyond), its bottom-centre position
      (m) and orientation quaternion ``(w, x, y, z)``; then the top, middle and bottom
      drawer openings (m) and the stove knob angle (rad) (0 when absent);
    * ``"instruction"``: ``Text``, the task's instruction.

    ``obs_mode="state"`` renders nothing and creates no OpenGL context.

    ## Rewards

    1.0 on the successful step, else 0.0.

    ## Starting State

    Each task has 50 fixed initial states (:func:`init_states`), generated
    deterministically from :data:`INIT_STATE_SEED` (placements jittered by up to 1.5 cm
    and +-0.2 rad, then 10 settling steps). ``reset(options={"init_state": i})``
    selects state ``i``; ``reset(seed=s)`` without it picks one with ``self.np_random``.

    ## Episode End

    **Terminates** on the first step at which every goal predicate holds (LIBERO's rule;
    ``info["is_success"] = True``); **truncates** after ``max_steps`` (Spatial 220,
    Object 280, Goal 300, Long 520).

    ## Info

    ``is_success``, ``init_state`` (the index), ``goal`` (each predicate's truth value,
    in ``spec.goal`` order), ``task`` (the task's name).

    ## Arguments

    ``gym.make("DSD/LIBERO-Spatial-v0", task_id=0, obs_mode="image", cameras=("agentview",
    "wrist"), width=128, height=128, max_steps=None, render_mode=None)``;
    ``suite=`` is set by the id.

    >>> import gymnasium as gym, numpy as np
    >>> import dsd_bench
    >>> env = gym.make("DSD/LIBERO-Object-v0", task_id=3, obs_mode="state")
    >>> obs, info = env.reset(options={"init_state": 7})
    >>> obs["instruction"], obs["objects"].shape, info["init_state"]
    ('pick up the bbq sauce and place it in the basket', (60,), 7)
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros(7))
    >>> terminated, info["is_success"]
    (False, False)
    >>> env.close()

    ## Version History

    * v0: initial release (primitive objects and fixtures, 50 init states per task).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": _CONTROL_HZ}

    def __init__(self, suite: str = "spatial", task_id: int = 0, *, render_mode: str | None = None,
                 obs_mode: str = "image", cameras=("agentview", "wrist"), width: int = 128, height: int = 128,
                 max_steps: int | None = None):
        if render_mode is not None:
            check_choice(render_mode, "render_mode", self.metadata["render_modes"])
        self.render_mode = render_mode
        self.suite = check_choice(suite, "suite", SUITE_MAX_STEPS)
        self.task_id = task_id
        self.spec_task = get_task(suite, task_id)
        self.obs_mode = check_choice(obs_mode, "obs_mode", ("image", "state"))
        if isinstance(cameras, str):
            raise ArgumentTypeError(f"cameras: expected a tuple of names, received the string {cameras!r}")
        self.cameras = tuple(cameras)
        for c in self.cameras:
            check_choice(c, "cameras", ("agentview", "wrist"))
        self.width = check_int(width, "width", minimum=1)
        self.height = check_int(height, "height", minimum=1)
        self.max_steps = self.spec_task.max_steps if max_steps is None else check_int(max_steps, "max_steps", minimum=1)
        self.instruction = self.spec_task.instruction
        self._scene = _Scene(self.spec_task, offscreen=(max(640, self.width), max(480, self.height)))
        self.model, self.data = self._scene.model, self._scene.data
        self.controller = self._scene.controller
        self._renderers: dict = {}
        self.action_space = spaces.Box(
            low=np.array([-_MAX_DPOS] * 3 + [-_MAX_DROT] * 3 + [-1.0]),
            high=np.array([_MAX_DPOS] * 3 + [_MAX_DROT] * 3 + [1.0]), dtype=np.float64)
        obs = {
            "state": spaces.Box(low=np.array([-2, -2, -2, -np.pi, -np.pi, -np.pi, 0], np.float32),
                                high=np.array([2, 2, 2, np.pi, np.pi, np.pi, 0.08], np.float32), dtype=np.float32),
            "objects": spaces.Box(-10.0, 10.0, (OBJECTS_DIM,), np.float32),
            "instruction": spaces.Text(max_length=160, charset=INSTRUCTION_CHARSET),
        }
        if self.obs_mode == "image":
            for c in self.cameras:
                obs[c] = spaces.Box(0, 255, (self.height, self.width, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self._steps = 0
        self._init_index = 0

    @property
    def init_states(self) -> np.ndarray:
        """The task's ``(50, nq)`` fixed initial states."""
        return init_states(self.suite, self.task_id)

    def _render(self, cam: str) -> np.ndarray:
        if cam not in self._renderers:
            self._renderers[cam] = CameraRenderer(self.model, cam, self.width, self.height)
        return self._renderers[cam].render(self.data)

    def _obs(self) -> dict:
        ctrl = self.controller
        state = np.empty(7, np.float32)
        state[:3] = ctrl.tcp_pos
        state[3:6] = matrix_to_rpy(ctrl.tcp_rot)
        state[6] = min(max(ctrl.finger_opening, 0.0), 0.08)
        obs = {"state": state, "objects": np.clip(self._scene.objects_vector(), -10, 10),
               "instruction": self.instruction}
        if self.obs_mode == "image":
            for c in self.cameras:
                obs[c] = self._render(c)
        return obs

    def _info(self, success: bool) -> dict:
        return {"is_success": bool(success), "init_state": self._init_index, "task": self.spec_task.name,
                "goal": [bool(self._scene.predicates.evaluate(p)) for p in self.spec_task.goal]}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        index = options.pop("init_state", None)
        if options:
            raise UnknownNameError(f"reset: expected options among ['init_state'], received {sorted(options)}")
        if index is None:
            index = int(self.np_random.integers(N_INIT_STATES))
        elif isinstance(index, bool) or not isinstance(index, numbers.Integral) or not 0 <= index < N_INIT_STATES:
            raise OutOfRangeError(f"init_state: expected an integer in 0..{N_INIT_STATES - 1}, received {index!r}")
        self._init_index = int(index)
        self._scene.set_state(self.init_states[self._init_index])
        self._steps = 0
        return self._obs(), self._info(False)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (7,):
            raise ShapeError(f"action: expected shape (7,) (dx, dy, dz, roll, pitch, yaw, g), received shape {a.shape}")
        if not np.isfinite(a).all():
            raise NonFiniteError(f"action: expected finite values, received {a.tolist()}")
        if self._steps >= self.max_steps:
            raise EpisodeOverError(f"step: the episode already has its {self.max_steps} steps (max_steps); "
                                   "call reset() first")
        a = np.clip(a, self.action_space.low, self.action_space.high)
        fingers = self.controller.finger_act
        before = self.data.ctrl[fingers].copy()
        self.controller.apply(a[:3], rpy_to_matrix(a[3:6]), a[6])
        self.data.ctrl[fingers] = before + np.clip(self.data.ctrl[fingers] - before, -_FINGER_RATE, _FINGER_RATE)
        mujoco.mj_step(self.model, self.data, nstep=_SUBSTEPS)
        self._steps += 1
        success = self._scene.success()
        truncated = bool(not success and self._steps >= self.max_steps)
        return self._obs(), float(success), bool(success), truncated, self._info(success)

    def render(self):
        if self.render_mode == "rgb_array":
            return self._render("agentview")
        return None

    def close(self):
        for r in self._renderers.values():
            r.close()
        self._renderers = {}


class LiberoSpatialEnv(LiberoStyleEnv):
    """``DSD/LIBERO-Spatial-v0`` (:class:`LiberoStyleEnv` with ``suite="spatial"``)."""

    def __init__(self, task_id: int = 0, **kwargs):
        super().__init__("spatial", task_id, **kwargs)


class LiberoObjectEnv(LiberoStyleEnv):
    """``DSD/LIBERO-Object-v0`` (:class:`LiberoStyleEnv` with ``suite="object"``)."""

    def __init__(self, task_id: int = 0, **kwargs):
        super().__init__("object", task_id, **kwargs)


class LiberoGoalEnv(LiberoStyleEnv):
    """``DSD/LIBERO-Goal-v0`` (:class:`LiberoStyleEnv` with ``suite="goal"``)."""

    def __init__(self, task_id: int = 0, **kwargs):
        super().__init__("goal", task_id, **kwargs)


class LiberoLongEnv(LiberoStyleEnv):
    """``DSD/LIBERO-Long-v0`` (:class:`LiberoStyleEnv` with ``suite="long"``)."""

    def __init__(self, task_id: int = 0, **kwargs):
        super().__init__("long", task_id, **kwargs)
