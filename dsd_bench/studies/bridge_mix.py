"""The Bridge co-training study (paper, *SimplerEnv*): ``dsd-bench study bridge-mix``.

For every codec (BIN, DSD-BIN), training set (``bridge``: the oxe5 mixture's
Bridge-like dataset alone; ``mix``: all five datasets) and training seed: train the
reference VLA policy on state observations (proprioception + object poses, no
camera: see :mod:`dsd_bench.baselines.vla.mixture_samples`) and evaluate it on the four
Bridge-like tasks, once from each of their 25 fixed initial configurations, with
**each decoding** in ``decodings`` (default argmax and median) on the same
checkpoint. With 3 training seeds that is 75 matched trials per task and 300 per
method and decoding: trial ``(seed, task, configuration)`` of one method is paired
with the same trial of another.

**Protocol v2** (as the LightTrack study): chunk padding ``mask`` (no loss past a
demo's end), 10 % of each dataset's demos held out and the held-out loss and token
accuracy recorded, every checkpoint evaluated with every decoding. The default
preset is ``small``, the transformer of the first run, trained for its full schedule:
on these ~90-demo datasets the held-out token loss is lowest after about 100 steps
and then rises while the training loss keeps falling, and early stopping on it
(``mlp``: the light MLP trunk with patience 4, :data:`STUDY_MLP`) picks policies that
fail in closed loop (BIN-bridge 0 % of 100 trials); without early stopping the MLP
trunk reaches 5-15 % where the transformer reached 27-31 % in the first run. ``base``
(a GPU) stays available. The first run (protocol v1: argmax, zero padding, no held-out
data) is kept in ``leaderboard/bridge_mix_study/``.

Co-training follows the paper: raw codecs (BIN) normalize each dataset with its own
``BOUNDS_Q99`` statistics, DSD codecs normalize the physical scales (stored scales
times each dataset's ``scale_factor``) with one set of parameters shared by all
datasets; at evaluation both decode with the ``bridge`` statistics. A mixture batch
draws a sample from ``bridge`` with probability ``bridge_weight`` (default 0.5) and
from each other dataset with an equal share of the rest.

Layout of ``out`` (default ``leaderboard/bridge_mix_study_v2/``)::

    data/                        the generated oxe5 mixture of training seed 0 (not meant for git)
    data/seed<s>/                that of training seed s > 0 (mixture seed data_seed + s)
    checkpoints/<method>/seed<s>/  dsd-bench train checkpoints (method = codec-training)
    runs/<method>/<decoding>/seed<s>/  harness records (episodes.jsonl, summary.json)
    study.md, study.json, success.png

Resumable: finished mixtures, checkpoints and evaluations
(:func:`~dsd_bench.studies.jobs.finished_run`) are kept, unfinished ones resume, and
the tables are recomputed from every finished run, so the study grows by seeds and
codecs. A policy whose every evaluation is finished is neither trained again nor needs
its mixture (a folder of committed runs on a fresh machine trains only what is
missing; its record keeps the training summary the earlier call wrote), and each
policy is evaluated and written as soon as its training ends.

Each training seed ``s`` varies what a rerun varies (:func:`seed_protocol`): the
policy's training seed and the mixture's generation seed (``data_seed + s``).

Tables, comparisons and the page: :mod:`dsd_bench.studies.bridge_mix_tables`.

>>> comparisons(["BIN", "DSD-BIN"])[0]
('DSD-BIN-mix', 'BIN-mix')
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsd_bench.studies.bridge_mix_tables import (PAPER, TASK_COLUMNS, bridge_mix_table, comparisons, decoded,
                                                  method_name, render_markdown, study_tables)
from dsd_bench.studies.common import check_study_codecs
from dsd_bench.studies.config import TrainedStudyConfig, study_call
from dsd_bench.studies.jobs import JobPool, finished_run, seed_list
from dsd_bench.errors import OutOfRangeError, UnknownNameError
from dsd_bench.provenance import environment

__all__ = ["BridgeMixStudyConfig", "STUDY_CODECS", "STUDY_DECODINGS", "TRAININGS", "PAPER", "STUDY_MLP", "method_name", "decoded",
           "comparisons", "bridge_mix_table", "study_tables", "render_markdown", "run_bridge_mix_study",
           "default_train_config", "demo_folder", "seed_protocol"]

STUDY_CODECS = ("BIN", "DSD-BIN")
STUDY_DECODINGS = ("argmax", "median")
TRAININGS = ("bridge", "mix")
#: Observations and chunking of every study policy (overrides of the training preset).
STUDY_POLICY = dict(obs="state", chunk_len=10, horizon=5, pad="mask")
#: Held-out demos (protocol v2), for every preset: the held-out loss is recorded; ``mlp`` also stops on it.
STUDY_HELD_OUT = dict(val_fraction=0.1)
#: Optimization of the default ``small`` preset in this study, sized for 2 CPU cores (``base``: the preset's own).
STUDY_SMALL = dict(steps=5000, batch_size=64, val_every=500, save_every=500, threads=1)
#: The ``mlp`` preset: the light MLP trunk of the LightTrack study's preset, with early stopping (see above).
STUDY_MLP = dict(trunk="mlp", d_model=32, ff_mult=2, n_layers=1, batch_size=256, lr=2e-3, steps=2000,
                 warmup_steps=50, val_every=100, save_every=200, patience=4, threads=1)
CONFIGS = ("small", "mlp", "base")


@dataclass(frozen=True)
class BridgeMixStudyConfig(TrainedStudyConfig):
    """The options of ``dsd-bench study bridge-mix`` (each field's docstring is its ``--help``)."""

    NAME = "bridge-mix"
    DEFAULT_OUT = "leaderboard/bridge_mix_study_v2"

    codecs: tuple = field(default=STUDY_CODECS, metadata={"metavar": "CODEC"})
    """codecs compared, raw ones optionally with bounds, e.g. BIN[minmax]"""
    seeds: int = 3
    """training seeds per method, 0..N-1"""
    decodings: tuple = STUDY_DECODINGS
    """decodings evaluated on every checkpoint (the first is the reference of the decoding comparisons)"""
    episodes_per_dataset: int = 100
    """scripted tries per mixture dataset"""
    data_seed: int = field(default=0, metadata={"cli": False})
    """seed of the mixture's generation for training seed 0 (seed s: data_seed + s)"""
    bridge_weight: float = 0.5
    """share of bridge samples in a mixture batch, in (0, 1)"""
    configs: int = 25
    """initial configurations per task evaluated, 1..25"""
    config: str = field(default="small", metadata={"choices": CONFIGS})
    """training preset: small (the transformer of its first run), mlp (the light CPU trunk with early stopping)
    or base (the 12 M-parameter GPU model)"""
    workers: int = 2
    """harness sub-envs per evaluation"""

    def __post_init__(self):
        super().__post_init__()
        from dsd_bench.envs.bridge_tasks import N_INIT_STATES

        object.__setattr__(self, "decodings", tuple(check_study_codecs(self.codecs, self.decodings)))
        if not 0 < self.bridge_weight < 1:
            raise OutOfRangeError(f"bridge_weight: expected a fraction in (0, 1), received {self.bridge_weight!r}")
        if not 1 <= self.configs <= N_INIT_STATES:
            raise OutOfRangeError(f"configs: expected 1..{N_INIT_STATES}, received {self.configs!r}")


def default_train_config(codec: str, seed: int, config: str = "small", **overrides):
    """The study's :class:`~dsd_bench.baselines.vla.config.TrainConfig` of ``codec`` and ``seed`` on preset ``config``
    (one of :data:`CONFIGS`).

    >>> cfg = default_train_config("BIN", 1)
    >>> cfg.obs, cfg.trunk, cfg.chunk_len, cfg.horizon, cfg.pad, cfg.val_fraction, cfg.patience, cfg.steps, cfg.seed
    ('state', 'transformer', 10, 5, 'mask', 0.1, 0, 5000, 1)
    >>> cfg = default_train_config("BIN", 0, "mlp")
    >>> cfg.trunk, cfg.patience
    ('mlp', 4)
    """
    from dsd_bench.baselines.vla.config import TrainConfig

    if config not in CONFIGS:
        raise UnknownNameError(f"config: expected one of {list(CONFIGS)}, received {config!r}")
    study = {**STUDY_POLICY, **STUDY_HELD_OUT, **(STUDY_SMALL if config == "small" else {}),
             **(STUDY_MLP if config == "mlp" else {}), **overrides, "codec": codec, "seed": seed}
    return TrainConfig(**study) if config == "mlp" else TrainConfig.preset(config, **study)


def demo_folder(seed: int) -> str:
    """The mixture of training seed ``seed`` under ``out``: ``data`` for seed 0 (the folder of every run before
    demo seeds), ``data/seed<s>`` for another.

    >>> demo_folder(0), demo_folder(2)
    ('data', 'data/seed2')
    """
    return "data" if seed == 0 else f"data/seed{seed}"


def seed_protocol(data_seed: int) -> dict:
    """What a training seed varies in this study (recorded in study.json and study.md)."""
    return {"training_seed": "TrainConfig.seed = s: the policy's initialization, the held-out split and the batch "
                             "order",
            "demo_seed": f"the oxe5 mixture generated with seed {data_seed} + s (seed 0: data/, the mixture of "
                         f"every run before demo seeds; seed s > 0: data/seed<s>/): every dataset's scripted tries "
                         f"differ between seeds",
            "fixed": "the evaluation: the same fixed initial configurations of the four Bridge-like tasks for every "
                     "seed and method (matched trials)",
            "why": "a rerun with another seed draws both a new policy initialization and new demos, so the spread "
                   "between training seeds is the spread between reruns, and the two-level interval over seeds is "
                   "a claim about the method, not about one training run or one demo set"}


def _mixture(root: Path, episodes: int, seed: int, progress: bool) -> list[dict]:
    """Generate the oxe5 mixture once into ``root``; its datasets' sizes."""
    from dsd_bench.demos.mixture import OXE5, dataset_id, generate_mixture

    done = root / "mixture.json"
    gen = root / "study_generation.json"
    want = {"episodes": episodes, "seed": seed}
    if not (done.exists() and gen.exists() and json.loads(gen.read_text()) == want):
        generate_mixture(root, episodes=episodes, seed=seed, overwrite=True, progress=progress)
        gen.write_text(json.dumps(want))
    out = []
    for spec in OXE5:
        g = json.loads((root / dataset_id(spec) / "generation.json").read_text())
        stats = json.loads((root / dataset_id(spec) / "dataset_statistics.json").read_text())
        out.append({"name": spec.name, "kept": g["kept"], "tried": g["tried"],
                    "transitions": stats[spec.name]["num_transitions"]})
    return out


def _train_job(job: dict) -> dict:
    """One training (runs in a worker process): returns the trainer state's summary."""
    from dsd_bench.baselines.vla.mixture_samples import STATE_KEYS, load_mixture_samples
    from dsd_bench.baselines.vla.config import TrainConfig
    from dsd_bench.baselines.vla.train import train

    cfg = TrainConfig.from_dict(job["config"])
    samples, factors = load_mixture_samples(job["data"], job["datasets"], chunk_len=cfg.chunk_len, pad=cfg.pad)
    weights = None
    if len(job["datasets"]) > 1:
        rest = (1.0 - job["bridge_weight"]) / (len(job["datasets"]) - 1)
        weights = {d: (job["bridge_weight"] if d == "bridge" else rest) for d in job["datasets"]}
    state = train(cfg, job["out"], demos=(samples, None), progress=False, log=lambda *a: None, target="bridge",
                  scale_factors=factors, state_keys=STATE_KEYS, dataset_weights=weights)
    return {"train_seconds": state.get("train_seconds"), "metrics": state.get("metrics"), "steps": state.get("step"),
            "best": state.get("best")}


def _recorded_state(policy: dict) -> dict:
    """The training summary (as :func:`_train_job` returns it) that a policy record of an earlier call kept."""
    return {"train_seconds": policy.get("train_seconds"), "metrics": policy.get("final_metrics"),
            "steps": policy.get("steps"), "best": policy.get("best")}


def run_bridge_mix_study(config=None, *args, progress: bool = True, command: str | None = None,
                         notes: str | None = None, log=print, **legacy) -> dict:
    """Generate, train, evaluate and tabulate a :class:`BridgeMixStudyConfig` into ``out`` (default
    ``config.DEFAULT_OUT``; see the module docstring); returns the study document. ``run_bridge_mix_study(codecs,
    seeds, out, **options)`` still works, with a ``DeprecationWarning``."""
    from dsd_bench._io import write_json_atomic
    from dsd_bench.demos.mixture import OXE5
    from dsd_bench.analysis.plots import bar_chart
    from dsd_bench.harness.records import read_records
    from dsd_bench.harness.runner import EPISODES_FILE, Execution, RunConfig, run
    from dsd_bench.metrics.stats import wilson_interval

    config, out = study_call(BridgeMixStudyConfig, config, args, legacy, positional=("codecs", "seeds", "out"),
                             renames={}, caller="run_bridge_mix_study")
    codecs, decodings, configs, workers = list(config.codecs), list(config.decodings), config.configs, config.workers
    bridge_weight, episodes_per_dataset, data_seed = config.bridge_weight, config.episodes_per_dataset, config.data_seed
    jobs, reduction, train_overrides, preset = config.jobs, config.reduction, config.overrides(), config.config
    out = Path(out)
    seeds_list = seed_list(config.seeds)
    command = command or config.to_command()
    data_info: list = []
    datasets = {"bridge": ["bridge"], "mix": [d.name for d in OXE5]}
    methods = [method_name(c, t) for c in codecs for t in TRAININGS]
    base = default_train_config(codecs[0], 0, preset, **(train_overrides or {}))
    records: dict = {d: {} for d in decodings}
    policies: list = []

    def write() -> dict:   # in the study's order of methods, seeds and decodings, whichever policy finished first
        ordered = {d: {m: dict(sorted(records[d][m].items())) for m in methods if m in records[d]}
                   for d in decodings}
        policies.sort(key=lambda p: (p["seed"], methods.index(p["method"]), decodings.index(p["decoding"])))
        tables = study_tables(ordered)
        doc = {"format": "dsd-bench-bridge-mix-study", "version": 2, "command": command,
               "environment": environment(), "codecs": list(codecs),
               "methods": methods, "decodings": decodings, "seeds": seeds_list, "config": preset, "configs": configs,
               "bridge_weight": bridge_weight, "episodes_per_dataset": episodes_per_dataset, "data_seed": data_seed,
               "data": data_info, "train_config": {k: v for k, v in base.to_dict().items() if k not in ("codec", "seed")},
               "reduction": reduction, "notes": notes, "seed_protocol": seed_protocol(data_seed),
               "setup": _setup(base, preset, configs, seeds_list, bridge_weight, episodes_per_dataset, decodings),
               "tables": tables, "policies": policies}
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "study.json", doc)
        (out / "study.md").write_text(render_markdown(doc))
        def bar(rate, n):  # a table cell (percent of n trials) as (fraction, Wilson low, high)
            return None if rate is None else (rate / 100, *wilson_interval(round(rate * n / 100), n))

        series = {decoded(m, d): [bar(r, n) for r, n in zip(row["tasks"], row["n_per_task"])]
                  + [bar(row["overall"], row["n"])]
                  for d, table in tables["by_decoding"].items()
                  for m, row in ((m, table["methods"][m]) for m in methods if m in table["methods"])}
        if series:
            bar_chart([*TASK_COLUMNS, "Overall"], series, out / "success.png",
                      title="Bridge-like success rate (Wilson 95 % intervals)")
        return doc

    prior = json.loads((out / "study.json").read_text()) if (out / "study.json").exists() else {}
    prior_states = {(p["method"], p["seed"]): _recorded_state(p) for p in prior.get("policies", [])}
    prior_data: dict = {}
    for row in prior.get("data", []):   # rows written before demo seeds have no "seed": seed 0's
        prior_data.setdefault(int(row.get("seed", 0)), []).append({k: v for k, v in row.items() if k != "seed"})

    def run_dir(job: dict, decoding: str, seed: int) -> Path:
        return out / "runs" / job["method"] / decoding / f"seed{seed}"

    def evaluated(job: dict, seed: int) -> bool:
        return all(finished_run(run_dir(job, d, seed), configs * len(TASK_COLUMNS)) for d in decodings)

    def evaluate(job: dict, state: dict, seed: int) -> None:
        for decoding in decodings:
            folder = run_dir(job, decoding, seed)
            if not finished_run(folder, configs * len(TASK_COLUMNS)):
                run(RunConfig("bridge", job["out"], episodes=configs, seed=0, decode=decoding), folder, resume=True,
                    execution=Execution(workers=workers, progress=progress, command=f"dsd-bench run --suite bridge "
                                        f"--policy {job['out']} --episodes {configs} --seed 0 --decode {decoding}"))
            recs = read_records(folder / EPISODES_FILE)
            records[decoding].setdefault(job["method"], {})[seed] = recs
            rate = float(np.mean([bool(r["success"]) for r in recs]))
            policies.append({"method": job["method"], "seed": seed, "decoding": decoding, "checkpoint": job["out"],
                             "run": str(folder), "n": len(recs), "success_rate": rate,
                             "train_seconds": state["train_seconds"], "steps": state["steps"], "best": state["best"],
                             "final_metrics": state["metrics"]})
            log(f"[{time.strftime('%H:%M:%S')}] {job['method']} seed {seed} {decoding}: {100 * rate:.1f} % of "
                f"{len(recs)}")

    for seed in seeds_list:  # seed-major: a partial study already compares every method
        data = out / demo_folder(seed)
        jobs_list = [{"method": method_name(c, t), "data": str(data), "datasets": datasets[t],
                      "bridge_weight": bridge_weight, "out": str(out / "checkpoints" / method_name(c, t) / f"seed{seed}"),
                      "config": default_train_config(c, seed, preset, **(train_overrides or {})).to_dict()}
                     for c in codecs for t in TRAININGS]
        # a policy whose every evaluation is finished needs neither its checkpoint nor its mixture (a study copied
        # without them, e.g. its committed runs on a fresh machine, trains only the missing policies)
        pending = [j for j in jobs_list if not evaluated(j, seed)]
        if pending or seed not in prior_data:
            t_data = time.perf_counter()
            rows = _mixture(data, episodes_per_dataset, data_seed + seed, progress)
            log(f"[{time.strftime('%H:%M:%S')}] seed {seed}: mixture ready in {data}: "
                + ", ".join(f"{d['name']} {d['kept']}/{d['tried']}" for d in rows)
                + f" ({time.perf_counter() - t_data:.0f} s)")
        else:
            rows = prior_data[seed]
        data_info += [{"seed": seed, **d} for d in rows]
        for job in jobs_list:
            if job not in pending:
                evaluate(job, prior_states.get((job["method"], seed)) or _recorded_state({}), seed)
        t0 = time.perf_counter()
        with JobPool(jobs) as pool:   # each policy is evaluated and written as soon as it is trained
            for job, state in pool.as_completed(_train_job, pending):
                evaluate(job, state, seed)
                write()
        if pending:
            log(f"[{time.strftime('%H:%M:%S')}] seed {seed}: trained and evaluated {len(pending)} policies in "
                f"{time.perf_counter() - t0:.0f} s")
        write()
    return write()


def _setup(base, config: str, configs: int, seeds_list, bridge_weight: float, episodes: int, decodings) -> str:
    return (f"Policy: dsd_bench.baselines.vla.policy ({config} preset on state observations: proprioception + the two "
            f"objects' poses, no camera; {base.trunk} trunk, d_model {base.d_model}, {base.n_layers} layers; at most "
            f"{base.steps} steps x {base.batch_size}, padding {base.pad}, {base.val_fraction:.0%} of the demos held "
            f"out, {f'early stopping with patience {base.patience}' if base.patience else 'no early stopping'}), "
            f"parallel decoding of one {base.chunk_len}-step "
            f"chunk, decoded with {' and '.join(decodings)} on the same checkpoints, executing {base.horizon} actions "
            f"per chunk. Data: `dsd-bench demos --mixture oxe5` with {episodes} scripted "
            f"tries per dataset (mixture seed data_seed + s for training seed s; failed tries dropped); -bridge trains on its bridge dataset, -mix on all "
            f"five (a batch sample comes from bridge with probability {bridge_weight}). Evaluation: the 4 "
            f"Bridge-like tasks from each of {configs} fixed initial configurations x {len(seeds_list)} training "
            f"seeds = {configs * len(seeds_list)} matched trials per task.")
