"""Paraphrased instructions of the LIBERO-style and Bridge-like tasks: the ``language`` perturbation's list.

:data:`PARAPHRASES` maps each task's instruction to three paraphrases, one per level of the ``language`` axis
(:mod:`dsd_bench.envs.perturb`), all naming the same objects, places and goal:

1. light: the same words, reordered or with one function word changed ("pick the X up", "the cabinet's top drawer");
2. moderate: common synonyms and another sentence frame ("grab", "put ... into", "set ... on");
3. strong: new vocabulary for the objects and places as well ("dish" for plate, "cupboard" for cabinet,
   "hamper" for basket, "cooktop" for stove), another structure.

The list is fixed and committed: a run with ``language:L`` shows every episode of a task the same paraphrase,
level ``L``'s, and never the original (:func:`paraphrase`). The deprecated ``DSD/LIBERO-Long-v0``'s tasks have
none.

>>> paraphrase("turn on the stove", 3)
'activate the cooktop by rotating its knob'
>>> paraphrase("put the carrot on the plate", 1)
'place the carrot on the plate'
"""

from __future__ import annotations

from dsd_bench.errors import OutOfRangeError, UnknownNameError

__all__ = ["PARAPHRASES", "paraphrase"]

_SPATIAL = {
    "pick up the black bowl between the plate and the ramekin and place it on the plate": (
        "pick up the black bowl between the ramekin and the plate and place it on the plate",
        "grab the black bowl that sits between the plate and the ramekin and put it on the plate",
        "the dark bowl in the middle of the ramekin and the dish should end up on top of the dish"),
    "pick up the black bowl next to the ramekin and place it on the plate": (
        "pick the black bowl next to the ramekin up and place it on the plate",
        "take the black bowl beside the ramekin and set it on the plate",
        "move the dark bowl adjacent to the small ramekin onto the dish"),
    "pick up the black bowl from table center and place it on the plate": (
        "pick up the black bowl from the center of the table and place it on the plate",
        "grab the black bowl in the middle of the table and put it on the plate",
        "lift the dark bowl sitting at the centre of the tabletop and lay it onto the dish"),
    "pick up the black bowl on the cookie box and place it on the plate": (
        "pick up the black bowl that is on the cookie box and place it on the plate",
        "take the black bowl off the cookie box and put it on the plate",
        "remove the dark bowl resting atop the biscuit carton and set it down on the dish"),
    "pick up the black bowl in the top drawer of the wooden cabinet and place it on the plate": (
        "pick up the black bowl in the wooden cabinet's top drawer and place it on the plate",
        "take the black bowl out of the top drawer of the wooden cabinet and put it on the plate",
        "retrieve the dark bowl stored in the uppermost drawer of the timber cupboard and set it on the dish"),
    "pick up the black bowl on the ramekin and place it on the plate": (
        "pick up the black bowl that is on the ramekin and place it on the plate",
        "take the black bowl off the ramekin and put it on the plate",
        "lift the dark bowl stacked on the small ramekin and move it onto the dish"),
    "pick up the black bowl next to the cookie box and place it on the plate": (
        "pick the black bowl next to the cookie box up and place it on the plate",
        "grab the black bowl beside the cookie box and set it on the plate",
        "move the dark bowl sitting alongside the biscuit carton onto the dish"),
    "pick up the black bowl on the stove and place it on the plate": (
        "pick up the black bowl that is on the stove and place it on the plate",
        "take the black bowl off the stove and put it on the plate",
        "lift the dark bowl from the cooktop and set it down on the dish"),
    "pick up the black bowl next to the plate and place it on the plate": (
        "pick the black bowl next to the plate up and place it on the plate",
        "grab the black bowl beside the plate and put it on the plate",
        "move the dark bowl that sits alongside the dish onto that dish"),
    "pick up the black bowl on the wooden cabinet and place it on the plate": (
        "pick up the black bowl that is on the wooden cabinet and place it on the plate",
        "take the black bowl off the top of the wooden cabinet and put it on the plate",
        "lift the dark bowl resting on the timber cupboard and set it down on the dish"),
}

_GROCERIES = {  # object suite: (the item in levels 1-2, the item in level 3, the level-3 verb)
    "alphabet soup": ("the can of alphabet soup", "move"), "cream cheese": ("the cream cheese package", "store"),
    "salad dressing": ("the bottle of salad dressing", "transfer"), "bbq sauce": ("the barbecue sauce", "drop"),
    "ketchup": ("the ketchup bottle", "load"), "tomato sauce": ("the can of tomato sauce", "move"),
    "butter": ("the butter pack", "stow"), "milk": ("the milk carton", "transfer"),
    "chocolate pudding": ("the chocolate pudding box", "drop"), "orange juice": ("the orange juice carton", "move"),
}
_OBJECT = {f"pick up the {item} and place it in the basket": (
    f"pick the {item} up and place it in the basket",
    f"grab the {item} and put it into the basket",
    f"{verb} {strong} into the hamper") for item, (strong, verb) in _GROCERIES.items()}

_GOAL = {
    "open the middle drawer of the cabinet": (
        "open the cabinet's middle drawer", "pull open the middle drawer of the cabinet",
        "slide out the second drawer of the cupboard"),
    "put the bowl on the stove": (
        "place the bowl on the stove", "set the bowl down on top of the stove", "move the bowl onto the cooktop"),
    "put the wine bottle on top of the cabinet": (
        "place the wine bottle on top of the cabinet", "set the wine bottle down on the top of the cabinet",
        "stand the bottle of wine on the cupboard's upper surface"),
    "open the top drawer and put the bowl inside": (
        "open the top drawer and place the bowl inside", "pull the top drawer open and put the bowl into it",
        "slide out the uppermost drawer, then store the bowl in it"),
    "put the bowl on top of the cabinet": (
        "place the bowl on top of the cabinet", "set the bowl down on the top of the cabinet",
        "move the bowl onto the cupboard's upper surface"),
    "push the plate to the front of the stove": (
        "push the plate to the stove's front", "slide the plate over to the front of the stove",
        "shove the dish until it sits before the cooktop"),
    "put the cream cheese in the bowl": (
        "place the cream cheese in the bowl", "drop the cream cheese into the bowl",
        "store the cream cheese package inside the bowl"),
    "turn on the stove": ("turn the stove on", "switch on the stove", "activate the cooktop by rotating its knob"),
    "put the bowl on the plate": (
        "place the bowl on the plate", "set the bowl down on top of the plate", "stack the bowl onto the dish"),
    "put the wine bottle on the rack": (
        "place the wine bottle on the rack", "set the wine bottle down on the rack",
        "stand the bottle of wine on the shelf rack"),
}

_LONG = {
    "put both the alphabet soup and the tomato sauce in the basket": (
        "put both the tomato sauce and the alphabet soup in the basket",
        "place the alphabet soup and the tomato sauce into the basket",
        "the can of alphabet soup and the can of tomato sauce both belong in the hamper"),
    "put both the cream cheese box and the butter in the basket": (
        "put both the butter and the cream cheese box in the basket",
        "place the cream cheese box and the butter into the basket",
        "load the cream cheese package and the butter pack into the hamper"),
    "turn on the stove and put the moka pot on it": (
        "turn the stove on and put the moka pot on it",
        "switch on the stove, then place the moka pot on top of it",
        "activate the cooktop and set the espresso maker on the burner"),
    "put the black bowl in the bottom drawer of the cabinet and close it": (
        "put the black bowl in the cabinet's bottom drawer and close it",
        "place the black bowl into the bottom drawer of the cabinet, then shut the drawer",
        "store the dark bowl in the lowest drawer of the cupboard and push it shut"),
    "put the white mug on the left plate and put the yellow and white mug on the right plate": (
        "put the yellow and white mug on the right plate and put the white mug on the left plate",
        "place the white mug onto the left plate and the yellow and white mug onto the right plate",
        "the plain white cup goes on the left dish, the yellow and white cup on the right dish"),
    "pick up the book and place it in the back compartment of the caddy": (
        "pick the book up and place it in the caddy's back compartment",
        "take the book and put it into the rear compartment of the caddy",
        "slot the black book into the rearmost section of the desk organizer"),
    "put the white mug on the plate and put the chocolate pudding to the right of the plate": (
        "put the chocolate pudding to the right of the plate and put the white mug on the plate",
        "place the white mug onto the plate and set the chocolate pudding on the plate's right side",
        "the white cup goes on the dish, and the chocolate pudding box goes just right of the dish"),
    "put both the alphabet soup and the cream cheese box in the basket": (
        "put both the cream cheese box and the alphabet soup in the basket",
        "place the alphabet soup and the cream cheese box into the basket",
        "load the can of alphabet soup and the cream cheese package into the hamper"),
    "put both moka pots on the stove": (
        "put the two moka pots on the stove", "place both of the moka pots onto the stove",
        "set the pair of espresso makers on the cooktop"),
    "put the yellow and white mug in the microwave and close it": (
        "put the yellow and white mug in the microwave and then close it",
        "place the yellow and white mug inside the microwave and shut its door",
        "load the yellow and white cup into the microwave oven and swing the door closed"),
}

_BRIDGE = {
    "put the carrot on the plate": (
        "place the carrot on the plate", "set the carrot down on top of the plate", "move the orange vegetable onto the dish"),
    "put the spoon on the towel": (
        "place the spoon on the towel", "set the spoon down on top of the towel", "lay the spoon onto the cloth"),
    "stack the green block on the yellow block": (
        "stack the green block on top of the yellow block", "place the green block onto the yellow block",
        "set the green cube atop the yellow cube"),
    "put the eggplant in the basket": (
        "place the eggplant in the basket", "drop the eggplant into the basket", "move the aubergine into the hamper"),
}

#: instruction -> (level-1, level-2, level-3 paraphrase), for every task of the four current LIBERO-style suites
#: and of ``DSD/Bridge-v0``.
PARAPHRASES: dict[str, tuple[str, str, str]] = {**_SPATIAL, **_OBJECT, **_GOAL, **_LONG, **_BRIDGE}


def paraphrase(instruction: str, level: int) -> str:
    """The ``language`` axis' level-``level`` (1-3) paraphrase of ``instruction`` (an error if it has none)."""
    if instruction not in PARAPHRASES:
        raise UnknownNameError(f"language perturbation: no paraphrases of the instruction {instruction!r}; expected "
                               "a task of the LIBERO-style suites (not the deprecated Long-v0) or of DSD/Bridge-v0")
    if isinstance(level, bool) or level not in (1, 2, 3):
        raise OutOfRangeError(f"language perturbation: expected a level in 1..3, received {level!r}")
    return PARAPHRASES[instruction][level - 1]
