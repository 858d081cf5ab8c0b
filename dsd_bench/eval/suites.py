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


#: the package's folders and modules whose code makes the LightTrack reference (its cache key)
REFERENCE_SOURCES = ("actions", "envs", "experts", "demos", "metrics", "_exact.py")


class LightTrackScorer:
    """DTW and Score of an executed image-plane path against the demos' mean path, in full and for the first lap.

    The reference and ``d_demo`` come from 50 scripted demos (5 speeds x 10
    repetitions, seed 0), generated once and cached in :func:`cache_dir` (keyed by the source
    of the code that makes them, :data:`REFERENCE_SOURCES`), with the
    reference's lap length in pixels (:attr:`lap_length_px`: the reference path's
    arc length, which is in units of the demos' bounding-box span, times the demos'
    mean span in pixels) and the demos' :attr:`pixels_per_metre`.

    The *first lap* of an episode (:func:`~dsd_bench.metrics.path.first_lap`) is its
    image-plane path cut at the marker's first return to the start by the paper's
    rule (the env's ``termination="paper"`` test: within ``return_radius`` of the
    start, below it, after having been ``leave_distance`` away; radii converted to
    pixels with the episode's ``pixels_per_metre``), or at one reference lap of arc
    length, whichever comes first; ``first_lap_dtw`` is its
    :func:`~dsd_bench.metrics.path.path_distance` to the same reference.
    """

    _CACHE_KEYS = ("reference", "d_demo", "lap_length_px", "pixels_per_metre")

    def __init__(self, shape: str = "triangle", n_speeds: int = 5, reps: int = 10, seed: int = 0):
        from dsd_bench import __version__
        from dsd_bench.provenance import source_fingerprint

        self.shape = shape
        # the cache is keyed by the code that generates the reference, not only the version: a cache written by
        # an earlier checkout of the same version (another controller, another demo grid) is never read
        self._key = dict(shape=shape, n_speeds=n_speeds, reps=reps, seed=seed, version=__version__,
                         code=source_fingerprint(*REFERENCE_SOURCES))
        self._reference = None
        self._d_demo = self._lap_length_px = self._pixels_per_metre = None

    def _load(self) -> None:
        from dsd_bench._io import write_json_atomic
        from dsd_bench.metrics.path import demo_distance, reference_path

        k = self._key
        path = cache_dir() / (f"lighttrack-reference-{k['shape']}-{k['n_speeds']}x{k['reps']}-s{k['seed']}-v{k['version']}"
                              f"-{k['code']}.json")
        data = json.loads(path.read_text()) if path.exists() else {}
        if not all(key in data for key in self._CACHE_KEYS):  # absent, or written before the lap length was kept
            import gymnasium as gym

            from dsd_bench.demos.lighttrack import generate_demos

            env = gym.make("DSD/LightTrack-v0", shape=k["shape"], obs_mode="state")  # as generate_demos makes it
            try:
                demos = generate_demos(k["shape"], k["n_speeds"], k["reps"], k["seed"], progress=False, env=env)
                ppm = env.unwrapped.pixels_per_metre
            finally:
                env.close()
            pixels = [d.marker_pixel for d in demos]
            reference = reference_path(pixels)
            span = float(np.mean([np.ptp(p, axis=0).max() for p in pixels]))
            lap = float(np.sqrt((np.diff(reference, axis=0) ** 2).sum(axis=1)).sum()) * span
            data = {**k, "reference": reference.tolist(), "d_demo": float(demo_distance(pixels)),
                    "demo_success": float(np.mean([d.success for d in demos])), "lap_length_px": lap,
                    "pixels_per_metre": float(ppm)}
            write_json_atomic(path, data)
        self._reference = np.asarray(data["reference"])
        self._d_demo = float(data["d_demo"])
        self._lap_length_px = float(data["lap_length_px"])
        self._pixels_per_metre = float(data["pixels_per_metre"])

    @property
    def reference(self) -> np.ndarray:
        """The demos' mean path, normalized (``(256, 2)``); generated and cached on first use, as the others."""
        if self._reference is None:
            self._load()
        return self._reference

    @property
    def d_demo(self) -> float:
        """The demos' own spread ``d_demo`` (:func:`~dsd_bench.metrics.path.demo_distance`)."""
        self.reference
        return self._d_demo

    @property
    def lap_length_px(self) -> float:
        """One reference lap of arc length in pixels of the demos' images (128 x 128)."""
        self.reference
        return self._lap_length_px

    @property
    def pixels_per_metre(self) -> float:
        """The demos' image scale (``LightTrackEnv.pixels_per_metre`` at 128 x 128)."""
        self.reference
        return self._pixels_per_metre

    def first_lap(self, info: dict) -> np.ndarray:
        """The first lap of the episode whose final step's ``info`` this is, in its image's pixels."""
        from dsd_bench.metrics.path import first_lap

        ppm = float(info.get("pixels_per_metre", self.pixels_per_metre))
        return first_lap(np.asarray(info["marker_path_pixels"], float),
                         start_radius=float(info.get("return_radius", 0.025)) * ppm,
                         lap_length=self.lap_length_px * ppm / self.pixels_per_metre,
                         leave_radius=float(info.get("leave_distance", 0.10)) * ppm,
                         down=(0.0, 1.0))  # image rows grow downwards: "below the start" is v > v_start

    def _distance(self, pixels) -> float | None:
        from dsd_bench.metrics.path import path_distance

        try:
            d = float(path_distance(pixels, self.reference))
        except ValueError:  # a path with < 2 distinct points (the arm never moved) has no shape
            return None
        return d if np.isfinite(d) else None

    def __call__(self, info: dict) -> dict:
        """``{"dtw", "score", "first_lap_dtw", "first_lap_score", "termination_rule", "path"}`` from the final
        step's ``info`` (``marker_path_pixels``; ``pixels_per_metre``, ``return_radius``, ``leave_distance`` and
        ``termination_rule`` as the env reports them, defaults where absent). A DTW that is undefined (a path
        without two distinct points) is ``None`` and scores 0."""
        from dsd_bench.metrics.path import score

        pixels = np.asarray(info["marker_path_pixels"], float)
        d = self._distance(pixels)
        d_lap = self._distance(self.first_lap(info))
        return {"dtw": d, "score": 0.0 if d is None else float(score(d, self.d_demo)),
                "first_lap_dtw": d_lap, "first_lap_score": 0.0 if d_lap is None else float(score(d_lap, self.d_demo)),
                "termination_rule": info.get("termination_rule"), "path": np.round(pixels, 3).tolist()}


_LIGHTTRACK_TASK = "trace the triangle with the light and return to the start"

SUITES: dict[str, Suite] = {
    "lighttrack": Suite(
        name="lighttrack", env_id="DSD/LightTrack-v0", tasks=(_LIGHTTRACK_TASK,),
        task_kwargs=({"shape": "triangle"},), default_episodes=10,
        scripted="dsd_bench.experts.lighttrack:LightTrackScriptedPolicy",
        scorer="dsd_bench.eval.suites:LightTrackScorer",
        env_kwargs={"obs_mode": "state"}),  # image policies ask for images through their env_overrides
}


def _libero_suites() -> dict[str, Suite]:
    """``libero-{spatial,object,goal,long}``: 10 tasks each (DSD/LIBERO-{Spatial,Object,Goal}-v0 and
    DSD/LIBERO-Long-v1, LIBERO-10); episode ``e`` of a task starts from its fixed initial state ``e % 50``, as
    LIBERO's evaluation walks its 50 initial states in order."""
    from dsd_bench.envs.libero_tasks import N_INIT_STATES, SUITE_ENV_IDS, suites  # plain data, no mujoco

    return {f"libero-{name}": Suite(
        name=f"libero-{name}", env_id=SUITE_ENV_IDS[name], tasks=tasks,
        task_kwargs=tuple({"task_id": i} for i in range(len(tasks))), default_episodes=50,
        scripted=f"dsd_bench.experts.libero:Libero{name.capitalize()}ScriptedPolicy",
        env_kwargs={"obs_mode": "state"}, init_states=N_INIT_STATES) for name, tasks in suites().items()}


SUITES.update(_libero_suites())


def _bridge_suite() -> Suite:
    """``bridge``: DSD/Bridge-v0's 4 SimplerEnv-like tasks; episode ``e`` starts in configuration ``e % 25``."""
    from dsd_bench.envs.bridge_tasks import BRIDGE_TASKS, N_INIT_STATES  # plain data, no mujoco

    return Suite(name="bridge", env_id="DSD/Bridge-v0", tasks=tuple(t.instruction for t in BRIDGE_TASKS),
                 task_kwargs=tuple({"task_id": i} for i in range(len(BRIDGE_TASKS))),
                 default_episodes=N_INIT_STATES, init_states=N_INIT_STATES,
                 scripted="dsd_bench.experts.bridge:BridgeScriptedPolicy", env_kwargs={"obs_mode": "state"})


SUITES["bridge"] = _bridge_suite()


def _libero_real_suites() -> dict[str, Suite]:
    """``libero-real-{spatial,object,goal,10,90}``: the real LIBERO benchmark (``dsd-bench[libero]``, in its own
    environment) through DSD/LIBERO-Real-v0; episode ``e`` of a task starts from its official initial state
    ``e % 50``; no scripted expert (``--policy scripted`` is refused)."""
    from dsd_bench.envs.libero_real_tasks import N_INIT_STATES, REAL_TASKS, real_instructions  # plain data

    return {f"libero-real-{name}": Suite(
        name=f"libero-real-{name}", env_id="DSD/LIBERO-Real-v0", tasks=real_instructions(name),
        task_kwargs=tuple({"task_id": i} for i in range(len(tasks))), default_episodes=N_INIT_STATES,
        scripted="dsd_bench.wrappers.libero_real:no_scripted_expert",
        scorer="dsd_bench.wrappers.libero_real:LiberoRealScorer", env_kwargs={"suite": name, "obs_mode": "state"},
        init_states=N_INIT_STATES) for name, tasks in REAL_TASKS.items()}


SUITES.update(_libero_real_suites())


def get_suite(name: str) -> Suite:
    """The suite called ``name`` (case-insensitive), or an error listing the known ones."""
    key = name.lower()
    if key not in SUITES:
        raise UnknownNameError(f"suite: expected one of {sorted(SUITES)}, received {name!r}")
    return SUITES[key]
