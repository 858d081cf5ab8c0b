"""``DSD/LIBERO-Real-v0``: the real LIBERO benchmark behind Gymnasium, with the action adapter the wrappers use.

The env (:class:`LiberoRealEnv`) wraps LIBERO's own simulator (``libero`` 0.1.1 on
robosuite 1.4: ``dsd-bench[libero]``, in a virtual environment of its own) and
plays the benchmark's evaluation protocol, as OpenVLA's ``run_libero_eval.py`` and
openpi's ``examples/libero/main.py`` do: the task's BDDL file, one of its 50
official initial states, 10 no-op settle steps, a per-suite step limit, success
from LIBERO's own goal predicate. The suites ``libero-real-{spatial,object,goal,10,90}``
of :mod:`dsd_bench.suites.suite` run it (data: :mod:`dsd_bench.envs.libero_real_tasks`).

:func:`libero_adapter` describes LIBERO's action for
:class:`~dsd_bench.wrappers.DSDActionWrapper` and
:class:`~dsd_bench.wrappers.TokenizedActionWrapper` (the env carries it as
``action_adapter``, which :func:`~dsd_bench.wrappers.adapters.adapter_for` finds):

>>> import numpy as np
>>> a = libero_adapter()
>>> a.name, a.layout.rotation
('libero-osc-pose', 'rotvec')
>>> a.to_native(np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.25, 1.0])).tolist()   # 1 cm up, 0.25 rad about z, close
[0.0, 0.0, 0.2, 0.0, 0.0, 0.5, 1.0]
"""

from __future__ import annotations

import contextlib
import io
import numbers
import string
from typing import NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dsd_bench.actions import ActionLayout
from dsd_bench.actions.adapter import ActionAdapter
from dsd_bench.errors import (AdapterError, ArgumentTypeError, NonFiniteError, OutOfRangeError, ShapeError,
                              UnknownNameError, UsageError)
from dsd_bench.wrappers.libero_config import LiberoNotInstalledError, import_libero, libero_versions

__all__ = ["LiberoRealEnv", "libero_adapter", "LiberoRealScorer", "no_scripted_expert", "benchmark_label",
           "RealSuite", "REAL_SUITES", "SETTLE_STEPS", "NOOP_ACTION", "OSC_POSE_OUTPUT_MAX", "CAMERAS",
           "LiberoNotInstalledError"]


class RealSuite(NamedTuple):
    """One real LIBERO suite: LIBERO's name for it, its policy-step limit and its number of tasks."""

    libero_name: str
    max_steps: int
    n_tasks: int


#: the suite (``libero-real-<name>``) -> LIBERO's name, step limit, tasks. The step limits are those of OpenVLA's
#: ``experiments/robot/libero/run_libero_eval.py`` and openpi's ``examples/libero/main.py`` ("longest training
#: demo has 193 / 254 / 270 / 505 / 373 steps").
REAL_SUITES: dict[str, RealSuite] = {
    "spatial": RealSuite("libero_spatial", 220, 10),
    "object": RealSuite("libero_object", 280, 10),
    "goal": RealSuite("libero_goal", 300, 10),
    "10": RealSuite("libero_10", 520, 10),
    "90": RealSuite("libero_90", 400, 90),
}
SETTLE_STEPS = 10
"""no-op steps after each reset, before the policy's first (not counted in the step limit): OpenVLA's and openpi's
``num_steps_wait`` ("for objects to stabilize in sim")"""
NOOP_ACTION = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0)
"""the settle steps' action (their ``LIBERO_DUMMY_ACTION``): zero OSC_POSE delta, gripper open"""

OSC_POSE_OUTPUT_MAX = (0.05, 0.05, 0.05, 0.5, 0.5, 0.5)
"""robosuite 1.4's OSC_POSE ``output_max`` (``input_max`` 1): m and rad per unit of LIBERO's action"""
CAMERAS = {"agentview": "agentview", "wrist": "robot0_eye_in_hand"}
"""observation key -> LIBERO camera"""
_CHARSET = string.ascii_letters + string.digits + " ',-."


def libero_adapter(output_max=OSC_POSE_OUTPUT_MAX) -> ActionAdapter:
    """LIBERO's 7-D action: robosuite OSC_POSE deltas in ``[-1, 1]`` and the gripper, -1 open / +1 close.

    ``native = raw / output_max`` on ``(dx, dy, dz)`` (m, world frame) and on the
    rotation vector ``(rx, ry, rz)`` (rad, world frame: robosuite turns it into a
    quaternion with ``axisangle2quat`` and pre-multiplies the current orientation);
    the gripper passes as it is, LIBERO's convention being dsd-bench's.
    """
    out = [float(x) for x in np.asarray(output_max, float).reshape(-1)]
    if len(out) != 6:
        raise AdapterError(f"output_max: expected 6 values (3 m, 3 rad), received {out}")
    return ActionAdapter.linear("libero-osc-pose", ActionLayout(rotation="rotvec"), units=out + [1.0])


def benchmark_label(versions: dict | None = None) -> str:
    """What the records call the simulator: ``"real LIBERO (libero 0.1.1, robosuite 1.4.0)"``.

    >>> benchmark_label({"libero": "0.1.1", "robosuite": "1.4.0"})
    'real LIBERO (libero 0.1.1, robosuite 1.4.0)'
    """
    v = libero_versions() if versions is None else versions
    return f"real LIBERO (libero {v.get('libero')}, robosuite {v.get('robosuite')})"


def _quat_to_rotvec(q) -> np.ndarray:
    """robosuite's ``quat2axisangle`` of an ``(x, y, z, w)`` quaternion, as openpi computes LIBERO's state.

    No sign flip: the angle is ``2 acos(w)`` in ``[0, 2 pi]``, so the vector stays continuous where LIBERO's
    downward-pointing gripper sits (``w`` near 0, an angle near pi).

    >>> _quat_to_rotvec([1.0, 0.0, 0.0, 0.0]).round(6).tolist(), _quat_to_rotvec([0.0, 0.0, 0.0, 1.0]).tolist()
    ([3.141593, 0.0, 0.0], [0.0, 0.0, 0.0])
    """
    q = np.asarray(q, np.float64)
    w = min(max(float(q[3]), -1.0), 1.0)
    den = np.sqrt(1.0 - w * w)
    if den < 1e-12:
        return np.zeros(3)
    return q[:3] * 2.0 * np.arccos(w) / den


class LiberoRealEnv(gym.Env):
    """The real LIBERO benchmark (``libero`` 0.1.1, robosuite 1.4): one task of one suite.

    ## Description

    LIBERO's Franka Panda at 20 Hz in the task's BDDL scene, built by LIBERO itself
    (``ControlEnv``, or ``OffScreenRenderEnv`` when cameras render). ``suite`` is
    one of ``"spatial"``, ``"object"``, ``"goal"``, ``"10"``, ``"90"``; ``task_id``
    indexes the benchmark's task order (order 0).

    ## Action Space

    ``Box(-1, 1, (7,), float32)``, LIBERO's own action, what its datasets hold and
    LIBERO-trained policies emit: OSC_POSE ``(dx, dy, dz, rx, ry, rz)`` scaled by
    robosuite's ``output_max`` (0.05 m, 0.5 rad per unit; the rotation a world-frame
    axis-angle increment), then the gripper, **-1 open, +1 close**. Out-of-box values
    are clipped. ``action_adapter`` (:func:`libero_adapter`) maps dsd-bench's raw
    physical actions (m, rotation vector in rad, gripper) onto it; it is checked
    against the controller LIBERO builds.

    ## Observation Space

    A ``Dict``:

    * ``"state"``: ``Box((8,), float32)``, the end effector's position (m), its
      orientation as an axis-angle vector (rad) and the two finger joints (m), as
      openpi feeds LIBERO policies;
    * ``"instruction"``: ``Text``, the task's instruction (absent with
      ``instruction=False``, for RL libraries without ``Text`` spaces, e.g.
      Stable-Baselines3);
    * ``"agentview"``, ``"wrist"`` (``obs_mode="image"``; ``cameras`` picks them):
      ``Box(0, 255, (height, width, 3), uint8)``, LIBERO's ``agentview`` and
      ``robot0_eye_in_hand`` renders turned by 180 degrees (upright, as OpenVLA and
      openpi feed them; ``upright=False``: as LIBERO renders them). LIBERO renders
      128 x 128 by default; OpenVLA and openpi render 256 x 256 (then resize to 224).

    ``obs_mode="state"`` (the default) builds no renderer and no OpenGL context.

    ## Rewards

    LIBERO's: 1.0 on a step at which the task's goal holds, else 0.0 (no
    ``reward_type`` option: LIBERO's own reward, unshaped).

    ## Starting State

    ``reset(seed=s, options={"init_state": i})``: LIBERO's own reset, then the
    benchmark's initial state ``i`` (0..49; ``Benchmark.get_task_init_states``),
    then ``settle_steps`` (10) steps of the no-op action ``[0, 0, 0, 0, 0, 0, -1]``
    for the objects to settle, not counted in ``max_steps``. Without ``init_state``
    one is drawn with ``self.np_random``. LIBERO's reset places fixtures with
    numpy's global generator (the initial state does not overwrite them), so the env
    seeds it with ``s`` for its reset and restores it afterwards: the same seed and
    state give the same episode, in any order.

    ## Episode End

    **Terminates** at the first step at which LIBERO's ``check_success()`` holds
    (the conjunction of the BDDL goal predicates: the benchmark's own success);
    **truncates** after ``max_steps`` policy steps (Spatial 220, Object 280, Goal
    300, LIBERO-10 520, LIBERO-90 400: :data:`REAL_SUITES`).

    ## Info

    ``is_success``, ``init_state`` (the index), ``task`` (LIBERO's task name),
    ``benchmark`` (:func:`benchmark_label`: ``"real LIBERO (libero 0.1.1, robosuite 1.4.0)"``).
    The task's name and instruction (``task_name``, ``instruction``) are LIBERO's own,
    read when the simulator is built (the harness's copy of them, checked against the
    installed package, is :mod:`dsd_bench.envs.libero_real_tasks`).

    ## Arguments

    ``gym.make("DSD/LIBERO-Real-v0", suite="spatial", task_id=0, obs_mode="state",
    cameras=("agentview", "wrist"), width=128, height=128, max_steps=None,
    settle_steps=10, upright=True, instruction=True)``. ``instruction=False`` drops the
    ``"instruction"`` observation.

    The simulator is built on the first ``reset``: making the env (to read its
    spaces, as ``dsd-bench serve`` does) needs no LIBERO, and ``reset`` raises
    :class:`~dsd_bench.wrappers.libero_config.LiberoNotInstalledError` where LIBERO
    is not installed. LIBERO's config file is written by dsd-bench
    (:mod:`dsd_bench.wrappers.libero_config`).

    >>> env = LiberoRealEnv("10", task_id=5)     # spaces only: the simulator comes with reset()
    >>> env.libero_suite, env.max_steps, env.action_space.shape, sorted(env.observation_space.spaces)
    ('libero_10', 520, (7,), ['instruction', 'state'])

    ## Version History

    * v0: initial release (libero 0.1.1, robosuite 1.4.0). Added within v0 for RL, default
      unchanged: ``instruction`` (default ``True``).
    """

    metadata = {"render_modes": [], "render_fps": 20}

    def __init__(self, suite: str = "spatial", task_id: int = 0, *, obs_mode: str = "state",
                 cameras=("agentview", "wrist"), width: int = 128, height: int = 128, max_steps: int | None = None,
                 settle_steps: int = SETTLE_STEPS, upright: bool = True, render_mode: str | None = None,
                 instruction: bool = True):
        if render_mode is not None:
            raise UnknownNameError(f"render_mode: expected None (images come as observations: obs_mode='image'), "
                                   f"received {render_mode!r}")
        self.render_mode = None
        if not isinstance(suite, str) or suite not in REAL_SUITES:
            raise UnknownNameError(f"suite: expected one of {list(REAL_SUITES)} (LIBERO-10 is '10'), "
                                   f"received {suite!r}")
        self.suite, real = suite, REAL_SUITES[suite]
        self.libero_suite = real.libero_name
        self.task_id = _int(task_id, "task_id", 0, real.n_tasks - 1)
        self.task_name = self.instruction = None   # LIBERO's, read when the simulator is built
        if obs_mode not in ("state", "image"):
            raise UnknownNameError(f"obs_mode: expected 'state' or 'image', received {obs_mode!r}")
        self.obs_mode = obs_mode
        if isinstance(cameras, str):
            raise ArgumentTypeError(f"cameras: expected a tuple of names, received the string {cameras!r}")
        self.cameras = names = tuple(cameras)
        if not names or any(c not in CAMERAS for c in names) or len(set(names)) < len(names):
            raise UnknownNameError(f"cameras: expected one or both of {list(CAMERAS)}, received {self.cameras}")
        self.width, self.height = _int(width, "width", 8, 4096), _int(height, "height", 8, 4096)
        self.max_steps = real.max_steps if max_steps is None else _int(max_steps, "max_steps", 1, 10 ** 6)
        self.settle_steps = _int(settle_steps, "settle_steps", 0, 1000)
        if not isinstance(upright, (bool, np.bool_)):
            raise ArgumentTypeError(f"upright: expected True or False, received {upright!r}")
        self.upright = bool(upright)
        if not isinstance(instruction, (bool, np.bool_)):
            raise ArgumentTypeError(f"instruction: expected True or False, received {type(instruction).__name__} "
                                    f"{instruction!r}")
        self.include_instruction = bool(instruction)
        self.action_adapter = libero_adapter()
        self.action_space = spaces.Box(-1.0, 1.0, (7,), np.float32)
        obs = {"state": spaces.Box(-10.0, 10.0, (8,), np.float32)}
        if self.include_instruction:
            obs["instruction"] = spaces.Text(max_length=160, charset=_CHARSET)
        if self.obs_mode == "image":
            for c in self.cameras:
                obs[c] = spaces.Box(0, 255, (self.height, self.width, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self._sim = self._states = None
        self._label = None
        self._steps, self._init_index = 0, None

    # -- the simulator -------------------------------------------------------------------------------------------
    def _build(self) -> None:
        from pathlib import Path

        lib = import_libero()
        with contextlib.redirect_stdout(io.StringIO()):   # "[info] using task orders ..."
            bench = lib.benchmark.get_benchmark(self.libero_suite)(task_order_index=0)
        if bench.get_num_tasks() != REAL_SUITES[self.suite].n_tasks:
            raise UsageError(f"{self.libero_suite}: the installed LIBERO has {bench.get_num_tasks()} tasks; expected "
                             f"{REAL_SUITES[self.suite].n_tasks} (LIBERO 0.1.1)")
        task = bench.get_task(self.task_id)
        states = np.asarray(bench.get_task_init_states(self.task_id), np.float64)
        if states.ndim != 2 or states.shape[0] < 1:
            raise UsageError(f"initial states of {task.name!r}: expected an (n_states, n_qpos) array, received "
                             f"{states.shape}")
        bddl = Path(lib.get_libero_path("bddl_files")) / task.problem_folder / task.bddl_file
        kwargs = dict(bddl_file_name=str(bddl), ignore_done=True, horizon=self.settle_steps + self.max_steps + 10)
        saved = np.random.get_state()   # LIBERO's constructor resets once, drawing from numpy's global generator
        try:
            if self.obs_mode == "image":
                sim = lib.OffScreenRenderEnv(camera_names=[CAMERAS[c] for c in self.cameras],
                                             camera_heights=self.height, camera_widths=self.width, **kwargs)
            else:
                sim = lib.ControlEnv(use_camera_obs=False, has_renderer=False, has_offscreen_renderer=False, **kwargs)
        finally:
            np.random.set_state(saved)
        controller = sim.robots[0].controller
        scale = np.asarray(controller.output_max, float) / np.asarray(controller.input_max, float)
        if type(controller).__name__ != "OperationalSpaceController" or not np.allclose(scale, OSC_POSE_OUTPUT_MAX):
            sim.close()
            raise AdapterError(f"LIBERO's arm controller: expected OSC_POSE scaled by {list(OSC_POSE_OUTPUT_MAX)}, "
                               f"received {type(controller).__name__} scaled by {scale.tolist()}")
        self._sim, self._states, self._label = sim, states, benchmark_label(lib.versions)
        self.task_name, self.instruction = task.name, task.language

    @property
    def sim(self):
        """LIBERO's own env (``ControlEnv``/``OffScreenRenderEnv``), built on first reset (``None`` before)."""
        return self._sim

    @property
    def init_states(self) -> np.ndarray:
        """The task's official ``(50, n)`` initial states (builds the simulator)."""
        if self._sim is None:
            self._build()
        return self._states

    def _obs(self, raw: dict) -> dict:
        state = np.concatenate([raw["robot0_eef_pos"], _quat_to_rotvec(raw["robot0_eef_quat"]),
                                raw["robot0_gripper_qpos"]]).astype(np.float32)
        obs = {"state": state, "instruction": self.instruction} if self.include_instruction else {"state": state}
        if self.obs_mode == "image":
            for c in self.cameras:
                img = raw[f"{CAMERAS[c]}_image"]
                obs[c] = np.ascontiguousarray(img[::-1, ::-1] if self.upright else img, dtype=np.uint8)
        return obs

    def _info(self, success: bool) -> dict:
        return {"is_success": bool(success), "init_state": self._init_index, "task": self.task_name,
                "benchmark": self._label}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        index = options.pop("init_state", None)
        if options:
            raise UnknownNameError(f"reset: expected options among ['init_state'], received {sorted(options)}")
        if index is not None and (isinstance(index, bool) or not isinstance(index, numbers.Integral)):
            raise ArgumentTypeError(f"init_state: expected an integer index, received {index!r}")
        if self._sim is None:
            self._build()
        n = len(self._states)
        if index is None:
            index = int(self.np_random.integers(n))
        elif not 0 <= index < n:
            raise OutOfRangeError(f"init_state: expected an integer in 0..{n - 1}, received {index!r}")
        self._init_index = int(index)
        rng_seed = int(self.np_random.integers(2 ** 32))   # from the episode seed: the same seed, the same fixtures
        saved = np.random.get_state()
        np.random.seed(rng_seed)
        try:
            self._sim.reset()
            raw = self._sim.set_init_state(self._states[self._init_index])
        finally:
            np.random.set_state(saved)
        for _ in range(self.settle_steps):
            raw, _, _, _ = self._sim.step(list(NOOP_ACTION))
        self._steps = 0
        return self._obs(raw), self._info(self._sim.check_success())

    def step(self, action):
        if self._sim is None or self._init_index is None:
            raise UsageError("step: expected reset() before the first step")
        a = np.asarray(action, np.float64)
        if a.shape != (7,):
            raise ShapeError(f"action: expected shape (7,) (LIBERO's OSC_POSE deltas + gripper), received {a.shape}")
        if not np.isfinite(a).all():
            raise NonFiniteError(f"action: expected finite values, received {a.tolist()}")
        raw, reward, done, _ = self._sim.step(np.clip(a, -1.0, 1.0).tolist())
        self._steps += 1
        success = bool(done)   # LIBERO's step returns its check_success() as done
        truncated = bool(not success and self._steps >= self.max_steps)
        return self._obs(raw), float(reward), success, truncated, self._info(success)

    def close(self):
        if self._sim is not None:
            self._sim.close()
            self._sim = None


def _int(value, name: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ArgumentTypeError(f"{name}: expected an integer, received {value!r}")
    if not low <= value <= high:
        raise OutOfRangeError(f"{name}: expected an integer in {low}..{high}, received {value}")
    return int(value)


class LiberoRealScorer:
    """The ``libero-real-*`` suites' per-episode extra: ``termination_rule`` names the simulator and its version.

    >>> LiberoRealScorer(task_id=0)({"benchmark": "real LIBERO (libero 0.1.1, robosuite 1.4.0)"})
    {'termination_rule': "real LIBERO (libero 0.1.1, robosuite 1.4.0): LIBERO's check_success() or the step limit"}
    """

    def __init__(self, task_id: int = 0):
        self.task_id = task_id

    def __call__(self, info: dict) -> dict:
        label = info.get("benchmark") or benchmark_label()
        return {"termination_rule": f"{label}: LIBERO's check_success() or the step limit"}


def no_scripted_expert():
    """``--policy scripted`` on a ``libero-real-*`` suite: there is none (LIBERO ships demonstrations, not experts).

    >>> no_scripted_expert()  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    dsd_bench.errors.UnknownNameError: policy 'scripted': the real LIBERO suites have no scripted expert; expected ...
    """
    raise UnknownNameError("policy 'scripted': the real LIBERO suites have no scripted expert; expected random, a "
                           "checkpoint directory, module:factory or ws://HOST:PORT")
