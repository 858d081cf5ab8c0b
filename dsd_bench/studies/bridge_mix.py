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

    data/                        the generated oxe5 mixture (not meant for git)
    checkpoints/<method>/seed<s>/  dsd-bench train checkpoints (method = codec-training)
    runs/<method>/<decoding>/seed<s>/  harness records (episodes.jsonl, summary.json)
    study.md, study.json, success.png

Resumable: finished checkpoints and evaluations are kept, unfinished ones resume.

**Statistics.** A cell of the table is the success rate over its trials pooled over
seeds. A comparison ``B vs A`` takes the matched trials of both methods: the
difference of success rates (B minus A, percentage points) with a paired
bootstrap interval stratified by task (:func:`~dsd_bench.metrics.stats.paired_bootstrap`),
and the exact McNemar p-value (:func:`~dsd_bench.metrics.stats.mcnemar_exact`);
p-values are Holm-adjusted (:func:`~dsd_bench.metrics.stats.holm`) over the family of
comparisons of the study: for every decoding, DSD vs raw per training set and mix
vs bridge per codec; and every other decoding against the first per method.

>>> comparisons(["BIN", "DSD-BIN"])[0]
('DSD-BIN-mix', 'BIN-mix')
>>> method_name("DSD-BIN", "mix")
'DSD-BIN-mix'
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsd_bench.studies.common import RAW_OF, check_study_codecs, paired_rows, pct, study_header, trial_key
from dsd_bench.studies.config import TrainedStudyConfig, study_call
from dsd_bench.studies.jobs import JobPool, finished_run, seed_list
from dsd_bench.errors import OutOfRangeError, UnknownNameError
from dsd_bench.provenance import environment

__all__ = ["BridgeMixStudyConfig", "STUDY_CODECS", "STUDY_DECODINGS", "TRAININGS", "PAPER", "STUDY_MLP", "method_name", "decoded",
           "comparisons", "bridge_mix_table", "study_tables", "render_markdown", "run_bridge_mix_study",
           "default_train_config"]

STUDY_CODECS = ("BIN", "DSD-BIN")
STUDY_DECODINGS = ("argmax", "median")
TRAININGS = ("bridge", "mix")
TASK_COLUMNS = ("Carrot", "Spoon", "Stack", "Eggplant")
#: The paper's SimplerEnv table (success %, Carrot, Spoon, Stack, Eggplant, Overall).
PAPER = {"BIN-bridge": (20.0, 40.0, 4.0, 96.0, 40.0), "BIN-mix": (12.0, 49.3, 12.0, 58.7, 33.0),
         "DSD-BIN-bridge": (45.3, 41.3, 9.3, 66.7, 40.7), "DSD-BIN-mix": (49.3, 40.0, 4.0, 80.0, 43.3)}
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
    """seed of the mixture's generation"""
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


def method_name(codec: str, training: str) -> str:
    return f"{codec}-{training}"


def decoded(method: str, decoding: str) -> str:
    """A method evaluated with one decoding: ``decoded("BIN-mix", "median") == "BIN-mix [median]"``."""
    return f"{method} [{decoding}]"


def comparisons(codecs) -> list[tuple[str, str]]:
    """``(b, a)`` pairs compared (b minus a): DSD vs raw under mix then bridge, then mix vs bridge per codec."""
    out = []
    for training in ("mix", "bridge"):
        out += [(method_name(c, training), method_name(RAW_OF[c], training)) for c in codecs
                if c in RAW_OF and RAW_OF[c] in codecs]
    out += [(method_name(c, "mix"), method_name(c, "bridge")) for c in codecs]
    return out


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
    """What co-training does to a DSD codec minus what it does to its raw counterpart, per matched trial:
    ``(dsd_mix - dsd_bridge) - (raw_mix - raw_bridge)`` (percentage points, paired bootstrap by task)."""
    from dsd_bench.metrics.stats import paired_bootstrap

    out = []
    for dsd in codecs:
        raw = RAW_OF.get(dsd)
        names = [method_name(c, t) for c in (dsd, raw) for t in ("mix", "bridge")]
        if raw not in codecs or any(m not in records for m in names):
            continue
        values, strata = [], []
        for s in sorted(set.intersection(*(set(records[m]) for m in names))):
            tables = [{trial_key(r): float(bool(r["success"])) for r in records[m][s]} for m in names]
            for k in sorted(set.intersection(*(set(t) for t in tables))):
                dm, db, rm, rb = (t[k] for t in tables)
                values.append((dm - db) - (rm - rb))
                strata.append(k[0])
        if values:
            res = paired_bootstrap(np.zeros(len(values)), values, strata, n_boot=n_boot, seed=seed)
            out.append({"dsd": dsd, "raw": raw, "difference": 100 * res.difference, "low": 100 * res.low,
                        "high": 100 * res.high, "n_trials": res.n_pairs})
    return out


def _percent_rows(rows: list[dict], n_tasks: int) -> list[dict]:
    for row in rows:
        per_task = row.pop("by_stratum")
        row["tasks"] = [100.0 * per_task[t] if t in per_task else None for t in range(n_tasks)]
        row.update(difference=100 * row["difference"], low=100 * row["low"], high=100 * row["high"])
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
             " | only B / only A | pairs | p | p (Holm) |", "|---" * (len(TASK_COLUMNS) + 6) + "|"]
    for c in rows:
        lines.append(f"| {c['b']} vs. {c['a']} | {c['difference']:+.1f} [{c['low']:+.1f}, {c['high']:+.1f}] | " +
                     " | ".join("-" if x is None else f"{x:+.1f}" for x in c["tasks"]) +
                     f" | {c['b_only']} / {c['a_only']} | {c['n_pairs']} | {c['p']:.4f} | {c['p_holm']:.4f} |")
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
                      "training seed, task and initial configuration; 95 % interval: paired bootstrap stratified by "
                      "task (10,000 replicates); p: exact McNemar, Holm-adjusted over every comparison of the "
                      "study.", ""]
        lines += _comparison_lines(t["comparisons"])
        for i in t.get("interactions", []):
            lines += ["", f"Co-training gain of {i['dsd']} minus that of {i['raw']} (per matched trial, "
                          f"{i['n_trials']} trials): {i['difference']:+.1f} points [{i['low']:+.1f}, "
                          f"{i['high']:+.1f}] (paper: +2.7 - (-7.0) = +9.7)."]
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
    lines += ["", "## Data", "", "| dataset | episodes kept / tried | transitions |", "|---|---|---|"]
    lines += [f"| {d['name']} | {d['kept']} / {d['tried']} | {d['transitions']} |" for d in doc["data"]]
    lines += ["", "![success rates](success.png)", ""]
    if doc.get("notes"):
        lines += ["## Notes", "", doc["notes"], ""]
    return "\n".join(lines)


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
    data = out / "data"
    t_data = time.perf_counter()
    data_info = _mixture(data, episodes_per_dataset, data_seed, progress)
    log(f"[{time.strftime('%H:%M:%S')}] mixture ready in {data}: "
        + ", ".join(f"{d['name']} {d['kept']}/{d['tried']}" for d in data_info)
        + f" ({time.perf_counter() - t_data:.0f} s)")
    datasets = {"bridge": ["bridge"], "mix": [d.name for d in OXE5]}
    methods = [method_name(c, t) for c in codecs for t in TRAININGS]
    base = default_train_config(codecs[0], 0, preset, **(train_overrides or {}))
    records: dict = {d: {} for d in decodings}
    policies: list = []

    def write() -> dict:
        tables = study_tables(records)
        doc = {"format": "dsd-bench-bridge-mix-study", "version": 2, "command": command,
               "environment": environment(), "codecs": list(codecs),
               "methods": methods, "decodings": decodings, "seeds": seeds_list, "config": preset, "configs": configs,
               "bridge_weight": bridge_weight, "episodes_per_dataset": episodes_per_dataset, "data_seed": data_seed,
               "data": data_info, "train_config": {k: v for k, v in base.to_dict().items() if k not in ("codec", "seed")},
               "reduction": reduction, "notes": notes,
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

    for seed in seeds_list:  # seed-major: a partial study already compares every method
        jobs_list = [{"method": method_name(c, t), "data": str(data), "datasets": datasets[t],
                      "bridge_weight": bridge_weight, "out": str(out / "checkpoints" / method_name(c, t) / f"seed{seed}"),
                      "config": default_train_config(c, seed, preset, **(train_overrides or {})).to_dict()}
                     for c in codecs for t in TRAININGS]
        t0 = time.perf_counter()
        with JobPool(jobs) as pool:
            trained = pool.map(_train_job, jobs_list)
        log(f"[{time.strftime('%H:%M:%S')}] seed {seed}: trained {len(jobs_list)} policies in "
            f"{time.perf_counter() - t0:.0f} s")
        for (job, state), decoding in ((js, d) for js in zip(jobs_list, trained) for d in decodings):
            run_dir = out / "runs" / job["method"] / decoding / f"seed{seed}"
            if not finished_run(run_dir, configs * len(TASK_COLUMNS)):
                run(RunConfig("bridge", job["out"], episodes=configs, seed=0, decode=decoding), run_dir, resume=True,
                    execution=Execution(workers=workers, progress=progress, command=f"dsd-bench run --suite bridge "
                                        f"--policy {job['out']} --episodes {configs} --seed 0 --decode {decoding}"))
            recs = read_records(run_dir / EPISODES_FILE)
            records[decoding].setdefault(job["method"], {})[seed] = recs
            rate = float(np.mean([bool(r["success"]) for r in recs]))
            policies.append({"method": job["method"], "seed": seed, "decoding": decoding, "checkpoint": job["out"],
                             "run": str(run_dir), "n": len(recs), "success_rate": rate,
                             "train_seconds": state["train_seconds"], "steps": state["steps"], "best": state["best"],
                             "final_metrics": state["metrics"]})
            log(f"[{time.strftime('%H:%M:%S')}] {job['method']} seed {seed} {decoding}: {100 * rate:.1f} % of "
                f"{len(recs)}")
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
            f"tries per dataset (seed 0; failed tries dropped); -bridge trains on its bridge dataset, -mix on all "
            f"five (a batch sample comes from bridge with probability {bridge_weight}). Evaluation: the 4 "
            f"Bridge-like tasks from each of {configs} fixed initial configurations x {len(seeds_list)} training "
            f"seeds = {configs * len(seeds_list)} matched trials per task.")
