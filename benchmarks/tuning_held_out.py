"""The equal-budget held-out tuning sweep's summary (issue 31, item 3): one table per codec from
``benchmarks/beast_closed_loop.py --json`` files, the configuration each decision rule picks, and the held-out
validation curves.

    python benchmarks/tuning_held_out.py --json A.json B.json ... --work /tmp/dsd-tune [--suite spatial] [--tasks 0 1 2 3 4]

Every number is on held-out data (beast_closed_loop.py's held-out demos and training-split states; never an
evaluation trial). A checkpoint's codec, degree, learning rate and steps come from its ``trainer_state.json`` under
``--work``; configurations of one codec (and degree) form a group, and the study preset (lr 2e-3, 1000 steps) is its
reference. The rule (stated before the sweep ran): the most median-decoding closed-loop successes over all states
played; ties go to the preset, then to more argmax successes, then to the lower learning rate. A choice other than the
preset "differs beyond noise" only if its exact McNemar p against the preset (median decoding, paired by state) is
< 0.05. The curves are each run's own validation token accuracy every ``val_every`` steps (the 10 % of its training
demos the trainer holds out, ``metrics.jsonl``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

PRESET = {"lr": 2e-3, "steps": 1000}


def outcomes(r: dict, decoding: str, keys=("closed", "closed_extra")) -> list:
    """The closed-loop outcomes of result ``r`` under ``decoding``: the held-out demo states, then the further ones
    (``keys``: those of them to use)."""
    return [s for key in keys for s in r.get(key, {}).get(decoding, {}).get("success", [])]


def choose(configs: list) -> dict:
    """The rule: most median successes; ties to the preset, then more argmax successes, then the lower lr.

    >>> cs = [{"lr": 2e-3, "preset": True, "median": [1, 0, 0], "argmax": [0, 0, 0]},
    ...       {"lr": 1e-3, "preset": False, "median": [1, 1, 0], "argmax": [0, 0, 0]}]
    >>> choose(cs)["lr"]
    0.001
    >>> cs[1]["median"] = [0, 1, 0]; choose(cs)["lr"]   # a tie goes to the preset
    0.002
    """
    return max(configs, key=lambda c: (sum(c["median"]), c["preset"], sum(c["argmax"]), -c["lr"]))


def _pct(xs) -> str:
    return f"{100 * np.mean(xs):.0f} % ({int(sum(xs))}/{len(xs)})" if len(xs) else "n/a"


def summarize(results: dict, work: Path) -> str:
    from dsd_bench.metrics.stats import mcnemar_exact

    groups: dict = {}
    for name, r in results.items():
        cfg = json.loads((work / "checkpoints" / name / "trainer_state.json").read_text())["config"]
        label = cfg["codec"] + (f" degree={cfg['degree']}" if "BEAST" in cfg["codec"] and cfg.get("degree", -1) >= 0 else "")
        curve = [json.loads(line) for line in (work / "checkpoints" / name / "metrics.jsonl").read_text().splitlines()
                 if line.strip()]
        groups.setdefault(label, []).append({
            "name": name, "lr": cfg["lr"], "steps": cfg["steps"], "r": r,
            "preset": abs(cfg["lr"] - PRESET["lr"]) < 1e-12 and cfg["steps"] == PRESET["steps"],
            "curve": {d["step"]: d["val_token_acc"] for d in curve if "val_token_acc" in d}})
    lines = []
    for label, cs in groups.items():
        cs.sort(key=lambda c: (c["steps"], c["lr"]))
        # only the states every config of the group played (the further ones only where all have them)
        keys = ("closed",) + (("closed_extra",) if all(set(c["r"].get("closed_extra", {})) >= {"argmax", "median"}
                                                       for c in cs) else ())
        for c in cs:
            c.update({d: outcomes(c["r"], d, keys) for d in ("argmax", "median")})
        ref = next((c for c in cs if c["preset"]), None)
        lines += [f"### {label}", "", f"closed loop over: {' + '.join(keys)} (the states every config here played)", "",
                  "| checkpoint | lr | steps | val acc | held-out acc argmax / median | executed trans tokens exact "
                  "| step-10 trans argmax / median (mm) | closed loop argmax | closed loop median "
                  "| vs preset argmax (pts, McNemar p) | vs preset median (pts, McNemar p) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for c in cs:
            r = c["r"]
            vs = []
            for d in ("argmax", "median"):
                if ref is None or c is ref or len(ref[d]) != len(c[d]) or not c[d]:
                    vs.append("-")
                else:
                    vs.append(f"{100 * (np.mean(c[d]) - np.mean(ref[d])):+.0f} (p = {mcnemar_exact(ref[d], c[d]):.3f})")
            lines.append("| " + " | ".join(map(str, [
                c["name"], f"{c['lr']:g}", c["steps"], f"{r['val_acc']:.3f}",
                f"{r['tokens']['argmax']['overall']:.3f} / {r['tokens']['median']['overall']:.3f}",
                f"{100 * r['misses']['argmax']['exact']:.1f} %",
                f"{r['chunks']['argmax']['trans_mm']:.2f} / {r['chunks']['median']['trans_mm']:.2f}",
                _pct(c["argmax"]), _pct(c["median"]), *vs])) + " |")
        if all(c["median"] for c in cs):
            best = choose(cs)
            p = mcnemar_exact(ref["median"], best["median"]) if ref is not None and best is not ref else None
            verdict = ("the preset itself" if best is ref else
                       f"differs from the preset beyond noise (McNemar p = {p:.3f} < 0.05)" if p is not None and p < 0.05
                       else f"differs from the preset, but within noise (McNemar p = {p:.3f})" if p is not None
                       else "no preset config in this group")
            lines += ["", f"chosen by the rule: **{best['name']}** (lr {best['lr']:g}, {best['steps']} steps): {verdict}"]
        stops = sorted({s for c in cs for s in c["curve"]})
        lines += ["", "validation token accuracy by step (the run's own held-out 10 % of its training demos):", "",
                  "| checkpoint | " + " | ".join(map(str, stops)) + " |", "|---|" + "---|" * len(stops)]
        for c in cs:
            lines.append(f"| {c['name']} | " + " | ".join(f"{c['curve'][s]:.3f}" if s in c["curve"] else "-"
                                                         for s in stops) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", nargs="+", required=True)
    ap.add_argument("--work", default="/tmp/dsd-tune")
    ap.add_argument("--suite", default="spatial")
    ap.add_argument("--tasks", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--train-demos", type=int, default=20)
    args = ap.parse_args(argv)
    results: dict = {}
    for f in args.json:   # closed loops of the same checkpoint in several files merge (as --render does)
        for name, r in json.loads(Path(f).read_text())["results"].items():
            have = results.setdefault(name, {})
            for k, v in r.items():
                have[k] = {**have[k], **v} if k in ("closed", "closed_extra") and k in have else v
    work = Path(args.work) / f"{args.suite}-t{'-'.join(map(str, args.tasks))}-n{args.train_demos}"
    text = summarize(results, work)
    print(text)
    return text


if __name__ == "__main__":
    main()
