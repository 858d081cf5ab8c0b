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
import importlib.abc
import importlib.util
import sys
import warnings

__all__ = ["REMOVED_IN", "removal", "moved_to", "MOVED_MODULES", "install_module_aliases"]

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


MOVED_MODULES = {
    **{f"dsd_bench.eval.{m}": f"dsd_bench.harness.{m}" for m in (
        "config", "run_config", "runner", "workers", "process_backend", "ray_backend", "records", "shards",
        "summary", "policies", "extras", "lighttrack")},
    **{f"dsd_bench.eval.{m}": f"dsd_bench.serving.{m}" for m in ("serve", "remote", "wire")},
    **{f"dsd_bench.eval.{m}": f"dsd_bench.analysis.{m}" for m in ("report", "plots", "replay")},
    "dsd_bench.eval.stats": "dsd_bench.metrics.stats",
    "dsd_bench.eval.suites": "dsd_bench.suites.suite",
    "dsd_bench.eval.builtin_suites": "dsd_bench.suites.builtin",
    "dsd_bench.eval.lighttrack_scorer": "dsd_bench.suites.lighttrack_scorer",
    **{f"dsd_bench.baselines.{m}": f"dsd_bench.baselines.vla.{m}" for m in (
        "model", "train", "config", "checkpoints", "samples", "suite_samples", "libero_samples", "mixture_samples")},
    **{f"dsd_bench.baselines.rl_{m}": f"dsd_bench.baselines.rl.{m}" for m in ("env", "plots", "policy")},
    **{f"dsd_bench.cli_{m}": f"dsd_bench.cli.{m}" for m in (
        "analyze", "common", "demos", "merge", "report", "rl", "run", "serve", "study", "train")},
    "dsd_bench.cli_registry": "dsd_bench.cli.listings",
    "dsd_bench.studies.lighttrack_v1": "dsd_bench.studies.archive.lighttrack_v1",
}
"""modules moved by the split into rooms by purpose (0.1.0): old dotted name -> new one. ``dsd_bench.eval`` itself,
whose modules went to :mod:`dsd_bench.harness`, :mod:`dsd_bench.serving`, :mod:`dsd_bench.analysis` and
:mod:`dsd_bench.suites`, stays importable as an empty package of these aliases until :data:`REMOVED_IN`"""

_OLD_PACKAGES = {"dsd_bench.eval": "dsd_bench.harness, dsd_bench.serving, dsd_bench.analysis and dsd_bench.suites"}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports an old module name as its new module (the same object, so classes and state are shared) and warns."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED_MODULES or fullname in _OLD_PACKAGES:
            return importlib.util.spec_from_loader(fullname, self, is_package=fullname in _OLD_PACKAGES)
        return None

    def create_module(self, spec):
        return None

    def exec_module(self, module):
        name = module.__name__
        if name in _OLD_PACKAGES:
            module.__doc__ = f"Moved to {_OLD_PACKAGES[name]} (this alias is {removal()})."
            return
        new = MOVED_MODULES[name]
        warnings.warn(f"module {name} moved to {new}; import it from there (this alias is {removal()})",
                      DeprecationWarning, stacklevel=2)
        sys.modules[name] = importlib.import_module(new)


def install_module_aliases() -> None:
    """Make every old name of :data:`MOVED_MODULES` importable (done once by ``import dsd_bench``).

    >>> import sys, warnings, dsd_bench
    >>> _ = sys.modules.pop("dsd_bench.eval.runner", None)   # warn again, as on a first import
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     from dsd_bench.eval.runner import run
    >>> run.__module__, "removed in dsd-bench 0.2.0" in str(caught[0].message)
    ('dsd_bench.harness.runner', True)
    """
    if not any(isinstance(finder, _MovedModules) for finder in sys.meta_path):
        sys.meta_path.append(_MovedModules())
