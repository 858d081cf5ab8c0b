"""The one error path of the ``dsd-bench`` command line, shared by every sub-command.

* :class:`OneLineParser`: argparse whose usage errors are one line,
  ``error: <message> (see `<prog> --help`)``, exit status 2.
* :func:`error_line`: the one line for an exception :func:`dsd_bench.cli.main` reports
  instead of a traceback: any :class:`~dsd_bench.errors.DSDBenchError`, and an
  ``OSError`` about a named path (a missing input file, ``--out`` naming a file, ...).
  Anything else is a bug and keeps its traceback.
* :func:`out_dir_arg`: the ``type=`` of every ``--out`` that names a directory to create.

``dsd-bench --debug COMMAND ...`` (or ``DSD_BENCH_DEBUG=1``) also prints the traceback.

>>> error_line(FileNotFoundError(2, "No such file or directory", "runs/x/episodes.jsonl"))
'runs/x/episodes.jsonl: no such file or directory (expected an existing path)'
>>> out_dir_arg("runs/new")
'runs/new'
"""

from __future__ import annotations

import argparse
import errno
import os
from pathlib import Path

from dsd_bench.errors import DSDBenchError

DEBUG_ENV = "DSD_BENCH_DEBUG"

_OS_REASONS = {
    errno.ENOENT: "no such file or directory (expected an existing path)",
    errno.EEXIST: "exists and is not a directory (expected a directory, or a path that does not exist yet)",
    errno.ENOTDIR: "a part of this path is a file (expected a directory)",
    errno.EISDIR: "is a directory (expected a file)",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ENOSPC: "no space left on the device",
    errno.EROFS: "read-only file system",
}


def one_line(text: str) -> str:
    """``text`` with its line breaks folded, so that an error is one line on stderr."""
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


def error_line(exc: BaseException) -> str | None:
    """The one-line message (without ``error:``) that reports ``exc``, or ``None`` if it is not an input error."""
    if isinstance(exc, DSDBenchError):
        return one_line(exc) or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename is not None:
        reason = _OS_REASONS.get(exc.errno, (exc.strerror or type(exc).__name__).lower())
        path = exc.filename if exc.filename2 is None else f"{exc.filename} -> {exc.filename2}"
        return one_line(f"{path}: {reason}")
    return None


def debug_requested(args=None) -> bool:
    """``--debug`` was given, or ``DSD_BENCH_DEBUG`` is set to anything but empty or ``0``."""
    return bool(getattr(args, "debug", False)) or os.environ.get(DEBUG_ENV, "").strip() not in ("", "0")


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (argparse prints the usage and the error: two or more)."""

    def error(self, message: str):
        self.exit(2, f"error: {one_line(message)} (see `{self.prog} --help`)\n")


def add_debug_flag(parser: argparse.ArgumentParser, top: bool = True) -> None:
    """``--debug`` on ``parser`` and, not overriding it, on every sub-command below it (it may go anywhere)."""
    help_text = f"on an error, also print the traceback (or set {DEBUG_ENV}=1)"
    if top:
        parser.add_argument("--debug", action="store_true", help=help_text)
    elif not any("--debug" in a.option_strings for a in parser._actions):
        parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=help_text)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                add_debug_flag(sub, top=False)


def out_dir_arg(text: str) -> str:
    """``--out``: a directory that exists or can be created; an existing *file* on the way is refused here."""
    path = Path(text)
    for p in (path, *path.parents):
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                what = "an existing file" if p == path else f"under {str(p)!r}, an existing file"
                raise argparse.ArgumentTypeError(f"expected a directory (existing or new), received {text!r}, {what}")
            break
    return text
