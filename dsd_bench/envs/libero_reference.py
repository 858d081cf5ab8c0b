"""The real LIBERO suites' task lists, as data: what dsd-bench's LIBERO-style suites are checked against.

Source: the LIBERO benchmark, ``libero/libero/benchmark/libero_suite_task_map.py`` of
https://github.com/Lifelong-Robot-Learning/LIBERO (last changed in commit
``4f0dd188960c25b608babc7de34e1e20a9d1306f``, 2023-06-07; unchanged at
``8f1084e3132a39270c3a13ebe37270a43ece2a01``), the lists ``libero_spatial``,
``libero_object``, ``libero_goal`` and ``libero_10`` copied in order: index ``i`` is the
benchmark's task ``i`` (``get_benchmark(name)()`` with the default task order 0). A
task's instruction is derived from its name as the benchmark's
``grab_language_from_filename`` does it (:func:`libero_language`): LIBERO-10 names
start with their scene (``LIVING_ROOM_SCENE2_...``), which is dropped.

Importing this module imports nothing but the standard library.

>>> LIBERO_INSTRUCTIONS["long"][5]
'pick up the book and place it in the back compartment of the caddy'
>>> libero_scene(LIBERO_TASKS["long"][9])
'KITCHEN_SCENE6'
"""

from __future__ import annotations

__all__ = ["LIBERO_SOURCE", "LIBERO_SUITE_NAMES", "LIBERO_TASKS", "LIBERO_INSTRUCTIONS", "libero_language",
           "libero_scene"]

LIBERO_SOURCE = ("https://github.com/Lifelong-Robot-Learning/LIBERO/blob/4f0dd188960c25b608babc7de34e1e20a9d1306f/"
                 "libero/libero/benchmark/libero_suite_task_map.py")
#: dsd-bench suite -> the LIBERO suite it reproduces.
LIBERO_SUITE_NAMES = {"spatial": "libero_spatial", "object": "libero_object", "goal": "libero_goal",
                      "long": "libero_10"}

#: dsd-bench suite -> LIBERO's task names, in the benchmark's index order.
LIBERO_TASKS: dict[str, tuple[str, ...]] = {
    "spatial": (
        "pick_up_the_black_bowl_between_the_plate_and_the_ramekin_and_place_it_on_the_plate",
        "pick_up_the_black_bowl_next_to_the_ramekin_and_place_it_on_the_plate",
        "pick_up_the_black_bowl_from_table_center_and_place_it_on_the_plate",
        "pick_up_the_black_bowl_on_the_cookie_box_and_place_it_on_the_plate",
        "pick_up_the_black_bowl_in_the_top_drawer_of_the_wooden_cabinet_and_place_it_on_the_plate",
        "pick_up_the_black_bowl_on_the_ramekin_and_place_it_on_the_plate",
        "pick_up_the_black_bowl_next_to_the_cookie_box_and_place_it_on_the_plate",
        "pick_up_the_black_bowl_on_the_stove_and_place_it_on_the_plate",
        "pick_up_the_black_bowl_next_to_the_plate_and_place_it_on_the_plate",
        "pick_up_the_black_bowl_on_the_wooden_cabinet_and_place_it_on_the_plate",
    ),
    "object": (
        "pick_up_the_alphabet_soup_and_place_it_in_the_basket",
        "pick_up_the_cream_cheese_and_place_it_in_the_basket",
        "pick_up_the_salad_dressing_and_place_it_in_the_basket",
        "pick_up_the_bbq_sauce_and_place_it_in_the_basket",
        "pick_up_the_ketchup_and_place_it_in_the_basket",
        "pick_up_the_tomato_sauce_and_place_it_in_the_basket",
        "pick_up_the_butter_and_place_it_in_the_basket",
        "pick_up_the_milk_and_place_it_in_the_basket",
        "pick_up_the_chocolate_pudding_and_place_it_in_the_basket",
        "pick_up_the_orange_juice_and_place_it_in_the_basket",
    ),
    "goal": (
        "open_the_middle_drawer_of_the_cabinet",
        "put_the_bowl_on_the_stove",
        "put_the_wine_bottle_on_top_of_the_cabinet",
        "open_the_top_drawer_and_put_the_bowl_inside",
        "put_the_bowl_on_top_of_the_cabinet",
        "push_the_plate_to_the_front_of_the_stove",
        "put_the_cream_cheese_in_the_bowl",
        "turn_on_the_stove",
        "put_the_bowl_on_the_plate",
        "put_the_wine_bottle_on_the_rack",
    ),
    "long": (
        "LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket",
        "LIVING_ROOM_SCENE2_put_both_the_cream_cheese_box_and_the_butter_in_the_basket",
        "KITCHEN_SCENE3_turn_on_the_stove_and_put_the_moka_pot_on_it",
        "KITCHEN_SCENE4_put_the_black_bowl_in_the_bottom_drawer_of_the_cabinet_and_close_it",
        "LIVING_ROOM_SCENE5_put_the_white_mug_on_the_left_plate_and_put_the_yellow_and_white_mug_on_the_right_plate",
        "STUDY_SCENE1_pick_up_the_book_and_place_it_in_the_back_compartment_of_the_caddy",
        "LIVING_ROOM_SCENE6_put_the_white_mug_on_the_plate_and_put_the_chocolate_pudding_to_the_right_of_the_plate",
        "LIVING_ROOM_SCENE1_put_both_the_alphabet_soup_and_the_cream_cheese_box_in_the_basket",
        "KITCHEN_SCENE8_put_both_moka_pots_on_the_stove",
        "KITCHEN_SCENE6_put_the_yellow_and_white_mug_in_the_microwave_and_close_it",
    ),
}


def libero_language(name: str) -> str:
    """A LIBERO task name's instruction, by the benchmark's rule (scene prefix dropped, ``_`` -> space).

    >>> libero_language("KITCHEN_SCENE10_close_the_top_drawer_of_the_cabinet")
    'close the top drawer of the cabinet'
    """
    if name[:1].isupper():  # LIBERO-100 names: <SCENE>_<task>
        start = name.find("SCENE") + (8 if "SCENE10" in name else 7)
        name = name[start:]
    return " ".join(name.split("_"))


def libero_scene(name: str) -> str | None:
    """The scene a LIBERO-100 task name starts with (``None`` for the Spatial/Object/Goal names)."""
    if not name[:1].isupper():
        return None
    return name[:name.find("SCENE") + (7 if "SCENE10" in name else 6)]


#: dsd-bench suite -> the benchmark's instructions, in its index order.
LIBERO_INSTRUCTIONS: dict[str, tuple[str, ...]] = {k: tuple(map(libero_language, v)) for k, v in LIBERO_TASKS.items()}
