"""Registries that packages fill from outside: one small mechanism for tokenizers, suites, studies and
checkpoint formats (internal, base layer).

A :class:`Registry` maps names to objects. It is filled two ways, and the built-ins use them too, so nothing is
special: in-process with :meth:`Registry.register` (``register_tokenizer``, ``register_suite``, ... are thin
wrappers), and by installed packages through an entry-point group (``[project.entry-points."dsd_bench.suites"]``
in their ``pyproject.toml``, ``NAME = "module:object"``), loaded on first use of the name. An in-process
registration wins over an entry point of the same name; two entry points of one name in one group are refused.
Every entry remembers where it came from (:meth:`Registry.origins`: the distribution and version, or
``"registered in process"``), which ``dsd-bench codecs`` and ``dsd-bench suites`` print. ``builtins``
(``{name: "module:object"}``, what dsd-bench's own ``pyproject.toml`` declares) stand in for entry points that no
installed metadata declares, so a source checkout on ``PYTHONPATH`` finds the built-ins too.

>>> reg = Registry("dsd_bench.examples", "example")
>>> reg.register("double", lambda x: 2 * x)
>>> reg.get("double")(21), reg.names()
(42, ['double'])
>>> reg.get("triple")
Traceback (most recent call last):
...
dsd_bench.errors.UnknownNameError: example 'triple': expected one of ['double'] (registered in process or through the 'dsd_bench.examples' entry-point group)
"""

from __future__ import annotations

import sys
from importlib.metadata import EntryPoint, entry_points

from dsd_bench.errors import ArgumentTypeError, DSDBenchError, UnknownNameError

__all__ = ["Registry", "RegistryError", "IN_PROCESS", "SOURCE_CHECKOUT"]

IN_PROCESS = "registered in process"
SOURCE_CHECKOUT = "dsd-bench built-in, no installed metadata"


class RegistryError(DSDBenchError, ValueError):
    """An entry point that cannot be loaded, a name given twice, or an object that fails the registry's check."""


class Registry:
    """Names -> objects of one kind (``kind``, for messages), filled in process and from entry-point ``group``.

    ``check(name, obj)`` (optional) validates an object when it is registered or first loaded, raising a
    :class:`~dsd_bench.errors.DSDBenchError` that names what was expected.
    """

    def __init__(self, group: str, kind: str, check=None, builtins: dict[str, str] | None = None):
        self.group, self.kind, self._check = group, kind, check
        self.builtins = dict(builtins or {})
        self._registered: dict[str, object] = {}
        self._loaded: dict[str, object] = {}
        self._scan: tuple | None = None

    def register(self, name: str, obj, *, replace: bool = False) -> None:
        """Register ``obj`` as ``name`` in this process (``replace=True`` to overwrite an earlier registration)."""
        if not isinstance(name, str) or not name.strip() or name != name.strip():
            raise ArgumentTypeError(f"{self.kind} name: expected a non-empty string without surrounding spaces, "
                                    f"received {name!r}")
        if name in self._registered and not replace:
            raise RegistryError(f"{self.kind} {name!r} is already registered ({self._registered[name]!r}); pass "
                                "replace=True to overwrite it")
        if self._check is not None:
            self._check(name, obj)
        self._registered[name] = obj

    def unregister(self, name: str) -> None:
        """Forget an in-process registration (tests, notebooks); entry points stay."""
        self._registered.pop(name, None)

    def _entry_points(self) -> dict:
        # scanning the installed distributions costs milliseconds; they change only when sys.path does (or a
        # package is installed into it: Registry.refresh())
        key = tuple(sys.path)
        if self._scan is None or self._scan[0] != key:
            self._scan = (key, self._scan_entry_points())
        return self._scan[1]

    def refresh(self) -> None:
        """Forget the cached entry points (after installing a plugin into a running process)."""
        self._scan = None

    def _scan_entry_points(self) -> dict:
        found: dict = {}
        for ep in entry_points(group=self.group):
            if ep.name in found and found[ep.name].value != ep.value:
                raise RegistryError(f"{self.kind} {ep.name!r} is declared twice in the {self.group!r} entry-point "
                                    f"group: {found[ep.name].value!r} and {ep.value!r} (uninstall one)")
            found[ep.name] = ep
        for name, value in self.builtins.items():   # a source checkout without installed metadata
            found.setdefault(name, EntryPoint(name, value, self.group))
        return found

    def names(self) -> list[str]:
        """Every known name, sorted: in-process registrations and entry points (not loaded)."""
        return sorted({*self._registered, *self._entry_points()})

    def __contains__(self, name) -> bool:
        return isinstance(name, str) and (name in self._registered or name in self._entry_points())

    def get(self, name: str):
        """The object registered as ``name``, loading its entry point on first use."""
        if name in self._registered:
            return self._registered[name]
        if name in self._loaded:
            return self._loaded[name]
        ep = self._entry_points().get(name) if isinstance(name, str) else None
        if ep is None:
            raise UnknownNameError(f"{self.kind} {name!r}: expected one of {self.names()} (registered in process "
                                   f"or through the {self.group!r} entry-point group)")
        try:
            obj = ep.load()
        except Exception as exc:   # an installed plugin that fails to import: name it, do not crash elsewhere
            raise RegistryError(f"{self.kind} {name!r}: its entry point {ep.value!r} (from "
                                f"{_distribution(ep)}) cannot be loaded: {type(exc).__name__}: {exc}") from exc
        if self._check is not None:
            self._check(name, obj)
        self._loaded[name] = obj
        return obj

    def origins(self) -> dict[str, str]:
        """``{name: where it came from}``: ``"DIST VERSION (module:object)"`` for an entry point, else
        :data:`IN_PROCESS`."""
        eps = self._entry_points()
        return {name: IN_PROCESS if name in self._registered else f"{_distribution(eps[name])} ({eps[name].value})"
                for name in self.names()}


def _distribution(ep) -> str:
    dist = getattr(ep, "dist", None)
    return f"{dist.metadata['Name']} {dist.version}" if dist is not None else SOURCE_CHECKOUT
