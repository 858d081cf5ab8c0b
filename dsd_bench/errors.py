"""The package's exception types.

Every error dsd-bench raises on bad input derives from :class:`DSDBenchError`
and from the matching builtin (``ValueError``, ``TypeError``, ...), so both
``except dsd_bench.errors.ShapeError`` and ``except ValueError`` work. Messages
name the argument, what was received and what was expected.
"""

from __future__ import annotations


class DSDBenchError(Exception):
    """Base class of every error raised by dsd-bench."""


class ShapeError(DSDBenchError, ValueError):
    """An array has the wrong shape or last dimension."""


class NonFiniteError(DSDBenchError, ValueError):
    """An array holds NaN or infinite values."""


class LayoutError(DSDBenchError, ValueError):
    """An :class:`~dsd_bench.actions.ActionLayout` is malformed or does not match an array."""


class StatisticsError(DSDBenchError, ValueError):
    """Dataset statistics are malformed, missing, or for the wrong dimension."""


class TokenError(DSDBenchError, ValueError):
    """Tokens lie outside the vocabulary or have the wrong length."""


class DecodeError(TokenError):
    """A token sequence cannot be decoded into an action chunk."""


class WeightsError(DSDBenchError, ValueError):
    """Learned weights (a safetensors buffer, a tokenizer's tensors) are malformed or do not match their config."""


class NotFittedError(DSDBenchError, RuntimeError):
    """A tokenizer, codec or normalizer was used before ``fit``."""


class UnknownNameError(DSDBenchError, ValueError):
    """A name (codec, suite, policy, dataset) is not one of the known ones."""


class ArgumentTypeError(DSDBenchError, TypeError):
    """An argument has the wrong type."""


class AdapterError(DSDBenchError, ValueError):
    """No action adapter describes an env's native action convention, or an adapter is malformed."""


class OutOfRangeError(DSDBenchError, ValueError):
    """A number lies outside the range where it has a meaning (a count below its minimum, a threshold past its cutoff)."""


class UsageError(DSDBenchError, ValueError):
    """A command-line argument that does not fit the others, or names a path of the wrong kind."""


class DirectoryBusyError(DSDBenchError, RuntimeError):
    """Another process is writing to the same output directory (it holds the directory's ``.lock``)."""


class MissingDependencyError(DSDBenchError, ImportError):
    """An optional dependency (an extra of the package) is not installed; the message names the extra.

    Every missing optional dependency raises it (torch, Stable-Baselines3, ray,
    websockets/msgpack, LIBERO), so ``except MissingDependencyError`` and
    ``except ImportError`` catch them all. Build the message with :meth:`needs`:

    >>> raise MissingDependencyError.needs("--backend ray", "ray", "ray", detail="No module named 'ray'")
    Traceback (most recent call last):
    ...
    dsd_bench.errors.MissingDependencyError: --backend ray needs ray: pip install 'dsd-bench[ray]' (No module named 'ray')
    """

    @classmethod
    def needs(cls, what: str, package: str, extra: str, *, detail: str | None = None) -> "MissingDependencyError":
        """The error "``what`` needs ``package``: pip install 'dsd-bench[``extra``]'" (then ``(detail)``)."""
        message = f"{what} needs {package}: pip install 'dsd-bench[{extra}]'"
        return cls(message if detail is None else f"{message} ({detail})")


def caused_by_ctrl_c(exc: BaseException) -> bool:
    """Whether ``exc`` is Ctrl-C: a ``KeyboardInterrupt``, or an error chained from one (its ``__cause__`` or
    ``__context__``). A compiled extension can turn the interrupt into another error: numba reports a
    ``KeyboardInterrupt`` raised in a jitted call's Python callback as ``SystemError: CPUDispatcher(...)
    returned a result with an exception set``, raised from it.

    >>> try:
    ...     try:
    ...         raise KeyboardInterrupt
    ...     except KeyboardInterrupt as interrupt:
    ...         raise SystemError("returned a result with an exception set") from interrupt
    ... except SystemError as wrapped:
    ...     caused_by_ctrl_c(wrapped), caused_by_ctrl_c(SystemError("another"))
    (True, False)
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False
