"""Optional dependencies of the served and distributed harness, imported only when used.

``dsd-bench serve`` and ``--policy ws://...`` need ``websockets`` and ``msgpack``
(``pip install 'dsd-bench[serve]'``); ``--backend ray`` needs ``ray``
(``pip install 'dsd-bench[ray]'``). A missing one raises
:class:`~dsd_bench.errors.MissingDependencyError` naming the extra to install
(``MissingExtraError`` is its old name here, an alias).

>>> require("json", "serve", "the policy server").__name__
'json'
>>> require("no_such_module_here", "ray", "--backend ray")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
dsd_bench.errors.MissingDependencyError: --backend ray needs the 'no_such_module_here' package: pip install 'dsd-bench[ray]' (...)
"""

from __future__ import annotations

import importlib

from dsd_bench.errors import MissingDependencyError

__all__ = ["MissingExtraError", "require"]

MissingExtraError = MissingDependencyError
"""the old name of :class:`~dsd_bench.errors.MissingDependencyError` (an alias: ``except`` and imports keep working)"""


def require(module: str, extra: str, what: str):
    """``import module``, or :class:`~dsd_bench.errors.MissingDependencyError` saying that ``what`` needs the ``extra``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError.needs(what, f"the {module.split('.')[0]!r} package", extra,
                                           detail=str(exc)) from None
