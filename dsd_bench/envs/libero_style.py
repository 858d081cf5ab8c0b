"""``DSD/LIBERO-{Spatial,Object,Goal}-v0`` and ``DSD/LIBERO-Long-v1``: LIBERO-style suites on the shared core."""

from __future__ import annotations

import functools
import numbers
import warnings

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dsd_bench._deprecated import removal
from dsd_bench.envs.core.controller import delta_eef_action_space, proprio_space, proprio_state
from dsd_bench.envs.core.options import check_bool, check_choice, check_delta_action, check_int
from dsd_bench.envs.core.render import CameraRenderer
from dsd_bench.envs.core.shaping import REWARD_TYPES, shaped_reward
from dsd_bench.envs.core.stability import InstabilityCounter
from dsd_bench.envs.libero_scene import _CONTROL_HZ, _FINGER_RATE, _SUBSTEPS, LiberoScene
from dsd_bench.envs.libero_tasks import (FIXTURE_JOINTS, INIT_STATE_SEED, INSTRUCTION_CHARSET, MAX_OBJECTS,
                                         N_INIT_STATES, SUITE_ENV_IDS, SUITE_MAX_STEPS, Placement, SpecError,
                                         TaskSpec, get_task, objects_dim, suite_tasks, suites)
from dsd_bench.envs.manipulation import DRAWERS
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, UnknownNameError

import mujoco  # noqa: E402,I001

__all__ = ["LiberoStyleEnv", "init_states", "train_init_state", "INIT_SPLITS", "OBJECTS_DIM",  # and, re-exported from libero_tasks:
           "TaskSpec", "Placement", "SpecError", "suite_tasks", "SUITE_MAX_STEPS", "suites", "get_task",
           "N_INIT_STATES", "INIT_STATE_SEED", "MAX_OBJECTS", "objects_dim"]

OBJECTS_DIM = MAX_OBJECTS * 7 + len(DRAWERS) + 1  # the v0 suites' (Long-v1: objects_dim("long") = 61)
_SUITE_INDEX = {s: i for i, s in enumerate(SUITE_MAX_STEPS)}


@functools.lru_cache(maxsize=8)
def _generator(suite: str, task_id: int) -> LiberoScene:
    return LiberoScene(get_task(suite, task_id), fixture_joints=FIXTURE_JOINTS[suite])


INIT_SPLITS = ("eval", "train")


@functools.lru_cache(maxsize=2048)
def _init_state(suite: str, task_id: int, index: int, split: str = "eval") -> np.ndarray:
    """State ``index`` alone (each state has its own seed and starts from a reset scene, so generating one
    gives the same ``qpos`` as generating all of them). ``split="train"`` draws from a seed stream of its own
    (one more seed word), so training states are never evaluation states."""
    words = [INIT_STATE_SEED, _SUITE_INDEX[suite], task_id, index] + ([1] if split == "train" else [])
    out = _generator(suite, task_id).sample_state(np.random.default_rng(words))
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=64)
def init_states(suite: str, task_id: int) -> np.ndarray:
    """``(50, nq)`` fixed initial ``qpos`` of a task, regenerated deterministically (see :data:`INIT_STATE_SEED`)."""
    out = np.array([_init_state(suite, task_id, i) for i in range(N_INIT_STATES)])
    out.setflags(write=False)
    return out


def train_init_state(suite: str, task_id: int, index: int) -> np.ndarray:
    """Training initial state ``index`` (``qpos``) of a task: drawn like :func:`init_states`' from a disjoint
    seed stream (``reset(options={"init_state": index, "split": "train"})`` starts from it)."""
    return _init_state(suite, task_id, int(index), "train")


class LiberoStyleEnv(gym.Env):
    """LIBERO-style tabletop manipulation: four suites of ten language-conditioned tasks.

    ## Description

    The 7-DoF Franka-like arm of :mod:`dsd_bench.envs.core` (MuJoCo primitives, parallel
    gripper) works at a table (the plane ``z = 0``) with primitive objects (bowls, a basket,
    plates, boxes, cans, bottles, mugs, a frying pan) and articulated fixtures (two
    cabinets with three drawers, a stove with a knob, a rack, a microwave with a hinged
    door, a desk caddy) from :mod:`dsd_bench.envs.manipulation`. Grasps hold by contact
    and friction only. Tasks are data (:class:`TaskSpec`); every suite's instructions
    equal the LIBERO benchmark's, in its index order
    (:mod:`dsd_bench.envs.libero_reference`):

    * ``DSD/LIBERO-Spatial-v0``: "pick up the black bowl <where> and place it on the
      plate" from ten layouts (two identical black bowls; the layout says which);
    * ``DSD/LIBERO-Object-v0``: pick one of ten groceries and place it in the basket;
    * ``DSD/LIBERO-Goal-v0``: ten goals in one scene (drawers, stove, rack, bowl, plate,
      cream cheese, wine bottle);
    * ``DSD/LIBERO-Long-v1``: LIBERO-10, task for task
      (:mod:`dsd_bench.envs.libero_long_tasks`): each task's scene objects and fixtures
      and its BDDL goal (``In``, ``On``, ``Close``, ``TurnOn``; "to the right of the
      plate" as LIBERO's table region), e.g. the book into the caddy's back
      compartment, the mug into the microwave and the door closed, the bowl into the
      bottom drawer and the drawer closed, both moka pots on the stove.
    * ``DSD/LIBERO-Long-v0`` (deprecated, removed in dsd-bench 0.2.0, ``suite="long-v0"``):
      the earlier Long suite, whose tasks are not LIBERO-10's; kept for the results made with it.

    Objects are primitives (a "bowl" is a 6 x 6 cm thin-walled square box, a can a
    square prism drawn as a cylinder); the fixtures sit at fixed poses
    (:mod:`dsd_bench.envs.manipulation`). Left and right are as the agentview camera
    sees the table (right = +y), as in LIBERO's instructions.

    ## Action Space

    ``Box((7,), float64)``, LightTrack's raw delta-EEF action at 20 Hz:
    ``(dx, dy, dz)`` world-frame tcp translation (m, +-0.05), ``(roll, pitch, yaw)`` a
    rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)`` about world axes at the tcp (rad, +-0.5),
    ``g`` gripper -1 open .. +1 closed. Clipped to the bounds; the
    :class:`~dsd_bench.envs.core.controller.DeltaEEFController` (DLS IK, joint servos,
    10 substeps of 5 ms) executes it.

    ## Observation Space

    A ``Dict``:

    * ``"agentview"``, ``"wrist"`` (``obs_mode="image"``, the default):
      ``Box(0, 255, (height, width, 3), uint8)`` (default 128 x 128, shadows off);
      ``cameras`` selects which of the two are rendered;
    * ``"state"``: ``Box((7,), float32)``, the proprioceptive ``(x, y, z, roll, pitch,
      yaw, opening)`` (as in LightTrack);
    * ``"objects"``: ``Box((60,), float32)`` (Long-v1: ``(61,)``): for each of the task's
      objects in ``spec.objects`` order (up to 8 slots, zeros beyond), its bottom-centre
      position (m) and orientation quaternion ``(w, x, y, z)``; then the top, middle and
      bottom drawer openings (m) and the stove knob angle (rad), and in Long-v1 the
      microwave door angle (rad) (0 when absent; :data:`~dsd_bench.envs.libero_tasks.FIXTURE_JOINTS`);
    * ``"instruction"``: ``Text``, the task's instruction; absent with
      ``instruction=False`` (for RL libraries without ``Text`` spaces, e.g.
      Stable-Baselines3).

    ``obs_mode="state"`` renders nothing and creates no OpenGL context.

    ## Rewards

    ``reward_type="sparse"`` (the default): 1.0 on the successful step, else 0.0.
    ``reward_type="dense"``: that plus potential-based shaping,
    ``sparse + phi(s_t) - phi(s_{t-1})`` (:mod:`dsd_bench.envs.core.shaping`), with
    ``phi`` in ``[0, 1]`` after the reset and each step (``info["potential"]``;
    :meth:`~dsd_bench.envs.libero_scene.LiberoScene.potential`): the mean over the
    goal predicates of

    * ``On``/``In(a, b)``: ``(reach + 2 * place) / 3``, ``reach = 1 - tanh(10 |tcp - pos(a)|)``,
      ``place = 1 - tanh(10 |pos(a) - target(b)|)`` (``pos`` an object's bottom centre;
      ``target`` where it rests when the predicate holds:
      :meth:`~dsd_bench.envs.libero_scene.LiberoScene.place_target`);
    * ``Open(d)``: ``clip(opening / threshold, 0, 1)``, the threshold ``Open`` uses
      (0.08 m; the microwave door 1.3 rad); ``Close(d)``: one minus that;
    * ``TurnOn``: ``clip(knob angle / 0.5 rad, 0, 1)``;

    and 1 for a predicate that holds (so ``phi = 1`` on success). The shaping sums to
    ``phi(s_T) - phi(s_0)`` over an episode.

    ## Starting State

    Each task has 50 fixed initial states (:func:`init_states`), generated
    deterministically from :data:`INIT_STATE_SEED` (placements jittered by up to 1.5 cm
    and +-0.2 rad around each placement's heading, fixture joints set as the task's
    BDDL ``:init`` says, e.g. a drawer or the microwave door open, then 10 settling
    steps). ``reset(options={"init_state": i})`` selects state ``i``; ``reset(seed=s)``
    without it picks one with ``self.np_random``. ``reset(options={"init_state": i,
    "split": "train"})`` starts from training state ``i`` (any ``i >= 0``), drawn the same way
    from a seed stream disjoint from the evaluation states' (for demonstrations).

    ## Episode End

    **Terminates** on the first step at which every goal predicate holds (LIBERO's rule;
    ``info["is_success"] = True``); **truncates** after ``max_steps`` (Spatial 220,
    Object 280, Goal 300, Long 520). Also **terminates**, without success, on a step at
    which MuJoCo found the simulation unstable and reset its state
    (``info["sim_unstable"] = True``, see :mod:`dsd_bench.envs.core.stability`).

    ## Info

    ``is_success``, ``init_state`` (the index), ``init_split`` (``"eval"``: the 50 fixed
    states; ``"train"``), ``goal`` (each predicate's truth value, in ``spec.goal`` order),
    ``task`` (the task's name), ``sim_unstable``.

    ## Arguments

    ``gym.make("DSD/LIBERO-Spatial-v0", task_id=0, obs_mode="image", cameras=("agentview",
    "wrist"), width=128, height=128, max_steps=None, render_mode=None, instruction=True,
    reward_type="sparse", perturb=None)``; ``suite=`` is set by the id. ``instruction=False`` drops the
    ``"instruction"`` observation; ``reward_type`` is ``"sparse"`` or ``"dense"`` (see *Rewards*).
    ``perturb={axis: level}`` (e.g. ``{"layout": 2, "dynamics": 1}``) perturbs each episode along the robustness
    axes of :mod:`dsd_bench.envs.perturb` (layout, robot-init, distractor, language, obs-noise, camera, lighting,
    dynamics, action-noise; levels 0-3, 0 = none): from the same initial state and seed as the unperturbed env,
    each axis drawing from a stream of its own; ``"language"`` replaces the ``"instruction"`` observation by a
    paraphrase (:mod:`dsd_bench.envs.paraphrases`), ``"distractor"`` adds objects, shown in the empty slots of
    ``"objects"``.

    >>> import gymnasium as gym, numpy as np
    >>> import dsd_bench
    >>> env = gym.make("DSD/LIBERO-Object-v0", task_id=3, obs_mode="state")
    >>> obs, info = env.reset(options={"init_state": 7})
    >>> obs["instruction"], obs["objects"].shape, info["init_state"]
    ('pick up the bbq sauce and place it in the basket', (60,), 7)
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros(7))
    >>> terminated, info["is_success"]
    (False, False)
    >>> env.close()
    >>> env = gym.make("DSD/LIBERO-Long-v1", task_id=9, obs_mode="state")
    >>> obs, info = env.reset(options={"init_state": 0})
    >>> obs["instruction"], obs["objects"].shape, info["goal"]
    ('put the yellow and white mug in the microwave and close it', (61,), [False, False])
    >>> env.close()

    ## Version History

    * v0: initial release (primitive objects and fixtures, 50 init states per task).
    * v1 (Long only): LIBERO-10 task for task, in the benchmark's order (v0's Long tasks
      matched none of LIBERO-10's by index and five were not in it): new fixtures
      (white cabinet with a reachable bottom drawer, microwave with a hinged door, desk
      caddy), mugs, a frying pan, a second moka pot, the chocolate pudding; table regions;
      the ``Close`` predicate and the door; the microwave door angle appended to
      ``"objects"`` (61 values). Spatial, Object and Goal stay v0 (unchanged).
    * Training initial states (``split="train"``) came later without a version bump: the
      evaluation states and every episode from them are unchanged.
    * Added within v0/v1 for RL, default unchanged: ``instruction`` (default ``True``) and
      ``reward_type`` (default ``"sparse"``).
    * Added within v0/v1, default unchanged: ``perturb`` (default ``None``: no perturbation, the same
      episodes bit for bit).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": _CONTROL_HZ}

    def __init__(self, suite: str = "spatial", task_id: int = 0, *, render_mode: str | None = None,
                 obs_mode: str = "image", cameras=("agentview", "wrist"), width: int = 128, height: int = 128,
                 max_steps: int | None = None, instruction: bool = True, reward_type: str = "sparse",
                 perturb=None):
        from dsd_bench.envs.perturb import check_perturb

        if render_mode is not None:
            check_choice(render_mode, "render_mode", self.metadata["render_modes"])
        self.render_mode = render_mode
        self.include_instruction = check_bool(instruction, "instruction")
        self.reward_type = check_choice(reward_type, "reward_type", REWARD_TYPES)
        self.suite = check_choice(suite, "suite", SUITE_MAX_STEPS)
        self.task_id = task_id
        self.spec_task = get_task(suite, task_id)
        self.obs_mode = check_choice(obs_mode, "obs_mode", ("image", "state"))
        if isinstance(cameras, str):
            raise ArgumentTypeError(f"cameras: expected a tuple of names, received the string {cameras!r}")
        self.cameras = tuple(cameras)
        for c in self.cameras:
            check_choice(c, "cameras", ("agentview", "wrist"))
        self.width = check_int(width, "width", minimum=1)
        self.height = check_int(height, "height", minimum=1)
        self.max_steps = self.spec_task.max_steps if max_steps is None else check_int(max_steps, "max_steps", minimum=1)
        self.perturb = check_perturb(perturb, SUITE_ENV_IDS[self.suite])
        self.instruction = self.spec_task.instruction
        extra = ()
        if self.perturb.get("distractor"):
            from dsd_bench.envs.perturb_scene import distractor_objects

            extra = distractor_objects(self.suite, self.task_id, self.perturb["distractor"])
        self._scene = LiberoScene(self.spec_task, offscreen=(max(640, self.width), max(480, self.height)),
                                  fixture_joints=FIXTURE_JOINTS[self.suite], extra_objects=extra)
        self.model, self.data = self._scene.model, self._scene.data
        self.controller = self._scene.controller
        self._instability_count = InstabilityCounter(self.data)
        self._perturbation = None   # None unless perturbed: the step's only extra work is that test
        if self.perturb:
            from dsd_bench.envs.perturb_scene import ScenePerturbation, libero_hooks

            self._perturbation = ScenePerturbation(self.perturb, libero_hooks(self))
            if self.perturb.get("language"):
                from dsd_bench.envs.paraphrases import paraphrase

                self.instruction = paraphrase(self.spec_task.instruction, self.perturb["language"])
        self._renderers: dict = {}
        self.action_space = delta_eef_action_space()
        obs = {
            "state": proprio_space(),
            "objects": spaces.Box(-10.0, 10.0, (objects_dim(self.suite),), np.float32),
        }
        if self.include_instruction:
            obs["instruction"] = spaces.Text(max_length=160, charset=INSTRUCTION_CHARSET)
        if self.obs_mode == "image":
            for c in self.cameras:
                obs[c] = spaces.Box(0, 255, (self.height, self.width, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self._steps, self._phi = 0, 0.0
        self._init_index, self._init_split = 0, "eval"

    @property
    def init_states(self) -> np.ndarray:
        """The task's ``(50, nq)`` fixed initial states."""
        return init_states(self.suite, self.task_id)

    def _render(self, cam: str) -> np.ndarray:
        if cam not in self._renderers:
            self._renderers[cam] = CameraRenderer(self.model, cam, self.width, self.height)
        return self._renderers[cam].render(self.data)

    def _obs(self) -> dict:
        obs = {"state": proprio_state(self.controller), "objects": self._scene.objects_vector(limit=10.0)}
        if self.include_instruction:
            obs["instruction"] = self.instruction
        if self.obs_mode == "image":
            for c in self.cameras:
                obs[c] = self._render(c)
        return obs if self._perturbation is None else self._perturbation.observe(obs)

    def _info(self, goal: list, unstable: bool = False) -> dict:
        info = {"is_success": all(goal) and not unstable, "init_state": self._init_index,
                "init_split": self._init_split, "task": self.spec_task.name, "goal": goal, "sim_unstable": unstable}
        if self.reward_type == "dense":
            info["potential"] = self._scene.potential()
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        index = options.pop("init_state", None)
        split = options.pop("split", "eval")
        if options:
            raise UnknownNameError(f"reset: expected options among ['init_state', 'split'], received "
                                   f"{sorted(options)}")
        if split not in INIT_SPLITS:
            raise UnknownNameError(f"split: expected one of {list(INIT_SPLITS)}, received {split!r}")
        top = N_INIT_STATES if split == "eval" else None
        if index is None:
            index = int(self.np_random.integers(N_INIT_STATES))
        elif (isinstance(index, bool) or not isinstance(index, numbers.Integral) or index < 0
              or (top is not None and index >= top)):
            raise OutOfRangeError(f"init_state: expected an integer in {f'0..{top - 1}' if top else '0, 1, ...'} "
                                  f"for split {split!r}, received {index!r}")
        self._init_index, self._init_split = int(index), split
        qpos = _init_state(self.suite, self.task_id, self._init_index, split)
        if self._perturbation is None:
            self._scene.set_state(qpos)
        else:   # the same initial state, then the perturbation's own streams (never self.np_random)
            self._perturbation.reset(qpos, seed)
        self._steps = 0
        self._instabilities = self._instability_count()
        info = self._info(self._scene.goal_status())
        self._phi = info.get("potential", 0.0)
        return self._obs(), info

    def step(self, action):
        a = check_delta_action(action, self._steps, self.max_steps)
        if self._perturbation is not None:
            a = self._perturbation.action(a)
        # clipped to the bounds; each finger's servo target moves by at most _FINGER_RATE
        self.controller.apply_action(a, self.action_space.low, self.action_space.high, _FINGER_RATE)
        mujoco.mj_step(self.model, self.data, nstep=_SUBSTEPS)
        self._steps += 1
        unstable = self._instability_count() > self._instabilities
        goal = self._scene.goal_status()
        success = all(goal) and not unstable
        truncated = bool(not success and not unstable and self._steps >= self.max_steps)
        info, reward = self._info(goal, unstable), float(success)
        if self.reward_type == "dense":
            reward, self._phi = shaped_reward(reward, info["potential"], self._phi), info["potential"]
        return self._obs(), reward, success or unstable, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._render("agentview")
        return None

    def close(self):
        for r in self._renderers.values():
            r.close()
        self._renderers = {}


class LiberoSpatialEnv(LiberoStyleEnv):
    """``DSD/LIBERO-Spatial-v0`` (:class:`LiberoStyleEnv` with ``suite="spatial"``)."""

    def __init__(self, task_id: int = 0, **kwargs):
        super().__init__("spatial", task_id, **kwargs)


class LiberoObjectEnv(LiberoStyleEnv):
    """``DSD/LIBERO-Object-v0`` (:class:`LiberoStyleEnv` with ``suite="object"``)."""

    def __init__(self, task_id: int = 0, **kwargs):
        super().__init__("object", task_id, **kwargs)


class LiberoGoalEnv(LiberoStyleEnv):
    """``DSD/LIBERO-Goal-v0`` (:class:`LiberoStyleEnv` with ``suite="goal"``)."""

    def __init__(self, task_id: int = 0, **kwargs):
        super().__init__("goal", task_id, **kwargs)


class LiberoLongEnv(LiberoStyleEnv):
    """``DSD/LIBERO-Long-v1``: LIBERO-10 (:class:`LiberoStyleEnv` with ``suite="long"``)."""

    def __init__(self, task_id: int = 0, **kwargs):
        super().__init__("long", task_id, **kwargs)


class LiberoLongV0Env(LiberoStyleEnv):
    """``DSD/LIBERO-Long-v0``, deprecated (:class:`LiberoStyleEnv` with ``suite="long-v0"``): its tasks are not
    LIBERO-10's; use ``DSD/LIBERO-Long-v1``. Kept, unchanged, for the results made with it, until dsd-bench 0.2.0."""

    def __init__(self, task_id: int = 0, **kwargs):
        warnings.warn(f"DSD/LIBERO-Long-v0 is deprecated and {removal()}: its tasks are not LIBERO-10's (none "
                      "matches by index); use DSD/LIBERO-Long-v1, LIBERO-10 task for task", DeprecationWarning,
                      stacklevel=2)
        super().__init__("long-v0", task_id, **kwargs)
