"""``dsd-bench export``: write a run in another harness's result format (see :mod:`dsd_bench.interop`)."""

from __future__ import annotations

FORMATS = ("vla-eval",)


def _cmd_export(args) -> int:
    from dsd_bench.harness.extras import require

    require("vla_eval", "vla-eval", "dsd-bench export --format vla-eval")
    from dsd_bench.interop.vla_eval_export import export_run

    (aggregate,) = export_run(args.run, args.out)
    print(f"exported {aggregate['num_episodes_total']} episodes of {args.run} as vla-eval's {aggregate['benchmark']!r} "
          f"(mean_success {aggregate.get('mean_success', 0.0):.3f}): {args.out}/{aggregate['benchmark']}"
          f"_aggregate.json and {args.out}/recording-{aggregate['eval_id']}.sqlite")
    return 0


def add_parser(subparsers) -> None:
    from dsd_bench.cli.common import out_dir_arg

    p = subparsers.add_parser(
        "export", help="write a run as another harness's result files (vla-eval)",
        description="Write the run in RUN (a `dsd-bench run --out` directory) as vla-eval's result files, through "
                    "vla-eval's own recorder and exporter: recording-<eval id>.sqlite and <benchmark>_aggregate.json "
                    "(per task its episodes, metrics and their means; `vla-eval export --db` reads the SQLite file "
                    "again). Needs dsd-bench[vla-eval].")
    p.add_argument("run", metavar="RUN", help="the run directory (run.json, episodes.jsonl)")
    p.add_argument("--format", required=True, choices=FORMATS, help="the result format: vla-eval")
    p.add_argument("--out", required=True, type=out_dir_arg,
                   help="a new or empty directory (or this run's earlier export, replaced)")
    p.set_defaults(func=_cmd_export)
