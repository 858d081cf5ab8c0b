"""What one training seed of a LIBERO-style study cost, demos to tables, from the CPU seconds its jobs recorded.

Run: ``python benchmarks/study_cost.py [--study leaderboard/libero_study_v3] [--codecs BIN 'BIN[minmax]' ...]``

Issue 30 item 4 asks for one seed of the five codecs (the default ``--codecs``) x 4
suites x 2 decodings x 500 trials in <= 45 min on 2 cores. Each seed whose every
policy recorded ``train_cpu_seconds`` and ``eval_cpu_seconds`` (study calls since
2026-12-23) is summed with its demo sets' seconds (``study.json`` ``data``) and
divided over 2 cores: the wall time of a perfectly packed 2-job run. CPU seconds are
measured under whatever shared the cores, so a loaded machine reads high. Printed
per seed: the sums, the share of each part and which dominates.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dsd_bench.studies.libero_tables import seed_costs

FIVE_CODECS = ("BIN", "BIN[minmax]", "DSD-BIN", "BEAST", "DSD-BEAST")
TARGET_MIN = 45.0


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, default=Path("leaderboard/libero_study_v3"),
                        help="a LIBERO-style study folder (holds study.json)")
    parser.add_argument("--codecs", nargs="+", default=list(FIVE_CODECS), help="the methods that count")
    args = parser.parse_args(argv)
    doc = json.loads((args.study / "study.json").read_text())
    costs = seed_costs(doc, codecs=set(args.codecs))
    if not costs:
        raise SystemExit(f"{args.study}/study.json: no training seed whose every policy of {args.codecs} "
                         "recorded its CPU time; expected a study run since 2026-12-23")
    print(f"{args.study}: {', '.join(args.codecs)} x {len(doc['suites'])} suites x {len(doc['decodings'])} "
          f"decodings; target <= {TARGET_MIN:.0f} min on 2 cores")
    print(f"{'seed':>4s} {'policies':>8s} {'train CPU s':>11s} {'eval CPU s':>10s} {'demos s':>8s} "
          f"{'2-core min':>10s}  shares (train / eval / demos)")
    for seed, c in costs.items():
        total = c["train"] + c["eval"] + c["demos"]
        shares = " / ".join(f"{100 * c[k] / total:.0f} %" for k in ("train", "eval", "demos"))
        top = max(("training", c["train"]), ("evaluation", c["eval"]), key=lambda kv: kv[1])[0]
        print(f"{seed:4d} {c['policies']:8d} {c['train']:11.0f} {c['eval']:10.0f} {c['demos']:8.0f} "
              f"{c['two_core_min']:10.1f}  {shares}; {top} dominates")


if __name__ == "__main__":
    main()
