"""The first LightTrack study (protocol v1), kept to reproduce ``leaderboard/lighttrack_study/``.

Superseded by :mod:`dsd_bench.studies.lighttrack` (protocol v2: decoding, padding,
bounds and loss weighting varied and recorded, held-out early stopping, power).
Protocol v1 below: argmax decoding, zero-motion padding, validation on training samples.


For every codec (BIN, DSD-BIN, BEAST, DSD-BEAST) and training seed: train the
reference VLA policy (``small`` config, 64x64 images + proprioception) on the 50
speed-varied demos (5 speeds x 10 repetitions, seed 0), evaluate it with the harness
(:func:`dsd_bench.harness.runner.run`) for ``episodes`` rollouts whose env seeds are the
same for every policy (run seed ``eval_seed``: matched start positions), and write
the paper's table - DTW (x1e-2) average and best, Score average and best, and the
difference of each DSD codec from its raw counterpart - with 95 % bootstrap
intervals over training seeds, plus the trajectory figure.

Layout of ``out`` (default ``leaderboard/lighttrack_study/``)::

    checkpoints/<codec>/seed<s>/   dsd-bench train checkpoint (not meant for git)
    runs/<codec>/seed<s>/          harness records (episodes.jsonl, summary.json)
    study.md, study.json, paths.png

Resumable: a finished checkpoint is not retrained (an unfinished one resumes) and a
finished evaluation is not rerun (an unfinished one resumes its records).

**Statistics.** Per policy (codec x seed) over its rollouts: mean and best (min) DTW,
mean and best (max) Score. The table's value is the mean of those per-seed numbers;
its interval a percentile bootstrap over seeds (``paired_bootstrap`` of the values
against zeros: resampling seeds). A delta pairs DSD seed ``s`` with raw seed ``s``
(same training seed, same evaluation seeds) and bootstraps the per-seed differences.
A rollout without a path shape (the marker never moved) has no DTW: it is left out
of the DTW numbers (counted in ``n_no_dtw``) and scores 0.

>>> rows = summarize_policy([{"dtw": 0.02, "score": 60.0}, {"dtw": 0.01, "score": 90.0}])
>>> rows["dtw_mean"], rows["dtw_best"], rows["score_best"]
(0.015, 0.01, 90.0)
"""

from __future__ import annotations

import shlex
import time
from pathlib import Path

import numpy as np

from dsd_bench.errors import UnknownNameError
from dsd_bench.provenance import environment
from dsd_bench.studies.common import RAW_OF

__all__ = ["STUDY_CODECS", "run_study", "summarize_policy", "study_table", "rollout_deltas", "render_markdown"]

STUDY_CODECS = ("BIN", "DSD-BIN", "BEAST", "DSD-BEAST")
METRICS = ("dtw_mean", "dtw_best", "score_mean", "score_best")
PAPER = {  # Table (paper, real robot): average, best
    "BIN": {"dtw_mean": 1.997, "dtw_best": 1.414, "score_mean": 67.90, "score_best": 81.08},
    "DSD-BIN": {"dtw_mean": 1.588, "dtw_best": 0.781, "score_mean": 77.13, "score_best": 95.38},
    "BEAST": {"dtw_mean": 2.743, "dtw_best": 1.222, "score_mean": 57.02, "score_best": 85.41},
    "DSD-BEAST": {"dtw_mean": 2.465, "dtw_best": 0.947, "score_mean": 68.25, "score_best": 91.62},
}


def summarize_policy(records) -> dict:
    """Mean / best DTW and Score over one policy's rollout records."""
    dtw = np.array([r["dtw"] for r in records if r.get("dtw") is not None], float)
    score = np.array([r.get("score", 0.0) for r in records], float)
    return {"n": len(records), "n_no_dtw": len(records) - len(dtw),
            "dtw_mean": float(dtw.mean()) if len(dtw) else None, "dtw_best": float(dtw.min()) if len(dtw) else None,
            "score_mean": float(score.mean()), "score_best": float(score.max()),
            "success_rate": float(np.mean([bool(r.get("success")) for r in records])) if records else 0.0,
            "safety_stops": int(sum(r.get("termination") == "safety_stop" for r in records))}


def _mean_ci(values, seed: int = 0):
    from dsd_bench.metrics.stats import paired_bootstrap

    v = np.asarray([x for x in values if x is not None], float)
    if len(v) == 0:
        return None
    if len(v) == 1:
        return {"value": float(v[0]), "low": None, "high": None, "n_seeds": 1}
    r = paired_bootstrap(np.zeros_like(v), v, np.zeros(len(v)), n_boot=10000, seed=seed)
    return {"value": r.difference, "low": r.low, "high": r.high, "n_seeds": len(v)}


def _delta_ci(raw, dsd, seed: int = 0):
    from dsd_bench.metrics.stats import paired_bootstrap

    pairs = [(a, b) for a, b in zip(raw, dsd) if a is not None and b is not None]
    if not pairs:
        return None
    a, b = np.array(pairs, float).T
    if len(a) == 1:
        return {"value": float(b[0] - a[0]), "low": None, "high": None, "n_seeds": 1}
    r = paired_bootstrap(a, b, np.zeros(len(a)), n_boot=10000, seed=seed)
    return {"value": r.difference, "low": r.low, "high": r.high, "n_seeds": len(a)}


def rollout_deltas(records: dict, seed: int = 0) -> dict:
    """Per-rollout paired deltas: DSD rollout ``(s, e)`` against raw rollout ``(s, e)`` (same training seed ``s``,
    same evaluation episode ``e``, hence the same start), bootstrapped within training seeds.

    ``records[codec][seed]`` is a list of harness records; returns ``{dsd codec: {"dtw": ci, "score": ci,
    "vs": raw, "n_pairs": n}}`` with DTW in the metric's units (pairs where either DTW is undefined dropped).
    """
    from dsd_bench.metrics.stats import paired_bootstrap

    out = {}
    for dsd, raw in RAW_OF.items():
        if dsd not in records or raw not in records:
            continue
        entry = {"vs": raw}
        for metric in ("dtw", "score"):
            a, b, strata = [], [], []
            for s in sorted(set(records[dsd]) & set(records[raw])):
                by_ep = {r["episode"]: r for r in records[raw][s]}
                for r in records[dsd][s]:
                    q = by_ep.get(r["episode"])
                    if q is not None and r.get(metric) is not None and q.get(metric) is not None:
                        a.append(q[metric])
                        b.append(r[metric])
                        strata.append(s)
            if a:
                res = paired_bootstrap(a, b, strata, n_boot=10000, seed=seed)
                entry[metric] = {"value": res.difference, "low": res.low, "high": res.high, "n_pairs": len(a)}
        out[dsd] = entry
    return out


def study_table(per_policy: dict) -> dict:
    """``{codec: {metric: {value, low, high}}, "delta": {dsd codec: {metric: ...}}}`` from
    ``per_policy[codec][seed] = summarize_policy(...)``."""
    table = {}
    for codec, seeds in per_policy.items():
        order = sorted(seeds)
        table[codec] = {m: _mean_ci([seeds[s][m] for s in order]) for m in METRICS}
        pooled = [s for s in order]
        table[codec]["seeds"] = pooled
        table[codec]["rollouts"] = sum(seeds[s]["n"] for s in order)
        table[codec]["safety_stops"] = sum(seeds[s]["safety_stops"] for s in order)
        table[codec]["success_rate"] = float(np.mean([seeds[s]["success_rate"] for s in order]))
        table[codec]["n_no_dtw"] = sum(seeds[s]["n_no_dtw"] for s in order)
    deltas = {}
    for dsd, raw in RAW_OF.items():
        if dsd in per_policy and raw in per_policy:
            common = sorted(set(per_policy[dsd]) & set(per_policy[raw]))
            deltas[dsd] = {m: _delta_ci([per_policy[raw][s][m] for s in common],
                                        [per_policy[dsd][s][m] for s in common]) for m in METRICS}
            deltas[dsd]["vs"] = raw
    table["delta"] = deltas
    return table


def _fmt(ci, scale=1.0, signed=False) -> str:
    if ci is None:
        return "-"
    f = "{:+.3f}" if signed else "{:.3f}"
    s = f.format(ci["value"] * scale)
    if ci.get("low") is not None:
        s += f" [{ci['low'] * scale:.3f}, {ci['high'] * scale:.3f}]"
    return s


def _metric_section(t: dict, codecs, metric: str, title: str, scale: float) -> list[str]:
    """One table (average / best of ``metric``, with the deltas and the paper's values)."""
    lines = [f"## {title}", "", "| Method | Average | Best | paper avg | paper best |", "|---|---|---|---|---|"]
    mean, best = f"{metric}_mean", f"{metric}_best"
    for c in codecs:
        paper = PAPER.get(c, {})
        lines.append(f"| {c} | {_fmt(t[c][mean], scale)} | {_fmt(t[c][best], scale)} | "
                     f"{paper.get(mean, '-')} | {paper.get(best, '-')} |")
        if c in t["delta"]:
            d, raw = t["delta"][c], PAPER.get(t["delta"][c]["vs"], {})
            paper_d = [f"{paper[k] - raw[k]:+.3f}" if k in paper and k in raw else "-" for k in (mean, best)]
            lines.append(f"| &nbsp; Δ (vs. {d['vs']}) | {_fmt(d[mean], scale, True)} | {_fmt(d[best], scale, True)} | "
                         f"{paper_d[0]} | {paper_d[1]} |")
    return lines + [""]


def render_markdown(doc: dict) -> str:
    """The study's markdown page: setup, the table (DTW x1e-2 and Score, average / best), deltas, paper values."""
    t = doc["table"]
    codecs = [c for c in doc["codecs"] if c in t]
    lines = ["# LightTrack representation study", "",
             f"Command: `{doc['command']}`", "",
             f"{doc['setup']}", ""]
    if doc.get("reduction"):
        lines += [f"**Reduced run:** {doc['reduction']}", ""]
    lines += ["Values: mean over training seeds of each policy's average (or best) over its rollouts; "
              "[95 % bootstrap interval over seeds]. Deltas pair DSD seed s with raw seed s.", ""]
    lines += _metric_section(t, codecs, "dtw", "DTW distance (x1e-2), lower is better", 100)
    lines += _metric_section(t, codecs, "score", "Score with 0.05 cutoff, higher is better", 1)
    if t.get("rollout_delta"):
        lines += ["## Per-rollout paired deltas (DSD minus raw; pairs share training seed and start)", "",
                  "| Method | Δ DTW (x1e-2) | Δ Score | pairs |", "|---|---|---|---|"]
        for c, d in t["rollout_delta"].items():
            n = d.get("score", {}).get("n_pairs", 0)
            lines.append(f"| {c} vs. {d['vs']} | {_fmt(d.get('dtw'), 100, True)} | {_fmt(d.get('score'), 1, True)} | "
                         f"{n} |")
        lines += [""]
    lines += ["## Rollouts", "", "| Method | seeds | rollouts | success rate | safety stops | no DTW | "
              "train s / run |", "|---|---|---|---|---|---|---|"]
    for c in codecs:
        secs = [p["train_seconds"] for p in doc["policies"] if p["codec"] == c and p.get("train_seconds")]
        lines.append(f"| {c} | {len(t[c]['seeds'])} | {t[c]['rollouts']} | {100 * t[c]['success_rate']:.0f} % | "
                     f"{t[c]['safety_stops']} | {t[c]['n_no_dtw']} | {np.mean(secs) if secs else float('nan'):.0f} |")
    lines += ["", "## Per policy", "", "| codec | seed | DTW avg (x1e-2) | DTW best | Score avg | Score best | "
              "success | safety stops |", "|---|---|---|---|---|---|---|---|"]
    for p in doc["policies"]:
        s = p["summary"]
        dm = "-" if s["dtw_mean"] is None else f"{100 * s['dtw_mean']:.3f}"
        db = "-" if s["dtw_best"] is None else f"{100 * s['dtw_best']:.3f}"
        lines.append(f"| {p['codec']} | {p['seed']} | {dm} | {db} | {s['score_mean']:.2f} | {s['score_best']:.2f} | "
                     f"{100 * s['success_rate']:.0f} % | {s['safety_stops']} |")
    lines += ["", f"d_demo (this env's demos, image plane): {doc.get('d_demo')}; paper: 0.005768.", "",
              "![paths](paths.png)", ""]
    if doc.get("notes"):
        lines += ["## Notes", "", doc["notes"], ""]
    return "\n".join(lines)


def run_study(codecs=STUDY_CODECS, seeds: int = 3, out="leaderboard/lighttrack_study", *, config: str = "small",
              episodes: int = 10, eval_seed: int = 0, demos=None, workers: int = 1, progress: bool = True,
              command: str | None = None, reduction: str | None = None, notes: str | None = None,
              train_overrides: dict | None = None, log=print) -> dict:
    """Train, evaluate and tabulate (see the module docstring); returns the study document."""
    from dsd_bench._io import write_json_atomic
    from dsd_bench.baselines.vla.config import TrainConfig
    from dsd_bench.baselines.vla.samples import default_demos
    from dsd_bench.baselines.vla.train import train
    from dsd_bench.codecs import CODEC_NAMES
    from dsd_bench.analysis.plots import plot_paths
    from dsd_bench.harness.records import read_records
    from dsd_bench.harness.runner import EPISODES_FILE, SUMMARY_FILE, Execution, RunConfig, run
    from dsd_bench.suites.suite import get_suite

    for c in codecs:
        if c not in CODEC_NAMES:
            raise UnknownNameError(f"codecs: expected names among {CODEC_NAMES}, received {c!r}")
    out = Path(out)
    seeds_list = list(range(int(seeds))) if isinstance(seeds, int) else [int(s) for s in seeds]
    base = TrainConfig.preset(config, **(train_overrides or {}))
    demos = default_demos(base.image_size if base.obs != "state" else None, progress) if demos is None else demos
    command = command or f"dsd-bench study lighttrack --codecs {' '.join(codecs)} --seeds {seeds} --out {out}"
    per_policy: dict = {}
    policies = []
    scorer = get_suite("lighttrack").make_scorer(0)

    def write() -> dict:
        doc = _document(codecs, seeds_list, episodes, eval_seed, config, base, command, reduction, notes,
                        scorer.d_demo if scorer.reference is not None else None, per_policy, policies)
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "study.json", doc)
        (out / "study.md").write_text(render_markdown(doc))
        runs = [(c, [r for p in policies if p["codec"] == c for r in p["records"]]) for c in codecs
                if any(p["codec"] == c for p in policies)]
        plot_paths(runs, scorer.reference, out / "paths.png")  # panel titles name codec and counts
        return doc

    for seed in seeds_list:          # seed-major: a partial study still has every codec
        for codec in codecs:
            cfg = TrainConfig.from_dict({**base.to_dict(), "codec": codec, "seed": seed})
            ck = out / "checkpoints" / codec / f"seed{seed}"
            t0 = time.perf_counter()
            state = train(cfg, ck, demos=demos, progress=progress, log=log)
            log(f"[{time.strftime('%H:%M:%S')}] trained {codec} seed {seed}: {state.get('train_seconds', 0):.0f} s "
                f"(this call {time.perf_counter() - t0:.0f} s)")
            run_dir = out / "runs" / codec / f"seed{seed}"
            summary_file = run_dir / SUMMARY_FILE
            records = read_records(run_dir / EPISODES_FILE) if (run_dir / EPISODES_FILE).exists() else []
            if not (summary_file.exists() and len(records) >= episodes):
                run(RunConfig("lighttrack", str(ck), episodes=episodes, seed=eval_seed), run_dir, resume=True,
                    execution=Execution(workers=workers, progress=progress, command=f"dsd-bench run --suite "
                                        f"lighttrack --policy {shlex.quote(str(ck))} --episodes {episodes} "
                                        f"--seed {eval_seed}"))
                records = read_records(run_dir / EPISODES_FILE)
            s = summarize_policy(records)
            log(f"[{time.strftime('%H:%M:%S')}] evaluated {codec} seed {seed}: DTW avg "
                f"{s['dtw_mean'] if s['dtw_mean'] is None else round(100 * s['dtw_mean'], 3)} (x1e-2), "
                f"Score avg {s['score_mean']:.2f}, best {s['score_best']:.2f}")
            per_policy.setdefault(codec, {})[seed] = s
            policies.append({"codec": codec, "seed": seed, "checkpoint": str(ck), "run": str(run_dir),
                             "train_seconds": state.get("train_seconds"), "final_metrics": state.get("metrics"),
                             "summary": s, "records": records})
            write()  # after every policy: a partial study already has its table
    return write()


def _records_by(policies) -> dict:
    out: dict = {}
    for p in policies:
        out.setdefault(p["codec"], {})[p["seed"]] = p["records"]
    return out


def _document(codecs, seeds_list, episodes, eval_seed, config, base, command, reduction, notes, d_demo,
              per_policy, policies) -> dict:
    done = sorted({p["seed"] for p in policies})
    return {"format": "dsd-bench-lighttrack-study", "version": 1, "command": command,
            "environment": environment(), "codecs": list(codecs),
           "seeds": seeds_list, "seeds_finished": done, "episodes": episodes, "eval_seed": eval_seed,
           "config": config, "train_config": base.to_dict(), "d_demo": d_demo,
           "reduction": reduction, "notes": notes,
           "setup": (f"Policy: dsd_bench.baselines.vla.policy ({config} config: {base.obs} observations, "
                     f"{base.image_size}x{base.image_size} images, d_model {base.d_model}, {base.n_layers} layers, "
                     f"{base.steps} steps x {base.batch_size}), parallel decoding of one 20-step chunk, argmax, "
                     f"executing {base.horizon} actions per chunk. Demos: 50 scripted speed-varied demos "
                     f"(5 speeds x 10 reps, seed 0). Evaluation: {episodes} rollouts per policy through "
                     f"dsd_bench.harness.runner.run with run seed {eval_seed} (the same start positions for every "
                     f"policy); {len(seeds_list)} training seeds per codec."),
           "table": {**study_table(per_policy), "rollout_delta": rollout_deltas(_records_by(policies))},
           "policies": [{k: v for k, v in p.items() if k != "records"} for p in policies]}
