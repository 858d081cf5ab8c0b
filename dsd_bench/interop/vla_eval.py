"""dsd-bench's suites as vla-eval benchmarks, on vla-eval's own ``StepBenchmark`` ABC.

vla-eval (allenai/vla-evaluation-harness, PyPI ``vla-eval``) names each benchmark of a YAML config by import
string; these are dsd-bench's (``pip install 'dsd-bench[vla-eval]'``, configs in ``examples/vla-eval/``):

* ``dsd_bench.interop.vla_eval:LightTrackBenchmark``: LightTrack, its episode result carrying the DTW and Score
  (whole path and first lap, as ``dsd-bench run`` records them), aggregated as means;
* ``dsd_bench.interop.vla_eval:LIBEROStyleBenchmark`` with ``params: {suite: spatial | object | goal | long}``;
* ``dsd_bench.interop.vla_eval:BridgeBenchmark``: the four SimplerEnv-like Bridge tasks;
* ``dsd_bench.interop.vla_eval:SuiteBenchmark`` with ``params: {suite: NAME}``: any registered suite (plugins).

Each takes the suite's tasks (``name`` the instruction, ``task_id``), its fixed initial states and its success
rule, and plays episode ``episode_idx`` of a task exactly as ``dsd-bench run --seed SEED`` plays it: the seed
``episode_seeds(seed, task_id, n)[episode_idx]``, the initial state ``episode_idx % init_states``, the env's own
step limit (``get_metadata()["max_steps"]``), the action clipped to the env's box, success and the scorer's
metrics from the final step. ``reset`` writes the episode's ``seed``, ``init_state`` and action bounds into the
task dict, which vla-eval's runner sends in ``EPISODE_START``: the bridge model server
(:mod:`~dsd_bench.interop.vla_eval_server`) resets the dsd-bench policy with them.

Observations are vla-eval's convention (``task_description``, ``images`` by camera, ``state``) plus
``dsd_bench``: the env's other observation keys as they are (``instruction``, ``objects``, ...), so that a
dsd-bench policy behind the bridge sees what it sees in ``dsd-bench run``. Actions are one ``(D,)`` action per
observation under ``"actions"`` (a ``(1, D)`` chunk is accepted; longer chunks are the model server's to
buffer). ``get_action_spec`` maps the suite's :class:`~dsd_bench.actions.spec.ActionSpec` onto vla-eval's
``DimSpec`` formats (:func:`dimspecs`), so vla-eval's own spec check compares it with a model server's.

>>> bench = LIBEROStyleBenchmark(suite="goal", env_options={"max_steps": 5})
>>> tasks = bench.get_tasks()
>>> len(tasks), tasks[1]["name"], bench.get_metadata()["max_steps"]
(10, 'put the bowl on the stove', 5)
>>> sorted(bench.get_action_spec()), bench.get_action_spec()["rotation"].format
(['gripper', 'position', 'rotation'], 'euler_xyz')
>>> bench.cleanup()
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from dsd_bench.errors import MissingDependencyError, ShapeError, UnknownNameError

try:
    from vla_eval.benchmarks.base import StepBenchmark, StepResult
    from vla_eval.specs import GRIPPER_CLOSE_01, GRIPPER_CLOSE_NEG, GRIPPER_CLOSE_POS, IMAGE_RGB, LANGUAGE, DimSpec
except ImportError as _exc:   # the extra is missing: say which one
    raise MissingDependencyError.needs("dsd_bench.interop.vla_eval", "vla-eval", "vla-eval", detail=str(_exc)) \
        from None

__all__ = ["SuiteBenchmark", "LightTrackBenchmark", "LIBEROStyleBenchmark", "BridgeBenchmark", "dimspecs",
           "OBSERVATION_KEY", "LIBERO_STYLE_SUITES", "benchmark_name"]

OBSERVATION_KEY = "dsd_bench"
"""the observation key holding the env's own non-image observation (what a dsd-bench policy reads)"""
LIBERO_STYLE_SUITES = ("spatial", "object", "goal", "long")
_ROTATIONS = {"rpy": "euler_xyz", "rotvec": "axis_angle", "rpy-intrinsic": "euler_XYZ_intrinsic"}
_GRIPPERS = {(-1.0, 1.0): GRIPPER_CLOSE_POS, (1.0, -1.0): GRIPPER_CLOSE_NEG, (0.0, 1.0): GRIPPER_CLOSE_01}


def benchmark_name(suite: str) -> str:
    """The benchmark name of a suite in the committed configs and in ``dsd-bench export --format vla-eval``.

    >>> benchmark_name("libero-spatial")
    'dsd-bench-libero-spatial'
    """
    return f"dsd-bench-{suite}"


def dimspecs(spec) -> dict[str, DimSpec]:
    """vla-eval ``DimSpec``s of an :class:`~dsd_bench.actions.spec.ActionSpec`: ``position`` (``delta_xyz`` or
    ``absolute_xyz``), ``rotation`` (``euler_xyz`` for RPY, ``axis_angle`` for a rotation vector) and ``gripper``
    (``binary_close_positive`` for ``(-1, 1)``, ...); undeclared or absent parts are left out.

    >>> from dsd_bench.actions.spec import ActionSpec
    >>> {k: v.format for k, v in dimspecs(ActionSpec(mode="delta", rotation="rotvec", gripper=(1, 0))).items()}
    {'position': 'delta_xyz', 'rotation': 'axis_angle', 'gripper': 'open_1_closed_0'}
    """
    out = {}
    if spec.mode is not None:
        out["position"] = DimSpec("position", 3, f"{spec.mode}_xyz", description=f"{spec.position_unit} m per unit")
    if spec.rotation not in (None, "none"):
        out["rotation"] = DimSpec("rotation", 3, _ROTATIONS[spec.rotation],
                                  description=f"{spec.rotation_unit} rad per unit")
    if isinstance(spec.gripper, tuple):
        out["gripper"] = _GRIPPERS.get(spec.gripper) or DimSpec(
            "gripper", 1, "open_{:g}_closed_{:g}".format(*spec.gripper), tuple(sorted(spec.gripper)))
    return out


def _is_image(value) -> bool:
    return isinstance(value, np.ndarray) and value.dtype == np.uint8 and value.ndim == 3 and value.shape[-1] == 3


class SuiteBenchmark(StepBenchmark):
    """A registered dsd-bench suite as a vla-eval benchmark (see the module docstring).

    ``suite``: its name; ``seed``: the run seed (as ``dsd-bench run --seed``); ``env_options``: ``gym.make``
    keywords of every env (``max_steps``, ``obs_mode``: ``"image"`` sends camera frames; as ``--env-option``).
    """

    #: dsd-bench's envs render headless on their own (``MUJOCO_GL``, default ``egl``, Mesa's software renderer
    #: where there is no GPU), so either backend runs with nothing to configure
    render_backends = frozenset({"gpu", "cpu"})
    SUITE: ClassVar[str | None] = None

    @classmethod
    def configure_render(cls, mode: str) -> dict[str, str]:
        return {}

    def __init__(self, suite: str | None = None, seed: int = 0, env_options: dict | None = None) -> None:
        from dsd_bench.harness.config import RunConfig
        from dsd_bench.suites.suite import get_suite

        super().__init__()
        name = self.SUITE if suite is None else suite
        if name is None:
            raise UnknownNameError(f"{type(self).__name__}: suite: expected a registered dsd-bench suite, received "
                                   "None")
        self.suite = get_suite(name)
        # the same checks as `dsd-bench run`: a seed >= 0, JSON env options
        config = RunConfig(self.suite.name, "scripted", seed=seed, env_options=dict(env_options or {}))
        self.seed, self.env_options = config.seed, config.env_options
        self._envs: dict[int, Any] = {}
        self._scorers: dict[int, Any] = {}
        self._terminated = False

    # --- vla-eval's data -------------------------------------------------------------------------------------

    def get_tasks(self) -> list[dict]:
        return [{"name": text, "suite": self.suite.name, "task_id": i} for i, text in enumerate(self.suite.tasks)]

    def _env(self, task_id: int):
        if task_id not in self._envs:
            self._envs[task_id] = self.suite.make_env(task_id, **self.env_options)
        return self._envs[task_id]

    def get_metadata(self) -> dict[str, Any]:
        env = self._env(0)
        return {"max_steps": int(getattr(env.unwrapped, "max_steps", 300)), "suite": self.suite.name,
                "env_id": self.suite.env_id, "seed": self.seed,
                "max_episodes_per_task": self.suite.init_states or None,
                "action_spec": self.suite.action_spec.to_dict()}

    def get_metric_keys(self) -> dict[str, str]:
        from dsd_bench.suites.suite import LightTrackScorer, load_ref

        keys = {"success": "mean"}
        scorer = None if self.suite.scorer is None else load_ref(self.suite.scorer)
        if isinstance(scorer, type) and issubclass(scorer, LightTrackScorer):
            keys.update(dict.fromkeys(("dtw", "score", "first_lap_dtw", "first_lap_score"), "mean"))
        return keys

    def get_action_spec(self) -> dict[str, DimSpec]:
        return dimspecs(self.suite.action_spec)

    def get_observation_spec(self) -> dict[str, DimSpec]:
        spec = {"language": LANGUAGE, "state": DimSpec("state", 0, "dsd_bench_observation")}
        space = self._env(0).observation_space
        for key, sub in getattr(space, "spaces", {}).items():
            if getattr(sub, "dtype", None) == np.uint8 and len(getattr(sub, "shape", ())) == 3:
                spec[key] = IMAGE_RGB
        return spec

    # --- one episode ---------------------------------------------------------------------------------------

    def reset(self, task: dict) -> Any:
        from dsd_bench.harness.runner import episode_seeds

        task_id, episode = int(task["task_id"]), int(task.get("episode_idx", 0))
        self.suite.check_task(task_id)
        env = self._env(task_id)
        seed = episode_seeds(self.seed, task_id, episode + 1)[episode]
        options = self.suite.reset_options(episode)
        space = env.action_space
        # read by the bridge model server from EPISODE_START (vla-eval's runner sends the task after this reset)
        task.update(seed=seed, action_dim=int(space.shape[0]), action_low=np.asarray(space.low, float).tolist(),
                    action_high=np.asarray(space.high, float).tolist(),
                    **({"init_state": options["init_state"]} if options else {}))
        self._terminated, self._return = False, 0.0
        obs, _ = env.reset(seed=seed, options=options)
        return obs

    def step(self, action: dict) -> StepResult:
        env = self._env(int(self._task["task_id"]))
        space = env.action_space
        raw = action.get("actions", action.get("action")) if isinstance(action, dict) else None
        a = np.asarray(raw, dtype=np.float64) if raw is not None else np.empty(0)
        if a.ndim == 2 and a.shape[0] == 1:
            a = a[0]
        if a.shape != space.shape:
            raise ShapeError(f"{type(self).__name__}: expected one action of shape {space.shape} under 'actions' "
                             f"(one per observation: the model server buffers longer chunks), received "
                             f"{None if raw is None else a.shape}")
        obs, reward, terminated, truncated, info = env.step(np.clip(a, space.low, space.high))
        self._terminated, self._return = bool(terminated), self._return + float(reward)
        self._recorder.record_step(reward=float(reward), action=a.tolist())
        return StepResult(obs=obs, reward=float(reward), done=bool(terminated or truncated), info=info)

    def make_obs(self, raw_obs: Any, task: dict) -> dict:
        if not isinstance(raw_obs, dict):
            return {"task_description": task["name"], "images": {}, OBSERVATION_KEY: {"__observation__": raw_obs}}
        images = {k: v for k, v in raw_obs.items() if _is_image(v)}
        rest = {k: v for k, v in raw_obs.items() if k not in images}
        out = {"task_description": task["name"], "images": images, OBSERVATION_KEY: rest}
        if "state" in rest:
            out["state"] = rest["state"]
        return out

    def get_step_result(self, step_result: StepResult) -> dict:
        from dsd_bench.harness.workers import _termination

        task_id = int(self._task["task_id"])
        success, why = _termination(self._terminated, step_result.info)
        if task_id not in self._scorers:
            self._scorers[task_id] = self.suite.make_scorer(task_id)
        scorer = self._scorers[task_id]
        extra = scorer(step_result.info) if scorer is not None else {}
        numbers = {k: v for k, v in extra.items() if v is None or isinstance(v, (bool, int, float, str))}
        return {"success": success, "termination": why, "return": self._return, "seed": self._task.get("seed"),
                **numbers}

    def cleanup(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


class LightTrackBenchmark(SuiteBenchmark):
    """dsd-bench's LightTrack (one task: trace the triangle), its DTW and Score in every episode result."""

    SUITE = "lighttrack"

    def __init__(self, seed: int = 0, env_options: dict | None = None) -> None:
        super().__init__(None, seed=seed, env_options=env_options)


class LIBEROStyleBenchmark(SuiteBenchmark):
    """dsd-bench's LIBERO-style suites: ``suite`` one of :data:`LIBERO_STYLE_SUITES` (or ``"libero-goal"``, ...).

    >>> LIBEROStyleBenchmark(suite="kitchen")
    Traceback (most recent call last):
    ...
    dsd_bench.errors.UnknownNameError: LIBEROStyleBenchmark: suite: expected one of ['spatial', 'object', 'goal', 'long'], received 'kitchen'
    """

    def __init__(self, suite: str = "spatial", seed: int = 0, env_options: dict | None = None) -> None:
        short = suite[len("libero-"):] if isinstance(suite, str) and suite.startswith("libero-") else suite
        if short not in LIBERO_STYLE_SUITES:
            raise UnknownNameError(f"LIBEROStyleBenchmark: suite: expected one of {list(LIBERO_STYLE_SUITES)}, "
                                   f"received {suite!r}")
        super().__init__(f"libero-{short}", seed=seed, env_options=env_options)


class BridgeBenchmark(SuiteBenchmark):
    """dsd-bench's Bridge-like suite: the four SimplerEnv Bridge tasks, episode ``e`` in configuration ``e % 25``."""

    SUITE = "bridge"

    def __init__(self, seed: int = 0, env_options: dict | None = None) -> None:
        super().__init__(None, seed=seed, env_options=env_options)
