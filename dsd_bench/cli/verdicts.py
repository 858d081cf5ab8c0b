"""``dsd-bench verdicts``: the page that says, claim by claim, what the committed studies make of the paper.

Thin over :mod:`dsd_bench.studies.verdicts`: reads the study folders under ``--studies-dir`` (default
``leaderboard``), applies the one rule of :mod:`dsd_bench.studies.verdict_rules` to each claim's measured
interval and writes ``--out`` (default ``STUDIES_DIR/verdicts.md``). Rerunning it on the same folders writes the
same file apart from its ``Date:`` line.

>>> import argparse
>>> parser = argparse.ArgumentParser(prog="dsd-bench")
>>> add_parser(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["verdicts"])
>>> args.studies_dir, args.out, command_line(args)
('leaderboard', None, 'dsd-bench verdicts')
>>> command_line(parser.parse_args(["verdicts", "--out", "v.md"]))
'dsd-bench verdicts --out v.md'
"""

from __future__ import annotations

import os
import shlex
from pathlib import Path

DEFAULT_STUDIES_DIR = "leaderboard"


def command_line(args) -> str:
    """The command as the page names it: only the options that differ from their defaults."""
    parts = ["dsd-bench", "verdicts"]
    if args.studies_dir != DEFAULT_STUDIES_DIR:
        parts += ["--studies-dir", args.studies_dir]
    if args.out is not None:
        parts += ["--out", args.out]
    return " ".join(shlex.quote(p) for p in parts)


def cmd_verdicts(args) -> int:
    """Write the verdicts page: one row per claim of the paper (the paper's number, the measured difference with
    its interval, decoding, seeds and trials, and a verdict word from one stated rule), read from the committed
    study folders."""
    from datetime import datetime, timezone

    from dsd_bench.errors import UsageError
    from dsd_bench.studies.verdicts import build_rows, render_page

    rows = build_rows(args.studies_dir)
    out = Path(args.out) if args.out is not None else Path(args.studies_dir) / "verdicts.md"
    if out.is_dir():
        raise UsageError(f"--out {str(out)!r}: is a directory; expected the markdown file to write")
    text = render_page(rows, command_line(args), datetime.now(timezone.utc).date().isoformat())
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, out)
    counts = {}
    for r in rows:
        counts[r["verdict"]] = counts.get(r["verdict"], 0) + 1
    print(f"written: {out} ({len(rows)} rows: " + ", ".join(f"{n} {w}" for w, n in counts.items()) + ")")
    return 0


def add_parser(subparsers) -> None:
    """Register the ``verdicts`` sub-command."""
    p = subparsers.add_parser("verdicts", help=cmd_verdicts.__doc__, description=cmd_verdicts.__doc__)
    p.add_argument("--studies-dir", default=DEFAULT_STUDIES_DIR, metavar="DIR",
                   help="the folder of committed study folders, each with its study.json (default: leaderboard)")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="the page to write (default: STUDIES_DIR/verdicts.md, i.e. leaderboard/verdicts.md)")
    p.set_defaults(func=cmd_verdicts)
