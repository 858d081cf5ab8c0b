"""The LightTrack representation study, protocol v2: every choice that can move the result is named and varied.

A **method** is a codec plus the training choices that differ from the protocol's
defaults, written ``CODEC[/field=value ...]``: ``BIN``, ``DSD-BIN``, ``BIN[minmax]``
(raw bounds), ``BIN/pad=zero`` (the zero-motion padding of protocol v1),
``DSD-BIN/w_min=1`` (no direction-loss down-weighting). Every method is trained
with the same preset (:data:`STUDY_PRESET`: state observations, the light MLP
trunk, held-out demos, early stopping on the held-out loss) for each training
seed, and every checkpoint is evaluated with **each decoding** in ``decodings``
(default argmax and median) on the same ``episodes`` rollouts: run seed
``eval_seed`` for every policy, so rollout ``e`` of every policy starts from the
same position (matched trials). Rollouts end by the env's ``termination`` rule,
``"paper"`` by default (at the return from below after the marker went 10 cm away,
as the paper's evaluation does; ``"coverage"`` is protocol v1's rule).

Statistics (:mod:`dsd_bench.studies.common`): per method and decoding the success
rate, mean full-rollout DTW, mean first-lap DTW and Score; per comparison (a DSD
codec against its raw counterpart with the same padding and decoding, and each
protocol variant against its baseline) the paired difference over matched
(training seed, start) trials with a two-level bootstrap interval (training seeds,
then starts within them, resampled), the between-seed standard deviation of the
per-seed differences, the minimum detectable difference at 80 % power for the
design as run (seeds x starts, :func:`~dsd_bench.studies.common.min_detectable_difference`),
and exact McNemar on success with Holm over every success comparison.

Layout of ``out`` (default ``leaderboard/lighttrack_study_v2/``)::

    checkpoints/<method>/seed<s>/      dsd-bench train checkpoints (git-ignored; rebuilt by the command)
    runs/<method>/<decoding>/seed<s>/  harness records (episodes.jsonl, summary.json)
    study.md, study.json

Resumable: finished checkpoints and evaluations are kept, unfinished ones resume.

>>> parse_method("DSD-BIN/w_min=1/pad=zero")
('DSD-BIN', {'w_min': 1.0, 'pad': 'zero'})
>>> baseline_of("BIN/pad=zero"), raw_counterpart("DSD-BIN/pad=zero")
('BIN', 'BIN/pad=zero')
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsd_bench.errors import OutOfRangeError, UnknownNameError
from dsd_bench.metrics.stats import holm
from dsd_bench.provenance import environment
from dsd_bench.studies.common import (DESIGN_NOTE, RAW_OF, baseline_of, check_study_codecs, design_cells, fmt_ci,
                                      paired_rows, parse_method, pct, raw_counterpart, raw_rivals, scaled,
                                      study_header)
from dsd_bench.studies.config import TrainedStudyConfig, study_call
from dsd_bench.studies.jobs import JobPool, finished_run, seed_list

__all__ = ["STUDY_METHODS", "STUDY_DECODINGS", "STUDY_PRESET", "parse_method", "baseline_of", "raw_counterpart",
           "raw_rivals", "comparisons", "study_table", "render_markdown", "run_study", "LighttrackStudyConfig"]

STUDY_METHODS = ("BIN", "DSD-BIN", "BEAST", "DSD-BEAST", "BIN[minmax]", "BIN/pad=zero", "DSD-BIN/pad=zero",
                 "DSD-BIN/w_min=1")
STUDY_DECODINGS = ("argmax", "median")
#: The training preset of the study (overrides of TrainConfig's defaults): state observations, the MLP trunk
#: (several times the samples/s of the v1 image transformer: benchmarks/bench_policy.py --study), held-out
#: early stopping.
STUDY_PRESET = dict(obs="state", trunk="mlp", d_model=32, ff_mult=2, n_layers=1, batch_size=256, lr=2e-3, steps=600,
                    warmup_steps=30, val_fraction=0.1, val_every=50, save_every=100, patience=4, threads=1)


@dataclass(frozen=True)
class LighttrackStudyConfig(TrainedStudyConfig):
    """The options of ``dsd-bench study lighttrack`` (each field's docstring is its ``--help``)."""

    NAME = "lighttrack"
    DEFAULT_OUT = "leaderboard/lighttrack_study_v2"

    codecs: tuple = field(default=STUDY_METHODS, metadata={"metavar": "METHOD"})
    """methods compared: codecs, raw ones optionally with bounds (BIN[minmax]), and training variants
    CODEC/field=value (pad, w_min, tau; BEAST: degree, n_ctrl), e.g. BIN/pad=zero DSD-BIN/w_min=1"""
    seeds: int = 5
    """training seeds per method, 0..N-1"""
    decodings: tuple = STUDY_DECODINGS
    """decodings evaluated on every checkpoint"""
    episodes: int = 30
    """evaluation rollouts per policy"""
    eval_seed: int = 0
    """harness run seed, shared by every policy (matched starts)"""
    demos: str | None = None
    """demo dataset directory with 64x64 images (default: generated once into the cache)"""
    ceiling: bool = True
    """the open-loop codec ceiling replay before training (--no-ceiling skips it)"""
    termination: str = field(default="paper", metadata={"choices": ("paper", "coverage")})
    """the env's episode-end rule for the rollouts"""

    def __post_init__(self):
        super().__post_init__()
        from dsd_bench.envs.light_track import TERMINATION_RULES

        decodings = check_study_codecs([parse_method(m)[0] for m in self.codecs], self.decodings)
        object.__setattr__(self, "decodings", tuple(decodings))
        if self.termination not in TERMINATION_RULES:
            raise UnknownNameError(f"termination: expected one of {list(TERMINATION_RULES)}, received "
                                   f"{self.termination!r}")
        if int(self.eval_seed) < 0:
            raise OutOfRangeError(f"eval_seed: expected an integer >= 0, received {self.eval_seed!r}")


def comparisons(methods) -> list[tuple[str, str]]:
    """``(b, a)`` pairs: each DSD method against its raw rivals (:func:`raw_rivals`), each variant against its
    baseline."""
    pairs = [(m, r) for m in methods for r in raw_rivals(m, methods)]
    pairs += [(m, baseline_of(m)) for m in methods if baseline_of(m) in methods]
    return pairs


def _key(method: str, decoding: str) -> str:
    return f"{method} @ {decoding}"


def _policy_row(records) -> dict:
    def mean(k):
        v = [r[k] for r in records if r.get(k) is not None]
        return float(np.mean(v)) if v else None
    terms = [r.get("termination") for r in records]
    return {"n": len(records), "success": float(np.mean([bool(r["success"]) for r in records])) if records else None,
            "dtw": mean("dtw"), "first_lap_dtw": mean("first_lap_dtw"), "score": mean("score"),
            "first_lap_score": mean("first_lap_score"), "truncated": terms.count("truncated"),
            "safety_stops": terms.count("safety_stop")}


def study_table(records: dict, methods, decodings, n_boot: int = 10000, seed: int = 0) -> dict:
    """Per ``method @ decoding`` rows and the comparison family from ``records[key][train seed] = [records]``."""
    rows = {k: _policy_row([r for s in sorted(v) for r in v[s]]) for k, v in records.items()}
    by_seed = lambda s, key: s  # noqa: E731  (stratify the bootstrap by training seed)
    family = []
    for d in decodings:
        pairs = [(_key(b, d), _key(a, d)) for b, a in comparisons(methods)]
        for metric in ("success", "dtw", "first_lap_dtw"):
            family += paired_rows(records, pairs, metric, n_boot=n_boot, seed=seed, stratify=by_seed, cluster=True)
    decode_pairs = [(_key(m, d), _key(m, decodings[0])) for m in methods for d in decodings[1:]]
    family += paired_rows(records, decode_pairs, "success", n_boot=n_boot, seed=seed, stratify=by_seed,
                          cluster=True)
    success = [r for r in family if r["metric"] == "success"]
    for row, p in zip(success, holm([r["p"] for r in success])):   # one family: every success comparison
        row["p_holm"] = float(p)
    return {"policies": rows, "comparisons": family, "robust": _robust(family, methods, decodings)}


def _robust(family, methods, decodings) -> list[dict]:
    """For each DSD codec against its raw family: does the sign of the success / first-lap DTW difference survive
    every decoding, padding and raw bound the study varied, and is it significant (interval excludes 0) in all?"""
    out = []
    for dsd in ("DSD-BIN", "DSD-BEAST"):
        for metric in ("success", "first_lap_dtw"):
            rows = [r for r in family if r["metric"] == metric and r["b"].split(" @ ")[0].split("/")[0] == dsd
                    and r["a"].split(" @ ")[0].split("/")[0].split("[")[0] == RAW_OF[dsd]]
            if rows:
                signs = {int(np.sign(r["difference"])) for r in rows}
                sig = all(r["low"] > 0 or r["high"] < 0 for r in rows)
                out.append({"dsd": dsd, "metric": metric, "settings": [r["b"] for r in rows],
                            "against": [r["a"] for r in rows],
                            "same_sign": len(signs) == 1, "significant_everywhere": sig and len(signs) == 1,
                            "differences": [r["difference"] for r in rows]})
    return out


def render_markdown(doc: dict) -> str:
    """The study page: setup, codec ceiling, per-policy table, comparisons, robustness."""
    t = doc["table"]
    lines = study_header("LightTrack representation study (protocol v2)", doc)
    if doc.get("ceiling"):
        lines += ["## Codec ceiling (open-loop replay of the training demos, before learning)", "", doc["ceiling"], ""]
    lines += ["## Policies (pooled over training seeds)", "",
              "| method | decoding | rollouts | success % | DTW (x1e-2) | first-lap DTW (x1e-2) | Score | truncated |",
              "|---|---|---|---|---|---|---|---|"]
    for key, r in t["policies"].items():
        m, d = key.split(" @ ")
        f = lambda x, s=100.0: "-" if x is None else f"{s * x:.3f}"  # noqa: E731
        lines.append(f"| {m} | {d} | {r['n']} | {pct(None if r['success'] is None else 100 * r['success'])} | "
                     f"{f(r['dtw'])} | {f(r['first_lap_dtw'])} | {f(r['score'], 1.0)} | {r['truncated']} |")
    lines += ["", "## Paired comparisons (B minus A over matched trials)", "",
              "Matched trials share training seed and start. " + DESIGN_NOTE + " Success p is Holm-adjusted over "
              "every success row. DTW in x1e-2, success in percentage points.", "",
              "| B vs. A | metric | Δ [95 % CI] | seeds x trials | seed SD | MDE (80 %) | only B / only A | "
              "p (Holm) |",
              "|---|---|---|---|---|---|---|---|"]
    for c in t["comparisons"]:
        design, sd, mde = design_cells(scaled(c, 100.0), digits=2)
        extra = (f"{c['b_only']} / {c['a_only']} | {c['p_holm']:.4f}" if c["metric"] == "success" else "- | -")
        lines.append(f"| {c['b']} vs. {c['a']} | {c['metric']} | {fmt_ci(c, 100.0, signed=True, digits=2)} | "
                     f"{design} | {sd} | {mde} | {extra} |")
    lines += ["", "## Which DSD effects survive every protocol choice", "",
              "| DSD codec | metric | same sign in every setting | interval excludes 0 in every setting | "
              "Δ against each raw rival (x100: points or x1e-2) |",
              "|---|---|---|---|---|"]
    for r in t["robust"]:
        lines.append(f"| {r['dsd']} | {r['metric']} | {'yes' if r['same_sign'] else 'no'} | "
                     f"{'yes' if r['significant_everywhere'] else 'no'} | "
                     + "; ".join(f"{a.split(' @ ')[0]} @ {a.split(' @ ')[1]}: {100 * d:+.2f}"
                                 for a, d in zip(r["against"], r["differences"])) + " |")
    if doc.get("notes"):
        lines += ["", "## Notes", "", doc["notes"]]
    return "\n".join(lines) + "\n"


def _job(job: dict) -> dict:
    """Train one (method, seed) and evaluate it with every decoding (one process, one torch thread)."""
    from dsd_bench.baselines.vla.config import TrainConfig
    from dsd_bench.baselines.vla.train import train
    from dsd_bench.harness.runner import Execution, RunConfig, run

    state = train(TrainConfig.from_dict(job["config"]), job["checkpoint"], demos=job["demos"], progress=False,
                  log=lambda *a: None)
    for d in job["decodings"]:
        if finished_run(job["runs"][d], job["episodes"]):
            continue
        config = RunConfig("lighttrack", job["checkpoint"], episodes=job["episodes"], seed=job["eval_seed"], decode=d,
                           env_options={"termination": job["termination"]})
        run(config, job["runs"][d], resume=True,
            execution=Execution(progress=False, command=config.to_command(out=job["runs"][d])))
    return {"method": job["method"], "seed": job["seed"], "train_seconds": state.get("train_seconds"),
            "stopped_early": state.get("stopped_early"), "best": state.get("best"),
            "val_token_acc_by_group": (state.get("metrics") or {}).get("val_token_acc_by_group")}


def run_study(config=None, *args, progress: bool = True, command: str | None = None, notes: str | None = None,
              log=print, **legacy) -> dict:
    """Train every method x seed of a :class:`LighttrackStudyConfig`, evaluate every decoding, write ``study.json``
    / ``study.md`` into ``out`` (default ``config.DEFAULT_OUT``); returns the doc. ``run_study(methods, seeds,
    out, **options)`` still works, with a ``DeprecationWarning``."""
    from tqdm.auto import tqdm

    from dsd_bench._io import write_json_atomic
    from dsd_bench.baselines.vla.config import TrainConfig
    from dsd_bench.baselines.vla.samples import default_demos
    from dsd_bench.harness.records import read_records
    from dsd_bench.harness.runner import EPISODES_FILE

    config, out = study_call(LighttrackStudyConfig, config, args, legacy, positional=("codecs", "seeds", "out"),
                             renames={"methods": "codecs"}, caller="run_study")
    methods, decodings, seeds, episodes = list(config.codecs), list(config.decodings), config.seeds, config.episodes
    eval_seed, termination, jobs, reduction = config.eval_seed, config.termination, config.jobs, config.reduction
    train_overrides = config.overrides()
    out = Path(out)
    seeds_list = seed_list(seeds)
    demos = str(default_demos(None, progress)) if config.demos is None else str(config.demos)
    command = command or config.to_command()
    ceiling_md = _ceiling(demos, methods, progress) if config.ceiling else None
    todo, meta = [], []
    for seed in seeds_list:            # seed-major: a partial study has every method
        for m in methods:
            codec, overrides = parse_method(m)
            cfg = TrainConfig(**{**STUDY_PRESET, **(train_overrides or {}), **overrides, "codec": codec,
                                 "seed": seed})
            slug = m.replace("/", "+")
            todo.append({"method": m, "seed": seed, "config": cfg.to_dict(), "demos": demos, "episodes": episodes,
                         "eval_seed": eval_seed, "decodings": decodings, "termination": termination,
                         "checkpoint": str(out / "checkpoints" / slug / f"seed{seed}"),
                         "runs": {d: str(out / "runs" / slug / d / f"seed{seed}") for d in decodings}})

    records: dict = {}   # filled as each job finishes: every run file is read once

    def finished(job_meta: dict) -> None:
        meta.append(job_meta)
        job = next(j for j in todo if (j["method"], j["seed"]) == (job_meta["method"], job_meta["seed"]))
        for d in decodings:
            records.setdefault(_key(job["method"], d), {})[job["seed"]] = read_records(
                Path(job["runs"][d]) / EPISODES_FILE)

    def write() -> dict:
        doc = {"format": "dsd-bench-lighttrack-study", "version": 2, "command": command,
               "environment": environment(), "methods": methods,
               "decodings": decodings, "seeds": seeds_list, "episodes": episodes, "eval_seed": eval_seed,
               "termination": termination,
               "train_preset": {**STUDY_PRESET, **(train_overrides or {})}, "reduction": reduction,
               "notes": notes, "ceiling": ceiling_md, "policies": sorted(meta, key=lambda p: (p["seed"],
                                                                                            p["method"])),
               "setup": _setup(methods, decodings, seeds_list, episodes, eval_seed, train_overrides, termination),
               "table": study_table(records, methods, decodings)}
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "study.json", doc)
        (out / "study.md").write_text(render_markdown(doc))
        return doc

    bar = tqdm(total=len(todo), desc="study lighttrack", unit="policy", disable=not progress)
    try:
        with JobPool(jobs) as pool:
            for _, result in pool.as_completed(_job, todo):
                finished(result)
                bar.update(1)
                log(f"[{time.strftime('%H:%M:%S')}] done {meta[-1]['method']} seed {meta[-1]['seed']} "
                    f"({meta[-1]['train_seconds'] or 0:.0f} s training)")
                write()
    finally:
        bar.close()
    return write()


def _ceiling(demos: str, methods, progress: bool) -> str | None:
    """The open-loop codec ceiling of the study's demos: each demo replayed through each codec before learning."""
    from dsd_bench.demos.lighttrack import load_demos
    from dsd_bench.analysis.replay import format_ceiling, replay_ceiling

    codecs = list(dict.fromkeys(parse_method(m)[0] for m in methods))
    return format_ceiling(replay_ceiling(load_demos(demos), codecs, progress=progress))


def _setup(methods, decodings, seeds_list, episodes, eval_seed, overrides, termination) -> str:
    preset = {**STUDY_PRESET, **(overrides or {})}
    return (f"Policy: dsd_bench.baselines (trunk {preset['trunk']}, {preset['obs']} observations, d_model "
            f"{preset['d_model']}, up to {preset['steps']} steps x {preset['batch_size']}, early stopping on held-out "
            f"demos with patience {preset['patience']}), one 20-step chunk per observation decoded in parallel, "
            f"10 actions executed per chunk. Demos: 50 scripted speed-varied demos (5 speeds x 10 reps). Methods: "
            f"{', '.join(methods)}; decodings: {', '.join(decodings)}, evaluated on the same checkpoints; "
            f"{len(seeds_list)} training seeds x {episodes} rollouts per policy, run seed {eval_seed} (matched "
            f"starts), episodes ended by the env's {termination!r} termination rule. Defaults: pad=mask, w_min=0.1, "
            f"raw bounds q99 (first-lap DTW reported beside the full-rollout DTW). Recorded in study.json: "
            + json.dumps(preset))
