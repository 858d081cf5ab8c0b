"""``dsd-bench demos``: generate scripted demonstrations as a Minari dataset.

``--suite`` is any registered suite with a demo generator (``dsd-bench suites``). For ``--suite lighttrack``
(speed-varied) thin over :func:`dsd_bench.demos.lighttrack.generate_lighttrack_dataset`; for ``--suite
libero-{spatial,object,goal,long}`` over
:func:`dsd_bench.demos.libero_style.generate_libero_dataset` (``--reps`` initial states
per task, successful episodes kept); for any other suite (``bridge``, ``oxe5``, a plugin's) over its own
generator (:meth:`dsd_bench.suites.suite.Suite.make_demos`, ``--episodes`` demos per task). Writes
``OUT/<dataset-id>/`` (Minari HDF5 files, ``dataset_statistics.json``,
``generation.json``) atomically, and prints the dataset's ``d_demo`` and its content hash
(:mod:`dsd_bench.demos.content`: the same demos give the same SHA-256 on every machine). ``--mixture oxe5``
writes the five-dataset heterogeneous mixture of :mod:`dsd_bench.demos.mixture`
instead (``--episodes`` tries per dataset; ``OUT/<dataset>-v0/`` each, ``OUT/mixture.json``).

``--profile`` (lighttrack) picks the operator's speed profile: ``constant`` (the
default) or ``corners`` (slows into every vertex, speeds up after it; the default
dataset id is then ``lighttrack-<shape>-corners-v0``); it is recorded in
``generation.json`` and the statistics' ``generation`` block.

``--format lerobot`` also writes each dataset as a LeRobotDataset v3 under ``OUT/lerobot/<dataset-id>/``
(:mod:`dsd_bench.interop.lerobot_export`: lerobot's own writer, in the lerobot environment that
``--lerobot-python`` or ``$DSD_BENCH_LEROBOT_PYTHON`` names, default ``.venv-lerobot/bin/python``; fps the suite's
control rate, a mixture part's own), read back there and checked against the Minari copy bit for bit.

>>> import argparse
>>> parser = argparse.ArgumentParser(prog="dsd-bench")
>>> add_parser(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["demos", "--suite", "lighttrack", "--speeds", "5", "--reps", "10", "--out", "d"])
>>> args.speeds, args.reps, args.shape, args.image_size, args.profile, args.format
(5, 10, 'triangle', None, 'constant', 'minari')
"""

from __future__ import annotations

from pathlib import Path

#: suites whose demos have flags of their own (--speeds, --reps, --shape, --profile); the others take --episodes
OWN_FLAGS = ("lighttrack", "libero-spatial", "libero-object", "libero-goal", "libero-long")
MIXTURE_EPISODES = 8


def _print_content(path, indent: str = "") -> None:
    """Print the dataset's content hash (:mod:`dsd_bench.demos.content`): the same demos give the same hash."""
    from dsd_bench.demos.content import recorded_content

    content = recorded_content(path)
    if not content:
        print(f"{indent}content sha256: not recorded (written before content hashes; regenerate with --overwrite)")
        return
    print(f"{indent}content sha256: {content['sha256']} (actions on a {content['action_grid']:g} grid)")


def _export(args, paths) -> None:
    """``--format lerobot``: each Minari dataset of ``paths`` as a LeRobotDataset v3 under ``OUT/lerobot/``."""
    if getattr(args, "format", "minari") != "lerobot":
        return
    from dsd_bench.interop.lerobot_export import export_lerobot, lerobot_python, recorded_control_hz
    from dsd_bench.suites.suite import get_suite

    python = lerobot_python(args.lerobot_python)
    for path in paths:
        fps = recorded_control_hz(path) or get_suite(args.suite).action_spec.control_hz
        result = export_lerobot(path, Path(args.out) / "lerobot", fps=fps, python=python, overwrite=args.overwrite)
        print(f"lerobot: {result.root} (repo id {result.repo_id}, {result.episodes} episodes, {result.frames} "
              f"frames at {result.fps} fps, videos {list(result.video_keys)}); LeRobotDataset reads the actions "
              "back equal to the Minari copy bit for bit")


def _cmd_libero(args) -> int:
    from dsd_bench.demos.libero_style import generate_libero_dataset

    path, kept, tried = generate_libero_dataset(
        args.out, args.suite.removeprefix("libero-"), states_per_task=args.reps, image_size=args.image_size,
        dataset_id=args.dataset_id, overwrite=args.overwrite, progress=not args.quiet)
    print(f"dataset: {path}")
    print(f"episodes: {kept} successful of {tried} scripted ({args.reps} initial states per task)")
    print(f"statistics: {path / 'dataset_statistics.json'}")
    _print_content(path)
    _export(args, [path])
    return 0


def _cmd_suite(args) -> int:
    from dsd_bench.suites.suite import get_suite

    path = get_suite(args.suite).make_demos(args.out, episodes=args.episodes, seed=args.seed,
                                            image_size=args.image_size, overwrite=args.overwrite,
                                            progress=not args.quiet)
    print(f"dataset: {path}")
    parts = [p.parent for p in sorted(path.glob("*/dataset_statistics.json"))] if (path / "mixture.json").exists() \
        else [path]
    for part in parts:
        _print_content(part, "" if part == path else f"{part.name}: ")
    _export(args, parts)
    return 0


def _cmd_mixture(args) -> int:
    import json

    from dsd_bench.demos.mixture import generate_mixture

    episodes = MIXTURE_EPISODES if args.episodes is None else args.episodes
    result = generate_mixture(args.out, args.mixture, episodes=episodes, seed=args.seed,
                              overwrite=args.overwrite, progress=False)
    print(f"mixture {args.mixture}: {args.out}/mixture.json")
    for name, (path, kept, tried) in result.items():
        stats = json.loads((path / "dataset_statistics.json").read_text())[name]
        q01, q99 = stats["action"]["q01"], stats["action"]["q99"]
        print(f"  {name}: {kept}/{tried} episodes, {path.name}; stored dx q01..q99 {q01[0]:.4g}..{q99[0]:.4g}, "
              f"gripper {q01[6]:.3g}..{q99[6]:.3g}, scale_factor {stats['dsd_scale']['factor']}")
        _print_content(path, "    ")
    return 0


def cmd_demos(args) -> int:
    """Generate scripted demos (a Minari dataset plus its statistics JSON)."""
    from dsd_bench.errors import UsageError

    profile = getattr(args, "profile", "constant")
    if profile != "constant" and (args.suite != "lighttrack" or getattr(args, "mixture", None)):
        raise UsageError(f"--profile {profile}: only for --suite lighttrack without --mixture (the LightTrack "
                         "tracker's speed profile)")
    if getattr(args, "mixture", None):
        if getattr(args, "format", "minari") != "minari":
            raise UsageError(f"--format {args.format}: not with --mixture (use --suite oxe5, whose parts each "
                             "become a LeRobot dataset)")
        return _cmd_mixture(args)
    if getattr(args, "format", "minari") == "lerobot":   # before generating: a missing environment fails at once
        from dsd_bench.interop.lerobot_export import lerobot_python

        lerobot_python(args.lerobot_python)
    if args.suite not in OWN_FLAGS:
        return _cmd_suite(args)
    if args.suite.startswith("libero-"):
        return _cmd_libero(args)
    from dsd_bench.demos.lighttrack import (dataset_paths, demo_speeds, generate_lighttrack_dataset,
                                            load_lighttrack_dataset)
    from dsd_bench.metrics.path import PAPER_D_DEMO, demo_distance

    path = generate_lighttrack_dataset(
        args.out, n_speeds=args.speeds, reps=args.reps, seed=args.seed, shape=args.shape,
        max_steps=args.max_steps, image_size=args.image_size, dataset_id=args.dataset_id,
        overwrite=args.overwrite, progress=not args.quiet, profile=profile)
    ds = load_lighttrack_dataset(path)
    print(f"speed profile: {profile}")
    speeds = demo_speeds(args.speeds)
    print(f"dataset: {path}")
    print(f"episodes: {ds.total_episodes}, steps: {ds.total_steps}, speeds (mm/step at 20 Hz): "
          + ", ".join(f"{1000 * s:.2f}" for s in speeds))
    print(f"statistics: {path / 'dataset_statistics.json'}")
    _print_content(path)
    if ds.total_episodes >= 2:
        d_demo = demo_distance(dataset_paths(ds, "pixels"))
        print(f"d_demo (camera image plane): {d_demo:.6f}  (paper, real robot: {PAPER_D_DEMO})")
    _export(args, [path])
    return 0


def add_parser(subparsers) -> None:
    """Register the ``demos`` sub-command."""
    from dsd_bench.cli.common import int_arg, out_dir_arg
    from dsd_bench.suites.suite import suite_name_arg, suite_names
    from dsd_bench.experts.tracker import PROFILES

    p = subparsers.add_parser("demos", help=cmd_demos.__doc__, description=cmd_demos.__doc__)
    p.add_argument("--suite", type=suite_name_arg, default="lighttrack", metavar="SUITE",
                   help=f"which suite's demos: one with a demo generator among {suite_names()} (default lighttrack)")
    p.add_argument("--speeds", type=int_arg(1), default=5,
                   help="number of speeds, evenly spaced over 5-15 mm/step (default 5)")
    p.add_argument("--reps", type=int_arg(1), default=10,
                   help="repetitions per speed; for libero-*: initial states per task (default 10)")
    p.add_argument("--out", required=True, type=out_dir_arg, help="directory the dataset goes into (a local Minari data dir)")
    p.add_argument("--seed", type=int_arg(0), default=0, help="seed of the env resets and operator variation (default 0)")
    p.add_argument("--shape", choices=("triangle", "square"), default="triangle", help="path shape (default triangle)")
    p.add_argument("--max-steps", type=int_arg(1), default=400, help="episode step limit (default 400)")
    p.add_argument("--image-size", type=int_arg(1), default=None,
                   help="also store square camera images of this size (JPEG-encoded by Minari: lossy)")
    p.add_argument("--profile", choices=PROFILES, default=PROFILES[0],
                   help="lighttrack: the operator's speed profile, constant or corners (slow into the vertices) "
                        "(default constant)")
    p.add_argument("--dataset-id", default=None,
                   help="Minari dataset id (default lighttrack-<shape>-v0; lighttrack-<shape>-<profile>-v0)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset of that id")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--format", choices=("minari", "lerobot"), default="minari",
                   help="minari (default), or lerobot: also a LeRobotDataset v3 of each dataset in OUT/lerobot/, "
                        "through lerobot's own writer in the lerobot environment (README, 'LeRobot datasets')")
    p.add_argument("--lerobot-python", default=None, metavar="PYTHON",
                   help="with --format lerobot: the lerobot environment's Python (default "
                        "$DSD_BENCH_LEROBOT_PYTHON, else .venv-lerobot/bin/python; bash .ci/lerobot-venv builds it)")
    p.add_argument("--mixture", choices=("oxe5",), default=None,
                   help="write a heterogeneous multi-dataset mixture instead of one suite's demos")
    p.add_argument("--episodes", type=int_arg(1), default=None,
                   help=f"with --mixture: scripted episodes tried per dataset (default {MIXTURE_EPISODES}); for a "
                        f"suite other than {', '.join(OWN_FLAGS)}: demos per task (default the suite's)")
    p.set_defaults(func=cmd_demos)
