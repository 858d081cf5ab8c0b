"""Benchmark suites the harness knows: env id, tasks, scripted policy and per-episode scoring.

>>> from dsd_bench.eval.suites import get_suite, SUITES
>>> suite = get_suite("lighttrack")
>>> suite.env_id, suite.tasks
('DSD/LightTrack-v0', ('trace the triangle with the light and return to the start',))
"""

from __future__ import annotations

import importlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsd_bench.errors import UnknownNameError

__all__ = ["Suite", "SUITES", "get_suite", "cache_dir", "LightTrackScorer"]


def cache_dir() -> Path:
    """Where generated reference data is cached: ``$DSD_BENCH_CACHE`` or ``~/.cache/dsd-bench``."""
    return Path(os.environ.get("DSD_BENCH_CACHE", Path.home() / ".cache" / "dsd-bench"))


def _import(ref: str):
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)


@dataclass(frozen=True)
class Suite:
    """One suite: ``tasks[task_id]`` is a task's instruction; ``task_kwargs[task_id]`` its env kwargs.

    ``env_kwargs`` apply to every task; policies that need other observations
    (images) override them through their ``env_overrides`` attribute.
    """

    name: str
    env_id: str
    tasks: tuple[str, ...]
    task_kwargs: tuple[dict, ...]
    default_episodes: int
    scripted: str
    scorer: str | None = None
    env_kwargs: dict = field(default_factory=dict)
    init_states: int = 0
    """> 0: episode ``e`` resets with ``options={"init_state": e % init_states}`` (fixed configurations, as in
    SimplerEnv); 0: the env draws its initial state from the episode seed"""

    def reset_options(self, episode: int) -> dict | None:
        return {"init_state": episode % self.init_states} if self.init_states else None

    def make_env(self, task_id: int, **overrides):
        import gymnasium as gym

        import dsd_bench  # noqa: F401  (registers the env ids)

        self.check_task(task_id)
        return gym.make(self.env_id, **{**self.env_kwargs, **self.task_kwargs[task_id], **overrides})

    def check_task(self, task_id: int) -> None:
        if not 0 <= task_id < len(self.tasks):
            raise UnknownNameError(f"task_id: expected 0..{len(self.tasks) - 1} for suite {self.name!r}, "
                                   f"received {task_id}")

    def make_scripted_policy(self):
        return _import(self.scripted)()

    def make_scorer(self, task_id: int):
        return None if self.scorer is None else _import(self.scorer)(**self.task_kwargs[task_id])


class LightTrackScorer:
    """DTW and Score of an executed image-plane path against the demos' mean path.

    The reference and ``d_demo`` come from 50 scripted demos (5 speeds x 10
    repetitions, seed 0), generated once and cached in :func:`cache_dir`.
    """

    def __init__(self, shape: str = "triangle", n_speeds: int = 5, reps: int = 10, seed: int = 0):
        from dsd_bench import __version__

        self.shape = shape
        self._key = dict(shape=shape, n_speeds=n_speeds, reps=reps, seed=seed, version=__version__)
        self._reference = None
        self.d_demo = None

    def _load(self) -> None:
        from dsd_bench._io import write_json_atomic
        from dsd_bench.metrics.path import demo_distance, reference_path

        k = self._key
        path = cache_dir() / f"lighttrack-reference-{k['shape']}-{k['n_speeds']}x{k['reps']}-s{k['seed']}-v{k['version']}.json"
        if path.exists():
            data = json.loads(path.read_text())
        else:
            from dsd_bench.demos.lighttrack import generate_demos

            demos = generate_demos(k["shape"], k["n_speeds"], k["reps"], k["seed"], progress=False)
            pixels = [d.marker_pixel for d in demos]
            data = {**k, "reference": reference_path(pixels).tolist(), "d_demo": float(demo_distance(pixels)),
                    "demo_success": float(np.mean([d.success for d in demos]))}
            write_json_atomic(path, data)
        self._reference = np.asarray(data["reference"])
        self.d_demo = float(data["d_demo"])

    @property
    def reference(self) -> np.ndarray:
        if self._reference is None:
            self._load()
        return self._reference

    def __call__(self, info: dict) -> dict:
        """``{"dtw", "score", "path"}`` from the final step's ``info`` (``marker_path_pixels``)."""
        from dsd_bench.metrics.path import path_distance, score

        pixels = np.asarray(info["marker_path_pixels"], float)
        ref = self.reference
        try:
            d = float(path_distance(pixels, ref))
        except ValueError:  # a path with < 2 distinct points (the arm never moved) has no shape
            d = float("nan")
        s = float(score(d, self.d_demo)) if np.isfinite(d) else 0.0
        return {"dtw": d if np.isfinite(d) else None, "score": s, "path": np.round(pixels, 3).tolist()}


_LIGHTTRACK_TASK = "trace the triangle with the light and return to the start"

SUITES: dict[str, Suite] = {
    "lighttrack": Suite(
        name="lighttrack", env_id="DSD/LightTrack-v0", tasks=(_LIGHTTRACK_TASK,),
        task_kwargs=({"shape": "triangle"},), default_episodes=10,
        scripted="dsd_bench.baselines.scripted:LightTrackScriptedPolicy",
        scorer="dsd_bench.eval.suites:LightTrackScorer",
        env_kwargs={"obs_mode": "state"}),  # image policies ask for images through their env_overrides
}


def _libero_suites() -> dict[str, Suite]:
    """``libero-{spatial,object,goal,long}``: 10 tasks each (DSD/LIBERO-*-v0); each episode's seed picks one
    of the task's 50 fixed initial states."""
    from dsd_bench.envs.libero_tasks import suites  # plain data, no mujoco

    return {f"libero-{name}": Suite(
        name=f"libero-{name}", env_id=f"DSD/LIBERO-{name.capitalize()}-v0", tasks=tasks,
        task_kwargs=tuple({"task_id": i} for i in range(len(tasks))), default_episodes=50,
        scripted=f"dsd_bench.baselines.libero_scripted:Libero{name.capitalize()}ScriptedPolicy",
        env_kwargs={"obs_mode": "state"}) for name, tasks in suites().items()}


SUITES.update(_libero_suites())


def _bridge_suite() -> Suite:
    """``bridge``: DSD/Bridge-v0's 4 SimplerEnv-like tasks; episode ``e`` starts in configuration ``e % 25``."""
    from dsd_bench.envs.bridge_tasks import BRIDGE_TASKS, N_INIT_STATES  # plain data, no mujoco

    return Suite(name="bridge", env_id="DSD/Bridge-v0", tasks=tuple(t.instruction for t in BRIDGE_TASKS),
                 task_kwargs=tuple({"task_id": i} for i in range(len(BRIDGE_TASKS))),
                 default_episodes=N_INIT_STATES, init_states=N_INIT_STATES,
                 scripted="dsd_bench.baselines.bridge_scripted:BridgeScriptedPolicy", env_kwargs={"obs_mode": "state"})


SUITES["bridge"] = _bridge_suite()


def get_suite(name: str) -> Suite:
    """The suite called ``name`` (case-insensitive), or an error listing the known ones."""
    key = name.lower()
    if key not in SUITES:
        raise UnknownNameError(f"suite: expected one of {sorted(SUITES)}, received {name!r}")
    return SUITES[key]
