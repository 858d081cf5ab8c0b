"""The one error path of the ``dsd-bench`` command line, shared by every sub-command.

* :class:`OneLineParser`: argparse whose usage errors are one line,
  ``error: <message> (see `<prog> --help`)``, exit status 2.
* :func:`error_line`: the one line for an exception :func:`dsd_bench.cli.main` reports
  instead of a traceback: any :class:`~dsd_bench.errors.DSDBenchError`, and an
  ``OSError`` about a named path (a missing input file, ``--out`` naming a file, ...).
  Anything else is a bug and keeps its traceback.
* :func:`out_dir_arg`: the ``type=`` of every ``--out`` that names a directory to create;
  :func:`int_arg`: the ``type=`` of an integer option with bounds (``--seed``, counts).

``dsd-bench --debug COMMAND ...`` (or ``DSD_BENCH_DEBUG=1``) also prints the traceback.

>>> error_line(FileNotFoundError(2, "No such file or directory", "runs/x/episodes.jsonl"))
'runs/x/episodes.jsonl: no such file or directory (expected an existing path)'
>>> out_dir_arg("runs/new")
'runs/new'
>>> int_arg(0)("3"), int_arg(0, 65535)("65535")
(3, 65535)
"""

from __future__ import annotations

import argparse
import errno
import os
import re
from pathlib import Path

from dsd_bench.errors import DSDBenchError

DEBUG_ENV = "DSD_BENCH_DEBUG"
_NUMERIC_VALUE = re.compile(r"^-\d[\d./:eE+-]*$")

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


def plain_text(text: str) -> str:
    """``text`` without the reStructuredText markup of docstrings (help derived from them): literals lose their
    double backquotes, a role keeps its text (``~`` its last name).

    >>> plain_text("The ``dsd-bench`` CLI (:func:`~dsd_bench.harness.runner.run`, :mod:`dsd_bench.eval`, "
    ...            ":class:`a policy <dsd_bench.harness.policies.RandomPolicy>`)")
    'The dsd-bench CLI (run, dsd_bench.eval, a policy)'
    """
    def role(match) -> str:
        body = match.group(1)
        label = re.match(r"(.*?)\s*<[^<>]*>$", body, re.S)
        if label:
            return label.group(1)
        return body[1:].rsplit(".", 1)[-1] if body.startswith("~") else body

    text = re.sub(r":[a-z]+(?::[a-z]+)?:`([^`]+)`", role, text)
    return re.sub(r"``([^`]+)``", r"\1", text)


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (argparse prints the usage and the error: two or more) and
    whose help shows no reStructuredText markup (:func:`plain_text`: descriptions come from docstrings)."""

    def format_help(self) -> str:
        return plain_text(super().format_help())

    def error(self, message: str):
        self.exit(2, f"error: {one_line(message)} (see `{self.prog} --help`)\n")

    def _parse_optional(self, arg_string):
        # a value that starts with "-" and a digit is a value, not an option (argparse only knows plain negative
        # numbers): ``--shard -1/2`` then reaches the option's own check, which names the expected form
        if _NUMERIC_VALUE.match(arg_string) and not self._has_negative_number_optionals:
            return None
        return super()._parse_optional(arg_string)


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


def restore_ctrl_c() -> None:
    """Make SIGINT raise ``KeyboardInterrupt`` again: a command started in the background of a shell (``cmd &``)
    inherits an ignored SIGINT, and Ctrl-C (or ``kill -INT``) must still stop it with its ``interrupted`` line."""
    import signal

    signal.signal(signal.SIGINT, signal.default_int_handler)


def out_dir_arg(text: str) -> str:
    """``--out``: a directory that exists or can be created; an existing *file* on the way is refused here, and so
    is a new directory under one where none can be created (``/proc``, a read-only mount), with the OS's reason."""
    import tempfile

    path = Path(text)
    for p in (path, *path.parents):
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                what = "an existing file" if p == path else f"under {str(p)!r}, an existing file"
                raise argparse.ArgumentTypeError(f"expected a directory (existing or new), received {text!r}, {what}")
            if p != path:   # a throw-away directory where the first new one would go: can one be made there?
                try:
                    os.rmdir(tempfile.mkdtemp(prefix=".dsd-bench-probe-", dir=p))
                except OSError as exc:
                    reason = _OS_REASONS.get(exc.errno, exc.strerror or type(exc).__name__).split(" (")[0]
                    raise argparse.ArgumentTypeError(
                        f"cannot create directory {text!r}: the OS refuses a new directory in {str(p)!r} "
                        f"({reason}); expected a directory that exists or can be created") from None
            break
    return text


def int_arg(low: int, high: int | None = None):
    """The ``type=`` of an integer option in ``[low, high]`` (no upper bound for ``None``): a value outside, or
    not an integer, is one usage error naming the range and what was received."""
    expected = f"an integer >= {low}" if high is None else f"an integer in [{low}, {high}]"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, received {text!r}") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {expected}, received {value}")
        return value

    parse.__name__ = f"int_arg({low}, {high})"
    return parse
