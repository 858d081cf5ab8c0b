"""Tables of the LIBERO-style representation study (:mod:`dsd_bench.studies.libero`).

``records[suite][label][train seed]`` holds harness records (``task_id``, ``episode``,
``success``) of one method; a method's ``label`` is its codec and decoding,
``"DSD-BIN [median]"``. Trials are matched on (training seed, task, initial state):
the harness starts episode ``e`` of every task from fixed initial state ``e``.

* A cell is the success rate over the suite's trials (pooled over training seeds)
  with its Wilson 95 % interval; *Average* is the mean of the four suites' rates, as
  the paper reports it (none for a method that has not run on every suite).
* A comparison (:func:`comparison_pairs`, same decoding) is ``DSD-X`` against each raw
  rival: ``X`` and ``X[bounds]`` such as ``BIN[minmax]`` when they are run; and each
  training variant such as ``DSD-BIN/w_min=1`` against its default method
  (``DSD-BIN``); a DSD variant that changes only the direction-loss weighting
  (:data:`DSD_LOSS_OPTIONS`) also against the default's raw rivals, which train
  with uniform weights whatever these options say. It is the paired difference over matched trials, per suite and,
  when there is more than one suite, pooled over the suites and the training seeds
  that every suite has (the pooled difference equals the mean of the per-suite
  differences when every suite has the same trials). With more than one training seed
  its interval is the two-level paired bootstrap (training seeds, then matched trials
  within them); with one, the paired bootstrap over trials stratified by task. Each row also has the between-seed
  standard deviation of the per-seed differences, the minimum detectable difference
  at 80 % power for the design as run (seeds x trials) and the exact McNemar
  p-value; every p-value of the study is Holm-adjusted in one family, each test
  counted once.

>>> label("DSD-BIN", "median")
'DSD-BIN [median]'
>>> rec = {"spatial": {label("BIN", "argmax"): {0: [{"task_id": 0, "episode": e, "success": e < 3}
...                                                 for e in range(4)]}}}
>>> t = libero_table(rec, n_boot=100)
>>> t["methods"]["BIN [argmax]"]["suites"]["spatial"]["rate"], t["methods"]["BIN [argmax]"]["average"]
(75.0, 75.0)
"""

from __future__ import annotations

import numpy as np

from dsd_bench.studies.common import (DESIGN_NOTE, baseline_of, design_cells, paired_rows, parse_method, pct,
                                      raw_counterpart, raw_rivals, scaled)

__all__ = ["SUITES", "SUITE_COLUMNS", "PAPER", "DSD_LOSS_OPTIONS", "label", "libero_table", "render_tables",
           "render_markdown", "plot_success", "seed_costs"]

SUITES = ("spatial", "object", "goal", "long")
SUITE_COLUMNS = {"spatial": "Spatial", "object": "Object", "goal": "Goal", "long": "Long"}
#: The paper's Table 2 (LIBERO, 500 trials per suite, one run per method): Spatial, Object, Goal, Long, Average.
PAPER = {"BIN": (83.4, 93.4, 91.8, 85.2, 88.5), "DSD-BIN": (93.6, 96.8, 95.0, 83.8, 92.3),
         "BEAST": (88.4, 96.4, 88.6, 78.4, 88.0), "DSD-BEAST": (92.4, 97.2, 89.4, 88.6, 91.9)}


#: Training options that only weight DSD codecs' direction tokens (:meth:`dsd_bench.codecs.Codec.loss_weights`;
#: raw codecs' weights are all ones): ``DSD-BIN/w_min=1`` against BIN asks whether DSD's gain outlives the weighting.
DSD_LOSS_OPTIONS = frozenset({"w_min", "tau"})


def label(codec: str, decoding: str) -> str:
    return f"{codec} [{decoding}]"


def _split(name: str) -> tuple[str, str]:
    codec, _, rest = name.partition(" [")
    return codec, rest.rstrip("]")


def _cell(flags) -> dict:
    from dsd_bench.metrics.stats import wilson_interval

    n, k = len(flags), int(np.sum(flags))
    low, high = wilson_interval(k, n)
    return {"rate": 100.0 * k / n, "low": 100.0 * float(low), "high": 100.0 * float(high), "n": n, "successes": k}


def _pooled(records: dict, name: str) -> dict:
    """One method's trials over every suite, task ids made distinct (``"spatial:3"``), over the training seeds
    that every suite has; empty unless the method ran on every suite.

    A pool over unequal seeds would not be the suites' average: a seed that only some suites have would weigh
    those suites alone (a study that runs seed-major, or narrowed to one suite, passes through such states).
    """
    by_suite = [by_method.get(name, {}) for by_method in records.values()]
    common = set.intersection(*(set(b) for b in by_suite)) if by_suite else set()
    out: dict = {}
    for suite, by_seed in zip(records, by_suite):
        for s in sorted(common):
            out.setdefault(s, []).extend({**r, "task_id": f"{suite}:{r['task_id']}"} for r in by_seed[s])
    return out


def comparison_pairs(names) -> list[tuple[str, str]]:
    """``(b, a)`` pairs with the same decoding, each once: every DSD method against its raw rivals
    (:func:`~dsd_bench.studies.common.raw_rivals`: its raw counterpart, then that codec with other bounds such as
    ``BIN[minmax]``, in the order given), then every training variant (``METHOD/field=value``) against its
    default method, and every DSD codec with options (``DSD-BEAST[hold,fitdir]``) against the DSD codec's default
    as well. A DSD variant of only :data:`DSD_LOSS_OPTIONS` (``DSD-BIN/w_min=1``: the direction weighting off) is
    also compared with its default's raw rivals, which never had the weighting. Names whose codec is unknown (a
    plugin's label) are not compared.

    >>> comparison_pairs(["BIN [argmax]", "DSD-BIN [argmax]", "BIN[minmax] [argmax]", "DSD-BIN [median]"])
    [('DSD-BIN [argmax]', 'BIN [argmax]'), ('DSD-BIN [argmax]', 'BIN[minmax] [argmax]')]
    >>> comparison_pairs(["DSD-BIN [argmax]", "DSD-BIN/w_min=1 [argmax]",
    ...                   "BIN [argmax]"])  # doctest: +NORMALIZE_WHITESPACE
    [('DSD-BIN [argmax]', 'BIN [argmax]'), ('DSD-BIN/w_min=1 [argmax]', 'DSD-BIN [argmax]'),
     ('DSD-BIN/w_min=1 [argmax]', 'BIN [argmax]')]
    >>> comparison_pairs(["BEAST [median]", "DSD-BEAST [median]", "DSD-BEAST[hold] [median]"])[1:]
    [('DSD-BEAST[hold] [median]', 'BEAST [median]'), ('DSD-BEAST[hold] [median]', 'DSD-BEAST [median]')]
    """
    from dsd_bench.codecs import is_codec_name

    split = [_split(n) for n in dict.fromkeys(names)]
    known = [(m, d) for m, d in split if is_codec_name(m.split("/")[0])]
    out = []
    for m, d in known:
        methods = [x for x, e in known if e == d]
        dsd_options = "[" in m.split("/")[0] and raw_counterpart(m) is not None
        variant = [baseline_of(m)] if ("/" in m or dsd_options) and baseline_of(m) in methods else []
        codec, overrides = parse_method(m)
        weighting_only = bool(overrides) and set(overrides) <= DSD_LOSS_OPTIONS and raw_counterpart(m) is not None
        unweighted_rivals = raw_rivals(codec, methods) if weighting_only else []
        out += [(label(m, d), label(r, d)) for r in raw_rivals(m, methods) + variant + unweighted_rivals]
    return list(dict.fromkeys(out))


def libero_table(records: dict, n_boot: int = 10000, seed: int = 0) -> dict:
    """``{"methods": {label: {"suites": {suite: cell}, "average", "tasks": {suite: [rate per task]}}},
    "comparisons": [rows]}`` (rates and differences in percent; see the module docstring)."""
    from dsd_bench.metrics.stats import holm

    names = list(dict.fromkeys(n for by_method in records.values() for n in by_method))
    methods = {}
    for n in names:
        suites, tasks = {}, {}
        for suite, by_method in records.items():
            trials = [r for s in sorted(by_method.get(n, {})) for r in by_method[n][s]]
            if not trials:
                continue
            suites[suite] = _cell([bool(r["success"]) for r in trials])
            ids = sorted({int(r["task_id"]) for r in trials})
            tasks[suite] = {t: 100.0 * np.mean([bool(r["success"]) for r in trials if r["task_id"] == t]) for t in ids}
        rates = [c["rate"] for c in suites.values()]
        whole = len(suites) == len(records)   # an average over fewer suites would not be comparable with the others
        methods[n] = {"suites": suites, "tasks": tasks, "average": float(np.mean(rates)) if whole else None}
    rows = []
    pairs = comparison_pairs(names)
    # the pooled scope only where there is something to pool: over one suite it repeats that suite's tests, and
    # each would count twice in the Holm family (doubling every p_Holm)
    for scope in [*records, *(["all"] if len(records) > 1 else [])]:
        recs = {n: (_pooled(records, n) if scope == "all" else records[scope].get(n, {})) for n in names}
        for row in paired_rows({n: v for n, v in recs.items() if v}, pairs, "success", n_boot=n_boot, seed=seed):
            row.pop("p_holm", None)
            rows.append({**scaled(row, 100.0), "scope": scope})
    if rows:
        for row, p in zip(rows, holm([r["p"] for r in rows])):
            row["p_holm"] = float(p)
    return {"methods": methods, "comparisons": rows}


def render_tables(table: dict, suites, show_paper: bool = True) -> list[str]:
    """Markdown lines: the success table in the paper's layout, the paired comparisons, the per-task appendix."""
    cols = [SUITE_COLUMNS[s] for s in suites]
    lines = ["## Success rate (%), Wilson 95 % interval", "", "| Method | " + " | ".join(cols) + " | Average |",
             "|---" * (len(cols) + 2) + "|"]
    for n, row in table["methods"].items():
        cells = [f"{c['rate']:.1f} [{c['low']:.1f}, {c['high']:.1f}]" if c else "-"
                 for c in (row["suites"].get(s) for s in suites)]
        lines.append(f"| {n} | " + " | ".join(cells) + f" | {pct(row['average'])} |")
    if show_paper:
        lines += ["", "The paper's Table 2 (real LIBERO, Florence-2 policies, 500 trials per suite):", "",
                  "| Method | Spatial | Object | Goal | Long | Average |", "|---|---|---|---|---|---|"]
        lines += [f"| {m} (paper) | " + " | ".join(f"{x:.1f}" for x in v) + " |" for m, v in PAPER.items()]
    lines += ["", "## Paired comparisons (percentage points, same decoding)", "",
              "DSD minus each raw rival (the raw codec and its other bounds), and each training variant minus its "
              "default method. Matched trials share training seed, task and initial state. " + DESIGN_NOTE +
              " With one training seed the trial-level bootstrap is stratified by task. p (Holm): adjusted over "
              "every row of the study, each test counted once (a one-suite study has no pooled scope). *All suites*: "
              "the matched trials of every suite, over the training seeds that every suite has.", "",
              "| B vs. A | scope | Δ [95 % CI] | seeds x trials | seed SD | only B / only A | MDE | p | p (Holm) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for c in table["comparisons"]:
        scope = "all suites" if c["scope"] == "all" else SUITE_COLUMNS.get(c["scope"], c["scope"])
        design, sd, mde = design_cells(c)
        lines.append(f"| {c['b']} vs. {c['a']} | {scope} | {c['difference']:+.1f} [{c['low']:+.1f}, "
                     f"{c['high']:+.1f}] | {design} | {sd} | {c['b_only']} / {c['a_only']} | {mde} | {c['p']:.4f} | "
                     f"{c['p_holm']:.4f} |")
    lines += ["", "## Appendix: success per task (%)", ""]
    for s in suites:
        have = [(n, row["tasks"][s]) for n, row in table["methods"].items() if s in row["tasks"]]
        if not have:
            continue
        ids = sorted({t for _, tasks in have for t in tasks})
        lines += [f"### {SUITE_COLUMNS[s]}", "", "| Method | " + " | ".join(f"task {t}" for t in ids) + " |",
                  "|---" * (len(ids) + 1) + "|"]
        lines += [f"| {n} | " + " | ".join(pct(tasks.get(t)) for t in ids) + " |" for n, tasks in have]
        lines.append("")
    return lines


def plot_success(doc: dict, path) -> None:
    """``success.png``: each method's success rate per suite with its Wilson interval."""
    from dsd_bench.analysis.plots import bar_chart

    t = doc["table"]["methods"]
    suites = [s for s in doc["suites"] if any(s in row["suites"] for row in t.values())]
    if not suites:
        return
    series = {n: [None if s not in row["suites"] else
                  (row["suites"][s]["rate"] / 100, row["suites"][s]["low"] / 100, row["suites"][s]["high"] / 100)
                  for s in suites] for n, row in t.items()}
    bar_chart([SUITE_COLUMNS[s] for s in suites], series, path,
              title="LIBERO-style success rate (Wilson 95 % intervals)")


def _cpu_lines(policies) -> list[str]:
    """The CPU time of the jobs that recorded it (calls since 2026-12-23): the 2-core time, whatever shared the cores."""
    train = [p["train_cpu_seconds"] for p in policies if p.get("train_cpu_seconds") is not None]
    evals = [v for p in policies for v in (p.get("eval_cpu_seconds") or {}).values() if v is not None]
    if not train and not evals:
        return []
    return [f"CPU time of the jobs that recorded it: training {sum(train) / 60:.1f} min ({len(train)} policies), "
            f"evaluation {sum(evals) / 60:.1f} min ({len(evals)} runs); on 2 cores, "
            f"{(sum(train) + sum(evals)) / 120:.1f} min of wall time.", ""]


def seed_costs(doc: dict, codecs=None) -> dict[int, dict]:
    """The cost of each training seed, demos to tables, from a study document's records: ``{seed: {"policies",
    "train", "eval", "demos", "two_core_min"}}`` (seconds; ``two_core_min``: their sum over 2 cores, in minutes).
    Only the methods in ``codecs`` (default: all) count, and only seeds where each such policy recorded its
    training CPU time and the evaluation CPU time of every decoding (calls since 2026-12-23); ``demos`` are
    the seed's demo sets' seconds.

    >>> doc = {"suites": ["spatial"], "data": {"spatial": {"seconds": 60.0}, "spatial/seed1": {"seconds": 30.0}},
    ...        "policies": [{"suite": "spatial", "codec": "BIN", "seed": 1, "train_cpu_seconds": 150.0,
    ...                      "eval_cpu_seconds": {"argmax": 40.0, "median": 20.0}},
    ...                     {"suite": "spatial", "codec": "BIN", "seed": 0, "train_cpu_seconds": None,
    ...                      "eval_cpu_seconds": {}}]}
    >>> seed_costs(doc)
    {1: {'policies': 1, 'train': 150.0, 'eval': 60.0, 'demos': 30.0, 'two_core_min': 2.0}}
    """
    from dsd_bench.studies.libero import demo_folder

    by_seed: dict[int, list] = {}
    for p in doc["policies"]:
        if codecs is None or p["codec"] in codecs:
            by_seed.setdefault(p["seed"], []).append(p)
    out = {}
    for seed, policies in sorted(by_seed.items()):
        evals = [p.get("eval_cpu_seconds") or {} for p in policies]
        if any(p.get("train_cpu_seconds") is None or not e or None in e.values()
               or not set(doc.get("decodings") or e) <= set(e) for p, e in zip(policies, evals)):
            continue
        train = sum(p["train_cpu_seconds"] for p in policies)
        ev = sum(sum(e.values()) for e in evals)
        demos = sum((doc.get("data") or {}).get(demo_folder(suite, seed), {}).get("seconds") or 0.0
                    for suite in sorted({p["suite"] for p in policies}))
        out[seed] = {"policies": len(policies), "train": round(train, 1), "eval": round(ev, 1),
                     "demos": round(demos, 1), "two_core_min": round((train + ev + demos) / 120, 1)}
    return out


def _seed_cost_lines(doc: dict) -> list[str]:
    costs = seed_costs(doc)
    if not costs:
        return []
    lines = ["One training seed, demos to tables, for every method it trained (a seed is listed once each of its "
             "policies recorded the CPU time of its training and of every decoding's evaluation; "
             "`benchmarks/study_cost.py` narrows it to some methods):", "",
             "| training seed | policies | training CPU min | evaluation CPU min | demos min | on 2 cores, min |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {seed} | {c['policies']} | {c['train'] / 60:.1f} | {c['eval'] / 60:.1f} | {c['demos'] / 60:.1f} | "
              f"{c['two_core_min']:.1f} |" for seed, c in costs.items()]
    return lines + [""]


def render_markdown(doc: dict) -> str:
    """The study page: setup, the paper's layout with our numbers and the paper's, comparisons, appendix."""
    from dsd_bench.studies.common import seed_protocol_lines, study_header

    lines = study_header("LIBERO-style representation study", doc)
    lines += [f"Wall time: {doc['wall_seconds'] / 60:.1f} min on this machine (every call of the command together).",
              "", *_cpu_lines(doc["policies"]), *_seed_cost_lines(doc)]
    lines += render_tables(doc["table"], [s for s in doc["suites"]])
    lines += ["## Policies", "", "| suite | method | seed | steps (best) | train s | eval s | held-out token acc |",
              "|---|---|---|---|---|---|---|"]
    for p in doc["policies"]:
        best = p.get("best") or {}
        acc = p.get("val_token_acc")
        lines.append(f"| {p['suite']} | {p['codec']} | {p['seed']} | {p.get('steps')} ({best.get('step', '-')}) | "
                     f"{p['train_seconds'] or 0:.0f} | {sum(v for v in p['eval_seconds'].values() if v is not None):.0f} | "
                     f"{'-' if acc is None else f'{acc:.3f}'} |")
    lines += ["", *seed_protocol_lines(doc.get("seed_protocol"))]
    if doc.get("ceiling"):
        lines += [doc["ceiling"], ""]
    lines += ["## Demos", "", "| demo set (data/...) | kept / tried | seconds |", "|---|---|---|"]
    lines += [f"| {s} | {d['kept']} / {d['tried']} | {d['seconds']} |" for s, d in doc["data"].items()]
    lines += ["", "![success rates](success.png)", ""]
    if doc.get("notes"):
        lines += ["## Notes", "", doc["notes"], ""]
    return "\n".join(lines)
