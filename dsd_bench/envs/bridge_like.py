"""``DSD/Bridge-v0``: a SimplerEnv-Bridge-like tabletop suite for a WidowX-like arm at 5 Hz."""

from __future__ import annotations

import functools
import numbers

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dsd_bench import _exact
from dsd_bench.actions.rotations import rpy_to_matrix
from dsd_bench.envs.bridge_tasks import (BRIDGE_TASKS, CONTROL_HZ, INIT_STATE_SEED, N_INIT_STATES, XY_TOLERANCE,
                                         BridgeTask)
from dsd_bench.envs.core.controller import DeltaEEFController, delta_eef_action_space, proprio_space, proprio_state
from dsd_bench.envs.core.options import check_bool, check_choice, check_delta_action, check_int, init_state_option
from dsd_bench.envs.core.render import CameraRenderer
from dsd_bench.envs.core.shaping import REWARD_TYPES, reach_place_potential, shaped_reward
from dsd_bench.envs.core.stability import instability_count
from dsd_bench.envs.core.arm import arm_xml as franka_arm_xml
from dsd_bench.envs.core.widowx import UR5, WIDOWX, arm_xml
from dsd_bench.envs.libero_tasks import INSTRUCTION_CHARSET
from dsd_bench.envs.manipulation import _object_xml
from dsd_bench.errors import UnknownNameError

import mujoco  # noqa: E402,I001

__all__ = ["BridgeLikeEnv", "init_states", "BRIDGE_TASKS", "N_INIT_STATES", "INIT_STATE_SEED", "scene_xml",
           "success_status", "ARMS"]

_TIMESTEP = 0.005
_SETTLE_STEPS = 3
_CHUNKS = 4  # servo targets are interpolated over 4 chunks of the substeps within a step
_FINGER_RATE = 0.008  # most a finger target moves per 50 ms (m)
_WORKSPACE = ((0.12, -0.3, 0.004), (0.45, 0.3, 0.35))
#: Where sources / targets start (x range, |y| range; the side is drawn per configuration).
_SOURCE_BOX = ((0.22, 0.32), (0.03, 0.11))
_TARGET_BOX = ((0.22, 0.33), (0.05, 0.12))


#: The arms a scene can hold: (description for the controller or None = Franka-like, x offset of the object
#: boxes from the WidowX's, controller damping, workspace height).
ARMS = {"widowx": (WIDOWX, 0.0, 0.01, 0.35), "ur5": (UR5, 0.2, 0.01, 0.5), "franka": (None, 0.26, 0.05, 0.6)}


def scene_xml(task: BridgeTask, offscreen=(640, 480), arm: str = "widowx", timestep: float = _TIMESTEP) -> str:
    """MJCF of an arm (:data:`ARMS`, default the WidowX-like one) at a table (the plane ``z = 0``), the task's
    two objects and cameras ``3rd_view`` (facing the robot from across the table) and ``wrist``."""
    check_choice(arm, "arm", ARMS)
    if arm == "franka":
        body, act = franka_arm_xml(arm_collisions=True, wrist_camera=True)
    else:
        body, act = arm_xml(ARMS[arm][0])
    dx = ARMS[arm][1]
    objs = _object_xml(task.source, 0) + _object_xml(task.target, 1)
    w, h = offscreen
    return f"""<mujoco model="dsd_bench_bridge">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual><global offwidth="{w}" offheight="{h}"/><quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.5 0.5 0.5" specular="0 0 0"/></visual>
  <worldbody>
    <geom name="table" type="plane" size="1 1 0.05" rgba="0.62 0.5 0.38 1" contype="1" conaffinity="1"/>
    <camera name="3rd_view" pos="{0.62 + dx * 1.4} 0 {0.32 + dx}" xyaxes="0 1 0 -0.69 0 0.73" fovy="55"/>
    {body}
    {objs}
  </worldbody>
  <actuator>{act}</actuator>
</mujoco>"""


def _half_extent(o) -> np.ndarray:
    return np.array(o.size[:2] if o.kind == "box" else (o.size[0], o.size[0]), float)


def success_status(task: BridgeTask, src_pos, tgt_pos, src_contacts) -> dict:
    """SimplerEnv-like final-step checks: ``xy`` (|offset| <= target half-extent + 3 mm per axis),
    ``z`` (source centre above the target's, bottom-to-top gap <= ``task.gap``), ``contact``
    (``src_contacts``, the set of body names the source touches, is within ``{target}`` when
    ``task.exclusive_contact``; else always true).

    >>> t = BRIDGE_TASKS[0]
    >>> success_status(t, [0.3, 0.05, 0.013], [0.31, 0.06, 0.0], {"plate"})["success"]
    True
    >>> success_status(t, [0.3, 0.05, 0.013], [0.31, 0.06, 0.0], {"plate", "table"})["success"]
    False
    """
    s, g = np.asarray(src_pos, float), np.asarray(tgt_pos, float)
    if task.kind == "push":  # a "push" task (the mixture's): the source, still on the table, touches the target
        reach = np.hypot(*_half_extent(task.source)) + _half_extent(task.target)[0] + 0.015
        xy, z = bool(_exact.norm(s[:2] - g[:2]) <= reach), bool(s[2] < 0.005)
        return {"xy": xy, "z": z, "contact": True, "success": xy and z}
    xy = bool(np.all(np.abs(s[:2] - g[:2]) <= _half_extent(task.target) + XY_TOLERANCE))
    src_c, tgt_c = s[2] + task.source.height / 2, g[2] + task.target.height / 2
    z = bool(src_c > tgt_c and s[2] - (g[2] + task.target.height) <= task.gap)
    contact = (not task.exclusive_contact) or set(src_contacts) <= {task.target.name}
    return {"xy": xy, "z": z, "contact": bool(contact), "success": bool(xy and z and contact)}


class _Scene:
    """Model, data, controller and checks of one task, for any arm of :data:`ARMS` at any control rate
    (the env uses the WidowX-like arm at 5 Hz; :mod:`dsd_bench.demos.mixture` the others)."""

    def __init__(self, task: BridgeTask, offscreen=(640, 480), arm: str = "widowx", control_hz: float = CONTROL_HZ):
        self.task, self.arm = task, arm
        self.substeps = max(_CHUNKS, round(1 / (control_hz * _TIMESTEP)))
        self.model = mujoco.MjModel.from_xml_string(scene_xml(task, offscreen, arm, 1 / (control_hz * self.substeps)))
        self.data = mujoco.MjData(self.model)
        desc, self.dx, damping, top = ARMS[arm]
        lo, hi = np.array(_WORKSPACE[0]), np.array(_WORKSPACE[1])
        lo[0], hi[0], hi[2] = lo[0] + self.dx, hi[0] + self.dx, top
        self.controller = DeltaEEFController(self.model, self.data, workspace=(lo, hi), arm=desc, damping=damping)
        self.finger_rate = _FINGER_RATE * (self.substeps / _CHUNKS) * self.model.opt.timestep / 0.05
        m = self.model
        self.src_body, self.tgt_body = m.body(task.source.name).id, m.body(task.target.name).id
        self.src_qpos = m.joint(f"{task.source.name}_joint").qposadr[0]
        self.tgt_qpos = m.joint(f"{task.target.name}_joint").qposadr[0]

    def objects_vector(self) -> np.ndarray:
        q = self.data.qpos
        return np.concatenate([q[self.src_qpos:self.src_qpos + 7], q[self.tgt_qpos:self.tgt_qpos + 7]]).astype(np.float32)

    def source_contacts(self) -> set:
        m, d = self.model, self.data
        out = set()
        for c in d.contact[:d.ncon]:
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            if self.src_body in (b1, b2):
                other = b2 if b1 == self.src_body else b1
                out.add("table" if other == 0 else m.body(other).name)
        return out

    def status(self) -> dict:
        q = self.data.qpos
        return success_status(self.task, q[self.src_qpos:self.src_qpos + 3], q[self.tgt_qpos:self.tgt_qpos + 3],
                              self.source_contacts())

    def place_target(self) -> np.ndarray:
        """Where the source's bottom centre rests on the target (in it, for a bowl or basket), world m."""
        target = self.task.target
        lift = 0.0 if target.kind in ("bowl", "basket") else target.height
        return self.data.qpos[self.tgt_qpos:self.tgt_qpos + 3] + np.array([0.0, 0.0, lift])

    def potential(self, status: dict) -> float:
        """The dense reward's ``phi`` (:class:`BridgeLikeEnv`'s *Rewards*) given :meth:`status`."""
        if status["success"]:
            return 1.0
        src = self.data.qpos[self.src_qpos:self.src_qpos + 3]
        return reach_place_potential(self.controller.tcp_pos, src, self.place_target())

    def sample_state(self, rng: np.random.Generator) -> np.ndarray:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.controller.reset_to_home()
        side = 1.0 if rng.random() < 0.5 else -1.0  # source left or right of the target
        r_src = float(np.hypot(*_half_extent(self.task.source)))
        r_tgt = float(np.hypot(*_half_extent(self.task.target)))
        for _ in range(200):
            src = np.array([rng.uniform(*_SOURCE_BOX[0]) + self.dx, side * rng.uniform(*_SOURCE_BOX[1])])
            tgt = np.array([rng.uniform(*_TARGET_BOX[0]) + self.dx, -side * rng.uniform(*_TARGET_BOX[1])])
            if _exact.norm(src - tgt) > r_src + r_tgt + 0.02:
                break
        yaw = rng.uniform(-self.task.source_yaw, self.task.source_yaw)
        d.qpos[self.src_qpos:self.src_qpos + 7] = [*src, 0.001, np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        d.qpos[self.tgt_qpos:self.tgt_qpos + 7] = [*tgt, 0.001, 1, 0, 0, 0]
        mujoco.mj_forward(m, d)
        for _ in range(_SETTLE_STEPS):
            self.controller.apply(np.zeros(3), np.eye(3), -1.0)
            mujoco.mj_step(m, d, nstep=self.substeps)
        return d.qpos.copy()

    def step(self, a: np.ndarray) -> None:
        """One control step of a clipped raw action: servo targets ramp over 4 chunks of the substeps."""
        d = self.data
        before = d.ctrl.copy()
        self.controller.apply(a[:3], rpy_to_matrix(a[3:6]), a[6])
        after = d.ctrl.copy()
        fingers = self.controller.finger_act
        for k, n in enumerate(np.array_split(np.arange(self.substeps), _CHUNKS), start=1):
            d.ctrl[:] = before + (after - before) * (k / _CHUNKS)  # joint targets ramp; fingers rate-limited
            d.ctrl[fingers] = before[fingers] + np.clip(after[fingers] - before[fingers], -self.finger_rate * k,
                                                        self.finger_rate * k)
            mujoco.mj_step(self.model, d, nstep=len(n))

    def set_state(self, qpos: np.ndarray) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        self.controller.set_joints(qpos[self.controller.qpos_idx], gripper=-1.0)


@functools.lru_cache(maxsize=8)
def init_states(task_id: int) -> np.ndarray:
    """``(25, nq)`` fixed initial ``qpos`` of a task, regenerated deterministically from :data:`INIT_STATE_SEED`."""
    scene = _Scene(BRIDGE_TASKS[task_id])
    out = np.array([scene.sample_state(np.random.default_rng([INIT_STATE_SEED, task_id, i]))
                    for i in range(N_INIT_STATES)])
    out.setflags(write=False)
    return out


class BridgeLikeEnv(gym.Env):
    """SimplerEnv-Bridge-like tabletop tasks for a WidowX-like arm at 5 Hz.

    ## Description

    The 6-DoF WidowX-like arm of :mod:`dsd_bench.envs.core.widowx` (MuJoCo primitives,
    parallel gripper; base at the origin, table top the plane ``z = 0``) does one of
    SimplerEnv's four Bridge tasks (``task_id``, :data:`BRIDGE_TASKS`):

    0. "put the carrot on the plate" (max 60 steps);
    1. "put the spoon on the towel" (60);
    2. "stack the green block on the yellow block" (60);
    3. "put the eggplant in the basket" (120).

    Objects are primitives (the carrot, spoon and eggplant are boxes, the plate a
    cylinder, the towel a 4 mm thick pad, the basket a thin-walled box); grasps hold by
    friction only.

    ## Action Space

    ``Box((7,), float64)``: ``(dx, dy, dz)`` world-frame tcp translation per step (m,
    +-0.05), ``(roll, pitch, yaw)`` rotation ``R = Rz Ry Rx`` about world axes at the tcp
    (rad, +-0.5), ``g`` gripper -1 open .. +1 closed (dsd-bench's convention; Bridge V2
    policies, gripper in [0, 1] with 1 = open, go through
    :func:`dsd_bench.wrappers.adapters.bridge_v2_adapter`). 5 Hz: 40 substeps of 5 ms, over
    which the joint servo targets ramp linearly (fingers by at most 8 mm per 50 ms).

    ## Observation Space

    A ``Dict``: ``"3rd_view"`` (``obs_mode="image"``, default): ``Box(0, 255, (height,
    width, 3), uint8)``; ``"state"``: ``Box((7,), float32)`` tcp ``(x, y, z, roll, pitch,
    yaw, opening)``; ``"objects"``: ``Box((14,), float32)``, the source's then the
    target's bottom-centre position and quaternion ``(w, x, y, z)``; ``"instruction"``:
    ``Text`` (absent with ``instruction=False``, for RL libraries without ``Text``
    spaces, e.g. Stable-Baselines3). ``obs_mode="state"`` renders nothing.

    ## Rewards

    ``reward_type="sparse"`` (the default): 1.0 at the final step if the task succeeded,
    else 0.0. ``reward_type="dense"``: that plus potential-based shaping,
    ``sparse + phi(s_t) - phi(s_{t-1})`` (:mod:`dsd_bench.envs.core.shaping`), with
    ``phi`` in ``[0, 1]`` after the reset and each step (``info["potential"]``): 1 while
    the success check holds, else ``(reach + 2 * place) / 3`` with
    ``reach = 1 - tanh(10 |tcp - source|)`` and ``place = 1 - tanh(10 |source - target|)``
    (``source``: its bottom centre; ``target``: the target's top centre, or its floor for
    the basket). The shaping sums to ``phi(s_T) - phi(s_0)`` over an episode.

    ## Starting State

    25 fixed configurations per task (:func:`init_states`): configuration ``i`` of task
    ``t`` comes from ``numpy.random.default_rng([INIT_STATE_SEED, t, i])`` (source and
    target on opposite sides, xy uniform in fixed boxes, source yaw +-0.4 rad; 3
    settling steps). ``reset(options={"init_state": i})`` picks one; else
    ``self.np_random`` does.

    ## Episode End

    **Truncates** after ``max_steps``; terminates, without success, only on a step at which
    MuJoCo found the simulation unstable and reset its state (``info["sim_unstable"] =
    True``, see :mod:`dsd_bench.envs.core.stability`). Success is judged at the final
    step as in SimplerEnv: the source's xy offset from the target within the target's
    half-extent + 3 mm on both axes, the source's centre above the target's and its
    bottom at most 2 cm above the target's top (6 cm for the eggplant); the carrot and
    the green block must touch nothing but the target (not the gripper, not the table).
    ``info["is_success"]`` reports the check at every step (it counts at the last).

    ## Info

    ``is_success``, ``checks`` (``xy``, ``z``, ``contact``), ``init_state``, ``task``,
    ``sim_unstable``.

    ## Arguments

    ``gym.make("DSD/Bridge-v0", task_id=0, obs_mode="image", width=128, height=128,
    max_steps=None, render_mode=None, instruction=True, reward_type="sparse", perturb=None)``.
    ``instruction=False`` drops the ``"instruction"`` observation; ``reward_type`` is
    ``"sparse"`` or ``"dense"`` (see *Rewards*). ``perturb={axis: level}`` perturbs each episode along the
    robustness axes of :mod:`dsd_bench.envs.perturb` (every one but ``distractor``; levels 0-3, 0 = none), from
    the same configuration and seed as the unperturbed env.

    >>> import gymnasium as gym, numpy as np
    >>> import dsd_bench
    >>> env = gym.make("DSD/Bridge-v0", task_id=2, obs_mode="state")
    >>> obs, info = env.reset(options={"init_state": 4})
    >>> obs["instruction"], obs["objects"].shape, info["init_state"]
    ('stack the green block on the yellow block', (14,), 4)
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros(7))
    >>> terminated, truncated, info["is_success"]
    (False, False, False)
    >>> env.close()

    ## Version History

    * v0: initial release (primitive objects, 25 configurations per task). Added within v0
      for RL, default unchanged: ``instruction`` (default ``True``) and ``reward_type``
      (default ``"sparse"``). Added within v0, default unchanged: ``perturb`` (default ``None``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(self, task_id: int = 0, *, render_mode: str | None = None, obs_mode: str = "image",
                 width: int = 128, height: int = 128, max_steps: int | None = None, instruction: bool = True,
                 reward_type: str = "sparse", perturb=None):
        from dsd_bench.envs.perturb import check_perturb

        if render_mode is not None:
            check_choice(render_mode, "render_mode", self.metadata["render_modes"])
        self.render_mode = render_mode
        self.include_instruction = check_bool(instruction, "instruction")
        self.reward_type = check_choice(reward_type, "reward_type", REWARD_TYPES)
        if isinstance(task_id, bool) or not isinstance(task_id, numbers.Integral) or not 0 <= task_id < len(BRIDGE_TASKS):
            raise UnknownNameError(f"task_id: expected an integer in 0..{len(BRIDGE_TASKS) - 1}, received {task_id!r}")
        self.task_id = int(task_id)
        self.task = BRIDGE_TASKS[self.task_id]
        self.obs_mode = check_choice(obs_mode, "obs_mode", ("image", "state"))
        self.width = check_int(width, "width", minimum=1)
        self.height = check_int(height, "height", minimum=1)
        self.max_steps = self.task.max_steps if max_steps is None else check_int(max_steps, "max_steps", minimum=1)
        self.perturb = check_perturb(perturb, "DSD/Bridge-v0")
        self.instruction = self.task.instruction
        self._scene = _Scene(self.task, offscreen=(max(640, self.width), max(480, self.height)))
        self.model, self.data = self._scene.model, self._scene.data
        self.controller = self._scene.controller
        self._perturbation = None   # None unless perturbed: the step's only extra work is that test
        if self.perturb:
            from dsd_bench.envs.perturb_scene import ScenePerturbation, bridge_hooks

            self._perturbation = ScenePerturbation(self.perturb, bridge_hooks(self))
            if self.perturb.get("language"):
                from dsd_bench.envs.paraphrases import paraphrase

                self.instruction = paraphrase(self.task.instruction, self.perturb["language"])
        self._renderer = None
        self.action_space = delta_eef_action_space()
        obs = {"state": proprio_space(), "objects": spaces.Box(-10.0, 10.0, (14,), np.float32)}
        if self.include_instruction:
            obs["instruction"] = spaces.Text(max_length=160, charset=INSTRUCTION_CHARSET)
        if self.obs_mode == "image":
            obs["3rd_view"] = spaces.Box(0, 255, (self.height, self.width, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self._steps, self._phi = 0, 0.0
        self._init_index = 0

    @property
    def init_states(self) -> np.ndarray:
        return init_states(self.task_id)

    def _render(self) -> np.ndarray:
        if self._renderer is None:
            self._renderer = CameraRenderer(self.model, "3rd_view", self.width, self.height)
        return self._renderer.render(self.data)

    def _obs(self) -> dict:
        obs = {"state": proprio_state(self.controller), "objects": np.clip(self._scene.objects_vector(), -10, 10)}
        if self.include_instruction:
            obs["instruction"] = self.instruction
        if self.obs_mode == "image":
            obs["3rd_view"] = self._render()
        return obs if self._perturbation is None else self._perturbation.observe(obs)

    def _info(self, status: dict, unstable: bool = False) -> dict:
        info = {"is_success": status["success"] and not unstable,
                "checks": {k: status[k] for k in ("xy", "z", "contact")}, "init_state": self._init_index,
                "task": self.task.name, "sim_unstable": unstable}
        if self.reward_type == "dense":
            info["potential"] = self._scene.potential(status)
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        index = init_state_option(options, N_INIT_STATES, self.np_random)
        self._init_index = int(index)
        if self._perturbation is None:
            self._scene.set_state(self.init_states[self._init_index])
        else:   # the same configuration, then the perturbation's own streams (never self.np_random)
            self._perturbation.reset(self.init_states[self._init_index], seed)
        self._steps = 0
        self._instabilities = instability_count(self._scene.data)
        info = self._info(self._scene.status())
        self._phi = info.get("potential", 0.0)
        return self._obs(), info

    def step(self, action):
        a = check_delta_action(action, self._steps, self.max_steps)
        if self._perturbation is not None:
            a = self._perturbation.action(a)
        self._scene.step(np.clip(a, self.action_space.low, self.action_space.high))
        self._steps += 1
        unstable = instability_count(self._scene.data) > self._instabilities
        status = self._scene.status()
        truncated = self._steps >= self.max_steps and not unstable
        reward, info = float(truncated and status["success"]), self._info(status, unstable)
        if self.reward_type == "dense":
            reward, self._phi = shaped_reward(reward, info["potential"], self._phi), info["potential"]
        return self._obs(), reward, unstable, bool(truncated), info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._render()
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
