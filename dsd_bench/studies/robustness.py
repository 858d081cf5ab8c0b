"""The robustness study: ``dsd-bench study robustness``. Does an action representation hold up when the scene changes?

It plays the LIBERO-style study's policies (:mod:`dsd_bench.studies.libero`: one multi-task policy per suite,
method and training seed, trained on unperturbed scripted demos) under every perturbation axis and level of
:mod:`dsd_bench.envs.perturb`, each against a **control arm** on the same trials:

* **Checkpoints**: ``<checkpoints>/checkpoints/<suite>/<method>/seed<s>/`` of a LIBERO-style study folder
  (``dsd-bench study libero --out FOLDER``; default ``leaderboard/libero_study_v3``), reused as they are; a missing
  or unfinished one stops the study before any evaluation, naming the ``dsd-bench study libero`` command that
  trains it (its cost then counts in that study's time, not this one's).
* **Arms**: the control (no perturbation) and ``AXIS:LEVEL`` for every axis in ``axes`` and level in ``levels``,
  each a ``dsd-bench run --suite libero-SUITE --policy CHECKPOINT --episodes STATES --decode D [--perturb
  AXIS:LEVEL]``: episode ``e`` of every task starts from fixed initial state ``e`` with the same seed in every
  arm, and the perturbation draws from its own stream, so trials pair across arms on (training seed, task,
  initial state). Every decoding in ``decodings`` plays every arm on the same checkpoint, once per state input in
  ``state_clips``: ``none`` (as the env gives it) and/or ``range`` (``dsd-bench run --state-clip range``: each
  state channel clipped to the training demos' [min, max]; labelled ``"argmax, state clipped"``). The reference
  policy standardizes its state by the demos' std plus 1e-3, so a channel the demos never vary (an empty object
  slot, a nearly still quaternion) meets a perturbation hundreds of standard deviations out; ``range`` separates
  that input effect from the representation's.
* **Reference**: the scripted expert (``scripted``, default on) plays every arm on the same trials.
* **Statistics** (:mod:`dsd_bench.studies.robustness_tables`): success per arm (Wilson), the paired drop against
  the control (two-level bootstrap over training seeds, then trials; exact McNemar, Holm over every drop), and
  per axis the DSD-minus-raw difference of the drops.
* **Observations**: state (the LIBERO-style study's). The image axes (``camera``, ``lighting``) change only
  camera images: they need ``image=True`` (checkpoints trained on the cameras, ``dsd-bench study libero
  --image``); without it they are refused.

Layout of ``out`` (default ``leaderboard/robustness_study/``)::

    runs/<suite>/<method>/<decoding>[-clipped]/seed<s>/<arm>/   harness records (arm: control, layout-L1, ...)
    runs/<suite>/scripted/<arm>/                      the scripted reference
    study.md, study.json, analysis.md                 the tables; the verdicts per axis and the choices

Resumable: a rerun keeps every finished run (:func:`~dsd_bench.studies.jobs.finished_run`), continues unfinished
ones (``--resume``), and recomputes the tables from every run.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from dsd_bench.envs.perturb import AXES
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, UnknownNameError, UsageError
from dsd_bench.harness.policies import STATE_CLIPS, check_state_clip
from dsd_bench.provenance import environment
from dsd_bench.studies.common import study_header
from dsd_bench.studies.config import StudyConfig
from dsd_bench.studies.jobs import JobPool, finished_run, seed_list
from dsd_bench.studies.libero import (STUDY_CODECS, STUDY_DECODINGS, _trained, check_suites_and_methods,
                                      method_folder)
from dsd_bench.studies.libero_tables import SUITES, label
from dsd_bench.studies.robustness_tables import (CONTROL, SCRIPTED, levels_lines, render_analysis, render_tables,
                                                 robustness_table, state_input_line)

__all__ = ["RobustnessStudyConfig", "STATE_AXES", "IMAGE_AXES", "run_robustness_study", "render_markdown",
           "arm_names", "arm_folder"]

IMAGE_AXES = ("camera", "lighting")
#: The axes a state-observation policy can feel (every axis but the image-only ones).
STATE_AXES = tuple(a for a in AXES if a not in IMAGE_AXES)


def arm_names(axes, levels) -> list[str]:
    """The study's arms: the control, then ``AXIS:LEVEL`` axis by axis.

    >>> arm_names(["layout", "dynamics"], [1, 2])
    ['control', 'layout:1', 'layout:2', 'dynamics:1', 'dynamics:2']
    """
    return [CONTROL] + [f"{a}:{lv}" for a in axes for lv in levels]


def arm_folder(arm: str) -> str:
    """An arm's run folder: ``control``, ``layout-L1``.

    >>> arm_folder("robot-init:2"), arm_folder("control")
    ('robot-init-L2', 'control')
    """
    axis, _, level = arm.partition(":")
    return arm if not level else f"{axis}-L{level}"


@dataclass(frozen=True)
class RobustnessStudyConfig(StudyConfig):
    """The options of ``dsd-bench study robustness`` (each field's docstring is its ``--help``)."""

    NAME = "robustness"
    DEFAULT_OUT = "leaderboard/robustness_study"

    checkpoints: str = "leaderboard/libero_study_v3"
    """the LIBERO-style study folder whose checkpoints/<suite>/<method>/seed<s>/ are played (dsd-bench study
    libero --out FOLDER)"""
    suites: tuple = field(default=SUITES, metadata={"choices": SUITES})
    """LIBERO-style suites"""
    codecs: tuple = field(default=STUDY_CODECS, metadata={"metavar": "METHOD"})
    """methods played: the LIBERO-style study's methods (codecs, BIN[minmax], training variants CODEC/field=value)"""
    seeds: int = 1
    """training seeds per suite and method, 0..N-1 (the checkpoints' seed<s> folders)"""
    decodings: tuple = STUDY_DECODINGS
    """decodings played on every checkpoint and arm"""
    state_clips: tuple = field(default=("none",), metadata={"choices": STATE_CLIPS})
    """state inputs played on every checkpoint and arm: none (as the env gives it) and/or range (each channel
    clipped to the training demos' [min, max], dsd-bench run --state-clip range; labelled 'state clipped')"""
    axes: tuple = field(default=STATE_AXES, metadata={"choices": AXES})
    """perturbation axes (dsd_bench.envs.perturb); camera and lighting need --image"""
    levels: tuple = (1, 2)
    """perturbation levels of every axis, 1..3 (0 is the control, always played)"""
    states: int = 10
    """fixed initial states played per task and arm, 1..50 (the same in every arm)"""
    scripted: bool = True
    """the scripted expert plays every arm too, the reference row (--no-scripted skips it)"""
    image: bool = False
    """the checkpoints take camera images (dsd-bench study libero --image): allows the camera and lighting axes"""
    tasks: tuple | None = field(default=None, metadata={"cli": False})
    """task ids played (default all ten)"""
    env_overrides: dict = field(default_factory=dict, metadata={"cli": False})
    """options of every evaluation env, e.g. max_steps for a smoke run"""

    def __post_init__(self):
        super().__post_init__()
        from dsd_bench.envs.libero_tasks import N_INIT_STATES

        object.__setattr__(self, "decodings", check_suites_and_methods(self.suites, self.codecs, self.decodings))
        if not self.state_clips or len(set(self.state_clips)) != len(self.state_clips):
            raise OutOfRangeError(f"state_clips: expected distinct values, at least one, received "
                                  f"{list(self.state_clips)}")
        for c in self.state_clips:
            check_state_clip(c)
        for name, values in (("axes", self.axes), ("levels", self.levels)):
            if not values or len(set(values)) != len(values):
                raise OutOfRangeError(f"{name}: expected distinct values, at least one, received {list(values)}")
        for a in self.axes:
            if a not in AXES:
                raise UnknownNameError(f"axes: unknown axis {a!r}; expected names among {list(AXES)}")
        if not self.image and set(self.axes) & set(IMAGE_AXES):
            raise UsageError(f"axes: {sorted(set(self.axes) & set(IMAGE_AXES))} change only camera images; expected "
                             "--image (checkpoints trained on the cameras) or state axes only")
        levels = tuple(int(v) if str(v).isdigit() else v for v in self.levels)
        if any(v not in (1, 2, 3) for v in levels):
            raise OutOfRangeError(f"levels: expected levels in 1..3 (0 is the control), received {list(self.levels)}")
        object.__setattr__(self, "levels", levels)
        if not 1 <= int(self.states) <= N_INIT_STATES:
            raise OutOfRangeError(f"states: expected 1..{N_INIT_STATES}, received {self.states!r}")

    @property
    def arms(self) -> list[str]:
        return arm_names(self.axes, self.levels)

    @property
    def variants(self) -> dict:
        """``{name: (decoding, state clip)}`` of every way a checkpoint is played, named as the tables label it
        (``"argmax"``, ``"argmax, state clipped"``)."""
        return {variant_name(d, c): (d, c) for c in self.state_clips for d in self.decodings}


def variant_name(decoding: str, state_clip: str) -> str:
    """How the tables name a decoding played with a state clip: the decoding alone for ``none``.

    >>> variant_name("median", "none"), variant_name("median", "range")
    ('median', 'median, state clipped')
    """
    return decoding if state_clip == "none" else f"{decoding}, state clipped"


def variant_folder(decoding: str, state_clip: str) -> str:
    """The runs folder of a decoding and state clip: ``argmax``, ``argmax-clipped``.

    >>> variant_folder("argmax", "range")
    'argmax-clipped'
    """
    return decoding if state_clip == "none" else f"{decoding}-clipped"


def _checkpoint(config: RobustnessStudyConfig, suite: str, method: str, seed: int) -> Path:
    return Path(config.checkpoints) / "checkpoints" / suite / method_folder(method) / f"seed{seed}"


def _check_checkpoints(config: RobustnessStudyConfig) -> None:
    """Every checkpoint the study plays exists and finished training, else one error naming the missing ones."""
    missing = [str(_checkpoint(config, s, m, seed)) for seed in seed_list(config.seeds) for s in config.suites
               for m in config.codecs if not _trained(_checkpoint(config, s, m, seed))]
    if missing:
        head = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
        raise UsageError(f"checkpoints: {len(missing)} of the LIBERO-style study's policies are missing or unfinished "
                         f"({head}); expected them trained first: dsd-bench study libero --out {config.checkpoints} "
                         f"--suites {' '.join(config.suites)} --codecs {' '.join(config.codecs)} --seeds "
                         f"{config.seeds}{' --image' if config.image else ''}")


def _run_job(job: dict) -> dict:
    """Play one policy (a checkpoint with each decoding, or the scripted expert) in every arm; resumable."""
    from dsd_bench.harness.runner import Execution, RunConfig, run

    seconds = {}
    for name, arms in job["runs"].items():
        decoding, state_clip = job["variants"].get(name, (None, "none"))
        for arm, folder in arms.items():
            if finished_run(folder, job["episodes"]):
                continue
            t0 = time.perf_counter()
            perturb = {} if arm == CONTROL else {arm.split(":")[0]: int(arm.split(":")[1])}
            config = RunConfig(f"libero-{job['suite']}", job["policy"], episodes=job["states"], seed=0,
                               tasks=job["tasks"], env_options=job["env_overrides"], perturb=perturb,
                               state_clip=state_clip, **({} if decoding is None else {"decode": decoding}))
            run(config, folder, resume=True, execution=Execution(progress=False, log=lambda *a: None))
            seconds[f"{name}/{arm}"] = round(time.perf_counter() - t0, 1)
    return {"key": job["key"], "seconds": seconds}


def _jobs(config: RobustnessStudyConfig, out: Path) -> list[dict]:
    tasks = None if config.tasks is None else [int(t) for t in config.tasks]
    episodes = (10 if tasks is None else len(tasks)) * int(config.states)
    common = {"states": int(config.states), "tasks": tasks, "episodes": episodes,
              "env_overrides": dict(config.env_overrides)}
    jobs = []
    for s in config.suites:
        if config.scripted:
            jobs.append({**common, "key": [s, SCRIPTED, None], "suite": s, "policy": "scripted", "variants": {},
                         "runs": {None: {a: str(out / "runs" / s / SCRIPTED / arm_folder(a)) for a in config.arms}}})
        for seed in seed_list(config.seeds):
            for m in config.codecs:
                root = out / "runs" / s / method_folder(m)
                jobs.append({**common, "key": [s, m, seed], "suite": s, "policy": str(_checkpoint(config, s, m, seed)),
                             "variants": config.variants,
                             "runs": {name: {a: str(root / variant_folder(*v) / f"seed{seed}" / arm_folder(a))
                                             for a in config.arms} for name, v in config.variants.items()}})
    return jobs


def _records(config: RobustnessStudyConfig, jobs: list) -> dict:
    """``records[suite][label][arm][seed]`` of every finished run."""
    from dsd_bench.harness.records import read_records
    from dsd_bench.harness.runner import EPISODES_FILE

    records: dict = {}
    for job in jobs:
        suite, method, seed = job["key"]
        for variant, arms in job["runs"].items():
            name = SCRIPTED if variant is None else label(method, variant)
            for arm, folder in arms.items():
                if finished_run(folder, job["episodes"]):
                    by_arm = records.setdefault(suite, {}).setdefault(name, {}).setdefault(arm, {})
                    by_arm[0 if seed is None else seed] = read_records(Path(folder) / EPISODES_FILE)
    return records


def run_robustness_study(config: RobustnessStudyConfig, out=None, *, progress: bool = True,
                         command: str | None = None, notes: str | None = None, log=print, n_boot: int = 10000) -> dict:
    """Play, tabulate and render a :class:`RobustnessStudyConfig` into ``out`` (default ``config.DEFAULT_OUT``;
    see the module docstring); returns the study document."""
    from tqdm.auto import tqdm

    from dsd_bench._io import write_json_atomic

    if not isinstance(config, RobustnessStudyConfig):
        raise ArgumentTypeError(f"run_robustness_study: expected a RobustnessStudyConfig, received "
                                f"{type(config).__name__}")
    out = Path(config.DEFAULT_OUT if out is None else out)
    _check_checkpoints(config)
    command = command or config.to_command()
    prior = json.loads((out / "study.json").read_text()) if (out / "study.json").exists() else {}
    t_start, prior_wall = time.perf_counter(), float(prior.get("wall_seconds") or 0.0)
    jobs = _jobs(config, out)
    seconds = dict(prior.get("seconds") or {})

    def write() -> dict:
        doc = {"format": "dsd-bench-robustness-study", "version": 1, "command": command, "environment": environment(),
               "checkpoints": str(config.checkpoints), "suites": list(config.suites), "codecs": list(config.codecs),
               "decodings": list(config.decodings), "state_clips": list(config.state_clips),
               "seeds": seed_list(config.seeds), "axes": list(config.axes),
               "levels": list(config.levels), "arms": config.arms, "states": int(config.states),
               "tasks": None if config.tasks is None else list(config.tasks), "scripted": config.scripted,
               "image": config.image, "env_overrides": dict(config.env_overrides), "reduction": config.reduction,
               "notes": notes, "seconds": seconds, "wall_seconds": round(prior_wall + time.perf_counter() - t_start, 1),
               "setup": _setup(config), "table": robustness_table(_records(config, jobs), n_boot=n_boot)}
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out / "study.json", doc)
        (out / "study.md").write_text(render_markdown(doc))
        (out / "analysis.md").write_text(render_analysis(doc))
        return doc

    bar = tqdm(total=len(jobs), desc="study robustness", unit="policy", disable=not progress)
    try:
        with JobPool(config.jobs) as pool:
            for _, result in pool.as_completed(_run_job, jobs):
                seconds.update({f"{'/'.join(map(str, result['key']))}/{k}": v for k, v in result["seconds"].items()})
                bar.update(1)
                log(f"[{time.strftime('%H:%M:%S')}] done {' '.join(map(str, result['key']))} "
                    f"({sum(result['seconds'].values()):.0f} s)")
                write()
    finally:
        bar.close()
    return write()


_CLIP_WORDS = {"none": "as the env gives it", "range": "clipped to the training demos' range ('state clipped')"}


def _setup(config: RobustnessStudyConfig) -> str:
    trials = f"{config.states} fixed initial states x {'10' if config.tasks is None else len(config.tasks)} tasks"
    return (f"Policies: the LIBERO-style study's checkpoints in {config.checkpoints}/checkpoints/ (trained on "
            f"unperturbed scripted demos, {'camera images' if config.image else 'state observations'}), "
            f"{', '.join(config.codecs)} x {len(seed_list(config.seeds))} training seed(s), decodings "
            f"{', '.join(config.decodings)}, state input {' and '.join(_CLIP_WORDS[c] for c in config.state_clips)}; "
            f"the scripted expert as the reference"
            f"{'' if config.scripted else ' (not played)'}. Arms: the control and {len(config.arms) - 1} "
            f"perturbed arms ({', '.join(config.axes)} at levels {', '.join(map(str, config.levels))}), each on the "
            f"same trials: {trials} per suite ({', '.join(config.suites)}), episode e from initial state e and the "
            f"same seed in every arm, the perturbation drawn from its own seeded stream.")


def render_markdown(doc: dict) -> str:
    """The study page: setup, the levels played, success per arm, the drops, DSD minus raw, the choices."""
    lines = study_header("Robustness study: action representations under perturbation", doc)
    lines += [f"Wall time: {doc['wall_seconds'] / 60:.1f} min on this machine (every call of the command together).", ""]
    lines += levels_lines(doc["axes"], doc["levels"])
    lines += render_tables(doc["table"], doc["arms"])
    lines += ["## Choices this table rests on", "",
              f"* Checkpoints reused from `{doc['checkpoints']}` (the LIBERO-style study's preset), not retrained.",
              "* Control arm: played by this study on the same trials, not taken from the LIBERO-style study's runs.",
              "* Pairing: training seed, task, initial state and episode seed; each perturbation axis draws from "
              "`default_rng([PERTURB_SEED, episode seed, 0, axis])` (dsd_bench.envs.perturb).",
              "* Pooled scope: every suite's trials together, task ids kept distinct.",
              "* Holm family: every drop row (each suite's and the pooled ones); the DSD-minus-raw rows carry "
              "intervals only.", state_input_line(doc),
              f"* Observations: {'camera images' if doc['image'] else 'state'}; "
              f"env overrides: {doc['env_overrides'] or 'none'}.", ""]
    if doc.get("notes"):
        lines += ["## Notes", "", doc["notes"], ""]
    return "\n".join(lines)
