"""``dsd-bench study lighttrack``: the paper's LightTrack representation study (needs the ``torch`` extra).

Thin over :func:`dsd_bench.baselines.study.run_study`: trains the reference VLA
policy per codec and seed, evaluates each through the harness with matched
evaluation seeds, and writes ``study.md``, ``study.json`` and ``paths.png`` into
``--out``. A rerun skips trained checkpoints and finished evaluations.

>>> import argparse
>>> parser = argparse.ArgumentParser(prog="dsd-bench")
>>> add_parser(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["study", "lighttrack", "--codecs", "BIN", "DSD-BIN", "--seeds", "2"])
>>> args.codecs, args.seeds, args.episodes, args.out
(['BIN', 'DSD-BIN'], 2, 10, 'leaderboard/lighttrack_study')
"""

from __future__ import annotations

import shlex
import sys


def cmd_study(args) -> int:
    """Train and evaluate the reference policy per codec and seed; write the study table and figure."""
    from dsd_bench.baselines.study import run_study
    from dsd_bench.errors import DSDBenchError

    command = " ".join(["dsd-bench"] + [shlex.quote(a) for a in sys.argv[1:]]) if sys.argv[1:2] == ["study"] \
        else None
    overrides = {} if args.steps is None else {"steps": args.steps}
    try:
        doc = run_study(args.codecs, args.seeds, args.out, config=args.config, episodes=args.episodes,
                        eval_seed=args.eval_seed, demos=args.demos, workers=args.workers,
                        progress=not args.quiet, command=command, reduction=args.reduction,
                        train_overrides=overrides)
    except DSDBenchError as exc:
        print(f"dsd-bench study: {exc}", file=sys.stderr)
        return 2
    print((f"{args.out}/study.md").replace("//", "/"))
    from dsd_bench.baselines.study import render_markdown

    print(render_markdown(doc))
    return 0


def add_parser(subparsers) -> None:
    """Register the ``study`` sub-command."""
    from dsd_bench.baselines.study import STUDY_CODECS
    from dsd_bench.codecs import CODEC_NAMES

    p = subparsers.add_parser("study", help=cmd_study.__doc__, description=cmd_study.__doc__)
    p.add_argument("suite", choices=("lighttrack",), help="the study's suite")
    p.add_argument("--codecs", nargs="+", choices=CODEC_NAMES, default=list(STUDY_CODECS),
                   help=f"codecs to compare (default {' '.join(STUDY_CODECS)})")
    p.add_argument("--seeds", type=int, default=3, help="training seeds per codec, 0..N-1 (default 3)")
    p.add_argument("--out", default="leaderboard/lighttrack_study", help="output directory "
                   "(default leaderboard/lighttrack_study)")
    p.add_argument("--config", choices=("small", "base"), default="small", help="training preset (default small)")
    p.add_argument("--steps", type=int, default=None, help="override the preset's optimizer steps")
    p.add_argument("--episodes", type=int, default=10, help="evaluation rollouts per policy (default 10)")
    p.add_argument("--eval-seed", type=int, default=0, help="harness run seed, shared by every policy (default 0)")
    p.add_argument("--demos", default=None, help="demo dataset directory with 64x64 images (default: generated "
                   "once into the cache)")
    p.add_argument("--workers", type=int, default=1, help="harness sub-envs (default 1)")
    p.add_argument("--reduction", default=None, help="note stating how this run is reduced from the full study")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_study)
