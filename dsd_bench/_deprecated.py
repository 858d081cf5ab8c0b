"""Aliases for public names that moved, and the deprecation warnings they raise until dsd-bench 0.2.0.

Every deprecated name, env id and call form warns with the version that removes it,
:data:`REMOVED_IN` (see ``tests/test_deprecated.py``, which lists every shim):

>>> import warnings
>>> __getattr__ = moved_to("dsd_bench.experts.tracker", ["PathTracer"], old="dsd_bench.demos.tracker")
>>> with warnings.catch_warnings(record=True) as caught:
...     warnings.simplefilter("always")
...     cls = __getattr__("PathTracer")
>>> cls.__module__
'dsd_bench.experts.tracker'
>>> print(caught[0].message)
dsd_bench.demos.tracker.PathTracer moved to dsd_bench.experts.tracker.PathTracer; import it from there (this alias is removed in dsd-bench 0.2.0)
"""

from __future__ import annotations

import importlib
import warnings

__all__ = ["REMOVED_IN", "removal", "moved_to"]

REMOVED_IN = "0.2.0"
"""the dsd-bench release that removes the deprecated names, env ids and call forms"""


def removal(removed_in: str = REMOVED_IN) -> str:
    """``"removed in dsd-bench <version>"``, the phrase every deprecation message carries."""
    return f"removed in dsd-bench {removed_in}"


def moved_to(new: str, names, *, old: str, removed_in: str = REMOVED_IN):
    """A module ``__getattr__`` for ``old`` that forwards ``names`` to module ``new`` with a warning that names
    the release removing the alias (``removed_in``, default :data:`REMOVED_IN`)."""
    names = frozenset(names)

    def __getattr__(name):
        if name in names:
            warnings.warn(f"{old}.{name} moved to {new}.{name}; import it from there (this alias is "
                          f"{removal(removed_in)})", DeprecationWarning, stacklevel=2)
            return getattr(importlib.import_module(new), name)
        raise AttributeError(f"module {old!r} has no attribute {name!r}")

    return __getattr__
