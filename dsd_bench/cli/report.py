"""``dsd-bench report``, ``dsd-bench compare`` and ``dsd-bench leaderboard {submit,build,check,verify}``.

Thin over :mod:`dsd_bench.analysis.report`, :mod:`dsd_bench.analysis.plots` and :mod:`dsd_bench.leaderboard`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

_RESULTS_HELP = "a run directory (with episodes.jsonl), an episodes .jsonl file, or a directory of run directories"


def _out_dir(args, first) -> Path:
    from dsd_bench.analysis.report import default_out_dir

    return Path(args.out) if args.out else default_out_dir(first)


def _reference(suite: str, file=None):
    """The reference path: from ``file`` (JSON list, or object with ``"reference"``), else ``suite``'s scorer."""
    import json

    from dsd_bench.errors import UnknownNameError
    from dsd_bench.suites.suite import get_suite

    if file is not None:
        from dsd_bench.errors import UsageError

        try:
            data = json.loads(Path(file).read_text())
            return data["reference"] if isinstance(data, dict) else data
        except (ValueError, KeyError) as exc:
            raise UsageError(f"--reference: expected a JSON list of [u, v] points or an object with 'reference', "
                             f"received {str(file)!r} ({type(exc).__name__}: {exc})") from exc
    try:
        scorer = get_suite(suite).make_scorer(0)
    except UnknownNameError:
        return None
    return getattr(scorer, "reference", None)


def _page_or_dir_arg(text: str) -> str:
    """``--out`` of ``report``/``compare``: a directory, or with ``--html`` the page itself (a path ending in .html)."""
    from dsd_bench.cli.common import out_dir_arg

    if text.lower().endswith(".html"):
        out_dir_arg(str(Path(text).parent))
        if Path(text).is_dir():
            raise argparse.ArgumentTypeError(f"expected a page file FILE.html, received the directory {text!r}")
        return text
    return out_dir_arg(text)


def _html_target(args, first, stem: str) -> tuple[Path, Path | None]:
    """``(output directory, page path or None)``: ``--out FILE.html`` names the page (its tables' files go beside
    it), else the page is ``<out>/<stem>.html`` with ``--html``."""
    from dsd_bench.errors import UsageError

    if args.out and args.out.lower().endswith(".html"):
        if not args.html:
            raise UsageError(f"--out {args.out!r}: a page file needs --html; expected a directory without it")
        return Path(args.out).parent, Path(args.out)
    out = _out_dir(args, first)
    return out, (out / f"{stem}.html" if args.html else None)


def _cmd_study_page(args) -> int:
    from dsd_bench.analysis.html_report import write_page
    from dsd_bench.analysis.html_study import study_page
    from dsd_bench.errors import UsageError

    if not args.html:
        raise UsageError(f"{args.results[0]!r} is a study folder: its tables are its study.md; pass --html for its "
                         "page, or give run directories")
    page_path = Path(args.out) if args.out and args.out.lower().endswith(".html") else \
        (Path(args.out) if args.out else Path(args.results[0])) / "study.html"
    print(f"written: {write_page(study_page(args.results[0], page_path), page_path)}")
    return 0


def _cmd_report(args) -> int:
    from dsd_bench.analysis import report as rep
    from dsd_bench.analysis.html_study import is_study_dir

    if len(args.results) == 1 and is_study_dir(args.results[0]):
        return _cmd_study_page(args)
    runs = rep.load_runs(args.results)
    data = rep.report(runs)
    text = rep.render_report(data)
    out, page_path = _html_target(args, args.results[0], "report")
    written = rep.write_outputs(out, "report", text, rep.report_rows(data), data)
    if args.plots:
        from dsd_bench.analysis.plots import plot_paths, plot_success_rates

        written.append(plot_success_rates(runs, out / "success.png"))
        path_suites = sorted({r["suite"] for run in runs for r in run.records if r.get("path")})
        for suite in path_suites:
            ref = _reference(suite, args.reference)
            if ref is not None:
                per_run = [(run.label, [r for r in run.records if r.get("suite") == suite]) for run in runs]
                written.append(plot_paths(per_run, ref, out / f"paths-{suite}.png", title=suite))
    if page_path is not None:
        from dsd_bench.analysis.html_report import report_page, write_page

        path_suites = sorted({r["suite"] for run in runs for r in run.records if r.get("path")})
        # the path figure needs one reference: --reference, else the path suite's own (one path suite only)
        reference = _reference(path_suites[0], args.reference) if len(path_suites) == 1 else None
        written.append(write_page(report_page(runs, page_path, reference=reference), page_path))
    print(text)
    print("written: " + ", ".join(str(p) for p in written))
    return 0


def _cmd_compare(args) -> int:
    from dsd_bench.analysis import report as rep

    a, b = rep.load_runs([args.a, args.b])
    data = rep.compare(a, b, n_boot=args.n_boot, seed=args.seed)
    text = rep.render_compare(data)
    out, page_path = _html_target(args, args.a, "compare")
    written = rep.write_outputs(out, "compare", text, rep.compare_rows(data), data)
    if page_path is not None:
        from dsd_bench.analysis.html_report import compare_page, write_page

        written.append(write_page(compare_page(a, b, data, page_path), page_path))
    print(text)
    print("written: " + ", ".join(str(p) for p in written))
    return 0


def _check_board(board) -> None:
    """A leaderboard directory must exist with its ``schema.json`` (a dsd-bench checkout's ``leaderboard/``)."""
    from dsd_bench.errors import UsageError

    board = Path(board)
    missing = board if not board.is_dir() else board / "schema.json"
    if not missing.exists():
        raise UsageError(f"--dir {str(board)!r}: expected a leaderboard directory with schema.json and submissions/, "
                         f"but {str(missing)!r} does not exist; run this from the root of a dsd-bench checkout, or "
                         f"pass --dir PATH/TO/leaderboard")


def _cmd_submit(args) -> int:
    from dsd_bench.errors import UsageError
    from dsd_bench.leaderboard import submit

    _check_board(args.dir)
    rebuild = None
    if args.rebuild is not None:
        rebuild = {"command": args.rebuild, "seed": args.rebuild_seed, "git_commit": args.rebuild_commit}
    elif args.rebuild_seed is not None or args.rebuild_commit is not None:
        raise UsageError("--rebuild-seed/--rebuild-commit: they describe --rebuild COMMAND, which was not given; "
                         "pass --rebuild with the command that trains the checkpoint")
    path = submit(args.results, args.name, args.run_command, args.dir, force=args.force, rebuild=rebuild,
                  method=args.method)
    print(f"wrote {path}; now run `dsd-bench leaderboard build` and commit both")
    return 0


def _cmd_build(args) -> int:
    from dsd_bench.leaderboard import build

    _check_board(args.dir)
    build(args.dir, plots=not args.no_plots)
    print(f"wrote {Path(args.dir) / 'README.md'}")
    if args.html:
        from dsd_bench.leaderboard.html import build_html

        pages = build_html(args.dir)
        print(f"wrote {pages[0]} and {len(pages) - 1} study pages")
    return 0


def _cmd_check(args) -> int:
    from dsd_bench.leaderboard import check

    _check_board(args.dir)
    problems = check(args.dir)
    for p in problems:
        print(f"leaderboard: {p}", file=sys.stderr)
    if not problems:
        print(f"leaderboard {args.dir}: all submissions valid, README.md up to date")
    return 1 if problems else 0


def _cmd_verify(args) -> int:
    import json
    import os

    from dsd_bench.errors import UsageError
    from dsd_bench.leaderboard import (record_verification, required_extras, resolve_submission, validate_submission,
                                       verify_submission)

    _check_board(args.dir)
    if args.record and (args.episodes is not None or args.time_limit is not None):
        raise UsageError("--record with --episodes/--time-limit: only a re-run of every episode can make a row "
                         "reproduced; drop them to re-run all of its episodes")
    paths = [resolve_submission(s, args.dir) for s in args.submissions] or \
        sorted((Path(args.dir) / "submissions").glob("*.json"))
    if args.print_extras:
        subs = [validate_submission(json.loads(p.read_text()), args.dir) for p in paths]
        for extra in required_extras(subs):
            print(extra)
        return 0
    failed = 0
    for p in paths:
        shown = os.path.relpath(p) if not os.path.relpath(p).startswith("..") else str(p)
        result = verify_submission(p, episodes=args.episodes, time_limit=args.time_limit, workers=args.workers,
                                   leaderboard_dir=args.dir)
        result.source = shown
        print(result.line(), flush=True)
        if args.record and record_verification(p, result, f"dsd-bench leaderboard verify {shown} --record"):
            status = "reproduced" if result.outcome == "matched" else "reported"
            print(f"{shown}: status is now {status}; run `dsd-bench leaderboard build` and commit both")
        failed += result.failed
    if failed:
        print(f"leaderboard verify: {failed} of {len(paths)} submissions failed (a mismatch, or a 'reproduced' row "
              "that cannot be re-run here)", file=sys.stderr)
    return 1 if failed else 0


def _usage(parser):
    def show_help(args) -> int:
        parser.print_help()
        return 2

    return show_help


def add_parser(subparsers) -> None:
    from dsd_bench.cli.common import int_arg

    p = subparsers.add_parser(
        "report", help="success rates (Wilson 95 %% CI) and LightTrack DTW/Score tables of finished runs",
        description="Tables over one or more runs: success rate per task and suite with Wilson 95 %% intervals; "
                    "for LightTrack the paper's DTW (x1e-2) and Score averages and bests, one row per run. "
                    "Prints markdown and writes report.md, report.csv and report.json.")
    p.add_argument("results", nargs="+", metavar="RESULTS", help=_RESULTS_HELP + ", or one study folder (with "
                   "--html: its page)")
    p.add_argument("--out", default=None, type=_page_or_dir_arg,
                   help="output directory (default: the first run's directory); with --html a path ending in .html "
                        "names the page (the tables' files go beside it)")
    p.add_argument("--html", action="store_true",
                   help="also write one self-contained HTML page (report.html; for a study folder study.html): "
                        "summary, Wilson intervals, per-task table, LightTrack metrics, figures, paired "
                        "comparisons of several runs, the rollout videos grouped by task and outcome")
    p.add_argument("--plots", action="store_true",
                   help="also write success.png and, for path suites, paths-<suite>.png against the reference")
    p.add_argument("--reference", default=None, metavar="FILE",
                   help="reference path for the path figure: a JSON list of [u, v] or an object with 'reference' "
                        "(default: the suite's own, generated from its demos on first use)")
    p.set_defaults(func=_cmd_report)

    p = subparsers.add_parser(
        "compare", help="paired comparison B - A of two runs: bootstrap CI, exact McNemar, Holm",
        description="Match the episodes of A and B by (suite, task_id, episode, seed) and report B - A per suite: "
                    "success difference with a paired, task-stratified bootstrap 95 %% CI and the exact McNemar "
                    "p-value (Holm-adjusted across suites); for LightTrack also DTW and Score differences. "
                    "Writes compare.md, compare.csv and compare.json.")
    p.add_argument("a", metavar="A", help=_RESULTS_HELP)
    p.add_argument("b", metavar="B", help=_RESULTS_HELP)
    p.add_argument("--out", default=None, type=_page_or_dir_arg,
                   help="output directory (default: A's directory); with --html a path ending in .html names the page")
    p.add_argument("--html", action="store_true",
                   help="also write compare.html: the paired table, both runs' tasks, the trials filmed in both "
                        "side by side")
    p.add_argument("--n-boot", type=int, default=10000, help="bootstrap resamples (default 10000)")
    p.add_argument("--seed", type=int_arg(0), default=0, help="bootstrap seed (default 0)")
    p.set_defaults(func=_cmd_compare)

    p = subparsers.add_parser("leaderboard", help="submit a run, rebuild or check leaderboard/",
                              description="Leaderboard submissions (data) and the README generated from them.")
    p.set_defaults(func=_usage(p))
    sub = p.add_subparsers(dest="leaderboard_command", metavar="ACTION")
    s = sub.add_parser("submit", help="write submissions/<slug>.json from a run",
                       description="Make a submission from a run directory's summary.json and write it to "
                                   "submissions/<slug of NAME>.json.")
    s.add_argument("results", metavar="RESULTS", help="run directory with summary.json, or that file")
    s.add_argument("--name", required=True, help="display name of the entry")
    s.add_argument("--command", dest="run_command", default=None,
                   help="the exact command that produced the run (required unless the run recorded it)")
    s.add_argument("--method", default=None,
                   help="the method this run is one suite of: the libero-style table gives one row per method over "
                        "the four LIBERO-style suites (default: the name)")
    s.add_argument("--force", action="store_true", help="overwrite an existing submission of that name")
    s.add_argument("--rebuild", default=None, metavar="COMMAND",
                   help="checkpoint policies: the command that trains the weights (e.g. the study command)")
    s.add_argument("--rebuild-seed", type=int_arg(0), default=None, metavar="SEED",
                   help="the training seed of this checkpoint among those --rebuild trains")
    s.add_argument("--rebuild-commit", default=None, metavar="SHA", help="the git commit to run --rebuild at")
    s.set_defaults(func=_cmd_submit)
    s = sub.add_parser("build", help="regenerate README.md and plots/ from submissions/")
    s.add_argument("--no-plots", action="store_true", help="only README.md")
    s.add_argument("--html", action="store_true",
                   help="also write index.html (every table, status, provenance, links to the studies) and each "
                        "study's study.html: the page the Pages workflow publishes")
    s.set_defaults(func=_cmd_build)
    s = sub.add_parser("check", help="validate every submission and check README.md is up to date (exit 1 if not)")
    s.set_defaults(func=_cmd_check)
    s = sub.add_parser(
        "verify", help="re-run submissions here and compare every episode (exit 1 on a mismatch)",
        description="Re-run each submission's settings through the harness and compare every episode's seed, "
                    "success and (LightTrack) DTW to 1e-6 with the submitted ones; print the first difference. "
                    "Re-runs scripted, random and module:factory policies and checkpoints whose files match the "
                    "recorded SHA-256; says why it does not re-run the others. Exit 1 on a mismatch, or when a "
                    "'reproduced' row cannot be re-run here.")
    s.add_argument("submissions", nargs="*", metavar="SUBMISSION",
                   help="submission files or names in submissions/ (default: every submission)")
    s.add_argument("--episodes", type=int, default=None, metavar="K",
                   help="re-run only the first K episodes per task (the same seeds: a deterministic subset)")
    s.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                   help="re-run per submission at most what fits in SECONDS, by its recorded wall time")
    s.add_argument("--workers", type=int, default=1, help="harness sub-envs (results do not depend on it)")
    s.add_argument("--record", action="store_true",
                   help="write the result into each submission: 'reproduced' after a full match, 'reported' after a "
                        "mismatch (then run `dsd-bench leaderboard build`)")
    s.add_argument("--print-extras", action="store_true",
                   help="only print the dsd-bench extras (e.g. torch) that re-running these submissions needs")
    s.set_defaults(func=_cmd_verify)
    for s in sub.choices.values():
        s.add_argument("--dir", default="leaderboard", help="the leaderboard directory (default ./leaderboard)")
