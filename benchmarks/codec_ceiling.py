"""The codec ceiling on held-out demos, every suite: open-loop replay through each codec.

    MUJOCO_GL=egl python benchmarks/codec_ceiling.py [--suites spatial object goal long bridge lighttrack]
        [--codecs none BIN DSD-BEAST DSD-BEAST[hold,fitdir] ...] [--fit-demos 20] [--held-demos 5]
        [--tasks 0 1 ...] [--in-sample] [--json out.json]
    python benchmarks/codec_ceiling.py --merge spatial.json object.json ...   # one table from earlier runs

The measurement is :func:`dsd_bench.analysis.ceiling.held_out_ceiling` (``dsd-bench analyze --replay --suite S
--demos-per-task N --held-out M`` for one suite): per task, the scripted expert's first ``fit`` successful demos
(training initial states 0, 1, 2, ... on the LIBERO-style suites) fit every codec (normalizer and tokenizer, every
step's 20-step chunk), the next ``held`` demos of each task, which no normalizer saw, are replayed open-loop (every
10 steps the demo's next 20-step chunk encoded, decoded with ``strict=False`` and its first 10 actions executed).
``--in-sample`` replays the fitting demos instead (the issue-31 table's setting). ``spatial``, ``object``, ``goal``,
``long`` are the LIBERO-style suites.

Printed: success % per suite and codec (``none`` replays the raw actions), then, on every held-out chunk, the
executed 10 steps' reconstruction (:func:`~dsd_bench.analysis.ceiling.reconstruction`).
"""

from __future__ import annotations

import argparse
import json

from dsd_bench.analysis.ceiling import format_held_out, held_out_ceiling
from dsd_bench.analysis.replay import NO_CODEC

SUITES = {"spatial": "libero-spatial", "object": "libero-object", "goal": "libero-goal", "long": "libero-long",
          "bridge": "bridge", "lighttrack": "lighttrack"}
CODECS = [NO_CODEC, "BIN", "BIN[minmax]", "DSD-BIN", "DSD-BIN[hold]", "BEAST", "BEAST[minmax]", "DSD-BEAST",
          "DSD-BEAST[hold]", "DSD-BEAST[fitdir]", "DSD-BEAST[hold,fitdir]", "FAST", "DSD-FAST", "DSD-FAST[hold]"]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suites", nargs="+", default=["spatial", "object", "goal", "long"], choices=list(SUITES))
    ap.add_argument("--codecs", nargs="+", default=CODECS)
    ap.add_argument("--fit-demos", type=int, default=20, help="fitting demos per task (default 20)")
    ap.add_argument("--held-demos", type=int, default=5, help="held-out demos per task, replayed (default 5)")
    ap.add_argument("--tasks", nargs="+", type=int, default=None, help="default: all of each suite's")
    ap.add_argument("--in-sample", action="store_true", help="replay the fitting demos instead of held-out ones")
    ap.add_argument("--json", default=None)
    ap.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                    help="print one table from the --json files of earlier runs (one suite each, say) and exit")
    args = ap.parse_args(argv)
    if args.merge:
        results = {s: r for p in args.merge for s, r in json.load(open(p))["results"].items()}
        print(format_held_out(results))
        return results
    names = list(dict.fromkeys(args.codecs))
    results = {SUITES[s]: held_out_ceiling(SUITES[s], [n for n in names if n != NO_CODEC], include_none=NO_CODEC in names,
                                           demos_per_task=args.fit_demos, held_out=args.held_demos, tasks=args.tasks,
                                           in_sample=args.in_sample, log=print)
               for s in args.suites}
    which = "fitting (in-sample)" if args.in_sample else "held-out"
    print(f"\nsuccess % of the open-loop replay of {which} demos "
          f"({args.fit_demos if args.in_sample else args.held_demos} per task, tasks {args.tasks or 'all'}); codecs "
          f"fitted on {args.fit_demos} demos per task\n")
    print(format_held_out(results))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "results": results}, f, indent=1)
    return results


if __name__ == "__main__":
    main()
