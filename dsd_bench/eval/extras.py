"""Optional dependencies of the served and distributed harness, imported only when used.

``dsd-bench serve`` and ``--policy ws://...`` need ``websockets`` and ``msgpack``
(``pip install 'dsd-bench[serve]'``); ``--backend ray`` needs ``ray``
(``pip install 'dsd-bench[ray]'``). A missing one raises :class:`MissingExtraError`
naming the extra to install.

>>> require("json", "serve", "the policy server").__name__
'json'
>>> require("no_such_module_here", "ray", "--backend ray")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
dsd_bench.eval.extras.MissingExtraError: --backend ray needs the 'no_such_module_here' package, ...: pip install 'dsd-bench[ray]' ...
"""

from __future__ import annotations

import importlib

from dsd_bench.errors import DSDBenchError

__all__ = ["MissingExtraError", "require"]


class MissingExtraError(DSDBenchError, ImportError):
    """An optional dependency is not installed; the message names the extra that installs it."""


def require(module: str, extra: str, what: str):
    """``import module``, or :class:`MissingExtraError` saying that ``what`` needs the ``extra``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(f"{what} needs the {module.split('.')[0]!r} package, which is not installed: "
                                f"pip install 'dsd-bench[{extra}]' ({exc})") from None
