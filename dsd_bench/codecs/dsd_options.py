"""DSD codec options: what a still step's direction is, and how DSD-BEAST bounds its direction control points.

Both are recorded: a DSD codec name carries them in brackets (``DSD-BEAST[hold,fitdir]``), and the codec JSON's
``options`` holds the values that differ from the defaults (a codec built without them writes the same JSON as
before they existed). The defaults are the paper's conventions and this package's earlier behaviour.

* ``null_direction`` (every DSD codec): the direction a *still* step (scale exactly 0) gets before the tokenizer
  sees the chunk.

  - ``"e3"`` (default; the paper's Eq. 3-4): ``(0, 0, 1)``.
  - ``"hold"`` (name option ``hold``): the direction of the nearest step of the same chunk whose scale is not 0
    (the earlier one on a tie); ``e3`` when no step of the chunk moves. A still step's direction does not change
    the action it represents, so this changes no decoded action of an exactly coded chunk; it only spares a
    tokenizer that smooths over time (BEAST, FAST, the learned ones) a jump to ``e3`` and back between two moving
    steps (a downward motion that pauses goes ``(0, 0, -1) -> (0, 0, 1) -> (0, 0, -1)`` under ``e3``).

* ``direction_bounds`` (DSD-BEAST only): the quantization bounds of the direction channels' control points.

  - ``"fixed"`` (default): ``[-1, 1]``, the range of a unit vector's components. A least-squares B-spline
    overshoots the values it fits wherever a direction turns inside a chunk, so control points leave that range
    and clip (on LIBERO-style Long demos one direction control point in five), which bends the whole curve.
  - ``"fitted"`` (name option ``fitdir``): min and max of the training chunks' control points, per control point,
    as BEAST fits every other channel.

>>> parse_dsd_options("hold,fitdir"), dsd_options_label({"null_direction": "hold"})
({'null_direction': 'hold', 'direction_bounds': 'fitted'}, '[hold]')
>>> import numpy as np
>>> nearest_moving(np.array([[False, True, True, False, True, True]]))
array([[1, 1, 2, 2, 4, 5]])
"""

from __future__ import annotations

import numpy as np

from dsd_bench.errors import ArgumentTypeError, UnknownNameError

__all__ = ["DSD_OPTIONS", "DSD_DEFAULTS", "NAME_FLAGS", "parse_dsd_options", "dsd_options_label",
           "check_dsd_options", "nearest_moving", "hold_still_directions"]

#: Each DSD option's allowed values, the default first.
DSD_OPTIONS = {"null_direction": ("e3", "hold"), "direction_bounds": ("fixed", "fitted")}
#: The defaults (the paper's conventions, and every codec written before these options existed).
DSD_DEFAULTS = {k: v[0] for k, v in DSD_OPTIONS.items()}
#: Name flag -> (option, value), in the order a canonical name lists them.
NAME_FLAGS = {"hold": ("null_direction", "hold"), "fitdir": ("direction_bounds", "fitted")}


def parse_dsd_options(text: str) -> dict:
    """The DSD options a name's bracket text names: comma-separated flags of :data:`NAME_FLAGS`, each once.

    Raises :class:`~dsd_bench.errors.UnknownNameError` for another flag or a repeated one.

    >>> parse_dsd_options("fitdir")
    {'direction_bounds': 'fitted'}
    """
    flags = [f.strip() for f in str(text).split(",")]
    unknown = [f for f in flags if f not in NAME_FLAGS]
    if unknown or len(set(flags)) != len(flags):
        raise UnknownNameError(f"DSD options: expected distinct flags among {sorted(NAME_FLAGS)} separated by "
                               f"commas, received {text!r}")
    return dict(NAME_FLAGS[f] for f in sorted(flags, key=list(NAME_FLAGS).index))


def dsd_options_label(options: dict) -> str:
    """The name suffix of ``options`` (``""`` when every option is its default).

    >>> dsd_options_label({}), dsd_options_label({"direction_bounds": "fitted", "null_direction": "hold"})
    ('', '[hold,fitdir]')
    """
    flags = [f for f, (k, v) in NAME_FLAGS.items() if options.get(k, DSD_DEFAULTS[k]) == v]
    return f"[{','.join(flags)}]" if flags else ""


def check_dsd_options(options: dict, *, dsd: bool, beast: bool, base: str) -> dict:
    """``options`` (``None`` values dropped) checked; returns only the non-default ones (what the JSON records).

    ``dsd``: whether the codec is a DSD one (a raw codec takes none); ``beast``: whether its tokenizer is
    BEAST's (``direction_bounds`` needs control points). Raises :class:`~dsd_bench.errors.ArgumentTypeError`.

    >>> check_dsd_options({"null_direction": "hold", "direction_bounds": "fixed"}, dsd=True, beast=True, base="X")
    {'null_direction': 'hold'}
    """
    given = {k: v for k, v in options.items() if v is not None}
    if given and not dsd:
        raise ArgumentTypeError(f"{base}: {sorted(given)} are options of the DSD codecs (directions and scales); "
                                f"a raw codec takes none")
    for k, v in given.items():
        if v not in DSD_OPTIONS[k]:
            raise ArgumentTypeError(f"{k}: expected one of {list(DSD_OPTIONS[k])}, received {v!r}")
    if given.get("direction_bounds", "fixed") != "fixed" and not beast:
        raise ArgumentTypeError(f"direction_bounds: only DSD-BEAST quantizes direction control points; "
                                f"{base} takes the default 'fixed', received {given['direction_bounds']!r}")
    return {k: v for k, v in given.items() if v != DSD_DEFAULTS[k]}


def nearest_moving(moving) -> np.ndarray:
    """For every step of ``moving`` ``(..., T)`` (bool), the index of the nearest moving step (the earlier on a
    tie; the step itself when it moves); ``-1`` where no step of that row moves.

    >>> nearest_moving(np.array([[False, False], [True, False]]))
    array([[-1, -1],
           [ 0,  0]])
    """
    m = np.asarray(moving, bool)
    if m.ndim < 1:
        raise ArgumentTypeError(f"moving: expected a (..., T) boolean array, received shape {m.shape}")
    t_len = m.shape[-1]
    t = np.arange(t_len)
    prev = np.maximum.accumulate(np.where(m, t, -1), axis=-1)
    nxt = np.flip(np.minimum.accumulate(np.flip(np.where(m, t, t_len), -1), axis=-1), -1)
    take_prev = (prev >= 0) & ((nxt >= t_len) | (t - prev <= nxt - t))
    out = np.where(take_prev, prev, nxt)
    return np.where(out >= t_len, -1, out)


def hold_still_directions(chunk, groups, still) -> np.ndarray:
    """``null_direction="hold"`` on DSD chunks ``(..., T, D)`` (a copy).

    ``groups``: ``[(scale channel, [3 direction channels]), ...]``; ``still`` ``(..., T, len(groups))``: whether
    step ``t`` of group ``j`` is still. A still step takes the direction of the nearest step of its chunk that is
    not (:func:`nearest_moving`); a chunk where no step of the group moves keeps its directions.

    >>> y = np.zeros((1, 3, 4)); y[0, :, 1:] = [[0, 0, -1], [0, 0, 1], [0, 0, -1]]
    >>> hold_still_directions(y, [(0, [1, 2, 3])], np.array([[[False], [True], [False]]]))[0, :, 3]
    array([-1., -1., -1.])
    """
    y = np.array(chunk, dtype=np.float64)
    still = np.asarray(still, bool)
    if y.ndim < 2 or still.shape != y.shape[:-1] + (len(groups),):
        raise ArgumentTypeError(f"still: expected a boolean array of shape {y.shape[:-1] + (len(groups),)} (one "
                                f"column per direction group of the chunks {y.shape}), received shape {still.shape}")
    for j, (_, dirs) in enumerate(groups):
        src = nearest_moving(~still[..., j])
        fill = still[..., j] & (src >= 0)
        if not fill.any():
            continue
        held = np.take_along_axis(y[..., dirs], np.maximum(src, 0)[..., None], axis=-2)
        sub = y[..., dirs]
        sub[fill] = held[fill]
        y[..., dirs] = sub
    return y
