"""``dsd-bench run``: evaluate a policy on a suite (see :func:`dsd_bench.harness.runner.run`)."""

from __future__ import annotations

import json
import shlex
import sys


def config_from_args(args):
    """The :class:`~dsd_bench.harness.config.RunConfig` of parsed ``dsd-bench run`` arguments (env options from their
    flags, :data:`~dsd_bench.harness.config.ENV_OPTION_FLAGS`)."""
    from dsd_bench.harness.config import ENV_OPTION_FLAGS, RunConfig
    from dsd_bench.harness.run_config import RunConfigError

    env_options = {name: getattr(args, name) for name in ENV_OPTION_FLAGS if getattr(args, name) is not None}
    for key, value in getattr(args, "env_option", None) or []:
        if key in ENV_OPTION_FLAGS or key in env_options:
            again = f"use {ENV_OPTION_FLAGS[key]}" if key in ENV_OPTION_FLAGS else "give each key once"
            raise RunConfigError(f"--env-option {key}: received it twice or with a flag of its own; {again}")
        env_options[key] = value
    return RunConfig(args.suite, args.policy, codec=args.codec, decode=args.decode, temperature=args.temperature,
                     seed=args.seed, episodes=args.episodes, tasks=args.tasks, env_options=env_options,
                     shard=args.shard, dataset=getattr(args, "dataset", None),
                     convert_actions=args.convert_actions, ignore_spec=args.ignore_spec, latency=args.latency,
                     transition=args.transition, perturb=getattr(args, "perturb", None) or [],
                     state_clip=getattr(args, "state_clip", "none"))


def execution_from_args(args, argv=None):
    """The :class:`~dsd_bench.harness.config.Execution` of parsed ``dsd-bench run`` arguments; its command is
    ``argv`` (default: this process's) as a shell line."""
    from dsd_bench.harness.config import Execution

    argv = sys.argv[1:] if argv is None else argv
    return Execution(workers=args.workers, backend=args.backend, ray_address=args.ray_address,
                     progress=not args.quiet, command=" ".join(["dsd-bench"] + [shlex.quote(a) for a in argv]),
                     video=getattr(args, "video", 0), video_size=getattr(args, "video_size", 256))


def _cmd_run(args) -> int:
    from dsd_bench.cli.common import restore_ctrl_c
    from dsd_bench.harness.runner import run
    from dsd_bench.harness.summary import format_overall

    restore_ctrl_c()   # a run started in the background of a shell inherits an ignored SIGINT
    summary = run(config_from_args(args), args.out, resume=args.resume, execution=execution_from_args(args, getattr(args, "argv", None)))
    print(format_overall(summary))
    print(f"results: {args.out}/episodes.jsonl, {args.out}/summary.json")
    filmed = sum(1 for r in summary.get("episodes") or [] if r.get("video"))
    if filmed:
        print(f"videos: {filmed} in {args.out}/videos (see them with `dsd-bench report {args.out} --html`)")
    if args.json:
        print(json.dumps(summary["overall"], indent=2))
    failed = summary.get("failed_to_run") or []
    if failed:
        print(f"{len(failed)} episodes failed to run (the policy could not be called; first: {failed[0]['error']}); "
              f"listed in {args.out}/failed.jsonl: rerun with --resume to play them", file=sys.stderr)
        return 1
    return 0


def add_parser(subparsers) -> None:
    from dsd_bench.cli.common import int_arg, out_dir_arg
    from dsd_bench.errors import DSDBenchError
    from dsd_bench.harness.config import parse_env_option
    from dsd_bench.harness.measured_latency import MEASURED
    from dsd_bench.harness.timing import TRANSITIONS

    def env_option_arg(text):
        import argparse

        try:
            return parse_env_option(text)
        except DSDBenchError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from exc

    def latency_arg(text):
        import argparse

        if text == MEASURED:
            return MEASURED
        try:
            return int_arg(0)(text)
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"expected an integer >= 0 or {MEASURED!r}, received {text!r}") from None

    from dsd_bench.harness.policies import BUILTIN_POLICIES, STATE_CLIPS
    from dsd_bench.suites.suite import SUITES
    from dsd_bench.tokenizers.decoding import DECODINGS

    p = subparsers.add_parser(
        "run", help="evaluate a policy on a suite; writes episodes.jsonl and summary.json",
        description="Evaluate POLICY on every task of SUITE. Episode seeds derive from --seed, so results do not "
                    "depend on --workers. Records are flushed per episode; --resume skips finished ones. Episodes "
                    "whose policy could not be called (a served policy's server gone) are listed in failed.jsonl, "
                    "the command exits 1, and --resume plays them; three in a row stop the run (a lost server is "
                    "retried for 30 s in all) with one error line and exit 2, without summary.json: --resume "
                    "continues it.")
    p.add_argument("--suite", required=True, help=f"suite name: one of {sorted(SUITES)}")
    p.add_argument("--policy", required=True,
                   help=f"one of {list(BUILTIN_POLICIES)}, a checkpoint directory, module:factory, or ws://HOST:PORT "
                        "(a policy served by `dsd-bench serve`; its API key from $DSD_BENCH_API_KEY)")
    p.add_argument("--codec", default=None, help="codec name (BIN, DSD-BIN, ...) for token-emitting policies")
    p.add_argument("--decode", default=DECODINGS[0], choices=DECODINGS,
                   help="how a token policy reads each token from its predicted distribution: argmax (most likely), "
                        "median or expectation (ordinal bins: BIN, BEAST; not FAST), sample (seeded by the episode "
                        "seed); recorded in the results (default argmax; scripted/random accept only the default)")
    p.add_argument("--temperature", type=float, default=1.0,
                   help="softmax temperature of median, expectation and sample (> 0; must be 1 for argmax; default 1)")
    p.add_argument("--episodes", type=int, default=None, help="episodes per task (default: the suite's)")
    p.add_argument("--tasks", type=int, nargs="+", default=None, metavar="ID",
                   help="play only these task ids (default: every task of the suite)")
    p.add_argument("--seed", type=int_arg(0), default=0, help="run seed; per-episode seeds derive from it (default 0)")
    p.add_argument("--workers", type=int, default=1,
                   help="parallel workers (process backend: AsyncVectorEnv sub-envs when > 1; ray: actors; default 1)")
    p.add_argument("--backend", default="process", choices=("process", "ray"),
                   help="where the episodes run: process (this machine's processes, default) or ray (Ray actors: a "
                        "local Ray started on demand, or the cluster at --ray-address; needs dsd-bench[ray]); the "
                        "records are the same")
    p.add_argument("--ray-address", default=None,
                   help="Ray cluster to run on with --backend ray: auto or HOST:PORT (default: a local Ray)")
    p.add_argument("--shard", default=None, metavar="I/N",
                   help="play shard I of N (0 <= I < N) of the episodes; join the shards' --out directories with "
                        "`dsd-bench merge`")
    p.add_argument("--out", default="runs/latest", type=out_dir_arg, help="output directory (default runs/latest)")
    p.add_argument("--resume", action="store_true", help="continue a run in --out, skipping recorded episodes")
    p.add_argument("--max-steps", type=int, default=None, help="override the env's episode step limit")
    p.add_argument("--env-option", type=env_option_arg, action="append", default=None, metavar="KEY=VALUE",
                   help="an env option without a flag of its own, passed to the suite's env (VALUE as JSON when it "
                        "parses, else as text; e.g. termination=coverage); repeatable")
    p.add_argument("--convert-actions", action="store_true",
                   help="convert the actions of a policy whose declared action spec differs from the suite's in "
                        "rotation format (RPY, rotation vector), gripper range or sign, or units; recorded in "
                        "run.json and the summary (refused where nothing needs converting)")
    p.add_argument("--ignore-spec", action="store_true",
                   help="play a policy whose declared action spec disagrees with the suite's as it is (a mismatch "
                        "is otherwise refused before the first episode); recorded in run.json")
    p.add_argument("--perturb", action="append", default=None, metavar="AXIS:LEVEL",
                   help="perturb every episode of the LIBERO-style or Bridge suites along a robustness axis (layout, "
                        "robot-init, distractor, language, obs-noise, camera, lighting, dynamics, action-noise; level "
                        "0-3, 0 = none; dsd_bench.envs.perturb): episode e starts from the same initial state and seed "
                        "as episode e of the unperturbed run; recorded in run.json and every record; repeatable")
    p.add_argument("--state-clip", default="none", choices=STATE_CLIPS,
                   help="a checkpoint policy's state input: none (as the env gives it, the default) or range (each "
                        "channel clipped to the training demos' [min, max] before the network sees it, so an input "
                        "the demos never varied, such as an empty object slot, stays in range); recorded in run.json")
    p.add_argument("--latency", type=latency_arg, default=0, metavar="K|measured",
                   help="inference latency in control steps: a chunk computed from the observation at step t first "
                        "acts at t + K while the previous one continues (default 0: at once); measured: a served "
                        "policy's median round trip, timed before the first episode, as K = ceil(seconds x the "
                        "suite's control rate), recorded in run.json (--resume keeps it; --latency K replays it)")
    p.add_argument("--transition", default="switch", choices=TRANSITIONS,
                   help="how a late chunk takes over: switch (its first action at t + K), skip (its first K actions "
                        "dropped) or ensemble (ACT temporal ensembling, the policy asked every step); default switch")
    p.add_argument("--dataset", default=None,
                   help="dataset whose statistics a token policy's codec decodes with (default: the codec's)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="also print the overall block as JSON")
    p.add_argument("--video", type=int_arg(0), default=0, metavar="N",
                   help="film the first N episodes of every task from the suite's render camera (also for state-only "
                        "policies): MP4s in OUT/videos with task, episode, step and outcome overlaid, each named in "
                        "its record's video field; a resumed run does not film finished episodes again; needs "
                        "dsd-bench[video] (default 0: none)")
    p.add_argument("--video-size", type=int, default=256, metavar="PX",
                   help="width and height of the filmed camera image in pixels (even, 64..480; default 256)")
    p.set_defaults(func=_cmd_run, interrupted="interrupted; rerun with --resume to continue")
