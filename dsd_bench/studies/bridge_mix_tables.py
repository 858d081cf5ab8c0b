"""Tables of the Bridge co-training study (:mod:`dsd_bench.studies.bridge_mix`): success per task, the paired
comparisons, the co-training interaction and the study page.

**Statistics.** A cell of the table is the success rate over its trials pooled over
seeds. A comparison ``B vs A`` takes the matched trials of both methods: the
difference of success rates (B minus A, percentage points); its interval is the
two-level paired bootstrap (training seeds, then matched trials within them:
:func:`~dsd_bench.studies.common.cluster_bootstrap`) when the trials come from more
than one training seed, else the paired bootstrap stratified by task
(:func:`~dsd_bench.metrics.stats.paired_bootstrap`). Each row also has the
between-seed SD of the per-seed differences, the MDE at 80 % power for the design as
run (:func:`~dsd_bench.studies.common.min_detectable_difference`) and the exact
McNemar p-value (:func:`~dsd_bench.metrics.stats.mcnemar_exact`); p-values are
Holm-adjusted (:func:`~dsd_bench.metrics.stats.holm`) over the family of
comparisons of the study: for every decoding, DSD vs raw per training set and mix
vs bridge per codec; and every other decoding against the first per method. The
co-training interaction gets the same interval and design statistics.

>>> method_name("DSD-BIN", "mix"), decoded("BIN-mix", "median")
('DSD-BIN-mix', 'BIN-mix [median]')
"""

from __future__ import annotations

import numpy as np

from dsd_bench.studies.common import (DESIGN_NOTE, RAW_OF, design_cells, difference_stats, paired_rows, pct,
                                      raw_rivals, scaled, seed_protocol_lines, study_header, trial_key)

__all__ = ["TASK_COLUMNS", "PAPER", "method_name", "decoded", "comparisons", "bridge_mix_table", "study_tables",
           "render_markdown"]

TASK_COLUMNS = ("Carrot", "Spoon", "Stack", "Eggplant")
#: The paper's SimplerEnv table (success %, Carrot, Spoon, Stack, Eggplant, Overall).
PAPER = {"BIN-bridge": (20.0, 40.0, 4.0, 96.0, 40.0), "BIN-mix": (12.0, 49.3, 12.0, 58.7, 33.0),
         "DSD-BIN-bridge": (45.3, 41.3, 9.3, 66.7, 40.7), "DSD-BIN-mix": (49.3, 40.0, 4.0, 80.0, 43.3)}


def method_name(codec: str, training: str) -> str:
    return f"{codec}-{training}"


def decoded(method: str, decoding: str) -> str:
    """A method evaluated with one decoding: ``decoded("BIN-mix", "median") == "BIN-mix [median]"``."""
    return f"{method} [{decoding}]"


def comparisons(codecs) -> list[tuple[str, str]]:
    """``(b, a)`` pairs compared (b minus a): DSD vs each raw rival in ``codecs`` (its raw codec, then that codec
    with other bounds such as ``BIN[minmax]``) under mix then bridge, then mix vs bridge per codec.

    >>> comparisons(["BIN", "BIN[minmax]", "DSD-BIN"])[:2]
    [('DSD-BIN-mix', 'BIN-mix'), ('DSD-BIN-mix', 'BIN[minmax]-mix')]
    """
    out = []
    for training in ("mix", "bridge"):
        out += [(method_name(c, training), method_name(raw, training)) for c in codecs if c in RAW_OF
                for raw in raw_rivals(c, codecs)]
    out += [(method_name(c, "mix"), method_name(c, "bridge")) for c in codecs]
    return out


def bridge_mix_table(records: dict, n_tasks: int = 4, n_boot: int = 10000, seed: int = 0) -> dict:
    """Success table and comparisons from ``records[method][train seed] = [harness records]``.

    Returns ``{"methods": {method: {"tasks": [rate per task], "overall": rate, "n": trials, "seeds": [...]}},
    "comparisons": [{"b", "a", "difference", "low", "high", "n_pairs", "p", "p_holm", "tasks": [...]}]}``
    with rates and differences in percent; a comparison uses the trials both methods have.
    """
    methods = {}
    for m, by_seed in records.items():
        trials = [r for s in sorted(by_seed) for r in by_seed[s]]
        per_task = [[bool(r["success"]) for r in trials if r["task_id"] == t] for t in range(n_tasks)]
        methods[m] = {"tasks": [100.0 * np.mean(v) if v else None for v in per_task],
                      "overall": 100.0 * np.mean([bool(r["success"]) for r in trials]) if trials else None,
                      "n": len(trials), "n_per_task": [len(v) for v in per_task], "seeds": sorted(by_seed)}
    codecs = sorted({m.rsplit("-", 1)[0] for m in records}, key=lambda c: (c.startswith("DSD-"), c))
    rows = _percent_rows(paired_rows(records, comparisons(codecs), "success", n_boot=n_boot, seed=seed,
                                     by_stratum=True), n_tasks)
    return {"methods": methods, "comparisons": rows, "interactions": _interactions(records, codecs, n_boot, seed)}


def _interactions(records: dict, codecs, n_boot: int, seed: int) -> list[dict]:
    """What co-training does to a DSD codec minus what it does to each raw rival (:func:`comparisons`), per
    matched trial: ``(dsd_mix - dsd_bridge) - (raw_mix - raw_bridge)`` (percentage points; the interval and design
    statistics of :func:`~dsd_bench.studies.common.difference_stats`: two-level over seeds, or by task with one
    seed)."""
    out = []
    for dsd, raw in ((d, r) for d in codecs if d in RAW_OF for r in raw_rivals(d, codecs)):
        names = [method_name(c, t) for c in (dsd, raw) for t in ("mix", "bridge")]
        if any(m not in records for m in names):
            continue
        values, strata, seeds = [], [], []
        for s in sorted(set.intersection(*(set(records[m]) for m in names))):
            tables = [{trial_key(r): float(bool(r["success"])) for r in records[m][s]} for m in names]
            for k in sorted(set.intersection(*(set(t) for t in tables))):
                dm, db, rm, rb = (t[k] for t in tables)
                values.append((dm - db) - (rm - rb))
                strata.append(k[0])
                seeds.append(s)
        if values:
            res = scaled(difference_stats(values, seeds, strata, n_boot=n_boot, seed=seed), 100.0)
            out.append({"dsd": dsd, "raw": raw, **res, "n_trials": res["n_pairs"]})
    return out


def _percent_rows(rows: list[dict], n_tasks: int) -> list[dict]:
    for row in rows:
        per_task = row.pop("by_stratum")
        row.update(scaled(row, 100.0), tasks=[100.0 * per_task[t] if t in per_task else None for t in range(n_tasks)])
    return rows


def study_tables(records_by_decoding: dict, n_tasks: int = 4, n_boot: int = 10000, seed: int = 0) -> dict:
    """The study's tables from ``records_by_decoding[decoding][method][train seed] = [harness records]``.

    ``{"by_decoding": {decoding: bridge_mix_table(...)}, "decoding_comparisons": [rows]}``: one
    :func:`bridge_mix_table` per decoding, then each later decoding against the first, per method
    (``decoded(method, decoding)`` names), on matched trials. Every success comparison of the study
    is one Holm family: ``p_holm`` is adjusted over all of them (``p_holm_within`` keeps a table's own).
    """
    from dsd_bench.metrics.stats import holm

    tables = {d: bridge_mix_table(recs, n_tasks, n_boot, seed) for d, recs in records_by_decoding.items()}
    decodings = list(records_by_decoding)
    flat = {decoded(m, d): v for d, recs in records_by_decoding.items() for m, v in recs.items()}
    pairs = [(decoded(m, d), decoded(m, decodings[0])) for d in decodings[1:] for m in records_by_decoding[d]
             if m in records_by_decoding[decodings[0]]]
    rows = _percent_rows(paired_rows(flat, pairs, "success", n_boot=n_boot, seed=seed, by_stratum=True), n_tasks)
    family = [r for t in tables.values() for r in t["comparisons"]] + rows
    if family:
        for r, p in zip(family, holm([r["p"] for r in family])):
            r["p_holm_within"], r["p_holm"] = r["p_holm"], float(p)
    return {"by_decoding": tables, "decoding_comparisons": rows}


def _comparison_lines(rows: list[dict]) -> list[str]:
    lines = ["| B vs. A | Δ overall [95 % CI] | " + " | ".join(f"Δ {c}" for c in TASK_COLUMNS) +
             " | only B / only A | seeds x trials | seed SD | MDE | p | p (Holm) |", "|---" * (len(TASK_COLUMNS) + 8)
             + "|"]
    for c in rows:
        lines.append(f"| {c['b']} vs. {c['a']} | {c['difference']:+.1f} [{c['low']:+.1f}, {c['high']:+.1f}] | " +
                     " | ".join("-" if x is None else f"{x:+.1f}" for x in c["tasks"]) +
                     f" | {c['b_only']} / {c['a_only']} | " + " | ".join(design_cells(c)) +
                     f" | {c['p']:.4f} | {c['p_holm']:.4f} |")
    return lines


def render_markdown(doc: dict) -> str:
    """The study page: setup, per decoding the paper's table layout with our numbers and the comparisons, the
    decodings against each other, the paper's numbers."""
    tables = doc["tables"]
    lines = study_header("Bridge co-training study (bridge-only vs. oxe5 mixture), protocol v2", doc)
    for decoding, t in tables["by_decoding"].items():
        lines += [f"## Success rate (%), {decoding} decoding", "",
                  "| Method | " + " | ".join(TASK_COLUMNS) + " | Overall | trials |",
                  "|---" * (len(TASK_COLUMNS) + 3) + "|"]
        for m in doc["methods"]:
            if m in t["methods"]:
                row = t["methods"][m]
                lines.append(f"| {m} | " + " | ".join(pct(x) for x in row["tasks"]) +
                             f" | {pct(row['overall'])} | {row['n']} |")
        lines += ["", f"Paired comparisons, {decoding} decoding (B minus A, percentage points). Matched trials share "
                      "training seed, task and initial configuration. " + DESIGN_NOTE + " With one training seed "
                      "the trial-level bootstrap is stratified by task. p (Holm): over every comparison of the "
                      "study.", ""]
        lines += _comparison_lines(t["comparisons"])
        for i in t.get("interactions", []):
            design, sd, mde = design_cells({"n_pairs": i["n_trials"], **i})
            lines += ["", f"Co-training gain of {i['dsd']} minus that of {i['raw']} (per matched trial, "
                          f"{design}): {i['difference']:+.1f} points [{i['low']:+.1f}, {i['high']:+.1f}], seed SD "
                          f"{sd}, MDE {mde} (paper: +2.7 - (-7.0) = +9.7)."]
        lines.append("")
    if tables["decoding_comparisons"]:
        lines += ["## Decodings against each other (same checkpoints)", ""]
        lines += _comparison_lines(tables["decoding_comparisons"])
    lines += ["", "## The paper's table (SimplerEnv, real OXE data, 75 trials per task)", "",
              "| Method | " + " | ".join(TASK_COLUMNS) + " | Overall |", "|---" * (len(TASK_COLUMNS) + 2) + "|"]
    lines += [f"| {m} | " + " | ".join(f"{x:.1f}" for x in v) + " |" for m, v in PAPER.items()]
    lines += ["", "Paper: DSD-BIN-mix minus BIN-mix +10.3 points (CI 5.0-15.7), Holm-adjusted McNemar p = 0.003.", "",
              "## Policies", "", "| method | seed | decoding | trials | success % | train s | steps (best) | "
                                 "held-out token acc |", "|---|---|---|---|---|---|---|---|"]
    for p in doc["policies"]:
        acc = (p.get("final_metrics") or {}).get("val_token_acc")
        best = p.get("best") or {}
        lines.append(f"| {p['method']} | {p['seed']} | {p['decoding']} | {p['n']} | {100 * p['success_rate']:.1f} | "
                     f"{p['train_seconds'] or 0:.0f} | {p.get('steps', '-')} ({best.get('step', '-')}) | "
                     f"{'-' if acc is None else f'{acc:.3f}'} |")
    lines += ["", *seed_protocol_lines(doc.get("seed_protocol"))]
    lines += ["## Data", "", "| demo seed | dataset | episodes kept / tried | transitions |", "|---|---|---|---|"]
    lines += [f"| {d.get('seed', 0)} | {d['name']} | {d['kept']} / {d['tried']} | {d['transitions']} |"
              for d in doc["data"]]
    lines += ["", "![success rates](success.png)", ""]
    if doc.get("notes"):
        lines += ["## Notes", "", doc["notes"], ""]
    return "\n".join(lines)
