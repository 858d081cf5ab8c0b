"""Stable-Baselines3 agents trained on the suites themselves, over the action representations.

``dsd-bench rl --suite lighttrack --algo ppo --action dsd --seeds 3 --steps 50000 --out DIR``
trains one agent per seed (:func:`run_rl`) and evaluates it **through the harness**
every ``eval_every`` steps (and before training): its checkpoint directory is a
``dsd-bench-sb3`` policy (:mod:`~dsd_bench.baselines.rl.policy`), played on the
suite's evaluation episodes (LIBERO-style: its fixed initial states, which training
never starts from). ``DIR`` then holds::

    rl.json                     the settings (an RLConfig); a rerun must match them
    seed_K/checkpoints/step_N/  the latest and the final checkpoint (SB3's own files)
    seed_K/evals/step_N/        each evaluation's harness run (episodes.jsonl, summary.json)
    seed_K/curve.csv            one row per evaluation: steps, success rate + Wilson interval, mean return,
                                LightTrack DTW and score, the training episodes finished since the previous
                                evaluation and their mean return, wall time
    curves.csv, curves.png      every seed's curve, and the success rate and return against steps

A killed run resumes with the same command: finished seeds are skipped and an
unfinished one continues from its last checkpoint (model, observation normalizer
and, for SAC, replay buffer; their SHA-256 checked first:
:func:`~dsd_bench.baselines.rl.policy.verify_agent_checkpoint`); an evaluation cut short resumes in its harness
run. The continued seed is not bit-identical to an uninterrupted one (the env is
reset and torch's random stream restarts at the checkpoint).

>>> cfg = RLConfig(RLTask("lighttrack"), algo="ppo", action="BIN", steps=2048, eval_every=1024)
>>> cfg.hyper["n_steps"], cfg.to_json()["task"]["suite"], RLConfig.from_json(cfg.to_json()) == cfg
(1024, 'lighttrack', True)
"""

from __future__ import annotations

import csv
import dataclasses
import json
import shutil
import time
from pathlib import Path

from dsd_bench._io import write_atomic
from dsd_bench.baselines.rl.env import CONTINUOUS_ACTIONS, RLTask, check_action, fit_task_codec, make_rl_env
from dsd_bench.baselines.rl.policy import (CODEC, MODEL, BUFFER, AgentCheckpointError, load_normalizer,
                                           read_agent_config, require_sb3, verify_agent_checkpoint,
                                           write_agent_checkpoint)
from dsd_bench.errors import ArgumentTypeError, DSDBenchError, UnknownNameError

__all__ = ["RLConfig", "ALGOS", "AGENT_DEFAULTS", "algo_class", "train_seed", "run_rl", "CURVE_FIELDS",
           "RLSettingsError", "read_curve", "check_settings"]

ALGOS = ("ppo", "sac")
AGENT_DEFAULTS = {
    "ppo": {"n_steps": 1024, "batch_size": 64, "n_epochs": 10, "learning_rate": 3e-4, "gamma": 0.99,
            "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0},
    "sac": {"buffer_size": 100_000, "learning_starts": 1000, "batch_size": 256, "learning_rate": 3e-4,
            "gamma": 0.99, "tau": 0.005, "train_freq": 1, "gradient_steps": 1},
}
"""Each algorithm's hyperparameters (SB3's own defaults, but for PPO's ``n_steps`` and SAC's buffer);
``RLConfig(hyper=...)`` overrides them and the run records the result."""
CURVE_FIELDS = ("steps", "success_rate", "wilson_low", "wilson_high", "episodes", "return_mean", "dtw_mean",
                "score_mean", "train_episodes", "train_return_mean", "wall_s")


class RLSettingsError(DSDBenchError, ValueError):
    """An output directory that holds an RL run with other settings."""


def algo_class(algo: str):
    """SB3's class for ``algo`` (``ppo`` or ``sac``)."""
    if algo not in ALGOS:
        raise UnknownNameError(f"algo: expected one of {list(ALGOS)}, received {algo!r}")
    sb3 = require_sb3()
    return {"ppo": sb3.PPO, "sac": sb3.SAC}[algo]


@dataclasses.dataclass(frozen=True)
class RLConfig:
    """One RL run's settings: the task, the algorithm and action representation, the budgets.

    ``net``: hidden layers of the actor and critic MLPs; ``codec_episodes``: scripted
    demonstrations a codec action space is fitted on (seed 0: every training seed
    sees the same codec); ``hyper``: overrides of :data:`AGENT_DEFAULTS`.
    """

    task: RLTask
    algo: str = "ppo"
    action: str = "raw"
    steps: int = 50_000
    eval_every: int = 10_240
    eval_episodes: int = 10
    eval_seed: int = 1000
    net: tuple = (64, 64)
    codec_episodes: int = 20
    hyper: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.task, RLTask):
            raise ArgumentTypeError(f"task: expected an RLTask, received {type(self.task).__name__}")
        check_action(self.action)
        if self.algo not in ALGOS:
            raise UnknownNameError(f"algo: expected one of {list(ALGOS)}, received {self.algo!r}")
        if self.algo == "sac" and self.action not in CONTINUOUS_ACTIONS:
            raise UnknownNameError(f"action: SAC needs a continuous action space, expected one of "
                                   f"{list(CONTINUOUS_ACTIONS)}, received {self.action!r} (use --algo ppo)")
        for name in ("steps", "eval_every", "eval_episodes", "codec_episodes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ArgumentTypeError(f"{name}: expected a positive integer, received {v!r}")
        unknown = set(self.hyper) - set(AGENT_DEFAULTS[self.algo])
        if unknown:
            raise UnknownNameError(f"hyper: expected keys among {sorted(AGENT_DEFAULTS[self.algo])} for "
                                   f"{self.algo}, received {sorted(unknown)}")
        object.__setattr__(self, "hyper", {**AGENT_DEFAULTS[self.algo], **self.hyper})
        object.__setattr__(self, "net", tuple(int(n) for n in self.net))
        if self.algo == "ppo" and self.eval_every % self.hyper["n_steps"]:
            raise ArgumentTypeError(f"eval_every: expected a multiple of PPO's n_steps ({self.hyper['n_steps']}), "
                                    f"so that evaluations fall between rollouts; received {self.eval_every}")

    def to_json(self) -> dict:
        return {**dataclasses.asdict(self), "task": dataclasses.asdict(self.task), "net": list(self.net)}

    @classmethod
    def from_json(cls, d: dict) -> "RLConfig":
        return cls(**{**d, "task": RLTask(**d["task"]), "net": tuple(d["net"])})


def _checkpoints(seed_dir: Path) -> list[tuple[int, Path]]:
    """``(step, dir)`` of the complete checkpoints of a seed, oldest first."""
    found = []
    for d in (seed_dir / "checkpoints").glob("step_*"):
        try:
            found.append((int(read_agent_config(d)["num_timesteps"]), d))
        except (AgentCheckpointError, KeyError, ValueError):
            continue
    return sorted(found)


def read_curve(path) -> list[dict]:
    """The rows of a ``curve.csv`` (numbers as floats, empty cells as None)."""
    path = Path(path)
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return [{k: (float(v) if v not in ("", None) else None) for k, v in row.items()} for row in csv.DictReader(f)]


def _csv_row(row: dict) -> dict:
    return {k: ("" if row.get(k) is None else row[k]) for k in CURVE_FIELDS}


def _write_curve(path: Path, rows: list[dict]) -> None:
    def write(tmp):
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, CURVE_FIELDS)
            w.writeheader()
            w.writerows(map(_csv_row, rows))

    write_atomic(path, write)


def _evaluate(cfg: RLConfig, ckpt: Path, out: Path) -> dict:
    """Play ``ckpt`` on the task's evaluation episodes through the harness; the curve row's metrics."""
    from dsd_bench.harness.records import read_records
    from dsd_bench.harness.runner import Execution, RunConfig, run

    config = RunConfig(cfg.task.suite, str(ckpt), episodes=cfg.eval_episodes, seed=cfg.eval_seed,
                       tasks=[cfg.task.task])
    summary = run(config, out, resume=True, execution=Execution(progress=False, log=lambda msg: None))
    o = summary["overall"]
    returns = [r["return"] for r in read_records(out / "episodes.jsonl")]
    return {"success_rate": o["success_rate"], "wilson_low": o["wilson_low"], "wilson_high": o["wilson_high"],
            "episodes": o["n"], "return_mean": sum(returns) / len(returns), "dtw_mean": o.get("dtw_mean"),
            "score_mean": o.get("score_mean")}


def _limit_threads() -> None:
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    threadpool_limits(1)


def _codec_for(cfg: RLConfig, latest: Path | None):
    if cfg.action in CONTINUOUS_ACTIONS:
        return None
    if latest is not None:
        from dsd_bench.codecs import codec_from_json

        return codec_from_json(latest / CODEC)
    return fit_task_codec(cfg.action, cfg.task, episodes=cfg.codec_episodes, seed=0)


def train_seed(cfg: RLConfig, seed: int, out, *, progress: bool = True) -> list[dict]:
    """Train (or continue) seed ``seed`` of ``cfg`` in ``out/seed_{seed}``; returns its curve rows.

    One process at a time per seed directory (a second one gets
    :class:`~dsd_bench.errors.DirectoryBusyError`)."""
    from dsd_bench._io import exclusive_directory

    with exclusive_directory(Path(out) / f"seed_{seed}", "seed directory"):
        return _train_seed(cfg, seed, out, progress=progress)


def _train_seed(cfg: RLConfig, seed: int, out, *, progress: bool) -> list[dict]:
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    from tqdm.auto import tqdm

    _limit_threads()
    seed_dir = Path(out) / f"seed_{seed}"
    curve_path = seed_dir / "curve.csv"
    ckpts = _checkpoints(seed_dir)
    latest = ckpts[-1][1] if ckpts else None
    if latest is not None:
        verify_agent_checkpoint(latest)   # its SHA-256, before its pickles are loaded
    codec = _codec_for(cfg, latest)
    monitor = Monitor(make_rl_env(cfg.task, cfg.action, codec=codec))
    seen = [0]   # training episodes finished before the last evaluation
    venv = DummyVecEnv([lambda: monitor])
    Algo = algo_class(cfg.algo)
    if latest is None:
        norm = VecNormalize(venv, norm_obs=True, norm_reward=False)
        model = Algo("MlpPolicy", norm, seed=seed, device="cpu", policy_kwargs={"net_arch": list(cfg.net)},
                     verbose=0, **cfg.hyper)
    else:
        norm = load_normalizer(latest)
        norm.set_venv(venv)
        norm.training = True
        model = Algo.load(str(latest / MODEL), env=norm, device="cpu")
        if (latest / BUFFER).exists():
            model.load_replay_buffer(str(latest / BUFFER))
    rows = [r for r in read_curve(curve_path) if r["steps"] <= model.num_timesteps]
    wall = rows[-1]["wall_s"] if rows else 0.0
    meta = {"run": cfg.to_json(), "seed": seed}

    def checkpoint_and_evaluate(t0: float) -> None:
        nonlocal wall
        step = int(model.num_timesteps)
        ckpt = seed_dir / "checkpoints" / f"step_{step:08d}"
        if not any(s == step for s, _ in _checkpoints(seed_dir)):
            write_agent_checkpoint(ckpt, model, norm, {**meta, "num_timesteps": step}, codec=codec)
        for s, d in _checkpoints(seed_dir)[:-1]:   # keep the latest only (the final one is the latest)
            shutil.rmtree(d)
        if rows and rows[-1]["steps"] == step:
            return
        metrics = _evaluate(cfg, ckpt, seed_dir / "evals" / f"step_{step:08d}")
        returns = monitor.get_episode_rewards()
        episodes, seen[0] = returns[seen[0]:], len(returns)
        wall += time.perf_counter() - t0
        rows.append({"steps": step, **metrics, "train_episodes": len(episodes),
                     "train_return_mean": sum(episodes) / len(episodes) if episodes else None,
                     "wall_s": round(wall, 1)})
        _write_curve(curve_path, rows)

    seed_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    checkpoint_and_evaluate(t0)
    label = f"{cfg.task.suite}:{cfg.task.task} {cfg.algo}/{cfg.action} seed {seed}"
    with tqdm(total=cfg.steps, initial=int(model.num_timesteps), desc=label, unit="step", disable=not progress) as bar:
        while model.num_timesteps < cfg.steps:
            t0 = time.perf_counter()
            before = model.num_timesteps
            model.learn(min(cfg.eval_every, cfg.steps - model.num_timesteps), reset_num_timesteps=False,
                        progress_bar=False)
            bar.update(model.num_timesteps - before)
            checkpoint_and_evaluate(t0)
    venv.close()
    return rows


def check_settings(out: Path, cfg: RLConfig) -> None:
    """Record ``cfg`` in ``out/rl.json``, or refuse an ``out`` that holds a run with other settings."""
    from dsd_bench._io import write_json_atomic

    path = out / "rl.json"
    if path.exists():
        old = json.loads(path.read_text())
        if old != cfg.to_json():
            diff = sorted(k for k in set(old) | set(cfg.to_json()) if old.get(k) != cfg.to_json().get(k))
            raise RLSettingsError(f"--out {str(out)!r}: holds an RL run with other settings ({', '.join(diff)} "
                                  f"differ: {[old.get(k) for k in diff]} there, {[cfg.to_json().get(k) for k in diff]} "
                                  "here); expected the same settings to resume, or a new --out")
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, cfg.to_json())


def run_rl(cfg: RLConfig, seeds: int, out, *, progress: bool = True) -> dict:
    """Train seeds ``0..seeds-1`` of ``cfg`` in ``out`` (resuming what is there); write the curves.

    Returns ``{"curves": {seed: rows}, "final": {seed: last row}}``.
    """
    from dsd_bench.baselines.rl.plots import plot_curves

    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ArgumentTypeError(f"seeds: expected a positive integer, received {seeds!r}")
    out = Path(out)
    check_settings(out, cfg)
    curves = {s: train_seed(cfg, s, out, progress=progress) for s in range(seeds)}
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ("seed",) + CURVE_FIELDS)
        w.writeheader()
        for s, rows in curves.items():
            w.writerows({"seed": s, **_csv_row(r)} for r in rows)
    plot_curves({f"{cfg.algo}/{cfg.action}": curves}, out / "curves.png",
                title=f"{cfg.task.suite} task {cfg.task.task}")
    return {"curves": curves, "final": {s: rows[-1] for s, rows in curves.items()}}
