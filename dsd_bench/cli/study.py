"""``dsd-bench study lighttrack | bridge-mix | libero | rl``: the paper's studies (need the ``torch`` extra).

One sub-command per study, whose flags and ``--help`` are the fields of its config
(:class:`~dsd_bench.studies.lighttrack.LighttrackStudyConfig`,
:class:`~dsd_bench.studies.bridge_mix.BridgeMixStudyConfig`,
:class:`~dsd_bench.studies.libero.LiberoStudyConfig`,
:class:`~dsd_bench.studies.rl.RLStudyConfig`): each field's docstring is its help.
A flag of another study is an error. The studies come from the ``dsd_bench.studies``
entry-point group (:mod:`dsd_bench.studies.registry`), so a plugin's study is a
sub-command too; one that cannot be loaded is listed with the reason. Each study trains the reference policies, evaluates
them through the harness on matched trials and writes ``study.md`` and ``study.json``
into ``--out``; a rerun skips trained checkpoints and finished evaluations.

>>> import argparse
>>> parser = argparse.ArgumentParser(prog="dsd-bench")
>>> add_parser(parser.add_subparsers(dest="command"))
>>> config_of(parser.parse_args(["study", "lighttrack", "--codecs", "BIN", "DSD-BIN", "--seeds", "2"]))
LighttrackStudyConfig(jobs=2, reduction=None, steps=None, train_overrides={}, codecs=('BIN', 'DSD-BIN'), seeds=2, decodings=('argmax', 'median'), episodes=30, eval_seed=0, demos=None, ceiling=True, termination='paper')
>>> parser.parse_args(["study", "bridge-mix", "--configs", "5"]).configs
5
"""

from __future__ import annotations

import argparse
import shlex
import sys
import typing



def _config_class(name: str):
    from dsd_bench.studies.registry import get_study

    return get_study(name).config_class()


def config_of(args):
    """The study config the parsed flags of ``dsd-bench study NAME`` describe."""
    from dsd_bench.studies.config import cli_fields

    cls = _config_class(args.suite)
    return cls(**{f.name: getattr(args, f.name) for f in cli_fields(cls)})


def cmd_study(args) -> int:
    """Train and evaluate the reference policy per method and seed; write the study table and figure."""
    from dsd_bench.studies.registry import get_study

    study = get_study(args.suite)
    config = config_of(args)
    command = " ".join(["dsd-bench"] + [shlex.quote(a) for a in sys.argv[1:]]) if sys.argv[1:2] == ["study"] \
        else None
    out = args.out or config.DEFAULT_OUT
    doc = study.run_function()(config, out, progress=not args.quiet, command=command)
    print((f"{out}/study.md").replace("//", "/"))
    print(study.render_function()(doc))
    return 0


def _argument(f, doc: str, hint) -> tuple[list[str], dict]:
    """``(flags, add_argument keywords)`` of one config field."""
    from dsd_bench.studies.config import default_of

    flag, default = "--" + f.name.replace("_", "-"), default_of(f)
    if hint is bool:
        return ([flag], dict(action="store_true", help=doc)) if not default else \
            (["--no-" + flag[2:]], dict(action="store_false", dest=f.name, help=doc))
    inner = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    kw = dict(dest=f.name, default=default, help=f"{doc} (default: {_shown(default)})")
    if inner[0] is tuple:
        kw["nargs"] = "+"
    else:
        kw["type"] = inner[0]
    kw.update({k: f.metadata[k] for k in ("choices", "metavar") if k in f.metadata})
    return [flag], kw


def _shown(value) -> str:
    return " ".join(map(str, value)) if isinstance(value, tuple) else str(value)


class _ForeignFlag(argparse.Action):
    """A flag of another study: using it is a usage error that names it and the studies that take it."""

    def __init__(self, option_strings, dest, owners=(), **kw):
        self.owners = owners
        super().__init__(option_strings, dest, nargs="*", help=argparse.SUPPRESS, default=argparse.SUPPRESS)

    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(f"{option_string} is a flag of `dsd-bench study {' | '.join(self.owners)}`, not of "
                     f"`{parser.prog}`")


def _flags_of(name: str) -> dict:
    """``{flag: add_argument keywords}`` of study ``name``."""
    from dsd_bench._config_docs import field_docs
    from dsd_bench.studies.config import cli_fields

    cls = _config_class(name)
    docs, hints = field_docs(cls), typing.get_type_hints(cls)
    out = {}
    for f in cli_fields(cls):
        flags, kw = _argument(f, docs.get(f.name, f.name), hints[f.name])
        out[flags[0]] = kw
    return out


def add_parser(subparsers) -> None:
    """Register the ``study`` sub-command with one sub-command per study."""
    from dsd_bench.cli.common import out_dir_arg

    from dsd_bench.errors import DSDBenchError
    from dsd_bench.studies.registry import get_study, study_names, study_origins

    p = subparsers.add_parser("study", help=cmd_study.__doc__, description=cmd_study.__doc__)
    studies = p.add_subparsers(dest="suite", metavar="STUDY", required=True)
    flags, broken = {}, {}
    for name in study_names():
        try:
            flags[name] = _flags_of(name)
        except DSDBenchError as exc:   # a plugin that cannot be loaded breaks only its own sub-command
            broken[name] = exc
    for name, exc in broken.items():
        studies.add_parser(name, help=f"(cannot be loaded: {exc})").set_defaults(func=_refuse(exc))
    origins = study_origins()
    for name in flags:
        cls = _config_class(name)
        sp = studies.add_parser(name, help=cls.__doc__, description=f"{cls.__doc__} From {origins[name]}; its "
                                                                     f"config: {cls.__module__}.{cls.__name__}.")
        for flag, kw in flags[name].items():
            sp.add_argument(flag, **kw)
        sp.add_argument("--out", default=None, type=out_dir_arg, help=f"output directory (default: "
                                                                      f"{cls.DEFAULT_OUT})")
        sp.add_argument("--quiet", action="store_true", help="no progress bars")
        for flag in sorted({f for other in flags.values() for f in other} - set(flags[name])):
            sp.add_argument(flag, action=_ForeignFlag, owners=[n for n in flags if flag in flags[n]])
        sp.set_defaults(func=cmd_study, interrupted="interrupted; rerun the same command to continue (it skips "
                                                     "trained checkpoints and finished evaluations)")


def _refuse(exc):
    def refuse(args):
        raise exc
    return refuse
