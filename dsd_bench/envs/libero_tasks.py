"""The LIBERO-style suites as data: :class:`TaskSpec` s (scene, placements, instruction, goal, step limit).

Suites: ``spatial``, ``object``, ``goal`` (``DSD/LIBERO-{Spatial,Object,Goal}-v0``) and
``long`` (``DSD/LIBERO-Long-v1``: LIBERO-10, task for task, defined in
:mod:`dsd_bench.envs.libero_long_tasks`); ``long-v0`` holds the tasks of the deprecated
``DSD/LIBERO-Long-v0`` (not LIBERO-10's; kept for the results made with them) and is
left out of :func:`suites`. The instructions equal the benchmark's, in its order
(:mod:`dsd_bench.envs.libero_reference`).

Importing this module does not import :mod:`mujoco` (the harness's suite registry reads
the instructions from here); :mod:`dsd_bench.envs.libero_style` builds and runs them.

>>> spec = get_task("goal", 3)
>>> spec.instruction, spec.goal
('open the top drawer and put the bowl inside', (('Open', 'top_drawer'), ('In', 'bowl', 'top_drawer')))
>>> get_task("long", 9).goal
(('In', 'yellow_white_mug', 'microwave_heating'), ('Close', 'microwave'))
"""

from __future__ import annotations

import functools
import numbers
import string
from dataclasses import dataclass, field

from dsd_bench.envs.core.cabinet import CABINETS
from dsd_bench.envs.core.options import check_choice
from dsd_bench.envs.manipulation import DRAWERS, FIXTURES, REGIONS, ObjectSpec, check_table_regions
from dsd_bench.errors import UnknownNameError

__all__ = ["TaskSpec", "Placement", "SpecError", "suites", "suite_tasks", "get_task", "SUITE_MAX_STEPS",
           "N_INIT_STATES", "INIT_STATE_SEED", "MAX_OBJECTS", "GROCERIES", "FIXTURE_JOINTS", "objects_dim",
           "SUITE_ENV_IDS"]

N_INIT_STATES = 50
#: Base seed of the fixed initial states: state ``i`` of task ``t`` in suite ``s`` comes from
#: ``numpy.random.default_rng([INIT_STATE_SEED, s, t, i])`` (``s`` = index in :data:`SUITE_MAX_STEPS`).
INIT_STATE_SEED = 20240917
MAX_OBJECTS = 8
INSTRUCTION_CHARSET = frozenset(string.ascii_letters + string.digits + " .,'-")
_PREDICATE_ARITY = {"On": 2, "In": 2, "Open": 1, "Close": 1, "Closed": 1, "TurnOn": 1}


class SpecError(UnknownNameError):
    """A :class:`TaskSpec` or :class:`Placement` is malformed (the message names the field)."""


@dataclass(frozen=True)
class Placement:
    """Where an object starts: ``xy`` nominal position, uniformly jittered by ``+-jitter`` (m); its yaw
    ``heading`` (rad) jittered by ``+-yaw``; ``on``: an object or region to rest on (``xy`` is then an offset
    from its centre; for drawers, from the drawer's front half)."""

    obj: str
    xy: tuple = (0.0, 0.0)
    on: str | None = None
    jitter: float = 0.015
    yaw: float = 0.2
    heading: float = 0.0

    def __post_init__(self):
        if len(tuple(self.xy)) != 2 or not all(isinstance(v, numbers.Real) for v in self.xy):
            raise SpecError(f"Placement.xy: expected two numbers, received {self.xy!r}")
        if not (isinstance(self.jitter, numbers.Real) and 0 <= self.jitter <= 0.05):
            raise SpecError(f"Placement.jitter: expected a number in [0, 0.05] m, received {self.jitter!r}")


@dataclass(frozen=True)
class TaskSpec:
    """One task as data: scene, initial-state distribution, instruction, goal, step limit.

    ``goal`` is a conjunction of predicates ``("On", a, b)``, ``("In", a, b)``, ``("Open", d)``,
    ``("Close", d)`` (v0 spelling ``"Closed"``), ``("TurnOn", "stove")``
    (:class:`~dsd_bench.envs.manipulation.Predicates`), in the BDDL file's order; ``d`` is a drawer or
    ``"microwave"``. ``joints`` sets fixture joints at the start (e.g. ``{"top_drawer_slide": 0.14}``);
    ``regions`` adds table regions ``{name: (x, y, hx, hy)}`` (BDDL's table regions, e.g. LIBERO's
    ``plate_right_region``) that ``On``/``In`` may name. Construction checks every field and names the bad one.
    """

    name: str
    instruction: str
    objects: tuple
    placements: tuple
    goal: tuple
    max_steps: int
    fixtures: tuple = ()
    joints: dict = field(default_factory=dict)
    regions: dict = field(default_factory=dict)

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
        cabinets = [f for f in self.fixtures if f in CABINETS]
        if len(cabinets) > 1:
            raise SpecError(f"TaskSpec.fixtures: expected at most one cabinet, received {cabinets}")
        try:
            table = check_table_regions(self.regions, taken=names)
        except UnknownNameError as e:
            raise SpecError(f"TaskSpec.{e}") from None
        object.__setattr__(self, "regions", table)
        regions = [r for r, f in REGIONS.items() if set(f) & set(self.fixtures)] + list(table)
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
        drawers = list(DRAWERS if cabinets else ()) + (["microwave"] if "microwave" in self.fixtures else [])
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
            elif kind in ("Open", "Close", "Closed") and args[0] not in drawers:
                raise SpecError(f"TaskSpec.goal: {pred!r}: expected a drawer or door of {drawers}")
            elif kind == "TurnOn" and (args[0] != "stove" or "stove" not in self.fixtures):
                raise SpecError(f"TaskSpec.goal: {pred!r}: expected ('TurnOn', 'stove') in a scene with a stove")
        for j, v in self.joints.items():
            if not isinstance(v, numbers.Real):
                raise SpecError(f"TaskSpec.joints: {j!r}: expected a number, received {v!r}")

    def object(self, name: str) -> ObjectSpec:
        return next(o for o in self.objects if o.name == name)


# -- the four suites ------------------------------------------------------------------------------
BLACK, WHITE, RED = (0.08, 0.08, 0.09, 1), (0.92, 0.92, 0.9, 1), (0.8, 0.15, 0.1, 1)
#: Suite -> step limit. The order fixes each suite's seed index (:data:`INIT_STATE_SEED`): ``long-v0`` (the
#: deprecated Long-v0 tasks) keeps index 3, the index ``long`` had before LIBERO-10's tasks replaced them.
SUITE_MAX_STEPS = {"spatial": 220, "object": 280, "goal": 300, "long-v0": 520, "long": 520}
#: Suite -> the registered env id that runs it.
SUITE_ENV_IDS = {"spatial": "DSD/LIBERO-Spatial-v0", "object": "DSD/LIBERO-Object-v0", "goal": "DSD/LIBERO-Goal-v0",
                 "long-v0": "DSD/LIBERO-Long-v0", "long": "DSD/LIBERO-Long-v1"}
_CURRENT = ("spatial", "object", "goal", "long")
_V0_JOINTS = ("top_drawer_slide", "middle_drawer_slide", "bottom_drawer_slide", "stove_knob_hinge")
#: Suite -> the fixture joints ``obs["objects"]`` reports after the objects (0 where the scene has none).
FIXTURE_JOINTS = {**{k: _V0_JOINTS for k in SUITE_MAX_STEPS}, "long": _V0_JOINTS + ("microwave_door_hinge",)}


def objects_dim(suite: str) -> int:
    """Length of ``obs["objects"]`` in ``suite``: 7 per object slot, then one per fixture joint.

    >>> objects_dim("goal"), objects_dim("long")
    (60, 61)
    """
    return MAX_OBJECTS * 7 + len(FIXTURE_JOINTS[check_choice(suite, "suite", SUITE_MAX_STEPS)])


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
    "salad_dressing": ("bottle", (0.02, 0.11), (0.9, 0.85, 0.5, 1)),
    "bbq_sauce": ("bottle", (0.022, 0.10), (0.35, 0.12, 0.05, 1)),
    "ketchup": ("bottle", (0.021, 0.11), (0.85, 0.05, 0.05, 1)),
    "tomato_sauce": ("can", (0.024, 0.06), (0.75, 0.3, 0.1, 1)),
    "butter": ("box", (0.03, 0.018, 0.03), (0.95, 0.9, 0.4, 1)),
    "milk": ("box", (0.022, 0.022, 0.10), (0.95, 0.95, 0.95, 1)),
    "chocolate_pudding": ("box", (0.025, 0.02, 0.04), (0.4, 0.25, 0.1, 1)),
    "orange_juice": ("box", (0.022, 0.022, 0.11), (1.0, 0.6, 0.1, 1)),
}
_BASKET = ObjectSpec("basket", "basket", rgba=(0.65, 0.5, 0.3, 1))
_SLOTS = ((0.36, 0.06), (0.36, 0.20), (0.50, 0.10), (0.48, 0.24))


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
            ObjectSpec("wine_bottle", "bottle", (0.022, 0.11), (0.2, 0.05, 0.1, 1)))
    pl = (Placement("bowl", (0.42, 0.07)), Placement("plate", (0.40, -0.11)),
          Placement("cream_cheese", (0.32, 0.18)), Placement("wine_bottle", (0.52, -0.02)))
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


def _long_v0() -> list[TaskSpec]:
    """The deprecated ``DSD/LIBERO-Long-v0`` tasks (not LIBERO-10's; see :mod:`dsd_bench.envs.libero_long_tasks`)."""
    n = SUITE_MAX_STEPS["long-v0"]
    bowl, plate = ObjectSpec("black_bowl", "bowl", rgba=BLACK), ObjectSpec("plate", "plate", rgba=WHITE)
    moka = ObjectSpec("moka_pot", "can", (0.028, 0.08), (0.3, 0.3, 0.32, 1))
    wine = ObjectSpec("wine_bottle", "bottle", (0.022, 0.11), (0.2, 0.05, 0.1, 1))
    mug_w, mug_y = ObjectSpec("white_mug", "can", (0.026, 0.06), WHITE), ObjectSpec("yellow_mug", "can", (0.026, 0.06), (0.95, 0.85, 0.3, 1))
    left_plate, right_plate = ObjectSpec("left_plate", "plate", rgba=WHITE), ObjectSpec("right_plate", "plate", rgba=WHITE)
    g = _grocery
    P = Placement
    basket_pl = P("basket", (0.46, -0.15), jitter=0.01, yaw=0.0)
    return [
        TaskSpec("long_0", "turn on the stove and put the moka pot on it", (moka, bowl),
                 (P("moka_pot", (0.40, -0.06)), P("black_bowl", (0.38, 0.12))),
                 (("TurnOn", "stove"), ("On", "moka_pot", "stove_burner")), n, ("stove",)),
        # LIBERO's is the bottom drawer; here the drawers' hook handles overhang a lower drawer's opening
        TaskSpec("long_1", "put the black bowl in the top drawer of the cabinet and close it", (bowl, plate),
                 (P("black_bowl", (0.40, 0.06)), P("plate", (0.40, -0.12))),
                 (("In", "black_bowl", "top_drawer"), ("Closed", "top_drawer")), n, ("cabinet",),
                 {"top_drawer_slide": 0.14}),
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
    from dsd_bench.envs.libero_long_tasks import long_tasks  # LIBERO-10; it builds on this module

    return {"spatial": tuple(_spatial()), "object": tuple(_object()), "goal": tuple(_goal()),
            "long-v0": tuple(_long_v0()), "long": tuple(long_tasks())}


def suites() -> dict[str, tuple[str, ...]]:
    """Suite name -> its tasks' instructions (index = ``task_id``), for the four current suites (``long`` is
    LIBERO-10; the deprecated ``long-v0`` is left out, :func:`suite_tasks` still has it).

    >>> s = suites()
    >>> sorted(s), [len(v) for v in s.values()]
    (['goal', 'long', 'object', 'spatial'], [10, 10, 10, 10])
    >>> s["object"][0]
    'pick up the alphabet soup and place it in the basket'
    """
    return {k: tuple(t.instruction for t in _suite_tasks()[k]) for k in _CURRENT}


def suite_tasks(suite: str) -> tuple[TaskSpec, ...]:
    """The :class:`TaskSpec` s of ``suite``."""
    check_choice(suite, "suite", SUITE_MAX_STEPS)
    return _suite_tasks()[suite]


def get_task(suite: str, task_id: int) -> TaskSpec:
    """Task ``task_id`` of ``suite``, or an error naming the valid range (one sentence, no task listing)."""
    tasks = suite_tasks(suite)
    if isinstance(task_id, bool) or not isinstance(task_id, numbers.Integral) or not 0 <= task_id < len(tasks):
        raise UnknownNameError(f"task_id: expected an integer in 0..{len(tasks) - 1} (LIBERO-style suite {suite!r} "
                               f"has {len(tasks)} tasks; see dsd_bench.envs.libero_tasks.suites()), "
                               f"received {task_id!r}")
    return tasks[task_id]
