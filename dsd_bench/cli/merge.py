"""``dsd-bench merge``: join the shards of a run into one run (see :mod:`dsd_bench.harness.shards`)."""

from __future__ import annotations

import shlex
import sys


def _cmd_merge(args) -> int:
    from dsd_bench.harness.shards import merge_runs
    from dsd_bench.harness.summary import format_overall

    summary = merge_runs(args.runs, args.out,
                         command=" ".join(["dsd-bench"] + [shlex.quote(a) for a in sys.argv[1:]]))
    print(format_overall(summary))
    print(f"merged {len(args.runs)} runs ({summary['overall']['n']} episodes): {args.out}/episodes.jsonl, "
          f"{args.out}/summary.json")
    return 0


def add_parser(subparsers) -> None:
    from dsd_bench.cli.common import out_dir_arg

    p = subparsers.add_parser(
        "merge", help="join the shards of a run (dsd-bench run --shard I/N) into one run directory",
        description="Join the run directories of the shards of one run (`dsd-bench run --shard I/N`, same settings) "
                    "into one run whose episodes.jsonl and summary.json are those of the unsharded run. Refuses "
                    "shards of different settings, overlapping shards, unfinished ones and missing episodes.")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="the shards' --out directories")
    p.add_argument("--out", required=True, type=out_dir_arg, help="a new directory for the merged run")
    p.set_defaults(func=_cmd_merge)
