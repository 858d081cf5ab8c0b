"""Aliases for public names that moved: they keep working for one release with a ``DeprecationWarning``.

>>> import warnings
>>> __getattr__ = moved_to("dsd_bench.experts.tracker", ["PathTracer"], old="dsd_bench.demos.tracker")
>>> with warnings.catch_warnings(record=True) as caught:
...     warnings.simplefilter("always")
...     cls = __getattr__("PathTracer")
>>> cls.__module__, "dsd_bench.experts.tracker.PathTracer" in str(caught[0].message)
('dsd_bench.experts.tracker', True)
"""

from __future__ import annotations

import importlib
import warnings


def moved_to(new: str, names, *, old: str):
    """A module ``__getattr__`` for ``old`` that forwards ``names`` to module ``new`` with a warning."""
    names = frozenset(names)

    def __getattr__(name):
        if name in names:
            warnings.warn(f"{old}.{name} moved to {new}.{name}; import it from there (this alias is removed in "
                          "the next release)", DeprecationWarning, stacklevel=2)
            return getattr(importlib.import_module(new), name)
        raise AttributeError(f"module {old!r} has no attribute {name!r}")

    return __getattr__
