"""``dsd-bench study lighttrack | bridge-mix | libero``: the paper's studies (need the ``torch`` extra).

``lighttrack`` is thin over :func:`dsd_bench.studies.lighttrack.run_study` (protocol
v2): trains the reference policy per method (codec plus training variant) and seed,
evaluates each checkpoint with every decoding through the harness on matched
starts, and writes ``study.md`` and ``study.json`` into ``--out``. ``bridge-mix`` is thin over
:func:`dsd_bench.studies.bridge_mix.run_bridge_mix_study`: per codec, bridge-only
and oxe5-mixture training, 25 configurations x seeds matched trials per Bridge-like
task, the paper's table with paired bootstrap CIs and Holm-adjusted McNemar p-values
(``study.md``, ``study.json``, ``success.png``). ``rl`` is thin over :func:`dsd_bench.studies.rl.run_rl_study` (SB3 agents per action
representation on LightTrack and one LIBERO-style task). ``libero`` is thin over
:func:`dsd_bench.studies.libero.run_libero_study`: one multi-task policy per suite,
codec and seed, 10 tasks x 50 initial states per suite, the paper's Table 2 layout.
A rerun skips trained checkpoints and finished evaluations.

>>> import argparse
>>> parser = argparse.ArgumentParser(prog="dsd-bench")
>>> add_parser(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["study", "lighttrack", "--codecs", "BIN", "DSD-BIN", "--seeds", "2"])
>>> args.codecs, args.seeds, args.episodes, args.out
(['BIN', 'DSD-BIN'], 2, None, None)
>>> parser.parse_args(["study", "bridge-mix", "--configs", "5"]).configs
5
"""

from __future__ import annotations

import shlex
import sys


def cmd_study(args) -> int:
    """Train and evaluate the reference policy per codec and seed; write the study table and figure."""
    from dsd_bench.studies.lighttrack import run_study

    command = " ".join(["dsd-bench"] + [shlex.quote(a) for a in sys.argv[1:]]) if sys.argv[1:2] == ["study"] \
        else None
    overrides = {} if args.steps is None else {"steps": args.steps}
    if args.suite == "rl":
        from dsd_bench.studies.rl import render_markdown, run_rl_study

        out = args.out or "leaderboard/rl_study"
        doc = run_rl_study(3 if args.seeds is None else args.seeds, out, jobs=args.jobs, progress=not args.quiet,
                           command=command, reduction=args.reduction)
    elif args.suite == "libero":
        from dsd_bench.studies.libero import (STUDY_CODECS, STUDY_DECODINGS, SUITES, render_markdown,
                                              run_libero_study)

        out = args.out or "leaderboard/libero_study"
        doc = run_libero_study(args.suites or SUITES, args.codecs or STUDY_CODECS,
                               1 if args.seeds is None else args.seeds, out,
                               decodings=args.decodings or STUDY_DECODINGS, demos=args.demos_per_task,
                               states=args.states, image=args.image, jobs=args.jobs, progress=not args.quiet,
                               command=command, reduction=args.reduction, train_overrides=overrides)
    elif args.suite == "bridge-mix":
        from dsd_bench.studies.bridge_mix import (STUDY_CODECS, STUDY_DECODINGS, render_markdown,
                                                  run_bridge_mix_study)

        out = args.out or "leaderboard/bridge_mix_study_v2"
        doc = run_bridge_mix_study(args.codecs or STUDY_CODECS, 3 if args.seeds is None else args.seeds, out,
                                   decodings=args.decodings or STUDY_DECODINGS,
                                   episodes_per_dataset=args.episodes_per_dataset,
                                   bridge_weight=args.bridge_weight, configs=args.configs,
                                   config=args.config or "small", jobs=args.jobs, workers=args.workers or 2,
                                   progress=not args.quiet, command=command, reduction=args.reduction,
                                   train_overrides=overrides)
    else:
        from dsd_bench.studies.lighttrack import STUDY_DECODINGS, STUDY_METHODS, render_markdown

        out = args.out or "leaderboard/lighttrack_study_v2"
        doc = run_study(args.codecs or STUDY_METHODS, 5 if args.seeds is None else args.seeds, out,
                        decodings=args.decodings or STUDY_DECODINGS, episodes=args.episodes or 30,
                        eval_seed=args.eval_seed, demos=args.demos, jobs=args.jobs, progress=not args.quiet,
                        command=command, reduction=args.reduction, train_overrides=overrides,
                        ceiling=not args.no_ceiling, termination=args.termination)
    print((f"{out}/study.md").replace("//", "/"))
    print(render_markdown(doc))
    return 0


def _lighttrack_methods():
    from dsd_bench.studies.lighttrack import STUDY_METHODS

    return STUDY_METHODS


def add_parser(subparsers) -> None:
    """Register the ``study`` sub-command."""
    from dsd_bench.cli_common import int_arg, out_dir_arg

    p = subparsers.add_parser("study", help=cmd_study.__doc__, description=cmd_study.__doc__)
    p.add_argument("suite", choices=("lighttrack", "bridge-mix", "libero", "rl"), help="the study (rl: SB3 agents over "
                   "action representations, dsd_bench.studies.rl; needs the rl extra)")
    p.add_argument("--codecs", nargs="+", default=None, metavar="METHOD",
                   help="codecs to compare, raw ones optionally with bounds, e.g. BIN[minmax]; lighttrack also takes "
                        "training variants CODEC/field=value (pad, w_min, tau), e.g. BIN/pad=zero DSD-BIN/w_min=1 "
                        "(default: lighttrack " + " ".join(_lighttrack_methods()) + "; bridge-mix BIN DSD-BIN)")
    p.add_argument("--seeds", type=int, default=None, help="training seeds per method, 0..N-1 (default: lighttrack "
                   "5, bridge-mix 3, libero 1, rl 3)")
    p.add_argument("--suites", nargs="+", default=None, choices=("spatial", "object", "goal", "long"),
                   help="libero: suites (default all four)")
    p.add_argument("--demos-per-task", type=int, default=50,
                   help="libero: successful scripted demos per task, from training initial states (default 50)")
    p.add_argument("--states", type=int, default=50,
                   help="libero: fixed initial states evaluated per task, 1..50 (default 50)")
    p.add_argument("--image", action="store_true", help="libero: train on the agentview + wrist cameras (a GPU "
                   "job) instead of the state observation")
    p.add_argument("--decodings", nargs="+", default=None, help="decodings evaluated on every checkpoint "
                   "(default argmax median)")
    p.add_argument("--termination", choices=("paper", "coverage"), default="paper",
                   help="lighttrack: the env's episode-end rule for the rollouts (default paper)")
    p.add_argument("--no-ceiling", action="store_true", help="lighttrack: skip the open-loop codec ceiling replay")
    p.add_argument("--out", default=None, type=out_dir_arg, help="output directory (default "
                   "leaderboard/lighttrack_study_v2 or leaderboard/bridge_mix_study_v2)")
    p.add_argument("--config", choices=("mlp", "small", "base"), default=None,
                   help="bridge-mix: training preset, small (the transformer of its first run, default), mlp (the "
                        "light CPU trunk with early stopping) or base (lighttrack always trains its STUDY_PRESET)")
    p.add_argument("--steps", type=int, default=None, help="override the preset's optimizer steps")
    p.add_argument("--episodes", type=int, default=None, help="lighttrack: evaluation rollouts per policy (default 30)")
    p.add_argument("--eval-seed", type=int_arg(0), default=0, help="lighttrack: harness run seed, shared by every policy (default 0)")
    p.add_argument("--demos", default=None, help="lighttrack: demo dataset directory with 64x64 images (default: generated "
                   "once into the cache)")
    p.add_argument("--workers", type=int, default=None, help="harness sub-envs (default: lighttrack 1, bridge-mix 2)")
    p.add_argument("--episodes-per-dataset", type=int, default=100,
                   help="bridge-mix: scripted tries per mixture dataset (default 100)")
    p.add_argument("--bridge-weight", type=float, default=0.5,
                   help="bridge-mix: share of bridge samples in a mixture batch (default 0.5)")
    p.add_argument("--configs", type=int, default=25,
                   help="bridge-mix: initial configurations per task evaluated, 1..25 (default 25)")
    p.add_argument("--jobs", type=int, default=2, help="policies trained and evaluated side by side (default 2)")
    p.add_argument("--reduction", default=None, help="note stating how this run is reduced from the full study")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_study, interrupted="interrupted; rerun the same command to continue (it skips trained "
                                               "checkpoints and finished evaluations)")
