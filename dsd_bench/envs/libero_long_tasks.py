"""``DSD/LIBERO-Long-v1``'s tasks: LIBERO-10, task for task, as :class:`~dsd_bench.envs.libero_tasks.TaskSpec` s.

Index ``i`` is LIBERO-10's task ``i`` (:data:`~dsd_bench.envs.libero_reference.LIBERO_TASKS`):
the benchmark's instruction, its scene's objects and fixtures (every object of the BDDL
file's ``:objects`` and ``:fixtures``, distractors included), and its ``:goal`` as
predicates, in the file's order. BDDL names map to dsd-bench's as follows:
``akita_black_bowl`` -> ``black_bowl``, ``porcelain_mug`` -> ``white_mug``,
``white_yellow_mug`` -> ``yellow_white_mug``, ``red_coffee_mug`` -> ``red_mug``,
``chefmate_8_frypan`` -> ``frying_pan``, ``black_book``, ``moka_pot_1``/``moka_pot_2``,
the groceries by their names; ``flat_stove_1_cook_region`` -> ``stove_burner``,
``white_cabinet_1_bottom_region`` -> ``bottom_drawer``, ``microwave_1_heating_region``
-> ``microwave_heating``, ``desk_caddy_1_back_contain_region`` -> ``caddy_back``,
``basket_1_contain_region`` -> ``basket``, ``Turnon`` -> ``TurnOn``.

"To the right of the plate" is LIBERO's: ``On(chocolate_pudding,
living_room_table_plate_right_region)``, a fixed table region of 10 x 10 cm whose centre
lies 10 cm to the right (+y, as the agentview camera sees it) of the plate's nominal
position (``plate_right``; ``plate_left`` mirrors it, as in the BDDL file). "Left" and
"right" plates are likewise the camera's (the left plate at -y).

Initial conditions from the BDDL ``:init``: the bottom drawer starts open (KITCHEN_SCENE4),
the microwave door open (KITCHEN_SCENE6), the stove on (KITCHEN_SCENE8). Placements are
LIBERO's regions, scaled into this arm's workspace (x forward from the base, y to the
left of the robot) with the layouts' neighbourhoods kept; the fixtures stand at the
fixed poses of :mod:`dsd_bench.envs.manipulation`.

>>> tasks = long_tasks()
>>> len(tasks), tasks[6].goal
(10, (('On', 'white_mug', 'plate'), ('On', 'chocolate_pudding', 'plate_right')))
>>> tasks[3].joints, tasks[3].fixtures
({'bottom_drawer_slide': 0.2}, ('white_cabinet', 'rack'))
"""

from __future__ import annotations

import numpy as np

from dsd_bench.envs.libero_tasks import BLACK, GROCERIES, SUITE_MAX_STEPS, WHITE, Placement, TaskSpec
from dsd_bench.envs.manipulation import ObjectSpec

__all__ = ["long_tasks", "PLATE_REGION_OFFSET"]

#: LIBERO's ``plate_{left,right}_region`` (LIVING_ROOM_SCENE6): centre offset along y from the plate's nominal
#: position and half extents (m).
PLATE_REGION_OFFSET, PLATE_REGION_HALF = 0.10, 0.05

_YELLOW_WHITE, _RED = (0.95, 0.85, 0.35, 1), (0.75, 0.1, 0.1, 1)
_MOKA = (0.028, 0.08), (0.3, 0.3, 0.32, 1)


def _g(name: str) -> ObjectSpec:
    kind, size, rgba = GROCERIES[name]
    return ObjectSpec(name, kind, size, rgba)


def _mugs(*names: str) -> tuple[ObjectSpec, ...]:
    colours = {"white_mug": WHITE, "yellow_white_mug": _YELLOW_WHITE, "red_mug": _RED}
    return tuple(ObjectSpec(n, "mug", rgba=colours[n]) for n in names)


def long_tasks() -> list[TaskSpec]:
    """The ten tasks, in LIBERO-10's order (see the module docstring)."""
    n = SUITE_MAX_STEPS["long"]
    P = Placement
    basket = ObjectSpec("basket", "basket", rgba=(0.65, 0.5, 0.3, 1))
    basket_pl = P("basket", (0.50, 0.21), jitter=0.01, yaw=0.0)
    # LIVING_ROOM_SCENE2: seven groceries and the basket (the basket to the right)
    scene2 = (basket,) + tuple(_g(k) for k in ("alphabet_soup", "cream_cheese", "tomato_sauce", "ketchup",
                                               "orange_juice", "milk", "butter"))
    scene2_pl = (basket_pl, P("alphabet_soup", (0.42, -0.14)), P("cream_cheese", (0.56, -0.02)),
                 P("tomato_sauce", (0.40, 0.02)), P("ketchup", (0.30, -0.10)), P("orange_juice", (0.34, -0.26)),
                 P("milk", (0.50, -0.22)), P("butter", (0.58, -0.16)))
    bowl = ObjectSpec("black_bowl", "bowl", rgba=BLACK)
    wine = ObjectSpec("wine_bottle", "bottle", (0.022, 0.11), (0.2, 0.05, 0.1, 1))
    plate = ObjectSpec("plate", "plate", rgba=WHITE)
    plate_xy = (0.57, 0.0)
    side = {f"plate_{s}": (plate_xy[0], plate_xy[1] + k * PLATE_REGION_OFFSET, PLATE_REGION_HALF, PLATE_REGION_HALF)
            for s, k in (("left", -1), ("right", 1))}
    return [
        TaskSpec("long_0_living_room_scene2", "put both the alphabet soup and the tomato sauce in the basket",
                 scene2, scene2_pl, (("In", "alphabet_soup", "basket"), ("In", "tomato_sauce", "basket")), n),
        TaskSpec("long_1_living_room_scene2", "put both the cream cheese box and the butter in the basket",
                 scene2, scene2_pl, (("In", "cream_cheese", "basket"), ("In", "butter", "basket")), n),
        TaskSpec("long_2_kitchen_scene3", "turn on the stove and put the moka pot on it",
                 (ObjectSpec("frying_pan", "pan", rgba=(0.15, 0.15, 0.16, 1)), ObjectSpec("moka_pot", "can", *_MOKA)),
                 (P("frying_pan", (0.36, 0.18)), P("moka_pot", (0.50, 0.0))),
                 (("TurnOn", "stove"), ("On", "moka_pot", "stove_burner")), n, ("stove",)),
        TaskSpec("long_3_kitchen_scene4", "put the black bowl in the bottom drawer of the cabinet and close it",
                 (bowl, wine), (P("black_bowl", (0.40, -0.16)), P("wine_bottle", (0.30, 0.12))),
                 (("Close", "bottom_drawer"), ("In", "black_bowl", "bottom_drawer")), n, ("white_cabinet", "rack"),
                 {"bottom_drawer_slide": 0.20}),
        TaskSpec("long_4_living_room_scene5",
                 "put the white mug on the left plate and put the yellow and white mug on the right plate",
                 _mugs("white_mug", "red_mug", "yellow_white_mug")
                 + (ObjectSpec("left_plate", "plate", rgba=WHITE), ObjectSpec("right_plate", "plate", rgba=WHITE)),
                 (P("left_plate", (0.52, -0.22)), P("right_plate", (0.52, 0.22)), P("white_mug", (0.42, -0.08)),
                  P("red_mug", (0.32, 0.0)), P("yellow_white_mug", (0.44, 0.10))),
                 (("On", "white_mug", "left_plate"), ("On", "yellow_white_mug", "right_plate")), n),
        TaskSpec("long_5_study_scene1", "pick up the book and place it in the back compartment of the caddy",
                 (ObjectSpec("black_book", "box", (0.05, 0.014, 0.09), (0.1, 0.1, 0.12, 1)),)
                 + _mugs("yellow_white_mug"),
                 (P("black_book", (0.42, 0.14), heading=-3 * np.pi / 8, yaw=np.pi / 8),
                  P("yellow_white_mug", (0.56, 0.04))),
                 (("In", "black_book", "caddy_back"),), n, ("caddy",)),
        TaskSpec("long_6_living_room_scene6",
                 "put the white mug on the plate and put the chocolate pudding to the right of the plate",
                 _mugs("white_mug", "red_mug") + (plate, _g("chocolate_pudding")),
                 (P("plate", plate_xy), P("white_mug", (0.42, -0.14)), P("chocolate_pudding", (0.45, 0.12)),
                  P("red_mug", (0.34, 0.0))),
                 (("On", "white_mug", "plate"), ("On", "chocolate_pudding", "plate_right")), n, regions=side),
        TaskSpec("long_7_living_room_scene1", "put both the alphabet soup and the cream cheese box in the basket",
                 (basket,) + tuple(_g(k) for k in ("alphabet_soup", "cream_cheese", "tomato_sauce", "ketchup")),
                 (basket_pl, P("alphabet_soup", (0.52, -0.06)), P("cream_cheese", (0.38, 0.05)),
                  P("tomato_sauce", (0.60, -0.20)), P("ketchup", (0.34, -0.14))),
                 (("In", "alphabet_soup", "basket"), ("In", "cream_cheese", "basket")), n),
        TaskSpec("long_8_kitchen_scene8", "put both moka pots on the stove",
                 (ObjectSpec("moka_pot_1", "can", *_MOKA), ObjectSpec("moka_pot_2", "can", *_MOKA)),
                 (P("moka_pot_1", (0.44, 0.18)), P("moka_pot_2", (0.52, 0.04))),
                 (("On", "moka_pot_1", "stove_burner"), ("On", "moka_pot_2", "stove_burner"), ("TurnOn", "stove")),
                 n, ("stove",), {"stove_knob_hinge": 0.9}),
        TaskSpec("long_9_kitchen_scene6", "put the yellow and white mug in the microwave and close it",
                 _mugs("white_mug", "yellow_white_mug"),
                 (P("white_mug", (0.40, -0.20)), P("yellow_white_mug", (0.42, 0.0))),
                 (("In", "yellow_white_mug", "microwave_heating"), ("Close", "microwave")), n, ("microwave",),
                 {"microwave_door_hinge": 1.5}),
    ]
