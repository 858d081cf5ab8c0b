"""Argument checks shared by the env constructors (messages name what was received).

>>> check_int(64, "width", minimum=1)
64
>>> check_choice("square", "shape", ("triangle", "square"))
'square'
>>> check_bool(False, "instruction")
False
>>> check_int(0, "width", minimum=1)
Traceback (most recent call last):
...
dsd_bench.errors.OutOfRangeError: width: expected an integer >= 1, received 0
"""

from __future__ import annotations

import numbers

import numpy as _np

from dsd_bench.errors import (ArgumentTypeError, DSDBenchError, NonFiniteError, OutOfRangeError, ShapeError,
                              UnknownNameError)

__all__ = ["EpisodeOverError", "check_int", "check_positive", "check_choice", "check_bool"]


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


def check_bool(value, name: str) -> bool:
    import numpy as np

    if not isinstance(value, (bool, np.bool_)):
        raise ArgumentTypeError(f"{name}: expected True or False, received {type(value).__name__} {value!r}")
    return bool(value)


def init_state_option(options: dict | None, n_states: int, rng) -> int:
    """The ``init_state`` of ``reset(options=...)`` (``rng`` picks one when absent); no other option is accepted.

    >>> import numpy as np
    >>> init_state_option({"init_state": 3}, 25, np.random.default_rng(0))
    3
    """
    options = dict(options or {})
    index = options.pop("init_state", None)
    if options:
        raise UnknownNameError(f"reset: expected options among ['init_state'], received {sorted(options)}")
    if index is None:
        return int(rng.integers(n_states))
    if isinstance(index, bool) or not isinstance(index, numbers.Integral) or not 0 <= index < n_states:
        raise OutOfRangeError(f"init_state: expected an integer in 0..{n_states - 1}, received {index!r}")
    return int(index)


def check_delta_action(action, steps: int, max_steps: int):
    """A finite ``(7,)`` float64 delta-EEF action of an episode that has steps left, else the matching error.

    The errors come in this order: the shape, a non-finite value, then the episode's end.
    """
    a = _np.asarray(action, dtype=_np.float64)
    if a.shape != (7,):
        raise ShapeError(f"action: expected shape (7,) (dx, dy, dz, roll, pitch, yaw, g), received shape {a.shape}")
    total = sum(a.tolist())  # NaN or +-inf unless every value is finite (or the sum overflows: checked below)
    if total - total != 0.0 and not _np.isfinite(a).all():
        raise NonFiniteError(f"action: expected finite values, received {a.tolist()}")
    if steps >= max_steps:
        raise EpisodeOverError(f"step: the episode already has its {max_steps} steps (max_steps); call reset() first")
    return a


__all__ += ["init_state_option", "check_delta_action"]
