"""``dsd-bench codecs``: what is registered, and where each entry came from (package and version).

Each listing is a :class:`Listing` (a sub-command name, its help, its columns and a function giving its rows);
:data:`LISTINGS` holds them and :func:`add_parser` turns each into a sub-command with a ``--json`` flag, so
another listing (``dsd-bench suites``) is one row function and one ``Listing`` entry.

>>> rows = codec_rows()
>>> rows[0][:3]
('BIN', 'BIN, BIN[minmax], BIN[q999], ..., DSD-BIN', 'argmax, median, expectation, sample')
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from typing import Callable

__all__ = ["Listing", "LISTINGS", "codec_rows", "suite_rows", "add_parser"]


@dataclass(frozen=True)
class Listing:
    """One ``dsd-bench <command>`` that prints a registry as a table (or JSON, one object per row)."""

    command: str
    help: str
    columns: tuple[str, ...]
    rows: Callable[[], list[tuple[str, ...]]]


def codec_rows() -> list[tuple[str, str, str, str]]:
    """One row per registered tokenizer: its name, the codec names it gives, the decodings that apply, its origin.

    A tokenizer whose entry point cannot be loaded is listed with the reason instead of its decodings.
    """
    from dsd_bench.errors import DSDBenchError
    from dsd_bench.tokenizers import ChunkTokenizer, get_tokenizer, tokenizer_origins
    from dsd_bench.tokenizers.decoding import DECODINGS, ORDINAL_DECODINGS

    rows = []
    for name, origin in tokenizer_origins().items():
        try:
            obj = get_tokenizer(name)
        except DSDBenchError as exc:
            decodings = f"cannot be loaded: {exc}"
        else:
            if isinstance(obj, type) and issubclass(obj, ChunkTokenizer):
                ordinal = bool(getattr(obj, "ordinal", False))
                decodings = ", ".join(m for m in DECODINGS if ordinal or m not in ORDINAL_DECODINGS)
            else:
                decodings = "as the tokenizer its factory builds says (ordinal or not)"
        rows.append((name, f"{name}, {name}[minmax], {name}[q999], ..., DSD-{name}", decodings, origin))
    return rows


def suite_rows() -> list[tuple[str, str, str, str, str]]:
    """One row per registered suite: its name, env ids, task count, demo format (``-``: none) and origin; a suite
    whose entry point cannot be loaded is listed with the reason."""
    from dsd_bench.errors import DSDBenchError
    from dsd_bench.suites.suite import get_suite, suite_origins

    rows = []
    for name, origin in suite_origins().items():
        try:
            s = get_suite(name)
        except DSDBenchError as exc:
            rows.append((name, f"cannot be loaded: {exc}", "", "", origin))
        else:
            rows.append((name, ", ".join(s.env_ids), str(s.n_tasks), s.demos.format if s.demos else "-", origin))
    return rows


LISTINGS: tuple[Listing, ...] = (
    Listing("codecs", "list the registered tokenizers, the codec names each gives and where each came from",
            ("tokenizer", "codecs", "decodings", "from"), codec_rows),
    Listing("suites", "list the registered suites, their env ids, task counts, demos and where each came from",
            ("suite", "env ids", "tasks", "demos", "from"), suite_rows),
)


def _run(listing: Listing, args) -> int:
    rows = listing.rows()
    if args.json:
        print(json.dumps([dict(zip(listing.columns, r)) for r in rows], indent=1))
        return 0
    from dsd_bench.cli.main import _format_table

    print(_format_table(list(listing.columns), [list(r) for r in rows]))
    return 0


def add_parser(subparsers) -> None:
    for listing in LISTINGS:
        p = subparsers.add_parser(listing.command, help=listing.help,
                                  description=listing.help[0].upper() + listing.help[1:] + " (package and version, "
                                  "or 'registered in process').")
        p.add_argument("--json", action="store_true", help="print JSON (one object per row) instead of a table")
        p.set_defaults(func=functools.partial(_run, listing))
