"""``dsd-bench analyze``: the Problems 1-3 diagnostics and the tokenizer metrics, one table row per codec.

Thin over :func:`dsd_bench.metrics.representation.analyze`: every codec is fitted
on the same chunks and measured on the same held-out ones (the last ``--holdout``
of each dataset): speed invariance, cross-dataset agreement, direction distortion;
reconstruction error, tokens per chunk, compression, vocabulary use, decode
failures of random and of one-token-changed sequences, latency. Without ``--data`` it
uses two synthetic datasets of speed-varied chunks
(:func:`~dsd_bench.metrics.representation.synthetic_datasets`); ``--data PATH``
reads a ``.npz`` file of raw chunks ``(N, T, 7)``, one array per dataset (the
first two, or those named by ``--datasets``, form the pair). ``--mixture DIR``
reads a mixture written by ``dsd-bench demos --mixture`` (actions converted to
physical units, cut into ``--chunk-len`` windows) and reports every dataset pair,
plus each dataset's percentile statistics. Prints the table(s) and writes
``OUT/analysis.md`` and ``OUT/analysis.json``.

``--replay --suite lighttrack`` measures the codec ceiling instead
(:func:`dsd_bench.analysis.replay.replay_ceiling`): every demo replayed open-loop in the
env through each codec (its own 20-step chunks, encoded and decoded, the first 10
steps executed; ``none`` replays the raw actions), scored like the harness. The
demos are ``--demos DIR`` (a dataset directory written by ``dsd-bench demos``) or the
50 generated ones (5 speeds x 10 repetitions, ``--seed``) with ``--profile`` (default
``constant``). Prints the table and writes ``OUT/replay.md`` and ``OUT/replay.json``.

``--replay --suite S --demos-per-task N --held-out M`` measures it on held-out demos, for every suite of
:data:`~dsd_bench.analysis.ceiling.CEILING_SUITES` (:func:`dsd_bench.analysis.ceiling.held_out_ceiling`): per task
(``--tasks``, default all), the scripted expert's first ``N`` successful demos fit every codec and the next ``M``
(never fitted on) are replayed (``--in-sample`` replays the fitting ones); success % per codec, then each codec's
reconstruction of the executed steps. The LIBERO-style suites and Bridge always replay held-out demos (``N``, ``M``
default 20 and 5); LightTrack does when ``--demos-per-task`` or ``--held-out`` is given. ``--json FILE`` also
writes the JSON there (any analysis).

Files of an earlier analysis in ``OUT`` are replaced, with a ``note:`` line on stderr
before the analysis starts (the README runs two analyses into each default folder).

>>> import argparse
>>> parser = argparse.ArgumentParser(prog="dsd-bench")
>>> add_parser(parser.add_subparsers(dest="command"))
>>> args = parser.parse_args(["analyze", "--codecs", "BIN", "DSD-BIN"])
>>> args.codecs, args.chunk_len, args.data
(['BIN', 'DSD-BIN'], 20, None)
>>> args = parser.parse_args(["analyze", "--replay", "--suite", "lighttrack", "--profile", "corners"])
>>> args.replay, args.suite, args.profile, args.horizon, args.demos
(True, 'lighttrack', 'corners', None, None)
>>> args = parser.parse_args(["analyze", "--replay", "--suite", "bridge", "--held-out", "2", "--tasks", "0", "1"])
>>> args.suite, args.demos_per_task, args.held_out, args.tasks, args.in_sample, args.json
('bridge', None, 2, [0, 1], False, None)
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

DEFAULT_CODECS = ("BIN", "DSD-BIN", "BEAST", "DSD-BEAST")


def load_chunks(path, names=None) -> dict:
    """``{dataset: raw chunks}`` from a ``.npz`` file (no pickles), in file order or the order of ``names``."""
    import zipfile

    import numpy as np

    from dsd_bench.errors import UnknownNameError, UsageError

    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise ValueError(f"it holds one {type(loaded).__name__}, not named arrays")
        with loaded as f:
            data = {k: f[k] for k in f.files}
    except FileNotFoundError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise UsageError(f"--data: expected a .npz file of raw chunks (N, T, 7), one array per dataset "
                         f"(numpy.savez), received {str(path)!r} ({exc})") from exc
    if names:
        missing = [n for n in names if n not in data]
        if missing:
            raise UnknownNameError(f"--datasets: {missing} are not in {path} (it holds {sorted(data)})")
        data = {n: data[n] for n in names}
    return data


def _notice_replaced(out, stem: str = "analysis") -> None:
    """One line on stderr, before the analysis starts, when it will replace the files of an earlier one in ``out``."""
    import sys

    held = [name for name in (f"{stem}.md", f"{stem}.json") if (Path(out) / name).exists()]
    if held:
        print(f"note: {Path(out)} holds an earlier {' and '.join(held)}: this analysis replaces them (pass --out DIR "
              "to keep them)", file=sys.stderr)


def _write(out, text: str, payload: dict, stem: str = "analysis", json_file=None) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    content = json.dumps(payload, indent=2)
    targets = [(out / f"{stem}.md", text), (out / f"{stem}.json", content)]
    for path, body in targets + ([(Path(json_file), content)] if json_file else []):
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(body)
        os.replace(tmp, path)


def _cmd_mixture(args) -> int:
    import itertools

    import numpy as np

    from dsd_bench.demos.mixture import load_mixture_actions, mixture_chunks
    from dsd_bench.metrics.representation import analyze, format_markdown, format_tokenizer_markdown

    actions = load_mixture_actions(args.mixture)
    _notice_replaced(args.out)
    chunks = mixture_chunks(actions, args.chunk_len)
    names = list(chunks)
    lines = [f"# Representation diagnostics: mixture `{args.mixture}`\n",
             "Per-dataset physical actions (m, rad): 1st / 99th percentiles of dx, dy, dz; chunks of "
             f"{args.chunk_len} steps.\n", "| dataset | episodes | chunks | q01 (dx, dy, dz) | q99 (dx, dy, dz) |",
             "|---|---|---|---|---|"]
    stats = {}
    for n in names:
        flat = np.concatenate(actions[n])
        q01, q99 = np.percentile(flat[:, :3], 1, axis=0), np.percentile(flat[:, :3], 99, axis=0)
        stats[n] = {"q01": q01.tolist(), "q99": q99.tolist(), "chunks": int(len(chunks[n]))}
        lines.append(f"| {n} | {len(actions[n])} | {len(chunks[n])} | {np.round(q01, 4).tolist()} | "
                     f"{np.round(q99, 4).tolist()} |")
    pairs = {}
    for a, b in itertools.combinations(names, 2):
        rows = analyze(args.codecs, data={a: chunks[a], b: chunks[b]}, seed=args.seed, holdout=args.holdout)
        pairs[f"{a}|{b}"] = rows
        lines += ["", f"## A = `{a}`, B = `{b}`", "", format_markdown(rows), "", format_tokenizer_markdown(rows)]
    text = "\n".join(lines) + "\n"
    _write(args.out, text, {"data": str(args.mixture), "statistics": stats, "pairs": pairs}, json_file=args.json)
    print(text)
    print(f"written: {Path(args.out) / 'analysis.md'}, {Path(args.out) / 'analysis.json'}")
    return 0


def _replay_demos(args):
    """The demos of ``--replay`` (from ``--demos`` or generated) and a line saying where they came from."""
    from dsd_bench.demos.lighttrack import dataset_settings, generate_demos, load_demos
    from dsd_bench.errors import UsageError

    if args.demos is None:
        profile = args.profile or "constant"
        demos = generate_demos(n_speeds=5, reps=10, seed=args.seed, profile=profile, progress=not args.quiet)
        return demos, f"generated: 5 speeds x 10 repetitions, seed {args.seed}, profile `{profile}`"
    path = Path(args.demos)
    if not (path / "generation.json").is_file() and not any(path.glob("data/*.hdf5")):
        raise UsageError(f"--demos: expected a dataset directory written by `dsd-bench demos --suite lighttrack "
                        f"--out DIR` (DIR/lighttrack-triangle-v0), received {str(path)!r}")
    settings = dataset_settings(path)
    if args.profile is not None and args.profile != settings["profile"]:
        raise UsageError(f"--profile: the demos in {str(path)!r} were generated with profile "
                        f"{settings['profile']!r}, but --profile {args.profile} was asked for; omit --profile or "
                        "pass the dataset's")
    return load_demos(path), f"`{path}` (profile `{settings['profile']}`)"


def _refuse_codec_options(args) -> None:
    from dsd_bench.errors import UsageError

    slashed = [c for c in args.codecs if "/" in c]
    if slashed:
        raise UsageError(f"--codecs: {slashed}: codec options after a slash are for the held-out ceiling only "
                         "(--replay with --demos-per-task / --held-out, or a suite other than lighttrack)")


def _cmd_held_out(args) -> int:
    from dsd_bench.analysis.ceiling import _describe, format_held_out, held_out_ceiling
    from dsd_bench.errors import UsageError

    if args.demos is not None:
        raise UsageError("--demos: not with the held-out ceiling (it makes its demos with the suite's scripted "
                         "expert); pass --demos DIR without --demos-per-task / --held-out for LightTrack's replay")
    if args.profile is not None and args.suite != "lighttrack":
        raise UsageError(f"--profile: only LightTrack's demos have a speed profile, received --suite {args.suite}")
    _notice_replaced(args.out, "replay")
    table = held_out_ceiling(args.suite, args.codecs, demos_per_task=20 if args.demos_per_task is None else
                             args.demos_per_task, held_out=5 if args.held_out is None else args.held_out,
                             tasks=args.tasks, chunk_len=args.chunk_len, horizon=args.horizon or 10,
                             in_sample=args.in_sample, seed=args.seed, profile=args.profile, progress=not args.quiet,
                             log=None if args.quiet else print)
    st = table["settings"]
    text = (f"# Codec ceiling: open-loop replay of the {args.suite} demos\n\nTasks {st['tasks']}"
            + (f"; tasks with fewer successful demos than asked: {st['short']}" if st["short"] else "")
            + f". {_describe({args.suite: table})}\n\n{format_held_out(table)}\n")
    _write(args.out, text, table, stem="replay", json_file=args.json)
    out = Path(args.out)
    print(text)
    print(f"written: {out / 'replay.md'}, {out / 'replay.json'}" + (f", {args.json}" if args.json else ""))
    return 0


def _cmd_replay(args) -> int:
    from dsd_bench.analysis.ceiling import CEILING_SUITES
    from dsd_bench.analysis.replay import format_ceiling, replay_ceiling
    from dsd_bench.errors import UsageError

    for flag, value in (("--data", args.data), ("--mixture", args.mixture), ("--datasets", args.datasets)):
        if value is not None:
            raise UsageError(f"{flag}: not used with --replay (it replays the suite's demos; see --demos)")
    if args.suite is None:
        raise UsageError(f"--replay: expected --suite lighttrack or another of {list(CEILING_SUITES[1:])} (the "
                         "suite whose demos are replayed)")
    if args.suite != "lighttrack" or args.demos_per_task is not None or args.held_out is not None:
        return _cmd_held_out(args)
    _refuse_codec_options(args)
    for flag, value in (("--tasks", args.tasks), ("--in-sample", args.in_sample or None)):
        if value is not None:
            raise UsageError(f"{flag}: only with the held-out ceiling (--demos-per-task N / --held-out M)")
    demos, source = _replay_demos(args)
    _notice_replaced(args.out, "replay")
    table = replay_ceiling(demos, args.codecs, chunk_len=args.chunk_len, horizon=args.horizon or 10,
                           progress=not args.quiet)
    st = table["settings"]
    text = (f"# Codec ceiling: open-loop replay of the {args.suite} demos\n\n"
            f"Demos: {source}; {st['n_demos']} demos, {100 * st['demo_success_rate']:.0f} % successful.\n"
            f"Every {st['horizon']} steps the demo's own next {st['chunk_len']}-step chunk (padded with its last "
            f"action) is encoded and decoded (codecs fitted on all the demos' chunks as dataset `{st['dataset']}`) "
            f"and its first {st['horizon']} actions executed; `none` replays the raw actions. Scored like the "
            "harness (reference: the 50 constant-speed demos).\n\n" + format_ceiling(table) + "\n")
    _write(args.out, text, {"demos": source, **table}, stem="replay", json_file=args.json)
    out = Path(args.out)
    print(text)
    print(f"written: {out / 'replay.md'}, {out / 'replay.json'}")
    return 0


def cmd_analyze(args) -> int:
    """Measure speed invariance, cross-dataset token agreement, direction distortion and the tokenizer metrics
    (reconstruction, tokens, vocabulary use, decode failures, latency) per codec (or, with --replay, each codec's
    open-loop replay ceiling on a suite's demos)."""
    from dsd_bench.errors import UsageError
    from dsd_bench.metrics.representation import analyze, format_markdown, format_tokenizer_markdown

    if getattr(args, "out", None) is None:   # each kind of analysis has its own default folder
        args.out = ("analysis/replay" if getattr(args, "replay", False)
                    else "analysis/mixture" if getattr(args, "mixture", None) else "analysis/codecs")
    if getattr(args, "replay", False):
        return _cmd_replay(args)
    for flag, value in (("--suite", getattr(args, "suite", None)), ("--demos", getattr(args, "demos", None)),
                        ("--profile", getattr(args, "profile", None)), ("--horizon", getattr(args, "horizon", None)),
                        ("--demos-per-task", getattr(args, "demos_per_task", None)),
                        ("--held-out", getattr(args, "held_out", None)), ("--tasks", getattr(args, "tasks", None)),
                        ("--in-sample", getattr(args, "in_sample", False) or None)):
        if value is not None:
            raise UsageError(f"{flag}: only with --replay")
    _refuse_codec_options(args)
    if getattr(args, "mixture", None):
        return _cmd_mixture(args)
    data = load_chunks(args.data, args.datasets) if args.data else None
    _notice_replaced(args.out)
    rows = analyze(args.codecs, data=data, chunk_len=args.chunk_len, n_chunks=args.n_chunks, seed=args.seed,
                   holdout=args.holdout)
    a, b = rows[0]["datasets"]
    source = f"`{args.data}`" if args.data else f"synthetic (seed {args.seed}, {args.n_chunks} chunks each)"
    table = format_markdown(rows) + "\n\n" + format_tokenizer_markdown(rows)
    fit = ", ".join(f"{n} {k}" for n, k in rows[0]["n_fit"].items())
    where = (f"A's {rows[0]['n_eval']} held-out chunks (holdout {args.holdout})" if args.holdout else
             f"A's {rows[0]['n_eval']} chunks, the fitted ones (holdout 0)")
    text = (f"# Representation diagnostics\n\nData: {source}; datasets A = `{a}`, B = `{b}`. Codecs fitted on "
            f"{fit} chunks; measured on {where}.\n"
            f"Speed invariance: A's chunks at speed factors 0.5, 0.75, 1.5, 2 against 1 (direction tokens).\n"
            f"Agreement: A's chunks encoded with A's and with B's statistics (all tokens).\n"
            f"Distortion: A's chunks encoded with A's statistics, decoded with B's (translation angle).\n"
            f"Reconstruction (A's statistics): per-step translation error, translation angle, rotation angle, "
            f"gripper flips. Compression: T x 7 values over the mean emitted tokens. Ids used and entropy: A's and "
            f"B's held-out tokens. Decode failures (DecodeError, A's statistics): 1000 uniformly random sequences; "
            f"each held-out chunk's tokens with one token changed. Latency: one chunk, median of 30 calls, one "
            f"BLAS thread.\n\n"
            f"{table}\n")
    _write(args.out, text, {"data": str(args.data) if args.data else "synthetic", "seed": args.seed,
                            "holdout": args.holdout, "rows": rows}, json_file=args.json)
    out = Path(args.out)
    print(table)
    print(f"written: {out / 'analysis.md'}, {out / 'analysis.json'}")
    return 0


def _holdout(text: str) -> float:
    value = float(text)
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"expected a fraction in [0, 1), received {text}")
    return value


def add_parser(subparsers) -> None:
    """Register the ``analyze`` sub-command."""
    from dsd_bench.analysis.ceiling import CEILING_SUITES
    from dsd_bench.cli.common import int_arg, out_dir_arg
    from dsd_bench.codecs import codec_name_arg
    from dsd_bench.experts.tracker import PROFILES

    p = subparsers.add_parser("analyze", help=cmd_analyze.__doc__, description=cmd_analyze.__doc__)
    def codec_arg(text: str) -> str:   # with --replay a BEAST codec may carry /n_ctrl=N, /degree=P
        base, sep, opts = text.partition("/")
        return codec_name_arg(base) + sep + opts

    p.add_argument("--codecs", nargs="+", type=codec_arg, default=list(DEFAULT_CODECS), metavar="CODEC",
                   help="codecs to compare: BIN, DSD-BIN, BEAST, DSD-BEAST, FAST, DSD-FAST, FSQ, DSD-FSQ, VQ, DSD-VQ "
                        "(the last four train with torch), raw ones optionally with bounds, e.g. BIN[minmax] "
                        "(default: BIN DSD-BIN BEAST DSD-BEAST); with --replay a BEAST codec may carry options "
                        "after a slash, BEAST/degree=2, BEAST/n_ctrl=14/degree=3")
    p.add_argument("--data", default=None,
                   help="a .npz file of raw chunks (N, T, 7), one array per dataset (default: synthetic data)")
    p.add_argument("--mixture", default=None, metavar="DIR",
                   help="a mixture directory from `dsd-bench demos --mixture`: diagnostics for every dataset pair")
    p.add_argument("--datasets", nargs=2, default=None, metavar=("A", "B"),
                   help="which two arrays of --data to compare (default: the first two)")
    p.add_argument("--chunk-len", type=int_arg(1), default=20,
                   help="steps per chunk: synthetic, or with --replay the demo chunks (default 20)")
    p.add_argument("--n-chunks", type=int_arg(1), default=200, help="synthetic chunks per dataset (default 200)")
    p.add_argument("--holdout", type=_holdout, default=0.2,
                   help="fraction of each dataset's chunks (the last ones) held out of fitting and measured on; 0 "
                        "measures on the fitted chunks (default 0.2)")
    p.add_argument("--seed", type=int_arg(0), default=0,
                   help="seed of the synthetic data, or with --replay of the generated demos (default 0)")
    p.add_argument("--out", default=None, type=out_dir_arg,
                   help="folder for analysis.md and analysis.json (replay.md, replay.json) (default: analysis/codecs, "
                        "analysis/mixture with --mixture, analysis/replay with --replay); an earlier analysis there is replaced, "
                        "with a note")
    p.add_argument("--replay", action="store_true",
                   help="the codec ceiling: replay the suite's demos open-loop through each codec (and none)")
    p.add_argument("--suite", choices=CEILING_SUITES, default=None, help="with --replay: whose demos")
    p.add_argument("--demos-per-task", type=int_arg(1), default=None, metavar="N",
                   help="with --replay: the held-out ceiling's fitting demos per task (default 20)")
    p.add_argument("--held-out", type=int_arg(1), default=None, metavar="M",
                   help="with --replay: held-out demos per task, replayed (default 5)")
    p.add_argument("--tasks", nargs="+", type=int_arg(0), default=None, metavar="TASK",
                   help="with --replay: the held-out ceiling's tasks (default: all of the suite's)")
    p.add_argument("--in-sample", action="store_true",
                   help="with --replay: the held-out ceiling replays its fitting demos instead")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the analysis's JSON to FILE")
    p.add_argument("--demos", default=None, metavar="DIR",
                   help="with --replay: a dataset directory from `dsd-bench demos` (default: 50 generated demos)")
    p.add_argument("--profile", choices=PROFILES, default=None,
                   help="with --replay: speed profile of the generated demos (default constant), or the one "
                        "--demos must have")
    p.add_argument("--horizon", type=int_arg(1), default=None,
                   help="with --replay: decoded actions executed per chunk (default 10)")
    p.add_argument("--quiet", action="store_true", help="with --replay: no progress bar")
    p.set_defaults(func=cmd_analyze)
