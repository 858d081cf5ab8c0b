"""The ``dsd-bench`` command line: thin sub-commands over the library.

Run ``dsd-bench --help`` for the list; each sub-command's ``--help`` documents it.
Errors take one path (:func:`main`): a bad argument or input prints one line
``error: ...`` on stderr and exits 2 (``--debug`` or ``DSD_BENCH_DEBUG=1`` adds the
traceback); Ctrl-C prints one line and exits 130.
"""

from __future__ import annotations

import importlib
import sys
import traceback

import numpy as np


def _demo_actions(n: int, seed: int) -> np.ndarray:
    """Speed-varied demo actions: the same few directions at several speeds, plus edge cases."""
    rng = np.random.default_rng(seed)
    base = np.array([
        [0.010, 0.000, 0.000, 0.00, 0.00, 0.00, -1.0],
        [0.000, 0.005, 0.005, 0.05, 0.00, 0.00, -1.0],
        [0.000, 0.000, -0.020, 0.00, 0.10, 0.20, 1.0],
        [0.000, 0.000, 0.000, 0.00, 0.00, 0.00, 1.0],
        [0.003, -0.004, 0.000, np.pi, 0.00, 0.00, 1.0],
        [0.000, 0.000, 0.010, 0.30, np.pi / 2, 0.20, -1.0],
    ])
    extra = rng.normal(0, [0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0], (max(n - len(base), 0), 7))
    extra[:, 6] = rng.choice([-1.0, 1.0], len(extra))
    return np.concatenate([base, extra])[:n]


def _format_table(headers, rows) -> str:
    cells = [headers] + [[f"{v:+.4f}" if isinstance(v, float) else str(v) for v in r] for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(headers))]
    lines = ["| " + " | ".join(c.ljust(w) for c, w in zip(row, widths)) + " |" for row in cells]
    lines.insert(1, "|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(lines)


def cmd_convert(args) -> int:
    """Convert demo actions raw -> DSD -> raw and print them as a table."""
    from dsd_bench.actions import dsd_to_raw, raw_to_dsd
    from dsd_bench.actions.rotations import rpy_to_matrix

    raw = _demo_actions(args.n, args.seed)
    dsd = raw_to_dsd(raw)
    back = dsd_to_raw(dsd)
    err = np.abs(rpy_to_matrix(raw[:, 3:6]) - rpy_to_matrix(back[:, 3:6])).max(axis=(1, 2))
    err = np.maximum(err, np.abs(raw[:, :3] - back[:, :3]).max(axis=1))
    headers = ["#", "dx", "dy", "dz", "roll", "pitch", "yaw", "g", "s_pos", "s_ori", "n_pos", "n_ori", "roundtrip err"]
    rows = []
    for i in range(len(raw)):
        d = dsd[i]
        rows.append([i, *[float(x) for x in raw[i, :6]], f"{raw[i, 6]:+.0f}", float(d[0]), float(d[1]),
                     "(" + ", ".join(f"{x:+.3f}" for x in d[3:6]) + ")",
                     "(" + ", ".join(f"{x:+.3f}" for x in d[6:9]) + ")", f"{err[i]:.1e}"])
    print("Raw delta-EEF actions (m, rad, RPY = Rz Ry Rx) and their DSD form (s_pos, s_ori, n_pos, n_ori):")
    print(_format_table(headers, rows))
    print(f"max round-trip error (translation and rotation matrix): {err.max():.2e}")
    return 0


# Modules that each expose ``add_parser(subparsers)`` registering one sub-command.
_COMMAND_MODULES: tuple[str, ...] = (
    "dsd_bench.cli.demos",
    "dsd_bench.cli.analyze",
    "dsd_bench.cli.run",
    "dsd_bench.cli.serve",
    "dsd_bench.cli.merge",
    "dsd_bench.cli.export",
    "dsd_bench.cli.report",
    "dsd_bench.cli.train",
    "dsd_bench.cli.study",
    "dsd_bench.cli.rl",
    "dsd_bench.cli.listings",
    "dsd_bench.cli.verdicts",
)


def build_parser():
    from dsd_bench import __version__
    from dsd_bench.cli.common import OneLineParser, add_debug_flag, int_arg

    parser = OneLineParser(prog="dsd-bench", description=__doc__.splitlines()[0])

    parser.add_argument("--version", action="version", version=f"dsd-bench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("convert", help=cmd_convert.__doc__, description=cmd_convert.__doc__)
    p.add_argument("--n", type=int, default=8, help="number of demo actions to print (default 8)")
    p.add_argument("--seed", type=int_arg(0), default=0, help="seed of the random demo actions (default 0)")
    p.set_defaults(func=cmd_convert)
    for name in _COMMAND_MODULES:
        importlib.import_module(name).add_parser(sub)
    add_debug_flag(parser)
    return parser


def main(argv=None) -> int:
    """Run one sub-command; the package's errors become one ``error:`` line and exit status 2.

    Sub-commands raise, they do not print their own errors: a
    :class:`~dsd_bench.errors.DSDBenchError` or an ``OSError`` about a named path is
    reported here (:func:`~dsd_bench.cli.common.error_line`); Ctrl-C prints the
    sub-command's ``interrupted`` line (e.g. how to resume) and exits 130.
    """
    from dsd_bench.cli.common import debug_requested, error_line
    from dsd_bench.errors import caused_by_ctrl_c

    args = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        args.argv = list(sys.argv[1:] if argv is None else argv)   # the command line a run records
        if not getattr(args, "func", None):
            parser.print_help()
            return 2
        return args.func(args)
    except BrokenPipeError:   # `dsd-bench codecs | head`: the reader left; say nothing more
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        return _interrupted(args)
    except Exception as exc:
        if caused_by_ctrl_c(exc):   # an extension (numba) that wrapped the KeyboardInterrupt
            return _interrupted(args)
        message = error_line(exc)
        if message is None:
            raise
        if debug_requested(args):
            traceback.print_exc()
        print(f"error: {message}", file=sys.stderr)
        return 2


def _interrupted(args) -> int:
    """Ctrl-C: the sub-command's ``interrupted`` line (the traceback too under ``--debug``); exit status 130."""
    from dsd_bench.cli.common import debug_requested

    if debug_requested(args):
        traceback.print_exc()
    print(getattr(args, "interrupted", None) or "interrupted", file=sys.stderr)
    return 130


if __name__ == "__main__":
    sys.exit(main())

