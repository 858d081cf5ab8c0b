"""The RL baselines study: SB3 agents on LightTrack and one LIBERO-style task over action representations.

``dsd-bench study rl`` trains, per task of :data:`STUDY_TASKS`, every method of
:data:`STUDY_METHODS` (PPO and SAC over the ``raw`` and ``dsd`` continuous spaces,
PPO over ``BIN`` and ``DSD-BIN`` tokens) for ``seeds`` seeds with the budgets of
:data:`STUDY_BUDGETS` (:func:`dsd_bench.baselines.rl.train.train_seed`, resumable), each
agent evaluated through the harness every ``eval_every`` steps. It writes into
``out`` (default ``leaderboard/rl_study``): per task and method the runs
(``TASK/ALGO-ACTION/``, as ``dsd-bench rl`` writes them), ``curves_TASK.png``,
``study.json`` and ``study.md``.

The table reports each method's final evaluation (the last checkpoint): success
over ``seeds x eval_episodes`` trials with its Wilson interval, the evaluation
return (sparse success plus the potential gained: how far the agent got) as mean
and per seed, and LightTrack's DTW. A comparison ``DSD vs raw`` (same algorithm)
pairs trials on (training seed, evaluation episode); its 95 % interval is a
two-level bootstrap over training seeds and then episodes, so with 3 seeds it
mostly measures how far apart the seeds are.

>>> rows = {("ppo", "raw"): {0: [{"task_id": 0, "episode": e, "success": False, "return": 0.1} for e in range(3)]},
...         ("ppo", "dsd"): {0: [{"task_id": 0, "episode": e, "success": e == 0, "return": 0.4} for e in range(3)]}}
>>> t = method_table(rows, n_boot=200)
>>> t["methods"]["ppo/dsd"]["success"]["rate"], round(t["comparisons"][0]["return"]["difference"], 3)
(33.3, 0.3)
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsd_bench.baselines.rl.train import RLConfig, read_curve, check_settings
from dsd_bench.baselines.rl.env import RLTask
from dsd_bench.provenance import environment
from dsd_bench.studies.common import paired_rows, study_header
from dsd_bench.studies.config import StudyConfig, study_call
from dsd_bench.studies.jobs import JobPool, seed_list

__all__ = ["RLStudyConfig", "STUDY_TASKS", "STUDY_METHODS", "STUDY_BUDGETS", "run_rl_study", "method_table", "render_markdown",
           "method_dir"]

STUDY_TASKS = (RLTask("lighttrack", 0), RLTask("libero-goal", 5))
"""LightTrack (state), and LIBERO-Goal's "push the plate to the front of the stove" (no grasp needed)."""
STUDY_METHODS = (("ppo", "raw"), ("ppo", "dsd"), ("sac", "raw"), ("sac", "dsd"), ("ppo", "BIN"), ("ppo", "DSD-BIN"))
STUDY_BUDGETS = {"ppo": {"steps": 81_920, "eval_every": 10_240}, "sac": {"steps": 20_000, "eval_every": 2_500}}
"""Environment steps and evaluation spacing per algorithm (sized so that the default study fits 60 minutes on
two cores); every method of an algorithm gets the same budget."""


@dataclass(frozen=True)
class RLStudyConfig(StudyConfig):
    """The options of ``dsd-bench study rl`` (each field's docstring is its ``--help``)."""

    NAME = "rl"
    DEFAULT_OUT = "leaderboard/rl_study"

    seeds: int = 3
    """training seeds per method, 0..N-1"""
    tasks: tuple = field(default=STUDY_TASKS, metadata={"cli": False})
    """the RLTasks trained on"""
    methods: tuple = field(default=STUDY_METHODS, metadata={"cli": False})
    """(algorithm, action space) pairs"""
    budgets: dict | None = field(default=None, metadata={"cli": False})
    """per algorithm, overrides of STUDY_BUDGETS (steps, eval_every, hyper)"""
    eval_episodes: int = field(default=10, metadata={"cli": False})
    """evaluation episodes per curve point"""


PAIRS = ((("ppo", "dsd"), ("ppo", "raw")), (("sac", "dsd"), ("sac", "raw")), (("ppo", "DSD-BIN"), ("ppo", "BIN")))


def task_label(task: RLTask) -> str:
    return f"{task.suite}-{task.task}"


def method_dir(out, task: RLTask, algo: str, action: str) -> Path:
    return Path(out) / task_label(task) / f"{algo}-{action}"


def _name(method) -> str:
    return f"{method[0]}/{method[1]}"


def _final_records(run_dir: Path, seed: int) -> list[dict]:
    from dsd_bench.harness.records import read_records

    rows = read_curve(run_dir / f"seed_{seed}" / "curve.csv")
    if not rows:
        return []
    return read_records(run_dir / f"seed_{seed}" / "evals" / f"step_{int(rows[-1]['steps']):08d}" / "episodes.jsonl")


def method_table(records: dict, *, n_boot: int = 10_000) -> dict:
    """``records[(algo, action)][seed] = final-evaluation harness records`` -> per-method cells and the
    ``DSD vs raw`` comparisons of :data:`PAIRS` (success, return and, where recorded, DTW)."""
    from dsd_bench.metrics.stats import wilson_interval

    methods = {}
    for m, by_seed in records.items():
        flat = [r for s in sorted(by_seed) for r in by_seed[s]]
        if not flat:
            continue
        k, n = sum(bool(r["success"]) for r in flat), len(flat)
        low, high = wilson_interval(k, n)
        per_seed = {s: float(np.mean([r["return"] for r in rs])) for s, rs in sorted(by_seed.items()) if rs}
        dtw = [r["dtw"] for r in flat if r.get("dtw") is not None]
        methods[_name(m)] = {
            "success": {"rate": round(100.0 * k / n, 1), "low": 100.0 * float(low), "high": 100.0 * float(high),
                        "n": n, "successes": k},
            "return_mean": float(np.mean(list(per_seed.values()))),
            "return_sd_seeds": float(np.std(list(per_seed.values()), ddof=1)) if len(per_seed) > 1 else None,
            "return_by_seed": per_seed,
            "success_by_seed": {s: float(np.mean([bool(r["success"]) for r in rs])) for s, rs in by_seed.items()},
            "dtw_mean": float(np.mean(dtw)) if dtw else None}
    named = {_name(m): v for m, v in records.items()}
    comparisons = []
    for b, a in PAIRS:
        if _name(b) not in methods or _name(a) not in methods:
            continue
        row = {"b": _name(b), "a": _name(a)}
        for metric in ("success", "return", "dtw"):
            got = paired_rows(named, [(_name(b), _name(a))], metric=metric, n_boot=n_boot,
                              stratify=lambda seed, key: seed, cluster=True)
            if got:
                row[metric] = got[0]
        comparisons.append(row)
    return {"methods": methods, "comparisons": comparisons}


def _train_job(job: tuple) -> tuple[int, float]:
    """One ``(config JSON, seed, run directory)``: train (resumable) and evaluate; returns the seed and seconds."""
    from dsd_bench.baselines.rl.train import train_seed

    cfg_json, seed, run_dir = job
    t0 = time.perf_counter()
    train_seed(RLConfig.from_json(cfg_json), seed, run_dir, progress=False)
    return seed, time.perf_counter() - t0


def study_configs(tasks=STUDY_TASKS, methods=STUDY_METHODS, budgets=None, eval_episodes: int = 10) -> list:
    """``[(task, (algo, action), RLConfig)]`` of the study."""
    budgets = {**STUDY_BUDGETS, **(budgets or {})}
    return [(t, m, RLConfig(t, algo=m[0], action=m[1], eval_episodes=eval_episodes, **budgets[m[0]]))
            for t in tasks for m in methods]


def run_rl_study(config=None, *args, progress: bool = True, command: str | None = None, log=print,
                 **legacy) -> dict:
    """Train and evaluate every (task, method, seed) of an :class:`RLStudyConfig` not yet finished, ``jobs`` at a
    time; write the study into ``out`` (default ``config.DEFAULT_OUT``). ``run_rl_study(seeds, out, **options)``
    still works, with a ``DeprecationWarning``."""
    from dsd_bench._io import write_json_atomic
    from dsd_bench.baselines.rl.plots import plot_curves

    config, out = study_call(RLStudyConfig, config, args, legacy, positional=("seeds", "out"), renames={},
                             caller="run_rl_study")
    seeds, tasks, methods, eval_episodes, jobs = config.seeds, config.tasks, config.methods, config.eval_episodes, \
        config.jobs
    out, reduction = Path(out), config.reduction
    configs = study_configs(tasks, methods, config.budgets, eval_episodes)
    pending = []
    for task, m, cfg in configs:
        run_dir = method_dir(out, task, *m)
        check_settings(run_dir, cfg)
        for s in seed_list(seeds):
            rows = read_curve(run_dir / f"seed_{s}" / "curve.csv")
            if not rows or rows[-1]["steps"] < cfg.steps:
                pending.append((cfg, s, run_dir))
    # the slowest first (the LIBERO-style task, then PPO's larger budget), for an even load on the workers
    pending.sort(key=lambda p: (p[0].task.suite == "lighttrack", p[0].algo != "ppo"))
    t0 = time.perf_counter()
    if pending:
        with JobPool(jobs) as pool:
            done = pool.as_completed(_train_job, [(cfg.to_json(), s, str(d)) for cfg, s, d in pending])
            for i, ((cfg_json, s, _), (_, secs)) in enumerate(done, 1):
                cfg = RLConfig.from_json(cfg_json)
                if progress:
                    log(f"[{time.strftime('%H:%M:%S')}] {i}/{len(pending)} done: {task_label(cfg.task)} "
                        f"{cfg.algo}/{cfg.action} seed {s} ({secs:.0f} s)")
    wall = time.perf_counter() - t0
    doc = {"format": "dsd-bench-rl-study", "version": 1, "command": command,
           "environment": environment(), "reduction": reduction,
           "seeds": seed_list(seeds), "methods": [_name(m) for m in methods],
           "configs": {f"{task_label(t)}/{_name(m)}": c.to_json() for t, m, c in configs},
           "tasks": {}, "setup": _setup(configs, seeds, eval_episodes)}
    old = out / "study.json"
    prior = json.loads(old.read_text()).get("wall_seconds", 0.0) if old.exists() else 0.0
    doc["wall_seconds"] = round(prior + wall, 1) if pending else prior
    for task in tasks:
        records, curves = {}, {}
        for m in methods:
            run_dir = method_dir(out, task, *m)
            records[m] = {s: _final_records(run_dir, s) for s in seed_list(seeds)}
            curves[_name(m)] = {s: read_curve(run_dir / f"seed_{s}" / "curve.csv") for s in seed_list(seeds)}
        plot_curves(curves, out / f"curves_{task_label(task)}.png", title=f"{task.suite} task {task.task}")
        doc["tasks"][task_label(task)] = {"task": {"suite": task.suite, "task": task.task}, **method_table(records),
                                          "train_seconds": _train_seconds(curves)}
    write_json_atomic(out / "study.json", doc)
    (out / "study.md").write_text(render_markdown(doc))
    return doc


def _train_seconds(curves: dict) -> dict:
    return {m: sum(rows[-1]["wall_s"] for rows in seeds.values() if rows) for m, seeds in curves.items()}


def _setup(configs, seeds: int, eval_episodes: int) -> str:
    budgets = {c.algo: (c.steps, c.eval_every) for _, _, c in configs}
    b = "; ".join(f"{a.upper()} {s:,} steps, evaluated every {e:,}" for a, (s, e) in sorted(budgets.items()))
    return (f"Agents: Stable-Baselines3 PPO and SAC, MLP 64x64, the algorithms' defaults but PPO n_steps 1024 "
            f"(recorded in study.json); {seeds} training seed{'s' if seeds > 1 else ''} per method; {b}. Observations: the state (no "
            f"instruction), flattened, SB3's running normalization; dense reward (sparse success plus "
            f"potential-based shaping, documented per env). Action spaces: raw delta-EEF and DSD, each rescaled to "
            f"[-1, 1] per dimension; BIN and DSD-BIN single-step tokens (MultiDiscrete 256 per token), the codecs "
            f"fitted on 20 scripted demonstrations of the task. Evaluation: through the harness, the "
            f"suite's evaluation episodes ({eval_episodes} per point; LIBERO-style: fixed initial states 0.."
            f"{eval_episodes - 1}, never a training start), the agent deterministic.")


def _fmt(x, digits: int = 3, signed: bool = False) -> str:
    if x is None:
        return "-"
    return (f"{{:+.{digits}f}}" if signed else f"{{:.{digits}f}}").format(x)


def render_markdown(doc: dict) -> str:
    """The study page: setup, one table per task, the comparisons, and how to read them."""
    lines = study_header("RL baselines over action representations (Stable-Baselines3)", doc)
    if doc.get("wall_seconds"):
        lines += [f"Wall time: {doc['wall_seconds'] / 60:.1f} min on this machine.", ""]
    for name, t in doc["tasks"].items():
        lines += [f"## {name}", "", "Final evaluation (last checkpoint), pooled over seeds.", "",
                  "| Method | success % [Wilson 95 %] | trials | return, mean over seeds (sd) | return per seed | "
                  "DTW |", "|---|---|---|---|---|---|"]
        for m in doc["methods"]:
            c = t["methods"].get(m)
            if c is None:
                continue
            s = c["success"]
            per = ", ".join(_fmt(v) for v in c["return_by_seed"].values())
            lines.append(f"| {m} | {s['rate']:.1f} [{s['low']:.1f}, {s['high']:.1f}] | {s['n']} | "
                         f"{_fmt(c['return_mean'])} ({_fmt(c['return_sd_seeds'])}) | {per} | {_fmt(c['dtw_mean'], 4)} |")
        lines += ["", "DSD minus raw, same algorithm, trials matched on (training seed, evaluation episode); 95 % "
                      "interval: bootstrap over seeds, then episodes; p: exact McNemar on success. Higher success and return "
                      "are better, lower DTW is better.", "",
                  "| Comparison | success (points) | p | return | DTW |", "|---|---|---|---|---|"]
        for c in t["comparisons"]:
            cells = []
            for metric, scale, d in (("success", 100.0, 1), ("return", 1.0, 3), ("dtw", 1.0, 4)):
                r = c.get(metric)
                cells.append("-" if r is None else f"{r['difference'] * scale:+.{d}f} [{r['low'] * scale:+.{d}f}, "
                                                   f"{r['high'] * scale:+.{d}f}]")
            p = c.get("success", {}).get("p")
            lines.append(f"| {c['b']} vs {c['a']} | {cells[0]} | {_fmt(p)} | {cells[1]} | {cells[2]} |")
        lines += ["", f"Curves: `curves_{name}.png`.", ""]
    return "\n".join(lines) + "\n"
