"""Argument checks shared by the env constructors (messages name what was received).

>>> check_int(64, "width", minimum=1)
64
>>> check_choice("square", "shape", ("triangle", "square"))
'square'
>>> check_int(0, "width", minimum=1)
Traceback (most recent call last):
...
dsd_bench.errors.OutOfRangeError: width: expected an integer >= 1, received 0
"""

from __future__ import annotations

import numbers

from dsd_bench.errors import ArgumentTypeError, DSDBenchError, OutOfRangeError, UnknownNameError

__all__ = ["EpisodeOverError", "check_int", "check_positive", "check_choice"]


class EpisodeOverError(DSDBenchError, RuntimeError):
    """``step()`` was called on an episode that cannot go on (call ``reset()``)."""


def check_int(value, name: str, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ArgumentTypeError(f"{name}: expected an integer, received {type(value).__name__} {value!r}")
    if minimum is not None and value < minimum:
        raise OutOfRangeError(f"{name}: expected an integer >= {minimum}, received {value}")
    return int(value)


def check_positive(value, name: str, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ArgumentTypeError(f"{name}: expected a number, received {type(value).__name__} {value!r}")
    if not (value >= 0 if allow_zero else value > 0) or value != value or value == float("inf"):
        bound = ">= 0" if allow_zero else "> 0"
        raise OutOfRangeError(f"{name}: expected a finite number {bound}, received {value}")
    return float(value)


def check_choice(value, name: str, choices) -> str:
    if value not in choices:
        raise UnknownNameError(f"{name}: expected one of {list(choices)}, received {value!r}")
    return value
