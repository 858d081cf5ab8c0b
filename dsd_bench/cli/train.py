"""``dsd-bench train``: train the reference VLA policy on a suite's demos (needs the ``torch`` extra).

Thin over :func:`dsd_bench.baselines.vla.suite_samples.train_suite`: ``--suite`` is any registered suite with a demo
generator (LightTrack, the LIBERO-style suites, Bridge, the ``oxe5`` mixture, a plugin's), whose demos are
generated once into the cache unless ``--demos`` names them; suites whose demos store no images train on
state (``--obs state``, the default for them). Every field of
:class:`~dsd_bench.baselines.vla.config.TrainConfig` is a flag whose help is the field's
docstring, on top of the ``--config`` preset. A rerun with the same flags resumes
from the last checkpoint in ``--out`` (or does nothing if it finished).

>>> import argparse
>>> parser = argparse.ArgumentParser(prog="dsd-bench")
>>> add_parser(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["train", "--suite", "lighttrack", "--codec", "BIN", "--out", "ck", "--steps", "5"])
>>> cfg = config_from_args(args)
>>> cfg.codec, cfg.steps, cfg.obs, cfg.horizon
('BIN', 5, 'both', 10)
>>> config_from_args(parser.parse_args(["train", "--suite", "libero-goal", "--out", "ck"])).obs
'state'
"""

from __future__ import annotations

from dataclasses import fields

_SKIP = {"codec", "seed", "obs"}  # explicit flags below


def _field_type(f):
    t = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    return {"int": int, "float": float, "str": str}.get(t)


def _channels(text: str) -> tuple:
    return tuple(int(x) for x in text.split(",") if x.strip())


def config_from_args(args):
    """The :class:`TrainConfig` of parsed arguments: the preset, then every flag that was given."""
    from dsd_bench.baselines.vla.config import TrainConfig

    from dsd_bench.suites.suite import get_suite

    overrides = {f.name: getattr(args, f.name) for f in fields(TrainConfig)
                 if getattr(args, f.name, None) is not None}
    if "obs" not in overrides and not get_suite(args.suite).demo_source().images:
        overrides["obs"] = "state"   # demos without images: the only observation they can train
    return TrainConfig.preset(args.config, **overrides)


def cmd_train(args) -> int:
    """Train the reference VLA policy; writes a checkpoint directory (safetensors + JSON)."""
    from dsd_bench.baselines.vla.suite_samples import train_suite
    from dsd_bench.suites.suite import get_suite

    cfg = config_from_args(args)
    state = train_suite(cfg, args.out, get_suite(args.suite), demos=args.demos, episodes=args.demo_episodes,
                        progress=not args.quiet)
    m = state.get("metrics", {})
    print(f"checkpoint: {args.out} (step {state['step']}, train {state.get('train_seconds', 0):.0f} s, "
          f"train loss {m.get('train_loss', float('nan')):.4f}, val loss {m.get('val_loss', float('nan')):.4f}, "
          f"val token acc {m.get('val_token_acc', float('nan')):.3f})")
    print(f"evaluate: dsd-bench run --suite {args.suite} --policy {args.out}")
    return 0


def add_parser(subparsers) -> None:
    """Register the ``train`` sub-command (flags from :class:`TrainConfig`'s field docstrings)."""
    from dsd_bench.baselines.vla.config import PRESETS, TrainConfig, field_docs
    from dsd_bench.cli.common import int_arg, out_dir_arg
    from dsd_bench.codecs import codec_name_arg
    from dsd_bench.suites.suite import suite_name_arg, suite_names

    docs = field_docs(TrainConfig)
    p = subparsers.add_parser(
        "train", help=cmd_train.__doc__,
        description=cmd_train.__doc__ + " Every timestep of every demo is a sample with its next-chunk_len "
        "actions (padded at a demo's end by zero motion with the last gripper value). A rerun resumes.")
    p.add_argument("--suite", type=suite_name_arg, default="lighttrack", metavar="SUITE",
                   help=f"the suite whose demos train the policy: one with a demo generator among {suite_names()} "
                        "(`dsd-bench suites` lists them; default lighttrack)")
    p.add_argument("--codec", type=codec_name_arg, default=None, metavar="CODEC",
                   help=docs["codec"] + "; raw ones optionally with bounds, e.g. BIN[minmax] (default DSD-BIN)")
    p.add_argument("--demos", default=None,
                   help="the suite's demos: a dataset directory written by `dsd-bench demos --suite lighttrack "
                        "--image-size 64 --out DIR` (DIR/lighttrack-triangle-v0), by `dsd-bench demos --suite "
                        "libero-*` (DIR/libero-*-scripted-v0), or a mixture directory with mixture.json (bridge, "
                        "oxe5: `dsd-bench demos --mixture oxe5 --out DIR`); default: generate the suite's demos "
                        "once into the cache ($DSD_BENCH_CACHE or ~/.cache/dsd-bench)")
    p.add_argument("--demo-episodes", type=int_arg(1), default=None, metavar="N",
                   help="without --demos: demos per task to generate (default the suite's: lighttrack 50 "
                        "speed-varied, libero-* 50 successful per task from the training states, bridge and oxe5 "
                        "100 tries per dataset)")
    p.add_argument("--out", required=True, type=out_dir_arg, help="checkpoint directory (resumed if it holds an unfinished run)")
    p.add_argument("--config", choices=sorted(PRESETS), default="small",
                   help="preset: small (CPU, 64x64 images + proprioception) or base (one GPU); default small")
    p.add_argument("--seed", type=int_arg(0), default=None, help=docs["seed"] + " (default 0)")
    p.add_argument("--obs", choices=("image", "state", "both"), default=None,
                   help=docs["obs"] + " (default both; state for suites whose demos store no images)")
    defaults = TrainConfig()
    for f in fields(TrainConfig):
        if f.name in _SKIP:
            continue
        flag = "--" + f.name.replace("_", "-")
        kind = _channels if f.name == "cnn_channels" else _field_type(f)
        default = getattr(defaults, f.name)
        if isinstance(default, tuple):
            default = ",".join(str(x) for x in default)
        p.add_argument(flag, dest=f.name, type=kind, default=None,
                       help=f"{docs.get(f.name, '')} (small default {default})")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train, interrupted="interrupted; rerun the same command to resume from the last "
                                               "checkpoint in --out")
