"""The latency study: ``dsd-bench study latency``. Does DSD's advantage grow or shrink when chunks arrive late?

Each policy plays every **timing cell**: the synchronous protocol (``K=0``) and, for every inference latency K > 0
in ``latencies`` and transition in ``transitions``, ``dsd-bench run --latency K --transition T``
(:mod:`dsd_bench.harness.timing`: the chunk computed from the observation at step t first acts at t + K, the
previous chunk continuing meanwhile; switch plays it whole and late, skip drops its first K actions, ensemble
averages every arrived prediction). ``switch`` and ``skip`` are the same protocol at K = 0 (skip drops nothing),
so ``K=0`` is played once and is their reference; ensembling changes the actions even without delay, so
``ensemble K=0`` is played too and is the ensemble's reference.

* **Suites**: LightTrack (success, DTW, first-lap DTW; ``episodes`` rollouts from run seed 0, the paper's
  termination rule) and LIBERO-style Spatial (success; ``states`` fixed initial states x the ten tasks).
* **Policies** (``--checkpoints DIR ...``): the LightTrack v2 study's (``DIR/checkpoints/<method>/seed<s>/``, e.g.
  ``leaderboard/lighttrack_study_v2``) and the LIBERO-style study's (``DIR/checkpoints/spatial/<method>/seed<s>/``,
  e.g. ``leaderboard/libero_study_v3``), reused where a finished one is found; any other is trained here
  (``out/checkpoints/<suite>/<method>/seed<s>/``) by that study's own job function with its own preset
  (:data:`dsd_bench.studies.lighttrack.STUDY_PRESET`, :func:`dsd_bench.studies.libero._train_config`).
* **Refused up front**: skip and ensemble need chunks longer than K (skip would drop a whole chunk; an ensemble
  would never have a prediction on time): a policy whose horizon (the actions it returns per chunk) is <= the
  largest K stops the study before any work, naming the method, its horizon and K.
* **Statistics** (:mod:`dsd_bench.studies.latency_tables`): every cell against its reference over matched trials
  (training seed, task, episode), and DSD minus raw: the per-trial difference of the two changes as a function of
  K, with its slope over K; two-level bootstrap over training seeds with more than one.
* **Budget**: before the evaluation the study measures here, per suite, an env step and a batched policy call,
  and prints cells x episodes x step limit / steps per second (an upper bound: every episode to its limit).

Layout of ``out`` (default ``leaderboard/latency_study/``)::

    checkpoints/<suite>/<method>/seed<s>/          policies trained here (git-ignored)
    data/spatial[/seed<s>]/                        Spatial demos of the policies trained here (git-ignored)
    runs/<suite>/<method>/<decoding>/seed<s>/<cell>/  harness records (cell: K0, switch-K4, skip-K4, ensemble-K0)
    study.md, study.json[, analysis.md]

Resumable: a finished run (:func:`~dsd_bench.studies.jobs.finished_run`) is not replayed, an unfinished one
resumes; the tables are recomputed from every finished run.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, UnknownNameError, UsageError
from dsd_bench.harness.timing import TRANSITIONS
from dsd_bench.provenance import environment
from dsd_bench.studies.common import check_study_codecs, parse_method
from dsd_bench.studies.config import TrainedStudyConfig
from dsd_bench.studies.jobs import JobPool, finished_run, seed_list
from dsd_bench.studies.latency_tables import (cell_folder, cell_names, latency_table, parse_cell, render_analysis,
                                              render_markdown)

__all__ = ["LatencyStudyConfig", "STUDY_SUITES", "STUDY_CODECS", "STUDY_LATENCIES", "run_latency_study",
           "render_markdown", "find_checkpoint"]

STUDY_SUITES = ("lighttrack", "spatial")
RUN_SUITES = {"lighttrack": "lighttrack", "spatial": "libero-spatial"}
STUDY_CODECS = ("BIN", "BIN[minmax]", "DSD-BIN", "BEAST", "DSD-BEAST", "DSD-BEAST[hold,fitdir]")
STUDY_LATENCIES = (0, 1, 2, 4, 8)
STUDY_DECODINGS = ("argmax", "median")
#: At most this often (seconds) the tables are rewritten while runs finish (always at the end).
WRITE_EVERY_S = 300.0
#: Steps per episode the budget's probe plays (synchronous, then ensembling).
PROBE_STEPS = 40


@dataclass(frozen=True)
class LatencyStudyConfig(TrainedStudyConfig):
    """The options of ``dsd-bench study latency`` (each field's docstring is its ``--help``)."""

    NAME = "latency"
    DEFAULT_OUT = "leaderboard/latency_study"

    suites: tuple = field(default=STUDY_SUITES, metadata={"choices": STUDY_SUITES})
    """suites: lighttrack (success, DTW, first-lap DTW) and spatial (LIBERO-style Spatial, success)"""
    codecs: tuple = field(default=STUDY_CODECS, metadata={"metavar": "METHOD"})
    """methods: any codec name (BIN[minmax], DSD-BEAST[hold,fitdir], ...) or training variant CODEC/field=value"""
    seeds: int = 2
    """training seeds per suite and method, 0..N-1 (the reused studies' seed<s> folders)"""
    decodings: tuple = STUDY_DECODINGS
    """decodings played on every checkpoint and cell"""
    latencies: tuple = STUDY_LATENCIES
    """inference latencies K in control steps; K = 0, the reference, is always played"""
    transitions: tuple = field(default=TRANSITIONS, metadata={"choices": TRANSITIONS})
    """chunk transitions played at every K > 0 (dsd_bench.harness.timing)"""
    episodes: int = 30
    """LightTrack rollouts per cell (run seed 0: the same starts in every cell)"""
    states: int = 5
    """Spatial fixed initial states per task and cell, 1..50"""
    checkpoints: tuple = field(default=(), metadata={"metavar": "DIR"})
    """study folders whose finished checkpoints are reused: a LightTrack v2 study (checkpoints/<method>/seed<s>/)
    and a LIBERO-style study (checkpoints/spatial/<method>/seed<s>/); a policy found in none is trained here with
    its study's settings"""
    demos_per_task: int = 50
    """successful scripted demos per task for Spatial policies trained here (the LIBERO-style study's)"""
    lighttrack_demos: str | None = None
    """demo dataset for LightTrack policies trained here (none: the LightTrack study's, generated once)"""
    analysis: bool = False
    """also write analysis.md: per setting, whether DSD's advantage grows, shrinks or shows no trend with K"""
    tasks: tuple | None = field(default=None, metadata={"cli": False})
    """Spatial task ids played and trained on (default all ten)"""
    env_overrides: dict = field(default_factory=dict, metadata={"cli": False})
    """options of every evaluation env, e.g. max_steps for a smoke run"""

    def __post_init__(self):
        super().__post_init__()
        from dsd_bench.envs.libero_tasks import N_INIT_STATES

        for s in self.suites:
            if s not in STUDY_SUITES:
                raise UnknownNameError(f"suites: expected names among {list(STUDY_SUITES)}, received {s!r}")
        _distinct("suites", self.suites)
        _distinct("codecs", self.codecs)
        for m in self.codecs:
            parse_method(m)
        object.__setattr__(self, "decodings", tuple(check_study_codecs([parse_method(m)[0] for m in self.codecs],
                                                                       self.decodings)))
        ks = []
        for k in self.latencies:
            if isinstance(k, bool) or not str(k).strip().isdigit():
                raise OutOfRangeError(f"latencies: expected whole numbers of control steps >= 0, received {k!r}")
            ks.append(int(k))
        _distinct("latencies", ks)
        if not any(k > 0 for k in ks):
            raise OutOfRangeError(f"latencies: expected at least one K > 0 (K = 0 is the reference), received {ks}")
        object.__setattr__(self, "latencies", tuple(sorted({0, *ks})))
        _distinct("transitions", self.transitions)
        for t in self.transitions:
            if t not in TRANSITIONS:
                raise UnknownNameError(f"transitions: expected names among {list(TRANSITIONS)}, received {t!r}")
        seed_list(self.seeds)
        if int(self.episodes) < 1:
            raise OutOfRangeError(f"episodes: expected an integer >= 1, received {self.episodes!r}")
        if not 1 <= int(self.states) <= N_INIT_STATES:
            raise OutOfRangeError(f"states: expected 1..{N_INIT_STATES}, received {self.states!r}")
        if int(self.demos_per_task) < 1:
            raise OutOfRangeError(f"demos_per_task: expected an integer >= 1, received {self.demos_per_task!r}")

    @property
    def cells(self) -> list[str]:
        return cell_names(self.transitions, self.latencies)

    def trials(self, suite: str) -> int:
        """The trials (episodes) of one run of ``suite``."""
        if suite == "lighttrack":
            return int(self.episodes)
        return (10 if self.tasks is None else len(self.tasks)) * int(self.states)


def _distinct(name: str, values) -> None:
    if not values or len(set(values)) != len(values):
        raise OutOfRangeError(f"{name}: expected distinct values, at least one, received {list(values)}")


def _slug(method: str) -> str:
    return method.replace("/", "+")


def _check_folders(config: LatencyStudyConfig) -> None:
    for d in config.checkpoints:
        if not (Path(d) / "checkpoints").is_dir():
            raise UsageError(f"checkpoints: {str(d)!r} is not a study folder with checkpoints; expected "
                             f"{d}/checkpoints/<method>/seed<s>/ (a LightTrack v2 study) or "
                             f"{d}/checkpoints/spatial/<method>/seed<s>/ (a LIBERO-style study)")


def find_checkpoint(folders, out, suite: str, method: str, seed: int) -> tuple[Path, str]:
    """``(checkpoint, source)``: the first finished one among each folder's layouts for ``suite`` (``source`` the
    folder), else this study's own ``out/checkpoints/<suite>/<method>/seed<s>`` (``"here"``: trained or to train)."""
    from dsd_bench.studies.libero import _trained

    for d in folders:
        layouts = [Path(d) / "checkpoints" / suite] + ([Path(d) / "checkpoints"] if suite == "lighttrack" else [])
        for root in layouts:
            if _trained(root / _slug(method) / f"seed{seed}"):
                return root / _slug(method) / f"seed{seed}", str(d)
    return Path(out) / "checkpoints" / suite / _slug(method) / f"seed{seed}", "here"


def _train_config(config: LatencyStudyConfig, suite: str, method: str, seed: int):
    """The TrainConfig the suite's own study trains ``method`` and ``seed`` with (its preset, its overrides)."""
    from dsd_bench.baselines.vla.config import TrainConfig
    from dsd_bench.studies import libero, lighttrack

    if suite == "spatial":
        return libero._train_config(method, seed, False, config.overrides())
    codec, options = parse_method(method)
    return TrainConfig(**{**lighttrack.STUDY_PRESET, **config.overrides(), **options, "codec": codec, "seed": seed})


def _policies(config: LatencyStudyConfig, out: Path) -> list[dict]:
    """Every (suite, method, seed): its checkpoint, where it comes from and its horizon."""
    from dsd_bench.studies.libero import _trained

    found = []
    for seed in seed_list(config.seeds):
        for suite in config.suites:
            for m in config.codecs:
                path, source = find_checkpoint(config.checkpoints, out, suite, m, seed)
                trained = _trained(path)
                horizon = (json.loads((path / "config.json").read_text())["horizon"] if trained
                           else _train_config(config, suite, m, seed).horizon)
                found.append({"suite": suite, "method": m, "seed": seed, "checkpoint": str(path),
                              "source": source, "trained": trained, "horizon": int(horizon)})
    return found


def _check_horizons(config: LatencyStudyConfig, policies) -> None:
    k = max(config.latencies)
    for t in ("skip", "ensemble"):
        for p in policies:
            if t in config.transitions and p["horizon"] <= k:
                raise UsageError(f"transition {t!r} needs chunks longer than K: {p['method']} ({p['suite']}, seed "
                                 f"{p['seed']}) acts on {p['horizon']} actions per chunk (its horizon) and K = {k}; "
                                 f"expected every K < {p['horizon']} (drop the larger K or {t})")


def _train_job(job: dict) -> dict:
    """Train one policy with its study's own job function (no evaluation); returns its training time."""
    from dsd_bench.studies import libero, lighttrack

    t0 = time.perf_counter()
    if job["suite"] == "spatial":
        data = libero._data_job(job["data"])
        libero._policy_job({"suite": "spatial", "codec": job["method"], "seed": job["seed"], "states": 1,
                            "decodings": [], "env_overrides": {}, "config": job["config"], "data": data["path"],
                            "checkpoint": job["checkpoint"], "runs": {}})
    else:
        lighttrack._job({"method": job["method"], "seed": job["seed"], "config": job["config"], "demos": job["demos"],
                         "episodes": 1, "eval_seed": 0, "decodings": [], "termination": "paper",
                         "checkpoint": job["checkpoint"], "runs": {}})
    return {"key": [job["suite"], job["method"], job["seed"]], "seconds": round(time.perf_counter() - t0, 1)}


def _run_config(job: dict):
    from dsd_bench.harness.runner import RunConfig

    transition, k = parse_cell(job["cell"])
    return RunConfig(RUN_SUITES[job["suite"]], job["checkpoint"], episodes=job["episodes"], seed=0,
                     decode=job["decoding"], tasks=job["tasks"], env_options=job["env_options"], latency=k,
                     transition=transition)


def _run_job(job: dict) -> dict:
    """Play one cell of one policy and decoding (resuming a partial run); returns its time and steps."""
    from dsd_bench.harness.records import read_records
    from dsd_bench.harness.runner import EPISODES_FILE, Execution, run

    t0 = time.perf_counter()
    run(_run_config(job), job["folder"], resume=True, execution=Execution(progress=False, log=lambda *a: None))
    steps = sum(int(r["steps"]) for r in read_records(Path(job["folder"]) / EPISODES_FILE))
    return {"folder": job["folder"], "seconds": round(time.perf_counter() - t0, 2), "steps": steps}


def _run_jobs(config: LatencyStudyConfig, out: Path, policies) -> list[dict]:
    tasks = None if config.tasks is None else [int(t) for t in config.tasks]
    jobs = []
    for p in policies:                               # seed-major, then suite, method, decoding, cell
        env = {"termination": "paper"} if p["suite"] == "lighttrack" else {}
        for d in config.decodings:
            root = out / "runs" / p["suite"] / _slug(p["method"]) / d / f"seed{p['seed']}"
            for cell in config.cells:
                jobs.append({"suite": p["suite"], "method": p["method"], "seed": p["seed"], "decoding": d,
                             "cell": cell, "checkpoint": p["checkpoint"], "horizon": p["horizon"],
                             "episodes": int(config.episodes if p["suite"] == "lighttrack" else config.states),
                             "tasks": tasks if p["suite"] == "spatial" else None, "trials": config.trials(p["suite"]),
                             "env_options": {**env, **config.env_overrides}, "folder": str(root / cell_folder(cell))})
    return jobs


def _probe(job: dict) -> dict:
    """Measured here, on the study's first pending run of a suite: the seconds to load its policy and make an env,
    and per step of one episode among ``slots`` played side by side by the harness's own loop (resets included),
    synchronous and with ensembling (a policy call every step); the env's step limit."""
    from dsd_bench._threads import one_torch_thread
    from dsd_bench.harness.runner import episode_seeds
    from dsd_bench.harness.workers import EPISODE_SLOTS, play_episodes, task_info
    from dsd_bench.suites.suite import get_suite

    t0, config = time.perf_counter(), _run_config(job)
    policy, suite, task = config.load_policy(), get_suite(config.suite), config.task_ids[0]
    options = {**getattr(policy, "env_overrides", {}), **config.env_options}
    limit = int(getattr(suite.make_env(task, **options).unwrapped, "max_steps", 0) or 400)
    slots, setup = min(EPISODE_SLOTS, job["trials"]), time.perf_counter() - t0
    envs = [suite.make_env(task, **{**options, "max_steps": min(limit, PROBE_STEPS)}) for _ in range(slots)]
    items = [task_info(suite, (task, e, s), envs[0].action_space)
             for e, s in enumerate(episode_seeds(0, task, slots))]
    per_step = {}
    with one_torch_thread():                         # as in the harness's workers
        for transition in ("ensemble", "switch", "ensemble"):        # the first pass warms up
            t0 = time.perf_counter()
            played = play_episodes(envs, policy, items, latency=0, transition=transition)
            per_step[transition] = (time.perf_counter() - t0) / sum(r["steps"] for r in played)
    for env in envs:
        env.close()
    h = job["horizon"]
    call = max(0.0, per_step["ensemble"] - per_step["switch"]) / (1 - 1 / h) if h > 1 else 0.0
    return {"setup_s": setup, "step_s": per_step["switch"] - call / h, "call_s": call, "slots": slots,
            "max_steps": limit, "horizon": h}


def _step_seconds(cell: str, horizon: int, probe: dict) -> float:
    """Seconds per step of one episode: the env and loop's share plus a policy call's every 1, h - K or h steps."""
    transition, k = parse_cell(cell)
    every = 1 if transition == "ensemble" else horizon - k if transition == "skip" else horizon
    return probe["step_s"] + probe["call_s"] / max(1, every)


def _budget(config, runs, pending, log) -> dict:
    """Print and return the evaluation budget: pending runs x trials x step limit at the measured step times."""
    probes = {}
    for j in pending:
        probes[j["suite"]] = probes.get(j["suite"]) or _probe(j)
    seconds = sum(probes[j["suite"]]["setup_s"] + j["trials"] * probes[j["suite"]]["max_steps"] *
                  _step_seconds(j["cell"], j["horizon"], probes[j["suite"]]) for j in pending)
    parallel = max(1, min(config.jobs, len(pending), os.cpu_count() or 1))
    seconds /= parallel
    rates = {s: {c: 1 / _step_seconds(c, p["horizon"], p) for c in ("K=0", "ensemble K=0")} for s, p in probes.items()}
    measured = "; ".join(f"{s}: {rates[s]['K=0']:.0f} steps/s synchronous (horizon {p['horizon']}), "
                         f"{rates[s]['ensemble K=0']:.0f} ensembling ({p['slots']} episodes side by side), "
                         f"<= {p['max_steps']} steps per episode" for s, p in probes.items())
    log(f"[latency] budget: {len(pending)} of {len(runs)} runs to play ({len(config.suites)} suites x "
        f"{len(config.codecs)} methods x {len(config.decodings)} decodings x {len(seed_list(config.seeds))} seeds x "
        f"{len(config.cells)} cells), trials per run: {', '.join(f'{s} {config.trials(s)}' for s in config.suites)}; "
        f"measured here: {measured}; at most {seconds / 60:.1f} min with {parallel} job(s) side by side on free cores "
        f"(load average now {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    return {"runs": len(runs), "pending": len(pending), "probes": probes, "steps_per_s": rates,
            "estimate_seconds": round(seconds, 1), "parallel": parallel, "load_average": os.getloadavg()[0]}


def _records(runs) -> dict:
    """``records[suite][label][cell][seed]`` of every finished run."""
    from dsd_bench.harness.records import read_records
    from dsd_bench.harness.runner import EPISODES_FILE

    records: dict = {}
    for j in runs:
        if finished_run(j["folder"], j["trials"]):
            by_cell = records.setdefault(j["suite"], {}).setdefault(f"{j['method']} [{j['decoding']}]", {})
            by_cell.setdefault(j["cell"], {})[j["seed"]] = read_records(Path(j["folder"]) / EPISODES_FILE)
    return records


def run_latency_study(config: LatencyStudyConfig, out=None, *, progress: bool = True, command: str | None = None,
                      notes: str | None = None, log=print, n_boot: int = 10000) -> dict:
    """Find or train the policies, play every cell, tabulate and render a :class:`LatencyStudyConfig` into ``out``
    (default ``config.DEFAULT_OUT``; see the module docstring); returns the study document."""
    from tqdm.auto import tqdm

    from dsd_bench._io import write_json_atomic
    from dsd_bench.baselines.vla.samples import default_demos
    from dsd_bench.studies.libero import demo_folder

    if not isinstance(config, LatencyStudyConfig):
        raise ArgumentTypeError(f"run_latency_study: expected a LatencyStudyConfig, received {type(config).__name__}")
    out = Path(config.DEFAULT_OUT if out is None else out)
    _check_folders(config)
    policies = _policies(config, out)
    _check_horizons(config, policies)
    command = command or config.to_command()
    prior = json.loads((out / "study.json").read_text()) if (out / "study.json").exists() else {}
    t_start, prior_wall = time.perf_counter(), float(prior.get("wall_seconds") or 0.0)
    seconds, training = dict(prior.get("seconds") or {}), dict(prior.get("training") or {})
    runs = _run_jobs(config, out, policies)
    to_train = [p for p in policies if not p["trained"]]
    log(f"[latency] {len(policies)} policies: {len(policies) - len(to_train)} found trained, {len(to_train)} to "
        f"train here with their study's preset; {len(runs)} runs in all")
    budget: dict = {}

    def write() -> dict:
        doc = {"format": "dsd-bench-latency-study", "version": 1, "command": command, "environment": environment(),
               "suites": list(config.suites), "codecs": list(config.codecs), "decodings": list(config.decodings),
               "seeds": seed_list(config.seeds), "latencies": list(config.latencies),
               "transitions": list(config.transitions), "cells": config.cells, "episodes": int(config.episodes),
               "states": int(config.states), "tasks": None if config.tasks is None else list(config.tasks),
               "checkpoints": list(config.checkpoints), "env_overrides": dict(config.env_overrides),
               "train_overrides": config.overrides(), "reduction": config.reduction, "notes": notes,
               "policies": [{k: v for k, v in p.items() if k != "trained"} for p in policies],
               "budget": budget or prior.get("budget"), "training": training, "seconds": seconds,
               "wall_seconds": round(prior_wall + time.perf_counter() - t_start, 1), "setup": _setup(config),
               "table": latency_table(_records(runs), n_boot=n_boot)}
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "study.json", doc)
        (out / "study.md").write_text(render_markdown(doc))
        if config.analysis:
            (out / "analysis.md").write_text(render_analysis(doc))
        return doc

    demos = str(config.lighttrack_demos) if config.lighttrack_demos else None
    if any(p["suite"] == "lighttrack" for p in to_train) and demos is None:
        demos = str(default_demos(None, progress))
    train_jobs = [{"suite": p["suite"], "method": p["method"], "seed": p["seed"], "checkpoint": p["checkpoint"],
                   "config": _train_config(config, p["suite"], p["method"], p["seed"]).to_dict(), "demos": demos,
                   "data": {"key": demo_folder("spatial", p["seed"]), "suite": "spatial", "demo_seed": p["seed"],
                            "root": str(out / "data" / demo_folder("spatial", p["seed"])), "image_size": None,
                            "demos": int(config.demos_per_task),
                            "tasks": None if config.tasks is None else [int(t) for t in config.tasks]}}
                  for p in to_train]
    with JobPool(config.jobs) as pool:
        # one Spatial policy per seed first: it writes that seed's demos, which the others then find
        first = [j for j in train_jobs if j["suite"] == "spatial" and j is next(
            x for x in train_jobs if x["suite"] == "spatial" and x["seed"] == j["seed"])]
        for phase in (first, [j for j in train_jobs if j not in first]):
            for job, result in pool.as_completed(_train_job, phase):
                training["/".join(map(str, result["key"]))] = result["seconds"]
                log(f"[{time.strftime('%H:%M:%S')}] trained {job['suite']} {job['method']} seed {job['seed']} "
                    f"({result['seconds']:.0f} s)")
        pending = [j for j in runs if not finished_run(j["folder"], j["trials"])]
        if pending:
            budget.update(_budget(config, runs, pending, log))
        bar = tqdm(total=len(pending), desc="study latency", unit="run", disable=not progress)
        last = time.perf_counter()
        try:
            for job, result in pool.as_completed(_run_job, pending):
                seconds[str(Path(result["folder"]).relative_to(out / "runs"))] = [result["seconds"], result["steps"]]
                bar.update(1)
                if time.perf_counter() - last > WRITE_EVERY_S:
                    write()
                    last = time.perf_counter()
        finally:
            bar.close()
    return write()


def _setup(config: LatencyStudyConfig) -> str:
    spatial = f"{config.states} fixed initial states x {10 if config.tasks is None else len(config.tasks)} tasks"
    return (f"Policies: the LightTrack v2 and LIBERO-style studies' (state observations, the MLP trunk; reused from "
            f"{', '.join(config.checkpoints) or 'no folder'} where finished, else trained here with the study's own "
            f"preset), methods {', '.join(config.codecs)} x {len(seed_list(config.seeds))} training seed(s), "
            f"decodings {', '.join(config.decodings)}. Timing: K in {', '.join(map(str, config.latencies))} control "
            f"steps x transitions {', '.join(config.transitions)} (dsd_bench.harness.timing; the null action, zero "
            f"motion with the gripper open, before the first chunk). Trials per cell: LightTrack {config.episodes} "
            f"rollouts from run seed 0 (the paper's termination rule), Spatial {spatial}; the same trials in every "
            f"cell of a policy.")
