"""Codec names: one raw and one DSD name per registered tokenizer, the raw-bounds options a name may carry,
and their parsing.

Every tokenizer registered as ``NAME`` (:mod:`dsd_bench.tokenizers.registry`: the built-ins BIN, BEAST, FAST,
FSQ, VQ and any plugin) gives the base names ``NAME`` and ``DSD-NAME`` (:func:`codec_names`;
:data:`CODEC_NAMES` holds the built-ins' ten). A name is a base name, optionally followed by raw bounds in
brackets: ``BIN``, ``BIN[minmax]``, ``BIN[q999]``, ``BIN[q0.05-0.95]`` (see :mod:`dsd_bench.codecs`). DSD codecs
take no bounds; their brackets hold the DSD options instead (:mod:`dsd_bench.codecs.dsd_options`):
``DSD-BIN[hold]``, ``DSD-BEAST[hold,fitdir]``.

>>> canonical_codec_name("BIN[q0.01-0.99]"), canonical_codec_name("FAST[q0.001-0.999]")
('BIN', 'FAST[q999]')
>>> canonical_codec_name("DSD-BEAST[fitdir,hold]")
'DSD-BEAST[hold,fitdir]'
>>> codec_names()[:4]
['BIN', 'DSD-BIN', 'BEAST', 'DSD-BEAST']
"""

from __future__ import annotations

import argparse

import numpy as np

from dsd_bench.actions.normalizers import BOUNDS_Q99, check_bounds
from dsd_bench.codecs.dsd_options import NAME_FLAGS, dsd_options_label, parse_dsd_options
from dsd_bench.errors import DSDBenchError, UnknownNameError
from dsd_bench.tokenizers.registry import BUILTIN_TOKENIZERS, tokenizer_names

__all__ = ["CODEC_NAMES", "NAMED_BOUNDS", "codec_names", "tokenizer_of", "parse_bounds", "bounds_label",
           "parse_codec_name", "is_codec_name", "canonical_codec_name", "codec_name_arg"]

DSD_PREFIX = "DSD-"
#: The built-in tokenizers' codec names (the ten that ship); :func:`codec_names` adds the registered plugins'.
CODEC_NAMES = tuple(n for t in BUILTIN_TOKENIZERS for n in (t, DSD_PREFIX + t))
NAMED_BOUNDS = {"q99": BOUNDS_Q99, "q999": (0.001, 0.999), "minmax": (0.0, 1.0)}


def codec_names() -> list[str]:
    """Every codec base name: ``NAME`` and ``DSD-NAME`` per registered tokenizer, the built-ins first."""
    return [n for t in tokenizer_names() for n in (t, DSD_PREFIX + t)]


def tokenizer_of(base: str) -> str:
    """The tokenizer name of a codec base name: ``"DSD-BIN"`` -> ``"BIN"``.

    >>> tokenizer_of("DSD-FAST"), tokenizer_of("VQ")
    ('FAST', 'VQ')
    """
    return base[len(DSD_PREFIX):] if base.startswith(DSD_PREFIX) else base


def name_syntax() -> str:
    """How a codec name is spelled, for error messages."""
    return (f"one of {', '.join(codec_names())}, raw ones optionally with bounds in brackets: NAME[minmax], "
            "NAME[q99], NAME[q999] or NAME[q<q_lo>-<q_hi>], e.g. BIN[minmax], FAST[q0.05-0.95] "
            f"(DSD codecs take no bounds, only the DSD options {', '.join(NAME_FLAGS)}: DSD-BEAST[hold,fitdir])")


def parse_bounds(spec) -> tuple[float, float]:
    """A named option (``"minmax"``), ``"q<lo>-<hi>"`` or a pair -> checked ``(q_lo, q_hi)``.

    >>> parse_bounds("minmax"), parse_bounds("q0.05-0.95")
    ((0.0, 1.0), (0.05, 0.95))
    """
    if isinstance(spec, str):
        if spec in NAMED_BOUNDS:
            return NAMED_BOUNDS[spec]
        lo, sep, hi = spec[1:].partition("-")
        try:
            if not (spec.startswith("q") and sep):
                raise ValueError
            spec = (float(lo), float(hi))
        except ValueError:
            raise UnknownNameError(f"bounds: expected one of {sorted(NAMED_BOUNDS)} or 'q<q_lo>-<q_hi>' "
                                   f"(e.g. 'q0.05-0.95'), received {spec!r}") from None
    return check_bounds(spec)


def bounds_label(bounds: tuple[float, float]) -> str:
    """The name suffix of ``bounds``: ``""`` (default), ``"[minmax]"``, ``"[q999]"`` or ``"[q0.05-0.95]"``.

    >>> bounds_label((0.01, 0.99)), bounds_label((0.0, 1.0)), bounds_label((0.05, 0.95))
    ('', '[minmax]', '[q0.05-0.95]')
    """
    if bounds == BOUNDS_Q99:
        return ""
    label = next((k for k, v in NAMED_BOUNDS.items() if v == bounds), None)
    return f"[{label or 'q' + '-'.join(np.format_float_positional(q, trim='-') for q in bounds)}]"


def parse_codec_name(name: str) -> tuple[str, dict]:
    """Split a codec name into its base name (one of :func:`codec_names`) and the options it names.

    Raises :class:`~dsd_bench.errors.UnknownNameError` for an unknown name or
    option (and bounds on a DSD codec), :class:`~dsd_bench.errors.OutOfRangeError`
    for bounds outside ``0 <= q_lo < q_hi <= 1``.

    >>> parse_codec_name("BIN")
    ('BIN', {})
    >>> parse_codec_name("FAST[q0.05-0.95]")
    ('FAST', {'bounds': (0.05, 0.95)})
    >>> parse_codec_name("DSD-BIN[hold]")
    ('DSD-BIN', {'null_direction': 'hold'})
    """
    if not isinstance(name, str):
        raise UnknownNameError(f"codec name: expected a string such as 'BIN' or 'BIN[minmax]', "
                               f"received {type(name).__name__}")
    base, sep, option = name.partition("[")
    names = codec_names()
    if base not in names or (sep and not option.endswith("]")):
        raise UnknownNameError(f"codec name: expected one of {tuple(names)}, raw ones optionally with bounds "
                               f"such as 'BIN[minmax]', received {name!r}")
    if not sep:
        return base, {}
    if base.startswith(DSD_PREFIX):
        try:
            return base, parse_dsd_options(option[:-1])
        except DSDBenchError:
            raise UnknownNameError(f"codec name: DSD codecs take no bounds (see dsd_bench.codecs), only the DSD "
                                   f"options {', '.join(NAME_FLAGS)} such as {base + '[hold]'!r} "
                                   f"(dsd_bench.codecs.dsd_options); expected {base!r}, received {name!r}") from None
    return base, {"bounds": parse_bounds(option[:-1])}


def is_codec_name(name) -> bool:
    """Whether :func:`~dsd_bench.codecs.make_codec` accepts ``name`` (``"BIN"``, ``"BIN[minmax]"``, ...).

    >>> is_codec_name("BIN[q999]"), is_codec_name("DSD-BIN[minmax]"), is_codec_name("BINS")
    (True, False, False)
    """
    try:
        parse_codec_name(name)
    except DSDBenchError:
        return False
    return True


def canonical_codec_name(name: str) -> str:
    """The name :attr:`Codec.name <dsd_bench.codecs.Codec.name>` gives the codec ``name`` builds.

    The default bounds drop out, named ones get their key: ``"BIN[q99]"`` -> ``"BIN"``,
    ``"BIN[q0-1]"`` -> ``"BIN[minmax]"``. Raises like :func:`parse_codec_name`.

    >>> canonical_codec_name("BIN[q99]"), canonical_codec_name("BIN[q0-1]"), canonical_codec_name("DSD-FAST")
    ('BIN', 'BIN[minmax]', 'DSD-FAST')
    """
    base, options = parse_codec_name(name)
    if base.startswith(DSD_PREFIX):
        return base + dsd_options_label(options)
    return base + (bounds_label(options["bounds"]) if "bounds" in options else "")


def codec_name_arg(text: str) -> str:
    """argparse ``type=`` for a codec name: returns the canonical name (:func:`canonical_codec_name`).

    An invalid name raises :class:`argparse.ArgumentTypeError`, which argparse
    prints as the usage error; the message lists the base names and the bracket
    syntax (and, for a known base name, what is wrong with its bounds).

    >>> codec_name_arg("BIN[minmax]"), codec_name_arg("BIN[q99]")
    ('BIN[minmax]', 'BIN')
    >>> codec_name_arg("FOO")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: invalid codec name 'FOO': expected one of BIN, DSD-BIN, ..., raw ones ...
    """
    try:
        return canonical_codec_name(text)
    except DSDBenchError as exc:
        known_base = isinstance(text, str) and text.partition("[")[0] in codec_names()
        why = f" ({exc})" if known_base else ""
        raise argparse.ArgumentTypeError(f"invalid codec name {text!r}{why}: expected {name_syntax()}") from None
