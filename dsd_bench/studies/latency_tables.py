"""Tables of the latency study (:mod:`dsd_bench.studies.latency`): each cell against K = 0, and DSD minus raw.

``records[suite][label][cell][train seed]`` holds the harness records of one method (``label``: codec and
decoding, ``"DSD-BIN [argmax]"``) in one timing cell: ``"K=0"`` (synchronous: ``switch`` and ``skip`` are the
same protocol at K = 0, so it is played once), ``"switch K=4"``, ``"skip K=4"``, ``"ensemble K=0"``,
``"ensemble K=4"``, ... Every cell of a method plays the same trials from the same episode seeds (training seed,
task, episode), so a late cell pairs with its reference trial by trial: ``K=0`` for switch and skip, ``ensemble
K=0`` for ensemble (ensembling changes the actions even without delay, so its own K = 0 is the reference).

* A cell: success rate, mean DTW and first-lap DTW (LightTrack) over its trials, pooled over training seeds.
* A change (:func:`~dsd_bench.studies.common.paired_rows`): the cell minus its reference over matched trials,
  per suite and metric (x100: success in points, DTW in x1e-2); two-level bootstrap over training seeds, then
  trials, with more than one seed; exact McNemar on success, Holm over every success change of the study.
* The interaction, for each DSD method and raw rival of the same decoding: per trial the difference of the two
  changes, ``(DSD_K - DSD_0) - (raw_K - raw_0)``, over the trials all four runs share
  (:func:`~dsd_bench.studies.common.difference_stats`: the same intervals); equivalently how much DSD's
  advantage over raw at K differs from its advantage at K = 0. The *advantage at K = 0* row gives that base.
* The slope: per trial the least-squares slope of the interaction over K (K = 0 included, where it is 0 by
  construction), over the trials every K shares, per control step; its interval says whether DSD's advantage
  grows (for DTW, lower is better: a negative interaction favours DSD) or shrinks with delay.

>>> rec = {"lighttrack": {"BIN [argmax]": {c: {0: [{"task_id": 0, "episode": e, "success": e < k, "dtw": 0.1 * k}
...                                            for e in range(4)]} for c, k in (("K=0", 3), ("switch K=2", 1))}}}
>>> t = latency_table(rec, n_boot=100)
>>> [(r["metric"], r["cell"], round(r["difference"], 6)) for r in t["changes"]][:2]
[('success', 'switch K=2', -50.0), ('dtw', 'switch K=2', -20.0)]
"""

from __future__ import annotations

import numpy as np

from dsd_bench.studies.common import (DESIGN_NOTE, difference_stats, paired_rows, parse_method, raw_rivals, scaled,
                                      study_header)

__all__ = ["SYNC", "METRICS", "cell_name", "parse_cell", "reference_of", "cell_folder", "cell_names", "rival_pairs",
           "latency_table", "render_tables", "render_analysis", "render_markdown"]

SYNC = "K=0"
#: The metrics of each suite; DTW is lower-is-better (a negative change favours the policy).
METRICS = {"lighttrack": ("success", "dtw", "first_lap_dtw"), "spatial": ("success",)}
LOWER_IS_BETTER = ("dtw", "first_lap_dtw")
SUITE_TITLES = {"lighttrack": "LightTrack", "spatial": "LIBERO-style Spatial"}
UNITS = {"success": "success, percentage points", "dtw": "DTW x1e-2, lower is better",
         "first_lap_dtw": "first-lap DTW x1e-2, lower is better"}
CELL_TITLES = {"success": "success %", "dtw": "DTW (x1e-2)", "first_lap_dtw": "first-lap DTW (x1e-2)"}


def cell_name(transition: str, k: int) -> str:
    """``"K=0"`` for synchronous play (switch or skip at K = 0), else ``"TRANSITION K=k"``.

    >>> cell_name("skip", 0), cell_name("skip", 4), cell_name("ensemble", 0)
    ('K=0', 'skip K=4', 'ensemble K=0')
    """
    return SYNC if k == 0 and transition != "ensemble" else f"{transition} K={int(k)}"


def parse_cell(cell: str) -> tuple[str, int]:
    """``(transition, K)`` of a cell name (``"K=0"``: ``("switch", 0)``)."""
    if cell == SYNC:
        return "switch", 0
    transition, _, k = cell.partition(" K=")
    return transition, int(k)


def reference_of(cell: str) -> str:
    """The K = 0 cell a cell is paired against: ``ensemble K=0`` for ensemble, ``K=0`` otherwise."""
    return cell_name(parse_cell(cell)[0], 0)


def cell_folder(cell: str) -> str:
    """A cell's run folder: ``K0``, ``skip-K4``, ``ensemble-K0``.

    >>> cell_folder("K=0"), cell_folder("skip K=4"), cell_folder("ensemble K=0")
    ('K0', 'skip-K4', 'ensemble-K0')
    """
    transition, k = parse_cell(cell)
    return "K0" if cell == SYNC else f"{transition}-K{k}"


def cell_names(transitions, latencies) -> list[str]:
    """The cells a method plays: the references first, then every transition at every K > 0.

    >>> cell_names(["switch", "skip", "ensemble"], [0, 2])
    ['K=0', 'ensemble K=0', 'switch K=2', 'skip K=2', 'ensemble K=2']
    """
    refs = list(dict.fromkeys(cell_name(t, 0) for t in transitions))
    return refs + [cell_name(t, k) for k in sorted(latencies) if k > 0 for t in transitions]


def _split(name: str) -> tuple[str, str]:
    method, _, decoding = name.partition(" [")
    return method, decoding.rstrip("]")


def rival_pairs(names) -> list[tuple[str, str]]:
    """``(dsd, raw)`` label pairs of the same decoding: each DSD method (DSD options such as ``[hold,fitdir]``
    compared like their plain codec) against its raw rivals (:func:`~dsd_bench.studies.common.raw_rivals`).

    >>> rival_pairs(["BEAST [argmax]", "DSD-BEAST[hold,fitdir] [argmax]", "BIN [median]", "DSD-BIN [argmax]"])
    [('DSD-BEAST[hold,fitdir] [argmax]', 'BEAST [argmax]')]
    """
    split = [_split(n) for n in dict.fromkeys(names)]
    out = []
    for m, d in split:
        codec, _ = parse_method(m)
        if not codec.startswith("DSD-"):
            continue
        plain = "/".join([codec.split("[")[0]] + m.split("/")[1:])
        methods = [x for x, e in split if e == d]
        out += [(f"{m} [{d}]", f"{r} [{d}]") for r in raw_rivals(plain, methods)]
    return out


def _values(by_seed: dict, metric: str) -> dict:
    """``{(seed, task, episode): value}`` of one run's records where ``metric`` is defined."""
    out = {}
    for s, recs in by_seed.items():
        for r in recs:
            v = r.get(metric)
            if v is not None:
                out[(s, r["task_id"], r["episode"])] = float(bool(v)) if metric == "success" else float(v)
    return out


def _sorted(keys) -> list:
    """Trial keys in their natural order (seed, task, episode); by their text where the types mix."""
    try:
        return sorted(keys)
    except TypeError:
        return sorted(keys, key=str)


def _stats(keys, d, n_boot, seed) -> dict:
    seeds = np.array([k[0] for k in keys])
    tasks = np.array([str(k[1]) for k in keys])
    return scaled(difference_stats(np.asarray(d, float), seeds, tasks, n_boot=n_boot, seed=seed), 100.0)


def _summary(by_seed: dict) -> dict:
    out = {"n": sum(len(v) for v in by_seed.values())}
    for metric in ("success", "dtw", "first_lap_dtw"):
        v = list(_values(by_seed, metric).values())
        out[metric] = float(np.mean(v)) if v else None
    return out


def interaction_rows(suite: str, runs_b: dict, runs_a: dict, metric: str, n_boot: int, seed: int) -> list[dict]:
    """The advantage at K = 0, the interaction at each K and its slope over K, of DSD (``runs_b[cell][seed]``)
    against raw (``runs_a``), per transition."""
    vb = {c: _values(v, metric) for c, v in runs_b.items()}
    va = {c: _values(v, metric) for c, v in runs_a.items()}
    rows = []
    shared = [c for c in runs_b if c in runs_a]
    for ref in [c for c in shared if c == reference_of(c)]:
        keys = _sorted(set(vb[ref]) & set(va[ref]))
        if keys:
            rows.append({"kind": "advantage", "cell": ref, "k": 0,
                         **_stats(keys, [vb[ref][x] - va[ref][x] for x in keys], n_boot, seed)})
    for transition in dict.fromkeys(parse_cell(c)[0] for c in shared if c != reference_of(c)):
        late = [c for c in shared if c != reference_of(c) and parse_cell(c)[0] == transition]
        ref = reference_of(late[0])
        if ref not in shared:
            continue
        per_k = {}
        for c in late:
            keys = _sorted(set(vb[c]) & set(vb[ref]) & set(va[c]) & set(va[ref]))
            per_k[c] = {x: (vb[c][x] - vb[ref][x]) - (va[c][x] - va[ref][x]) for x in keys}
            if keys:
                rows.append({"kind": "interaction", "cell": c, "k": parse_cell(c)[1],
                             **_stats(keys, list(per_k[c].values()), n_boot, seed)})
        keys = _sorted(set.intersection(*(set(v) for v in per_k.values())))
        if keys:
            ks = np.array([0] + [parse_cell(c)[1] for c in late], float)
            inter = np.array([[0.0] + [per_k[c][x] for c in late] for x in keys])
            slopes = (inter - inter.mean(1, keepdims=True)) @ (ks - ks.mean()) / ((ks - ks.mean()) ** 2).sum()
            rows.append({"kind": "slope", "cell": transition, "k": [int(k) for k in ks],
                         **_stats(keys, slopes, n_boot, seed)})
    return [{**r, "suite": suite, "metric": metric} for r in rows]


def latency_table(records: dict, n_boot: int = 10000, seed: int = 0) -> dict:
    """``{"cells": {suite: {label: {cell: summary}}}, "changes": [rows], "interaction": [rows]}`` (x100)."""
    from dsd_bench.metrics.stats import holm

    cells, changes, inter = {}, [], []
    for suite, by_label in records.items():
        cells[suite] = {n: {c: _summary(v) for c, v in arms.items()} for n, arms in by_label.items()}
        for metric in METRICS.get(suite, ("success",)):
            for name, arms in by_label.items():
                pairs = [(c, reference_of(c)) for c in arms if c != reference_of(c) and reference_of(c) in arms]
                for row in paired_rows(arms, pairs, metric, n_boot=n_boot, seed=seed):
                    row.pop("p_holm", None)
                    changes.append({**scaled(row, 100.0), "suite": suite, "metric": metric, "method": name,
                                    "cell": row["b"], "reference": row["a"]})
            for b, a in rival_pairs(list(by_label)):
                inter += [{**r, "dsd": b, "raw": a}
                          for r in interaction_rows(suite, by_label[b], by_label[a], metric, n_boot, seed)]
    success = [r for r in changes if r["metric"] == "success"]
    for row, p in zip(success, holm([r["p"] for r in success]) if success else []):
        row["p_holm"] = float(p)
    return {"cells": cells, "changes": changes, "interaction": inter}


def favours(row: dict) -> int:
    """+1 where the row's interval says DSD's side is better (interaction or slope), -1 the raw side, 0 neither."""
    sign = -1.0 if row["metric"] in LOWER_IS_BETTER else 1.0
    low, high = sorted((sign * row["low"], sign * row["high"]))
    return 1 if low > 0 else -1 if high < 0 else 0


def _ci(row, digits=1) -> str:
    if row is None:
        return "-"
    return f"{row['difference']:+.{digits}f} [{row['low']:+.{digits}f}, {row['high']:+.{digits}f}]"


def render_tables(table: dict, suites, latencies, transitions) -> list[str]:
    """Markdown lines: the cells, the change of each from K = 0, the DSD-minus-raw interaction and its slope."""
    ks = [k for k in sorted(latencies) if k > 0]
    lines = []
    for suite in [s for s in suites if s in table["cells"]]:
        title = SUITE_TITLES.get(suite, suite)
        for metric in METRICS.get(suite, ("success",)):
            scale = 100.0
            lines += [f"## {title}: {CELL_TITLES[metric]} per cell", "",
                      "| method | transition | K=0 | " + " | ".join(f"K={k}" for k in ks) + " |",
                      "|---|---|---" + "|---" * len(ks) + "|"]
            for name, arms in table["cells"][suite].items():
                for t in transitions:
                    vals = [arms.get(cell_name(t, k), {}).get(metric) for k in [0, *ks]]
                    lines.append(f"| {name} | {t} | " + " | ".join("-" if v is None else f"{scale * v:.1f}"
                                                                   for v in vals) + " |")
            lines.append("")
            rows = {(r["method"], r["cell"]): r for r in table["changes"] if r["suite"] == suite
                    and r["metric"] == metric}
            lines += [f"### Change from K = 0 ({UNITS[metric]})", "",
                      "Each cell minus its reference on the same trials (switch, skip: the synchronous K=0; ensemble: "
                      "ensemble K=0); `*`: McNemar p < 0.05 after Holm over every success change.", "",
                      "| method | transition | " + " | ".join(f"K={k}" for k in ks) + " |",
                      "|---|---" + "|---" * len(ks) + "|"]
            for name in table["cells"][suite]:
                for t in transitions:
                    got = [rows.get((name, cell_name(t, k))) for k in ks]
                    lines.append(f"| {name} | {t} | " + " | ".join(
                        _ci(r) + ("*" if r is not None and r.get("p_holm", 1.0) < 0.05 else "") for r in got) + " |")
            lines.append("")
            inter = [r for r in table["interaction"] if r["suite"] == suite and r["metric"] == metric]
            if not inter:
                continue
            lines += [f"### DSD minus raw as a function of K ({UNITS[metric]})", "",
                      "Per trial (DSD_K - DSD_0) - (raw_K - raw_0): how much DSD's advantage at K differs from its "
                      "advantage at K = 0 (given in the first column). Slope: per control step, least squares over "
                      "K = 0 and every K.", "",
                      "| DSD vs. raw | transition | advantage at K=0 | " + " | ".join(f"K={k}" for k in ks) +
                      " | slope per step |", "|---|---|---" + "|---" * len(ks) + "|---|"]
            for b, a in dict.fromkeys((r["dsd"], r["raw"]) for r in inter):
                mine = {(r["kind"], r["cell"]): r for r in inter if (r["dsd"], r["raw"]) == (b, a)}
                for t in transitions:
                    ref = cell_name(t, 0)
                    cells = [mine.get(("interaction", cell_name(t, k))) for k in ks]
                    lines.append(f"| {b} vs. {a} | {t} | {_ci(mine.get(('advantage', ref)))} | "
                                 + " | ".join(_ci(r) for r in cells) + f" | {_ci(mine.get(('slope', t)), 2)} |")
            lines.append("")
    return lines + ["Intervals: " + DESIGN_NOTE, ""]


def render_analysis(doc: dict) -> str:
    """``analysis.md``: per suite and metric, in how many settings DSD's advantage grows, shrinks or shows no
    detectable trend with delay (the slope's interval), and every setting whose interval excludes 0."""
    words = {1: "grows (DSD degrades more gracefully)", -1: "shrinks (DSD degrades faster)", 0: "no detectable trend"}
    lines = ["# Latency study: does DSD's advantage grow with delay?", "",
             f"Source: `study.json` in this folder (`{doc['command']}`). A setting is one DSD method against one raw "
             "rival, one decoding and one transition; its verdict is the 95 % interval of the slope of the "
             "interaction over K (see study.md): above 0 on DSD's side (success up, DTW down) it grows, on the raw "
             "side it shrinks, else no detectable trend. Slopes: percentage points (success) or x1e-2 (DTW) per control step.",
             ""]
    if doc.get("reduction"):
        lines += [f"**Reduced run:** {doc['reduction']}", ""]
    rows = doc["table"]["interaction"]
    for suite in doc["suites"]:
        for metric in METRICS.get(suite, ("success",)):
            slopes = [r for r in rows if r["suite"] == suite and r["metric"] == metric and r["kind"] == "slope"]
            if not slopes:
                continue
            count = {v: sum(favours(r) == v for r in slopes) for v in (1, -1, 0)}
            lines += [f"## {SUITE_TITLES.get(suite, suite)}: {metric}", "",
                      f"Of {len(slopes)} settings, DSD's advantage {words[1].split(' (')[0]} with K in {count[1]}, "
                      f"{words[-1].split(' (')[0]} in {count[-1]}, and shows no detectable trend in {count[0]}.", "",
                      "| DSD vs. raw | transition | slope per step [95 % CI] | MDE (80 %) | verdict | largest-K "
                      "interaction |", "|---|---|---|---|---|---|"]
            for r in slopes:
                last = max((x for x in rows if x["suite"] == suite and x["metric"] == metric and x["kind"] ==
                            "interaction" and (x["dsd"], x["raw"]) == (r["dsd"], r["raw"]) and
                            parse_cell(x["cell"])[0] == r["cell"]), key=lambda x: x["k"], default=None)
                mde = "-" if r.get("mde80") is None else f"{r['mde80']:.2f}"
                at = "-" if last is None else f"K={last['k']}: {_ci(last)}"
                lines.append(f"| {r['dsd']} vs. {r['raw']} | {r['cell']} | {_ci(r, 2)} | {mde} | {words[favours(r)]}"
                             f" | {at} |")
            lines.append("")
    return "\n".join(lines)


def render_markdown(doc: dict) -> str:
    """The study page: setup, budget, per-cell tables, changes from K = 0, DSD minus raw, the choices, policies."""
    lines = study_header("Latency study: action representations under inference delay", doc)
    lines += [f"Wall time: {doc['wall_seconds'] / 60:.1f} min on this machine (every call of the command together).",
              ""]
    b, runs = doc.get("budget"), list((doc.get("seconds") or {}).values())
    if b:
        lines += [f"Budget printed before the evaluation: {b['pending']} of {b['runs']} runs, at most "
                  f"{b['estimate_seconds'] / 60:.1f} min (every episode to its step limit)."]
    if runs:
        lines += [f"Played: {len(runs)} runs, {sum(r[1] for r in runs)} steps in {sum(r[0] for r in runs) / 60:.1f} "
                  f"min of job time ({sum(r[1] for r in runs) / max(1e-9, sum(r[0] for r in runs)):.0f} steps/s)."]
    lines += ["", *render_tables(doc["table"], doc["suites"], doc["latencies"], doc["transitions"])]
    lines += ["## Choices this table rests on", "",
              "* References: `K=0` (synchronous) for switch and skip, which are the same protocol at K = 0 and so "
              "share one run; `ensemble K=0` for ensemble (ensembling changes the actions without delay too).",
              "* Horizons: skip and ensemble need chunks longer than K; a policy with a shorter horizon is refused "
              "before any work, not dropped from the table.",
              "* Pairing: training seed, task and episode (the same start and seed in every cell of a policy).",
              "* Holm family: every success change from K = 0; the DSD-minus-raw rows carry intervals only.",
              f"* Env overrides: {doc['env_overrides'] or 'none'}.", "",
              "## Policies", "", "| suite | method | seed | horizon | checkpoint | from |", "|---|---|---|---|---|---|"]
    lines += [f"| {p['suite']} | {p['method']} | {p['seed']} | {p['horizon']} | `{p['checkpoint']}` | "
              f"{'trained here' if p['source'] == 'here' else p['source']} |" for p in doc["policies"]]
    if doc.get("notes"):
        lines += ["", "## Notes", "", doc["notes"]]
    return "\n".join(lines) + "\n"
