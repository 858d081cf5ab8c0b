"""``dsd-bench rl``: train Stable-Baselines3 agents on a suite's task over one action representation.

Thin over :func:`dsd_bench.baselines.rl.train.run_rl` (needs the ``rl`` extra). A rerun of
the same command skips finished seeds and continues an unfinished one from its
last checkpoint; ``dsd-bench run --suite S --policy OUT/seed_0/checkpoints/step_N``
plays a checkpoint again.

>>> import argparse
>>> parser = argparse.ArgumentParser(prog="dsd-bench")
>>> add_parser(parser.add_subparsers(dest="command"))
>>> a = parser.parse_args(["rl", "--suite", "lighttrack", "--algo", "sac", "--action", "dsd", "--out", "o"])
>>> a.algo, a.action, a.seeds, a.steps, a.reward
('sac', 'dsd', 1, 50000, 'dense')
"""

from __future__ import annotations


def cmd_rl(args) -> int:
    """Train SB3 agents (PPO, SAC) on one task of a suite with a raw, DSD or tokenized action space."""
    from dsd_bench.baselines.rl.train import RLConfig, run_rl
    from dsd_bench.baselines.rl.env import RLTask

    task = RLTask(args.suite, args.task, reward_type=args.reward, max_steps=args.max_steps)
    extra = {} if args.eval_every is None else {"eval_every": args.eval_every}
    cfg = RLConfig(task, algo=args.algo, action=args.action, steps=args.steps, eval_episodes=args.eval_episodes,
                   net=tuple(args.net), **extra)
    result = run_rl(cfg, args.seeds, args.out, progress=not args.quiet)
    print(f"{cfg.task.suite} task {cfg.task.task}, {cfg.algo} over {cfg.action} actions, {cfg.steps} steps, "
          f"{cfg.eval_episodes} evaluation episodes per point")
    for seed, row in result["final"].items():
        extra = f", DTW {row['dtw_mean']:.4f}" if row.get("dtw_mean") is not None else ""
        print(f"seed {seed}: success {100 * row['success_rate']:.1f} % [{100 * row['wilson_low']:.1f}, "
              f"{100 * row['wilson_high']:.1f}], return {row['return_mean']:.3f}{extra} ({row['wall_s']:.0f} s)")
    print(f"curves: {args.out}/curves.csv, {args.out}/curves.png")
    return 0


def add_parser(subparsers) -> None:
    """Register the ``rl`` sub-command."""
    from dsd_bench.cli.common import out_dir_arg
    from dsd_bench.suites.suite import suite_name_arg, suite_names

    p = subparsers.add_parser("rl", help=cmd_rl.__doc__, description=cmd_rl.__doc__)
    p.add_argument("--suite", required=True, type=suite_name_arg, metavar="SUITE",
                   help=f"harness suite: one of {suite_names()} whose env has a dense reward (not libero-real-*; "
                        "`dsd-bench suites` lists them)")
    p.add_argument("--task", type=int, default=0, help="task id within the suite (default 0)")
    p.add_argument("--algo", required=True, choices=("ppo", "sac"), help="the SB3 algorithm")
    p.add_argument("--action", required=True, metavar="raw|dsd|CODEC",
                   help="action space: raw (delta EEF), dsd (DSDActionWrapper), both rescaled to [-1, 1], or a codec "
                        "name such as BIN or DSD-BIN (MultiDiscrete tokens of one step; PPO only)")
    p.add_argument("--seeds", type=int, default=1, help="training seeds 0..N-1 (default 1)")
    p.add_argument("--steps", type=int, default=50_000, help="environment steps per seed (default 50000)")
    p.add_argument("--eval-every", type=int, default=None,
                   help="steps between harness evaluations (default 10240, a multiple of PPO's n_steps)")
    p.add_argument("--eval-episodes", type=int, default=10, help="harness episodes per evaluation (default 10)")
    p.add_argument("--reward", choices=("dense", "sparse"), default="dense",
                   help="the env's reward_type (default dense: potential-based shaping of the sparse success)")
    p.add_argument("--max-steps", type=int, default=None, help="episode step limit (default: the env's)")
    p.add_argument("--net", type=int, nargs="+", default=[64, 64], help="hidden layer sizes (default 64 64)")
    p.add_argument("--out", required=True, type=out_dir_arg, help="output directory (a rerun resumes it)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_rl, interrupted="interrupted; rerun the same command to continue from the last "
                                            "checkpoint")
