"""Tables of the robustness study (:mod:`dsd_bench.studies.robustness`): success per arm, the drop against the
control on the same trials, and the DSD-minus-raw difference of those drops.

``records[suite][label][arm][train seed]`` holds harness records (``task_id``, ``episode``, ``success``) of one
method (``label``: codec and decoding, ``"DSD-BIN [argmax]"``, or ``"scripted"``, the reference) in one arm
(``"control"``, or ``"AXIS:LEVEL"``). Every arm of a method plays the same trials: the same checkpoint (training
seed), task and initial state, from the same episode seed (the perturbation draws from its own stream), so a
perturbed trial pairs with its control trial and the drop is a paired difference.

* A cell: the success rate over the arm's trials (pooled over training seeds), Wilson 95 % interval.
* A drop (:func:`~dsd_bench.studies.common.paired_rows`): perturbed minus control over matched trials, per suite
  and pooled over the suites (task ids made distinct), in percentage points; the two-level bootstrap over
  training seeds, then trials, when there is more than one seed, else the paired bootstrap over trials
  stratified by task; the exact McNemar p-value, Holm-adjusted over every drop of the study in one family.
* DSD minus raw: for each DSD method and raw rival of the same decoding
  (:func:`~dsd_bench.studies.libero_tables.comparison_pairs`), the per-trial difference of the two drops,
  ``(P_dsd - C_dsd) - (P_raw - C_raw)``, over the trials all four runs share
  (:func:`~dsd_bench.studies.common.difference_stats`: the same intervals); positive: DSD loses less. Beside it,
  ``under``: ``P_dsd - P_raw``, the two methods in the perturbed arm on the same trials (which one holds up
  better there, whatever its control); a method with the higher control can lose more and still be ahead.

>>> rec = {"goal": {"BIN [argmax]": {arm: {0: [{"task_id": 0, "episode": e, "success": e < k} for e in range(4)]}
...                                  for arm, k in (("control", 3), ("layout:1", 1))}}}
>>> t = robustness_table(rec, n_boot=100)
>>> t["cells"]["goal"]["BIN [argmax]"]["layout:1"]["rate"], t["drops"][0]["difference"], t["drops"][0]["b_only"]
(25.0, -50.0, 0)
"""

from __future__ import annotations

import numpy as np

from dsd_bench.studies.common import DESIGN_NOTE, design_cells, difference_stats, paired_rows, scaled
from dsd_bench.studies.libero_tables import SUITE_COLUMNS, _cell, comparison_pairs

__all__ = ["CONTROL", "SCRIPTED", "FEASIBLE", "FLOOR", "state_input_line", "robustness_table", "render_tables", "levels_lines", "render_analysis",
           "verdict"]

CONTROL = "control"
SCRIPTED = "scripted"
#: The scripted expert must still solve a perturbed arm at levels 1-2 this often (%) for the arm to be feasible.
FEASIBLE = 80.0
#: A DSD-minus-raw setting whose two perturbed arms both succeed at most this often (%) is at the floor: each drop
#: is then its control's success, and their difference only the difference of the controls.
FLOOR = 5.0


def _scopes(records: dict) -> list[str]:
    return [*records, *(["all"] if len(records) > 1 else [])]   # pooled only where there is something to pool


def _runs(records: dict, scope: str, name: str) -> dict:
    """``{arm: {seed: [records]}}`` of one method in one scope (pooled: task ids made distinct, ``"goal:3"``)."""
    if scope != "all":
        return records[scope].get(name, {})
    out: dict = {}
    for suite, by_method in records.items():
        for arm, by_seed in by_method.get(name, {}).items():
            for s, recs in by_seed.items():
                out.setdefault(arm, {}).setdefault(s, []).extend({**r, "task_id": f"{suite}:{r['task_id']}"}
                                                                 for r in recs)
    return out


def _flags(by_seed: dict) -> dict:
    """``{(seed, task, episode): success}`` of one run."""
    return {(s, r["task_id"], r["episode"]): float(bool(r["success"])) for s, recs in by_seed.items() for r in recs}


def _drop_of_drops(runs_b: dict, runs_a: dict, arm: str):
    """``(differences, under, seeds, tasks)`` over the trials all four runs share: ``(P_b - C_b) - (P_a - C_a)``
    and ``P_b - P_a`` (the two methods in the perturbed arm)."""
    parts = [_flags(runs.get(x, {})) for runs in (runs_b, runs_a) for x in (arm, CONTROL)]
    keys = sorted(set(parts[0]).intersection(*parts[1:]), key=str)
    d = [(parts[0][k] - parts[1][k]) - (parts[2][k] - parts[3][k]) for k in keys]
    under = [parts[0][k] - parts[2][k] for k in keys]
    return (np.array(d, float), np.array(under, float), np.array([k[0] for k in keys]),
            np.array([str(k[1]) for k in keys]))


def robustness_table(records: dict, n_boot: int = 10000, seed: int = 0) -> dict:
    """``{"cells": {scope: {label: {arm: cell}}}, "drops": [rows], "dsd_vs_raw": [rows]}`` (percent, points)."""
    from dsd_bench.metrics.stats import holm

    names = list(dict.fromkeys(n for by_method in records.values() for n in by_method))
    cells, drops, dsd = {}, [], []
    for scope in _scopes(records):
        runs = {n: _runs(records, scope, n) for n in names}
        cells[scope] = {n: {arm: _cell([bool(r["success"]) for s in sorted(by_seed) for r in by_seed[s]])
                            for arm, by_seed in arms.items() if any(by_seed.values())} for n, arms in runs.items()}
        for n, arms in runs.items():
            perturbed = [a for a in arms if a != CONTROL]
            if CONTROL not in arms or not perturbed:
                continue
            for row in paired_rows(arms, [(a, CONTROL) for a in perturbed], "success", n_boot=n_boot, seed=seed):
                row.pop("p_holm", None)
                drops.append({**scaled(row, 100.0), "scope": scope, "method": n, "arm": row["b"]})
        for b, a in comparison_pairs([n for n in names if n != SCRIPTED]):
            if CONTROL not in runs[b] or CONTROL not in runs[a]:
                continue
            for arm in [x for x in runs[b] if x != CONTROL and x in runs[a]]:
                d, under, seeds, tasks = _drop_of_drops(runs[b], runs[a], arm)
                if len(d):
                    stats = difference_stats(under, seeds, tasks, n_boot=n_boot, seed=seed)
                    dsd.append({**scaled(difference_stats(d, seeds, tasks, n_boot=n_boot, seed=seed), 100.0),
                                "scope": scope, "dsd": b, "raw": a, "arm": arm,
                                "under": {k: 100.0 * stats[k] for k in ("difference", "low", "high")}})
    if drops:
        for row, p in zip(drops, holm([r["p"] for r in drops])):
            row["p_holm"] = float(p)
    return {"cells": cells, "drops": drops, "dsd_vs_raw": dsd}


def _scope_name(scope: str) -> str:
    return "all suites" if scope == "all" else SUITE_COLUMNS.get(scope, scope)


def _interval(row: dict) -> str:
    return f"{row['difference']:+.1f} [{row['low']:+.1f}, {row['high']:+.1f}]"


def levels_lines(axes, levels) -> list[str]:
    """The perturbation levels the study played, with their physical meaning (:mod:`dsd_bench.envs.perturb`)."""
    from dsd_bench.envs import perturb as P

    meaning = {
        "layout": lambda lv: f"each standing object moved {100 * P.LAYOUT_SHIFT[lv]:.0f} cm",
        "robot-init": lambda lv: f"arm joints offset uniformly within +-{P.ROBOT_INIT[lv]:.2f} rad",
        "distractor": lambda lv: f"{P.DISTRACTORS[lv]} extra object(s) on the table",
        "language": lambda lv: f"the level-{lv} paraphrase of the instruction",
        "obs-noise": lambda lv: f"state noise std {100 * P.OBS_NOISE[lv]:.1f} % of each channel's spread "
                                f"({1000 * P.OBS_NOISE[lv] * P.CHANNEL_SPREAD['position']:.0f} mm on positions), "
                                f"images {P.IMAGE_NOISE[lv]:.0f} gray levels",
        "camera": lambda lv: f"camera moved {100 * P.CAMERA_SHIFT[lv][0]:.0f} cm, turned {P.CAMERA_SHIFT[lv][1]:.0f} deg",
        "lighting": lambda lv: f"light moved {P.LIGHTING[lv][0]:.1f} m, intensity x[1/{P.LIGHTING[lv][1]}, "
                               f"{P.LIGHTING[lv][1]}]",
        "dynamics": lambda lv: f"object masses and friction x[1/{P.DYNAMICS[lv]}, {P.DYNAMICS[lv]}] (log-uniform)",
        "action-noise": lambda lv: f"step noise std {1000 * P.ACTION_NOISE[lv][0]:.0f} mm, "
                                   f"{P.ACTION_NOISE[lv][1]:.3f} rad",
    }
    lines = ["## Perturbation levels", "", "| arm | what changes in every episode |", "|---|---|"]
    lines += [f"| {a}:{lv} | {meaning[a](lv)} |" for a in axes for lv in levels]
    return lines + [""]


def render_tables(table: dict, arms) -> list[str]:
    """Markdown lines: success per arm, the drops (matrix, then the rows in full), DSD minus raw."""
    lines = ["## Success rate (%), Wilson 95 % interval", ""]
    for scope, by_method in table["cells"].items():
        lines += [f"### {_scope_name(scope)}", "", "| Method | " + " | ".join(arms) + " |", "|---" * (len(arms) + 1) + "|"]
        for n, by_arm in by_method.items():
            lines.append(f"| {n} | " + " | ".join(f"{c['rate']:.1f} [{c['low']:.1f}, {c['high']:.1f}]" if c else "-"
                                                 for c in (by_arm.get(a) for a in arms)) + " |")
        lines.append("")
    perturbed = [a for a in arms if a != CONTROL]
    lines += ["## Drop against the control (percentage points, perturbed minus control on the same trials)", "",
              DESIGN_NOTE + " p (Holm): every drop of the study (each suite's and the pooled ones) in one family.", ""]
    for scope in table["cells"]:
        rows = {(r["method"], r["arm"]): r for r in table["drops"] if r["scope"] == scope}
        methods = list(dict.fromkeys(m for m, _ in rows))
        lines += [f"### {_scope_name(scope)}", "", "| Method | " + " | ".join(perturbed) + " |",
                  "|---" * (len(perturbed) + 1) + "|"]
        lines += [f"| {m} | " + " | ".join(_interval(rows[(m, a)]) if (m, a) in rows else "-" for a in perturbed)
                  + " |" for m in methods]
        lines.append("")
    lines += ["### Every drop", "", "| method | arm | scope | Δ [95 % CI] | seeds x trials | seed SD | only perturbed / "
              "only control | MDE | p | p (Holm) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in table["drops"]:
        design, sd, mde = design_cells(r)
        lines.append(f"| {r['method']} | {r['arm']} | {_scope_name(r['scope'])} | {_interval(r)} | {design} | {sd} | "
                     f"{r['b_only']} / {r['a_only']} | {mde} | {r['p']:.4f} | {r['p_holm']:.4f} |")
    lines += ["", "## DSD minus raw: the difference of the drops (points; positive: DSD loses less)", "",
              "Per trial, (perturbed - control) of the DSD method minus the same of its raw rival (same decoding), "
              "over the trials all four runs share; intervals as above (no test: an interval per axis).", "",
              "| DSD vs. raw | scope | " + " | ".join(perturbed) + " |", "|---|---" + "|---" * len(perturbed) + "|"]
    keyed = {(r["dsd"], r["raw"], r["scope"], r["arm"]): r for r in table["dsd_vs_raw"]}
    for b, a, scope in dict.fromkeys((r["dsd"], r["raw"], r["scope"]) for r in table["dsd_vs_raw"]):
        lines.append(f"| {b} vs. {a} | {_scope_name(scope)} | " + " | ".join(
            _interval(keyed[(b, a, scope, x)]) if (b, a, scope, x) in keyed else "-" for x in perturbed) + " |")
    return lines + [""]


def state_input_line(doc: dict) -> str:
    """The choices line that says which state input the policies saw (``state_clips``)."""
    clips = doc.get("state_clips") or ["none"]
    words = {"none": "as the env gives it (unlabelled rows)",
             "range": "each channel clipped to the training demos' [min, max] (rows labelled 'state clipped', "
                      "dsd-bench run --state-clip range)"}
    return ("* State input: " + "; ".join(words[c] for c in clips) + ". The policy standardizes its state by the "
            "demos' std plus 1e-3: a channel the demos never vary (an empty object slot, a still quaternion) meets a "
            "perturbation hundreds of standard deviations out unless clipped.")


def _at_floor(table: dict, row: dict) -> bool:
    cells = table["cells"].get(row["scope"], {})
    rates = [(cells.get(n) or {}).get(row["arm"]) for n in (row["dsd"], row["raw"])]
    return all(c is not None and c["rate"] <= FLOOR for c in rates)


def verdict(row: dict) -> int:
    """+1: the interval of a DSD-minus-raw row lies above 0 (DSD loses less), -1: below (DSD loses more), 0: it
    covers 0 (no detectable difference).

    >>> verdict({"low": 0.5, "high": 9.0}), verdict({"low": -9.0, "high": -0.5}), verdict({"low": -1.0, "high": 2.0})
    (1, -1, 0)
    """
    return 1 if row["low"] > 0 else -1 if row["high"] < 0 else 0


def _axis(arm: str) -> str:
    return arm.split(":")[0]


def _feasibility_lines(table: dict, arms) -> list[str]:
    perturbed = [a for a in arms if a != CONTROL]
    lines = ["## Is every perturbed arm still solvable? (the scripted expert)", ""]
    scopes = [s for s in table["cells"] if SCRIPTED in table["cells"][s]]
    if not scopes:
        return lines + ["The scripted expert was not played (`--no-scripted`): feasibility is not measured here.", ""]
    lines += [f"Success of the scripted expert per arm (%); an arm at level 1-2 below {FEASIBLE:.0f} % would make the "
              "perturbation, not the policy, the cause of a drop.", "",
              "| scope | control | " + " | ".join(perturbed) + " |", "|---|---" + "|---" * len(perturbed) + "|"]
    short = []
    for scope in scopes:
        cells = table["cells"][scope][SCRIPTED]
        lines.append(f"| {_scope_name(scope)} | " + " | ".join(
            "-" if cells.get(a) is None else f"{cells[a]['rate']:.1f}" for a in [CONTROL, *perturbed]) + " |")
        short += [f"{a} ({_scope_name(scope)}: {cells[a]['rate']:.1f} %)" for a in perturbed
                  if cells.get(a) and int(a.split(":")[1]) <= 2 and cells[a]["rate"] < FEASIBLE]
    lines += ["", "Every arm at level 1-2 is solved by the expert at least this often." if not short else
              f"Below {FEASIBLE:.0f} % at level 1-2: {', '.join(short)}; read those arms' drops with care.", ""]
    return lines


def render_analysis(doc: dict) -> str:
    """``analysis.md``: does any representation degrade less? Per axis and level, every DSD method against its raw
    rival (same decoding), the verdict of the difference of the drops, counted; then the expert's feasibility check
    and every choice the verdicts rest on."""
    table, arms = doc["table"], doc["arms"]
    words = {1: "DSD loses less", -1: "DSD loses more", 0: "no detectable difference"}
    seeds = len(doc.get("seeds") or [0])
    lines = ["# Robustness study: does any representation degrade less?", "",
             f"Source: `study.json` in this folder (`{doc['command']}`). A setting is one DSD method against its raw "
             "rival (same decoding) in one perturbed arm. Its statistic is, per trial, the DSD method's (perturbed - "
             "control) minus the raw rival's, in points; positive: DSD loses less. Its verdict is the 95 % interval: "
             "above 0 DSD loses less, below 0 it loses more, else no detectable difference (the MDE says how small a "
             "difference the design could have seen). The last column is the other question, which method is ahead "
             "under the perturbation: per trial the DSD method's success minus the raw rival's in the perturbed arm; "
             "a method with the higher control can lose more and still be ahead.", ""]
    if doc.get("reduction"):
        lines += [f"**Reduced run:** {doc['reduction']}", ""]
    if seeds == 1:
        lines += ["**One training seed:** the intervals cover the trials of one training run, not the spread between "
                  "training runs, so a verdict here is about these checkpoints, not yet about the method.", ""]
    rows = table["dsd_vs_raw"]
    scopes = list(dict.fromkeys(r["scope"] for r in rows))
    words["floor"] = f"both at the floor (<= {FLOOR:.0f} %)"
    kind = lambda r: "floor" if _at_floor(table, r) else verdict(r)   # noqa: E731
    for scope in scopes:
        mine = [r for r in rows if r["scope"] == scope]
        count = {v: sum(kind(r) == v for r in mine) for v in (1, -1, 0, "floor")}
        lines += [f"## {_scope_name(scope)}", "",
                  f"Of {len(mine)} settings, DSD loses less in {count[1]}, loses more in {count[-1]}, shows no "
                  f"detectable difference in {count[0]}, and {count['floor']} have both methods at the floor (both "
                  f"perturbed arms at most {FLOOR:.0f} % success: each drop is then its control's success, so their "
                  "difference is only the difference of the controls, and says nothing about robustness).", ""]
        by_axis = {}
        for r in mine:
            by_axis.setdefault(_axis(r["arm"]), []).append(r)
        lines += ["| axis | settings | DSD loses less | DSD loses more | no detectable difference | both at the floor |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {ax} | {len(rs)} | " + " | ".join(str(sum(kind(r) == v for r in rs)) for v in (1, -1, 0, "floor"))
                  + " |" for ax, rs in by_axis.items()]
        lines += ["", "| DSD vs. raw | arm | difference of drops [95 % CI] | MDE (80 %) | verdict | DSD minus raw "
                      "under the perturbation [95 % CI] |", "|---|---|---|---|---|---|"]
        lines += [f"| {r['dsd']} vs. {r['raw']} | {r['arm']} | {_interval(r)} | "
                  f"{'-' if r.get('mde80') is None else format(r['mde80'], '.1f')} | {words[kind(r)]} | "
                  f"{_interval(r['under']) if r.get('under') else '-'} |" for r in mine]
        lines.append("")
    if not rows:
        lines += ["No DSD method and raw rival were both played in the control and a perturbed arm: nothing to "
                  "compare.", ""]
    hurt = [r for r in table["drops"] if r["method"] != SCRIPTED and r["p_holm"] < 0.05]
    lines += ["## Which perturbations hurt at all", "",
              f"{len(hurt)} of {sum(r['method'] != SCRIPTED for r in table['drops'])} policy drops differ from the "
              "control at Holm-adjusted p < 0.05 (exact McNemar over every drop of the study in one family): "
              + (", ".join(f"{r['method']} {r['arm']} ({_interval(r)})" for r in hurt) or "none") + ".", ""]
    lines += _feasibility_lines(table, arms)
    lines += ["## Choices these verdicts rest on", "",
              f"* Policies: the checkpoints in `{doc['checkpoints']}` (trained on unperturbed demos), "
              f"{', '.join(doc['codecs'])} x {seeds} training seed(s); decodings {', '.join(doc['decodings'])}.",
              f"* Trials: {doc['states']} fixed initial states per task"
              f"{'' if doc.get('tasks') is None else ' (tasks ' + ', '.join(map(str, doc['tasks'])) + ')'}, the same "
              "in every arm; the control is played by this study on those trials.",
              f"* Axes and levels: {', '.join(doc['axes'])} at levels {', '.join(map(str, doc['levels']))} "
              "(their physical meaning: study.md).",
              "* Rivals: each DSD codec against the raw codec of the same family and decoding "
              "(dsd_bench.studies.libero_tables.comparison_pairs).",
              "* Intervals: " + DESIGN_NOTE,
              state_input_line(doc),
              "* No multiplicity correction on the DSD-minus-raw verdicts (an interval per setting): with many "
              "settings, expect about 1 in 20 to exclude 0 by chance.",
              f"* Observations: {'camera images' if doc.get('image') else 'state'}; env overrides: "
              f"{doc.get('env_overrides') or 'none'}.", ""]
    return "\n".join(lines)
