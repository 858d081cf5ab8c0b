"""The LIBERO-style representation study (paper, Table 2): ``dsd-bench study libero``.

For every suite (Spatial, Object, Goal, Long), method (default BIN, BIN[minmax],
DSD-BIN, BEAST, DSD-BEAST; a training variant such as ``DSD-BIN/w_min=1``, the
direction-loss weighting off, is accepted too) and training seed: one **multi-task**
reference policy trained on the suite's scripted demos, evaluated through the
harness on the suite's 10 tasks x 50 fixed initial states = 500 trials, with **each
decoding** in ``decodings`` (default argmax and median) on the same checkpoint.

* **Demos**: the scripted experts (:mod:`dsd_bench.experts.libero`), ``demos`` successful
  episodes per task (default 50, as LIBERO ships 50 human demos per task), started
  from the task's *training* initial states, which are disjoint from the 50
  evaluation states (:func:`dsd_bench.envs.libero_style.init_states` with
  ``split="train"``).
* **Seeds** (:data:`SEED_PROTOCOL`): training seed ``s`` varies what a rerun varies, the
  policy's training seed and the demo set: demo set ``s`` starts from training state
  ``s * DEMO_SEED_STRIDE`` (seed 0 from state 0: the demos and folders of the runs made
  before demo seeds, which resume as they are).
* **Training**: protocol v2 (:data:`STUDY_PRESET`): state observations
  (proprioception + the objects vector + the instruction;
  :mod:`dsd_bench.baselines.vla.libero_samples`), the light MLP trunk, padding ``mask``,
  10 % of the demos held out (the held-out loss recorded; the full schedule is
  trained, without early stopping). ``image=True``
  trains on the agentview and wrist cameras instead (LIBERO's observations; for a
  GPU: it is far slower on a CPU).
* **Evaluation**: ``dsd-bench run --suite libero-SUITE --policy CHECKPOINT --episodes
  50 --decode D``: episode ``e`` of every task starts from initial state ``e``, so
  trials of two methods are matched on (training seed, task, initial state).
* **Statistics** (:mod:`dsd_bench.studies.libero_tables`): Wilson intervals per
  cell; paired comparisons of DSD against each raw rival (BIN and BIN[minmax]) and of
  each training variant against its default, per suite and decoding, with the
  two-level bootstrap over training seeds (one seed: over trials), the between-seed
  SD, the MDE for the design as run and McNemar, Holm over every row; the paper's
  numbers beside ours; per-task appendix.

Layout of ``out`` (default ``leaderboard/libero_study/``)::

    data/<suite>/                    demo set 0 (Minari; git-ignored)
    data/<suite>/seed<s>/            demo set s > 0
    checkpoints/<suite>/<method>/seed<s>/  dsd-bench train checkpoints (git-ignored; DSD-BIN+w_min=1 for
                                           DSD-BIN/w_min=1)
    runs/<suite>/<method>/<decoding>/seed<s>/  harness records
    study.md, study.json, success.png

Resumable per (suite, method, seed): a rerun keeps finished demos, checkpoints and
evaluations (:func:`~dsd_bench.studies.jobs.finished_run`) and continues the
unfinished ones, so the study can run in parts and grow by seeds or methods; the
tables are recomputed from every finished run.

>>> STUDY_PRESET["trunk"], STUDY_PRESET["pad"], STUDY_PRESET["chunk_len"]
('mlp', 'mask', 20)
"""

from __future__ import annotations

import json
import shlex
import time
from dataclasses import dataclass, field
from pathlib import Path

from dsd_bench.errors import OutOfRangeError, UnknownNameError
from dsd_bench.provenance import environment
from dsd_bench.studies.common import check_study_codecs, parse_method
from dsd_bench.studies.config import TrainedStudyConfig, study_call
from dsd_bench.studies.jobs import JobPool, finished_run, seed_list
from dsd_bench.studies.libero_tables import SUITE_COLUMNS, SUITES, label, libero_table
from dsd_bench.studies.libero_tables import plot_success as _plot
from dsd_bench.studies.libero_tables import render_markdown

__all__ = ["LiberoStudyConfig", "STUDY_CODECS", "STUDY_DECODINGS", "STUDY_PRESET", "IMAGE_PRESET", "run_libero_study",
           "render_markdown"]

STUDY_CODECS = ("BIN", "BIN[minmax]", "DSD-BIN", "BEAST", "DSD-BEAST")
#: Demo seed ``s`` tries the training initial states from ``s * DEMO_SEED_STRIDE`` on (seed 0: from 0, the demos of
#: every run before demo seeds existed), so that demo sets of different seeds share no initial state as long as one
#: set tries fewer states than the stride (:data:`MAX_DEMOS_PER_TASK`).
DEMO_SEED_STRIDE = 10_000
#: At most ``2 * demos_per_task + 10`` states are tried per task (generate_libero_dataset): within the stride.
MAX_DEMOS_PER_TASK = (DEMO_SEED_STRIDE - 10) // 2
#: What a training seed varies in this study (recorded in study.json and study.md).
SEED_PROTOCOL = {
    "training_seed": "TrainConfig.seed = s: the policy's initialization, the held-out split of the demos and the "
                     "order of the batches",
    "demo_seed": f"demo set s: the successful scripted demos from the training initial states s * "
                 f"{DEMO_SEED_STRIDE}, s * {DEMO_SEED_STRIDE} + 1, ... of each task (seed 0: from state 0, "
                 f"data/<suite>/; seed s > 0: data/<suite>/seed<s>/), so no two seeds share a demo",
    "fixed": "the evaluation: the same 50 fixed initial states per task for every seed and method (matched trials)",
    "why": "a rerun of the study with another seed draws both a new policy initialization and a new demo set, so "
           "the spread between training seeds is the spread a reader would see between reruns, and the two-level "
           "interval over seeds is a claim about the method, not about one training run or one demo set"}
STUDY_DECODINGS = ("argmax", "median")
#: The training preset of the study (overrides of TrainConfig's defaults), sized for 2 CPU cores.
#: No early stopping: on the Bridge study's small datasets the held-out token loss bottoms out long before the
#: policy works in closed loop (see :mod:`dsd_bench.studies.bridge_mix`); the held-out loss is still recorded.
STUDY_PRESET = dict(obs="state", trunk="mlp", d_model=64, ff_mult=2, n_layers=1, batch_size=256, lr=2e-3, steps=1000,
                    warmup_steps=50, chunk_len=20, horizon=10, pad="mask", val_fraction=0.1, val_every=100,
                    save_every=100, patience=0, threads=1)
#: ``image=True``: LIBERO's two cameras (agentview + wrist at 128x128, as LIBERO renders them) and the transformer.
IMAGE_PRESET = dict(obs="both", trunk="transformer", image_size=128, d_model=64, n_layers=2, batch_size=64,
                    steps=20000, threads=0, device="auto")


@dataclass(frozen=True)
class LiberoStudyConfig(TrainedStudyConfig):
    """The options of ``dsd-bench study libero`` (each field's docstring is its ``--help``)."""

    NAME = "libero"
    DEFAULT_OUT = "leaderboard/libero_study"

    suites: tuple = field(default=SUITES, metadata={"choices": SUITES})
    """LIBERO-style suites"""
    codecs: tuple = field(default=STUDY_CODECS, metadata={"metavar": "METHOD"})
    """methods compared: codecs, raw ones optionally with bounds (BIN[minmax]), and training variants
    CODEC/field=value (pad, w_min, tau; BEAST: degree, n_ctrl), e.g. DSD-BIN/w_min=1 (compared with DSD-BIN)"""
    seeds: int = 1
    """training seeds per suite and method, 0..N-1; seed s trains with TrainConfig seed s on demo set s"""
    decodings: tuple = STUDY_DECODINGS
    """decodings evaluated on every checkpoint"""
    demos_per_task: int = 50
    """successful scripted demos per task, from training initial states (demo set s per training seed s)"""
    states: int = 50
    """fixed initial states evaluated per task, 1..50"""
    image: bool = False
    """train on the agentview + wrist cameras (a GPU job) instead of the state observation"""
    config: str = field(default="mlp", metadata={"choices": ("mlp",)})
    """training preset: mlp, the study's only one (STUDY_PRESET, the light MLP trunk; --image swaps in the
    cameras); kept so that a command written with bridge-mix's --config mlp reads the same"""
    tasks: tuple | None = field(default=None, metadata={"cli": False})
    """task ids whose demos are generated (default all ten; the evaluation always covers the ten)"""
    env_overrides: dict = field(default_factory=dict, metadata={"cli": False})
    """options of every evaluation env, e.g. max_steps for a smoke run"""
    ceiling: bool = True
    """the codec ceiling on held-out scripted demos of every suite and codec in study.md (ceiling.json caches it;
    --no-ceiling skips it)"""

    def __post_init__(self):
        super().__post_init__()
        from dsd_bench.envs.libero_tasks import N_INIT_STATES

        object.__setattr__(self, "decodings", check_suites_and_methods(self.suites, self.codecs, self.decodings))
        if not 1 <= int(self.states) <= N_INIT_STATES:
            raise OutOfRangeError(f"states: expected 1..{N_INIT_STATES}, received {self.states!r}")
        if not 1 <= int(self.demos_per_task) <= MAX_DEMOS_PER_TASK:
            raise OutOfRangeError(f"demos_per_task: expected 1..{MAX_DEMOS_PER_TASK} successful demos per task "
                                  f"(demo sets of different seeds must not overlap), received "
                                  f"{self.demos_per_task!r}")


def check_suites_and_methods(suites, codecs, decodings) -> tuple:
    """The checked decodings of a LIBERO-style study's suites, methods (codecs and training variants, distinct) and
    decodings (every decoding applies to every codec), else the error that names what was received."""
    for s in suites:
        if s not in SUITES:
            raise UnknownNameError(f"suites: expected names among {list(SUITES)}, received {s!r}")
    checked = check_study_codecs([str(m).split("/")[0] for m in codecs], decodings)
    for m in codecs:
        parse_method(m)       # the options of a training variant
    if len(set(codecs)) != len(codecs):
        raise OutOfRangeError(f"codecs: expected distinct methods, received {list(codecs)}")
    return tuple(checked)


def _train_config(method: str, seed: int, image: bool, overrides: dict | None):
    """The TrainConfig of ``method`` (``CODEC[/field=value ...]``) and training seed ``seed``."""
    from dsd_bench.baselines.vla.config import TrainConfig

    codec, options = parse_method(method)
    return TrainConfig(**{**STUDY_PRESET, **(IMAGE_PRESET if image else {}), **(overrides or {}), **options,
                          "codec": codec, "seed": seed})


def demo_folder(suite: str, seed: int) -> str:
    """The data folder (under ``out/data``) of demo set ``seed``: ``spatial`` for seed 0 (the folder of every run
    before demo seeds), ``spatial/seed1`` for seed 1.

    >>> demo_folder("spatial", 0), demo_folder("spatial", 2)
    ('spatial', 'spatial/seed2')
    """
    return suite if seed == 0 else f"{suite}/seed{seed}"


def method_folder(method: str) -> str:
    """A method's folder name: ``DSD-BIN/w_min=1`` -> ``DSD-BIN+w_min=1`` (a codec's name is its folder)."""
    return method.replace("/", "+")


def _data_job(job: dict) -> dict:
    """Generate one suite's demos (or find them generated); returns what the study records of them."""
    from dsd_bench.demos.libero_style import generate_libero_dataset

    root = Path(job["root"])
    info_file = root / "study_data.json"
    # demo set 0 keeps the request of the runs made before demo seeds, so that they resume without regenerating
    want = {k: job[k] for k in ("suite", "demos", "tasks", "image_size")}
    if job["demo_seed"]:
        want["demo_seed"] = job["demo_seed"]
    if info_file.exists() and json.loads(info_file.read_text()).get("request") == want:
        return json.loads(info_file.read_text())
    t0 = time.perf_counter()
    path, kept, tried = generate_libero_dataset(root, job["suite"], successes_per_task=job["demos"],
                                                tasks=job["tasks"], split="train", image_size=job["image_size"],
                                                overwrite=True, progress=False,
                                                first_state=job["demo_seed"] * DEMO_SEED_STRIDE)
    info = {"request": want, "path": str(path), "kept": kept, "tried": tried,
            "seconds": round(time.perf_counter() - t0, 1)}
    info_file.write_text(json.dumps(info, indent=1))
    return info


def _trained(checkpoint: Path) -> bool:
    from dsd_bench.baselines.vla.checkpoints import TRAINER_FILE

    try:
        return bool(json.loads((checkpoint / TRAINER_FILE).read_text()).get("finished"))
    except (FileNotFoundError, json.JSONDecodeError):
        return False


def _keep_recorded_times(meta: dict, prior: dict | None) -> dict:
    """A resumed job's times: those its first run recorded, for the parts this call found done (``None``)."""
    if prior is None:
        return meta
    out = dict(meta)
    for key in ("eval_seconds", "eval_cpu_seconds"):
        out[key] = {d: (prior.get(key) or {}).get(d) if v is None else v for d, v in (meta.get(key) or {}).items()}
    for key in ("job_train_seconds", "train_cpu_seconds"):
        out[key] = prior.get(key) if meta.get(key) is None else meta[key]
    return out


def _recorded_cpu(state: dict):
    """The training CPU seconds a checkpoint trained by an earlier call recorded (``None`` before they were)."""
    cpu = state.get("train_cpu_seconds")
    return None if cpu is None else round(cpu, 1)


def _policy_job(job: dict) -> dict:
    """Train one (suite, codec, seed) and evaluate it with every decoding (one process, one torch thread)."""
    from dsd_bench.baselines.vla.config import TrainConfig
    from dsd_bench.baselines.vla.libero_samples import STATE_KEYS, load_libero_samples
    from dsd_bench.baselines.vla.train import train
    from dsd_bench.harness.runner import Execution, RunConfig, run

    cfg = TrainConfig.from_dict(job["config"])
    trained_before = _trained(Path(job["checkpoint"]))
    t0, c0 = time.perf_counter(), time.process_time()   # CPU time: the 2-core budget whatever else shares the cores
    # a finished checkpoint needs no demos: train() returns its state before reading them
    samples = None if trained_before else load_libero_samples(job["data"], chunk_len=cfg.chunk_len, pad=cfg.pad)
    state = train(cfg, job["checkpoint"], demos=(samples, None), progress=False, log=lambda *a: None,
                  state_keys=STATE_KEYS)
    t_train, c_train = time.perf_counter() - t0, time.process_time() - c0
    eval_seconds, eval_cpu = {}, {}
    for d in job["decodings"]:
        if finished_run(job["runs"][d], 10 * job["states"]):
            eval_seconds[d] = eval_cpu[d] = None   # finished by an earlier call: the study keeps its recorded times
            continue
        t1, c1 = time.perf_counter(), time.process_time()
        run(RunConfig(f"libero-{job['suite']}", job["checkpoint"], episodes=job["states"], seed=0, decode=d,
                      env_options=job["env_overrides"]), job["runs"][d], resume=True,
            execution=Execution(progress=False, command=f"dsd-bench run --suite libero-{job['suite']} --policy "
                                f"{shlex.quote(job['checkpoint'])} --episodes {job['states']} --decode {d}"))
        eval_seconds[d], eval_cpu[d] = round(time.perf_counter() - t1, 1), round(time.process_time() - c1, 1)
    return {"suite": job["suite"], "codec": job["codec"], "seed": job["seed"],
            "train_seconds": state.get("train_seconds"),
            "job_train_seconds": None if trained_before else round(t_train, 1),
            "train_cpu_seconds": _recorded_cpu(state) if trained_before else round(c_train, 1),
            "eval_cpu_seconds": eval_cpu,
            "eval_seconds": eval_seconds, "steps": state.get("step"), "stopped_early": state.get("stopped_early"),
            "best": state.get("best"), "val_token_acc": (state.get("metrics") or {}).get("val_token_acc")}


def _evaluated_only(job: dict) -> dict:
    """What the study records of a cell found evaluated but with no record of its training (a study folder that
    kept its runs and lost its study.json)."""
    return {"suite": job["suite"], "codec": job["codec"], "seed": job["seed"], "train_seconds": None,
            "job_train_seconds": None, "eval_seconds": {d: None for d in job["decodings"]}, "steps": None,
            "stopped_early": None, "best": None, "val_token_acc": None}


def run_libero_study(config=None, *args, progress: bool = True, command: str | None = None,
                     notes: str | None = None, log=print, **legacy) -> dict:
    """Generate, train, evaluate and tabulate a :class:`LiberoStudyConfig` into ``out`` (default
    ``config.DEFAULT_OUT``; see the module docstring); returns the study document. ``run_libero_study(suites,
    codecs, seeds, out, **options)`` still works, with a ``DeprecationWarning``."""
    from tqdm.auto import tqdm

    from dsd_bench._io import write_json_atomic
    from dsd_bench.harness.records import read_records
    from dsd_bench.harness.runner import EPISODES_FILE

    config, out = study_call(LiberoStudyConfig, config, args, legacy, renames={"demos": "demos_per_task"},
                             positional=("suites", "codecs", "seeds", "out"), caller="run_libero_study")
    suites, codecs, decodings = list(config.suites), list(config.codecs), list(config.decodings)
    seeds, demos, states, tasks, image = config.seeds, config.demos_per_task, config.states, config.tasks, config.image
    jobs, reduction, env_overrides, train_overrides = config.jobs, config.reduction, config.env_overrides, \
        config.overrides()
    out = Path(out)
    seeds_list = seed_list(seeds)
    command = command or config.to_command()
    t_start = time.perf_counter()
    image_size = 128 if image else None
    data_jobs = [{"key": demo_folder(s, seed), "root": str(out / "data" / demo_folder(s, seed)), "suite": s,
                  "demo_seed": seed, "demos": int(demos), "image_size": image_size,
                  "tasks": None if tasks is None else [int(t) for t in tasks]} for seed in seeds_list for s in suites]
    todo = [{"suite": s, "codec": c, "seed": seed, "states": int(states), "decodings": decodings,
             "env_overrides": dict(env_overrides or {}),
             "config": _train_config(c, seed, image, train_overrides).to_dict(),
             "data_key": demo_folder(s, seed),
             "checkpoint": str(out / "checkpoints" / s / method_folder(c) / f"seed{seed}"),
             "runs": {d: str(out / "runs" / s / method_folder(c) / d / f"seed{seed}") for d in decodings}}
            for seed in seeds_list for s in suites for c in codecs]      # seed-major, then suite-major
    data: dict = {}
    records: dict = {}
    policies: list = []

    prior = json.loads((out / "study.json").read_text()) if (out / "study.json").exists() else {}
    prior_policies = {(p["suite"], p["codec"], p["seed"]): p for p in prior.get("policies", [])}
    prior_wall = float(prior.get("wall_seconds") or 0.0)   # the study's time so far, over every call

    def finished(meta: dict) -> None:
        meta = _keep_recorded_times(meta, prior_policies.get((meta["suite"], meta["codec"], meta["seed"])))
        policies.append(meta)
        job = next(j for j in todo if (j["suite"], j["codec"], j["seed"]) == (meta["suite"], meta["codec"],
                                                                             meta["seed"]))
        for d in decodings:
            records.setdefault(job["suite"], {}).setdefault(label(job["codec"], d), {})[job["seed"]] = \
                read_records(Path(job["runs"][d]) / EPISODES_FILE)

    def write() -> dict:
        ordered = {s: {label(c, d): records[s][label(c, d)] for c in codecs for d in decodings
                       if label(c, d) in records.get(s, {})} for s in suites if s in records}
        doc = {"format": "dsd-bench-libero-study", "version": 1, "command": command,
               "environment": environment(), "suites": suites,
               "codecs": codecs, "decodings": decodings, "seeds": seeds_list, "demos_per_task": demos,
               "states": states, "image": image, "reduction": reduction, "notes": notes,
               "train_preset": {**STUDY_PRESET, **(IMAGE_PRESET if image else {}), **(train_overrides or {})},
               "env_overrides": dict(env_overrides or {}), "data": data, "seed_protocol": SEED_PROTOCOL,
               "policies": sorted(policies, key=lambda p: (p["seed"], suites.index(p["suite"]),
                                                           codecs.index(p["codec"]))),
               "wall_seconds": round(prior_wall + time.perf_counter() - t_start, 1),
               "setup": _setup(suites, codecs, decodings, seeds_list, demos, states, image, train_overrides),
               "ceiling": ceiling,
               "table": libero_table(ordered)}
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "study.json", doc)
        (out / "study.md").write_text(render_markdown(doc))
        _plot(doc, out / "success.png")
        return doc

    # a cell whose every evaluation is finished needs neither its checkpoint nor its demos (so a study copied
    # without them, e.g. its committed runs on a fresh machine, resumes with only the missing cells)
    pending = [j for j in todo if not all(finished_run(j["runs"][d], 10 * j["states"]) for d in decodings)]
    needed = {j["data_key"] for j in pending}
    data.update({k: v for k, v in (prior.get("data") or {}).items() if k not in needed})
    data_jobs = [j for j in data_jobs if j["key"] in needed]
    for job in todo:
        if job not in pending:
            finished(prior_policies.get((job["suite"], job["codec"], job["seed"])) or _evaluated_only(job))
    ceiling = _ceiling(config, out, measure=False)   # at once where ceiling.json holds it, else after the cells
    bar = tqdm(total=len(data_jobs) + len(pending), desc="study libero", unit="job", disable=not progress)
    try:
        with JobPool(jobs) as pool:
            for job, info in zip(data_jobs, pool.map(_data_job, data_jobs)):
                data[job["key"]] = info
                bar.update(1)
                log(f"[{time.strftime('%H:%M:%S')}] libero-{job['suite']} demo set {job['demo_seed']}: "
                    f"{info['kept']} kept of {info['tried']} tried")
            for job in pending:
                job["data"] = data[job["data_key"]]["path"]
            for _, result in pool.as_completed(_policy_job, pending):
                finished(result)
                bar.update(1)
                p = policies[-1]
                log(f"[{time.strftime('%H:%M:%S')}] done {p['suite']} {p['codec']} seed {p['seed']} "
                    f"({p['train_seconds'] or 0:.0f} s training)")
                write()
    finally:
        bar.close()
    if config.ceiling and ceiling is None:
        ceiling = _ceiling(config, out, measure=True, progress=progress)
    return write()


def _ceiling(config: LiberoStudyConfig, out: Path, *, measure: bool, progress: bool = False) -> str | None:
    """The study's codec-ceiling section (:func:`~dsd_bench.analysis.ceiling.study_ceiling_section`): each codec of
    its methods (a training variant's codec once; BEAST's degree and n_ctrl kept) fitted on up to 20 scripted demos
    per task and replayed on up to 5 held-out ones (a toy study: fewer), cached in ``out/ceiling.json``."""
    from dsd_bench.analysis.ceiling import CODEC_OPTIONS, study_ceiling_section

    if not config.ceiling:
        return None
    codecs = []
    for m in config.codecs:
        codec, options = parse_method(m)
        codecs.append("/".join([codec] + [f"{k}={v}" for k, v in options.items() if k in CODEC_OPTIONS]))
    fit, preset = min(20, int(config.demos_per_task)), {**STUDY_PRESET, **config.overrides()}
    return study_ceiling_section([f"libero-{s}" for s in config.suites], list(dict.fromkeys(codecs)),
                                 cache=out / "ceiling.json", demos_per_task=fit, held_out=min(5, max(1, fit // 4)),
                                 tasks=None if config.tasks is None else [int(t) for t in config.tasks],
                                 chunk_len=preset["chunk_len"], horizon=preset["horizon"],
                                 progress=progress, measure=measure)


def _setup(suites, codecs, decodings, seeds_list, demos, states, image, overrides) -> str:
    preset = {**STUDY_PRESET, **(IMAGE_PRESET if image else {}), **(overrides or {})}
    obs = "agentview + wrist cameras and proprioception" if image else \
        "proprioception + the objects vector (no camera)"
    return (f"Policy: dsd_bench.baselines, one multi-task policy per suite, codec and training seed ({preset['trunk']} "
            f"trunk, {obs}, the instruction; d_model {preset['d_model']}; up to {preset['steps']} steps x "
            f"{preset['batch_size']}, padding {preset['pad']}, {preset['val_fraction']:.0%} of the demos held out, "
            f"{'early stopping with patience %d' % preset['patience'] if preset['patience'] else 'no early stopping'}"
            f"), one {preset['chunk_len']}-step chunk per observation "
            f"decoded in parallel, {preset['horizon']} actions executed per chunk. Demos: {demos} successful scripted "
            f"episodes per task from training initial states disjoint from the evaluation states, a demo set of "
            f"its own per training seed (seed s: TrainConfig seed s and demo set s). Evaluation: "
            f"{states} fixed initial states x 10 tasks per suite x {len(seeds_list)} training "
            f"seed(s), decodings {', '.join(decodings)} on the same checkpoints. Suites: "
            f"{', '.join(SUITE_COLUMNS[s] for s in suites)}; methods: {', '.join(codecs)}. Recorded in study.json: "
            + json.dumps(preset))
