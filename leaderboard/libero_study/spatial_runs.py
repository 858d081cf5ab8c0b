"""LIBERO-style Spatial over three training runs: seeds 0 and 1 of ``../libero_study_spatial_seeds`` and seed 0 of
this study. All three share the code, the evaluation states and the settings; the first two were trained on one demo
set, the third on a set generated again (its demos differ from the first set's from ~1e-18 on: BLAS threads), so they
are three training runs, not two seeds plus a replica.

Run from the repository root: ``python leaderboard/libero_study/spatial_runs.py > leaderboard/libero_study/spatial_runs.txt``
"""
import numpy as np

from dsd_bench.harness.records import read_records
from dsd_bench.studies.libero_tables import label, libero_table

runs = {"a0": ("leaderboard/libero_study_spatial_seeds", 0), "a1": ("leaderboard/libero_study_spatial_seeds", 1),
        "b0": ("leaderboard/libero_study", 0)}
rec = {"spatial": {}}
for codec in ("BIN", "DSD-BIN", "BEAST", "DSD-BEAST"):
    for dec in ("argmax", "median"):
        rec["spatial"][label(codec, dec)] = {
            k: read_records(f"{root}/runs/spatial/{codec}/{dec}/seed{s}/episodes.jsonl") for k, (root, s) in runs.items()}
t = libero_table(rec)
for m, row in t["methods"].items():
    c = row["suites"]["spatial"]
    print(f"{m:22s} {c['rate']:.1f} [{c['low']:.1f}, {c['high']:.1f}] n={c['n']}")
for r in t["comparisons"]:
    if r["scope"] == "spatial":
        print(f"{r['b']} vs {r['a']}: {r['difference']:+.1f} [{r['low']:+.1f}, {r['high']:+.1f}] {r['b_only']}/{r['a_only']} "
              f"n={r['n_pairs']} p={r['p']:.2g} holm={r['p_holm']:.2g}")
for codec, raw in (("DSD-BIN", "BIN"), ("DSD-BEAST", "BEAST")):
    for dec in ("argmax", "median"):
        per = [100 * (np.mean([r["success"] for r in rec["spatial"][label(codec, dec)][k]])
                      - np.mean([r["success"] for r in rec["spatial"][label(raw, dec)][k]])) for k in runs]
        half = 4.303 * np.std(per, ddof=1) / np.sqrt(len(per))   # t(0.975, 2 degrees of freedom)
        print(f"{codec} minus {raw} [{dec}] per run {[f'{x:+.1f}' for x in per]}, mean {np.mean(per):+.1f}, "
              f"sd {np.std(per, ddof=1):.1f}, t interval over runs [{np.mean(per) - half:+.1f}, {np.mean(per) + half:+.1f}]")
