"""``DSD/LightTrack-v0``: trace a shape with a light marker on a 7-DoF arm's gripper."""

from __future__ import annotations

import numbers
import string

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dsd_bench import _exact
from dsd_bench.envs.core.arm import scene_xml  # importing dsd_bench.envs.core sets MUJOCO_GL first
from dsd_bench.envs.core.controller import DeltaEEFController, proprio_state
from dsd_bench.envs.core.options import check_bool, check_choice, check_delta_action, check_int, check_positive
from dsd_bench.envs.core.render import CameraRenderer, camera_intrinsics, project_points
from dsd_bench.envs.core.shaping import REWARD_TYPES, closed_polyline_potential, shaped_reward
from dsd_bench.errors import OutOfRangeError, UnknownNameError

import mujoco  # noqa: E402,I001  (after dsd_bench.envs.core)

__all__ = ["LightTrackEnv", "SHAPES", "TERMINATION_RULES", "shape_vertices", "shape_path", "paper_return"]

#: Shape vertices in the vertical plane of motion, as ``(y, z)`` offsets from the
#: start (m); vertex 0 is the start, the path visits them in order and closes.
SHAPES: dict[str, np.ndarray] = {
    # apex at the top -> bottom right (as the camera sees it) -> bottom left -> apex
    "triangle": np.array([[0.0, 0.0], [0.13, -0.22], [-0.13, -0.22]]),
    # top left -> top right -> bottom right -> bottom left -> top left
    "square": np.array([[0.0, 0.0], [0.2, 0.0], [0.2, -0.2], [0.0, -0.2]]),
}
#: Nominal start of each shape (world x, y, z, m): the shape lies in the plane x = 0.45.
STARTS: dict[str, np.ndarray] = {
    "triangle": np.array([0.45, 0.0, 0.45]),
    "square": np.array([0.45, -0.1, 0.45]),
}
#: The episode-end rules of ``LightTrackEnv(termination=...)``; the first is the default.
TERMINATION_RULES = ("coverage", "paper")
INSTRUCTION_CHARSET = frozenset(string.ascii_letters + string.digits + " .,'-")
_CONTROL_HZ = 20
_TIMESTEP = 0.005
_SUBSTEPS = round(1 / (_CONTROL_HZ * _TIMESTEP))
_MAX_DPOS, _MAX_DROT = 0.05, 0.5

_SCENE = """
<light name="key" pos="1.2 -0.6 1.6" dir="-0.6 0.3 -0.8" diffuse="0.5 0.5 0.5" castshadow="false"/>
<geom name="backdrop" type="box" size="0.02 1.2 0.8" pos="-0.45 0 0.8" rgba="0.12 0.13 0.16 1"
      contype="0" conaffinity="0"/>
<camera name="front" pos="1.55 0 0.36" xyaxes="0 1 0 0 0 1" fovy="26"/>
"""


def shape_vertices(shape: str, start) -> np.ndarray:
    """``(n, 3)`` world vertices of ``shape`` anchored at ``start`` (vertex 0 = start)."""
    check_choice(shape, "shape", SHAPES)
    yz = SHAPES[shape]
    out = np.repeat(np.asarray(start, float)[None], len(yz), axis=0)
    out[:, 1:] += yz
    return out


def shape_path(shape: str, start) -> np.ndarray:
    """The closed polyline ``(n + 1, 3)``: the vertices and the start again."""
    v = shape_vertices(shape, start)
    return np.concatenate([v, v[:1]])


def paper_return(pos, start, max_distance, *, return_radius: float = 0.025, leave_distance: float = 0.10):
    """The paper's episode end, elementwise: the marker is back at its start from below after leaving it.

    True where the marker has been at least ``leave_distance`` away from its start
    (``max_distance >= leave_distance``, ``max_distance`` the largest distance from
    the start so far) and now is within ``return_radius`` of it
    (``|pos - start| < return_radius``) and lower (``pos_z < start_z``). No vertex has
    to be visited. The rule of ``LightTrackEnv(termination="paper")``.

    Args:
        pos: ``(..., 3)`` marker positions (world, m).
        start: ``(..., 3)`` start positions, broadcast against ``pos``.
        max_distance: ``(...)`` largest distance from the start up to each position (m).
        return_radius: the ball around the start that counts as back (m).
        leave_distance: how far the marker must have gone first (m).

    Returns:
        A bool array of the broadcast leading shape (a numpy bool for single positions).

    >>> import numpy as np
    >>> start = np.zeros(3)
    >>> path = np.array([[0, 0, 0], [0, 0.08, -0.1], [0, 0, -0.01], [0, 0, 0.01]])  # out 12.8 cm, back below, above
    >>> far = np.maximum.accumulate(np.linalg.norm(path - start, axis=-1))
    >>> paper_return(path, start, far).tolist()
    [False, False, True, False]
    >>> paper_return(path, start, np.minimum(far, 0.09)).tolist()                  # never 10 cm away: no return
    [False, False, False, False]
    """
    pos = np.asarray(pos, float)
    start = np.asarray(start, float)
    dist = np.linalg.norm(pos - start, axis=-1)
    return (np.asarray(max_distance) >= leave_distance) & (dist < return_radius) & (pos[..., 2] < start[..., 2])


class LightTrackEnv(gym.Env):
    """Trace a triangle (or a square) in a vertical plane with the light on the gripper.

    ## Description

    A 7-DoF Franka-like arm (:mod:`dsd_bench.envs.core.arm`, MuJoCo primitives) carries
    an emissive light marker at its tool-centre point (tcp). A fixed camera ``front``
    faces the vertical plane ``x = 0.45 m`` in which the marker moves. The task, after
    the paper's *Motion Tracking with Speed Varying Demonstrations*: trace the shape,
    starting at vertex 0, and return to the start. The episode records the marker's
    path in 3-D and in the camera image; :mod:`dsd_bench.metrics.path` scores it
    against the demonstrations' mean path with DTW.

    ## Action Space

    ``Box(low, high, (7,), float64)``: the paper's raw delta-EEF action per control
    step (20 Hz), ``(dx, dy, dz, roll, pitch, yaw, g)``:

    | index | meaning | unit | bounds |
    |---|---|---|---|
    | 0-2 | tcp translation, world frame | m per step | +-0.05 |
    | 3-5 | rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)`` about world axes at the tcp | rad per step | +-0.5 |
    | 6 | gripper, -1 open .. +1 closed | - | [-1, 1] |

    Values outside the bounds are clipped. The controller
    (:class:`~dsd_bench.envs.core.controller.DeltaEEFController`) integrates the
    action into a goal pose (``p += dp``, ``R_goal = R @ R_goal``, goal kept within
    5 cm of the measured tcp), takes one damped least-squares IK step and lets joint
    position servos track it over 10 physics substeps of 5 ms.

    ## Observation Space

    A ``Dict``:

    * ``"image"`` (only with ``obs_mode="image"``, the default):
      ``Box(0, 255, (height, width, 3), uint8)``, the ``front`` camera (shadows,
      reflections, skybox and haze off);
    * ``"state"``: ``Box((7,), float32)``, the proprioceptive state ``(x, y, z, roll,
      pitch, yaw, opening)``: tcp position (m, world frame), tcp orientation as RPY in
      the action's convention (the tcp frame is world-aligned at the home posture,
      gripper pointing down, so RPY stays near 0), finger opening (m, 0 .. 0.08);
    * ``"instruction"``: ``Text``, e.g. ``"trace the triangle with the light and return
      to the start"``; absent with ``instruction=False`` (for RL libraries without
      ``Text`` spaces, e.g. Stable-Baselines3).

    ``obs_mode="state"`` drops the image and never creates an OpenGL context. With
    ``gymnasium.vector.AsyncVectorEnv`` pass ``shared_memory=False``: Gymnasium's shared
    memory does not carry ``Text`` (the instruction arrives as blanks).

    ## Rewards

    ``reward_type="sparse"`` (the default): 1.0 on the step that ends the episode
    successfully, else 0.0. ``reward_type="dense"``: that plus potential-based shaping,
    ``sparse + phi(s_t) - phi(s_{t-1})`` (:mod:`dsd_bench.envs.core.shaping`), with
    ``phi = clip(1 - remaining / lap, 0, 1)`` after the reset and each step
    (``info["potential"]``): ``remaining`` is the distance from the marker to its
    current target (vertex ``waypoints_reached + 1``, the start once every vertex is
    reached) plus the lengths of the sides after it along the closed path
    :func:`shape_path`, ``lap`` that path's length (0 at the start, near 1 back there).
    The shaping sums to ``phi(s_T) - phi(s_0)`` over an episode. Score rollouts with
    :mod:`dsd_bench.metrics.path`, not with the reward.

    ## Starting State

    The arm starts at rest with the tcp world-aligned at the shape's nominal start plus a
    uniform offset in ``[-start_jitter, start_jitter]`` in y and z (``self.np_random``,
    seeded by ``reset(seed=...)``); the whole shape moves with the start.

    ## Episode End

    The episode **terminates** when

    1. *success*: the marker is back at its start by the rule that ``termination``
       names (both rules share the return test: within ``return_radius`` (0.025 m) of
       its start **from below**, i.e. lower than the start (``z < z_start``) while
       inside that ball. A marker that enters the ball from above does not end the
       episode until it drops below the start's height, so an overshoot through the
       start from above is not a return):

       * ``termination="coverage"`` (the default): the path is covered first - the
         marker has come within ``cover_tolerance`` (0.04 m) of every vertex after
         the start, in order - and then returns;
       * ``termination="paper"``: the paper's rule ("evaluation stops automatically
         when the light marker returns to within 2.5 cm of its starting point from
         below"): the marker has been at least ``leave_distance`` (0.10 m) away from
         its start at some step, then returns; no vertex has to be visited
         (:func:`paper_return`). A rollout that cuts a corner still ends at its
         return, as on the real robot; one that stays within 10 cm of the start runs
         to ``max_steps``.

       The default stays ``"coverage"``, the rule every v0 result so far was run
       under (and the cached reference demos, whose scripted paths end at the same
       step under both rules); pass ``termination="paper"`` for the paper's protocol.
       The harness records the value (``env_overrides`` of the run's summary, and
       each LightTrack episode record's ``termination_rule``);
    2. *safety stop*: the maximum-rotation guard fires - the tcp orientation is more than
       ``max_rotation`` (0.6 rad) away from its start orientation
       (``info["safety_stop"] = True``).

    It **truncates** after ``max_steps`` (400) steps. (``gym.make``'s own
    ``max_episode_steps`` adds a ``TimeLimit`` wrapper outside the env, whose
    truncating step's ``info`` lacks the path; read ``env.unwrapped.marker_path`` then,
    or pass ``max_steps``.)

    ## Info

    Every step: ``marker_pos`` (3,) (world, m) and ``marker_pixel`` (2,) (``(u, v)``:
    column, row of the ``front`` camera image, projected with its intrinsics
    ``env.unwrapped.camera_matrix`` at the env's image size); ``start`` (3,);
    ``waypoints_reached`` (vertices after the start reached so far), ``path_covered``,
    ``distance_to_start``, ``left_start`` (the marker has been ``leave_distance`` away
    from its start; computed under both rules), ``rotation_deviation`` (rad),
    ``safety_stop``, ``is_success``. On the step that terminates or truncates, also
    the whole episode's ``marker_path`` ``(t + 1, 3)`` and ``marker_path_pixels``
    ``(t + 1, 2)``, from the reset on (also at any time as
    ``env.unwrapped.marker_path`` / ``.marker_path_pixels``), and what it takes to
    measure that path in pixels: ``termination_rule``, ``return_radius`` and
    ``leave_distance`` (m), and ``pixels_per_metre`` (``env.unwrapped.pixels_per_metre``:
    image pixels per metre of marker motion in the shape's plane, which faces the
    camera; it scales with ``height``).

    ## Arguments

    ``gym.make("DSD/LightTrack-v0", render_mode=None, task_id=0, obs_mode="image", shape="triangle",
    width=128, height=128, max_steps=400, start_jitter=0.01,
    return_radius=0.025, cover_tolerance=0.04, max_rotation=0.6, termination="coverage",
    leave_distance=0.10, instruction=True, reward_type="sparse")``. ``task_id`` exists so that every
    suite's env takes one; LightTrack has a single task, ``0`` (anything else is an error).
    ``termination`` is one of :data:`TERMINATION_RULES` (see *Episode End*); ``cover_tolerance``
    applies to ``"coverage"``, ``leave_distance`` (``> return_radius``) to ``"paper"``. The step limit is
    the env's own (the registration sets no ``TimeLimit``) so that ``info`` can carry
    the whole path. ``render_mode="rgb_array"`` makes ``render()`` return the camera
    image. ``instruction=False`` drops the ``"instruction"`` observation;
    ``reward_type`` is ``"sparse"`` or ``"dense"`` (see *Rewards*).

    >>> import gymnasium as gym, numpy as np
    >>> import dsd_bench
    >>> env = gym.make("DSD/LightTrack-v0", obs_mode="state", max_steps=3)
    >>> obs, info = env.reset(seed=0)
    >>> sorted(obs), obs["state"].shape
    (['instruction', 'state'], (7,))
    >>> for _ in range(3):
    ...     obs, reward, terminated, truncated, info = env.step(np.zeros(7))
    >>> truncated, info["marker_path"].shape, info["marker_path_pixels"].shape
    (True, (4, 3), (4, 2))
    >>> env.close()

    ## Version History

    * v0: initial release (triangle and square, 20 Hz, primitive Franka-like arm).
      Later added within v0, default behaviour unchanged: the ``termination`` option
      (``"coverage"``, the original rule and default; ``"paper"``, the paper's
      return-from-below after 10 cm away) with ``leave_distance``, the
      ``left_start`` / episode-end info keys, ``task_id`` (``0`` only), and for RL
      ``instruction`` (default ``True``) and ``reward_type`` (default ``"sparse"``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": _CONTROL_HZ}

    def __init__(self, render_mode: str | None = None, *, task_id: int = 0, obs_mode: str = "image",
                 shape: str = "triangle",
                 width: int = 128, height: int = 128, max_steps: int = 400,
                 start_jitter: float = 0.01, return_radius: float = 0.025, cover_tolerance: float = 0.04,
                 max_rotation: float = 0.6, termination: str = "coverage", leave_distance: float = 0.10,
                 instruction: bool = True, reward_type: str = "sparse"):
        if render_mode is not None:
            check_choice(render_mode, "render_mode", self.metadata["render_modes"])
        self.render_mode = render_mode
        if isinstance(task_id, bool) or not isinstance(task_id, numbers.Integral) or task_id != 0:
            raise UnknownNameError(f"task_id: expected 0 (LightTrack has a single task; pick the path with shape=), "
                                   f"received {task_id!r}")
        self.task_id = 0
        self.obs_mode = check_choice(obs_mode, "obs_mode", ("image", "state"))
        self.shape = check_choice(shape, "shape", SHAPES)
        self.width = check_int(width, "width", minimum=1)
        self.height = check_int(height, "height", minimum=1)
        self.max_steps = check_int(max_steps, "max_steps", minimum=1)
        self.start_jitter = check_positive(start_jitter, "start_jitter", allow_zero=True)
        if self.start_jitter > 0.05:
            raise OutOfRangeError(f"start_jitter: expected at most 0.05 m, received {start_jitter}")
        self.return_radius = check_positive(return_radius, "return_radius")
        self.cover_tolerance = check_positive(cover_tolerance, "cover_tolerance")
        self.max_rotation = check_positive(max_rotation, "max_rotation")
        self.termination = check_choice(termination, "termination", TERMINATION_RULES)
        self.leave_distance = check_positive(leave_distance, "leave_distance")
        if not self.leave_distance > self.return_radius:
            raise OutOfRangeError(f"leave_distance: expected a distance above return_radius ({self.return_radius} m), "
                                  f"received {leave_distance}")
        self.instruction = f"trace the {shape} with the light and return to the start"
        self.include_instruction = check_bool(instruction, "instruction")
        self.reward_type = check_choice(reward_type, "reward_type", REWARD_TYPES)

        self.model = mujoco.MjModel.from_xml_string(scene_xml(
            _SCENE, offscreen=(max(640, self.width), max(480, self.height)), timestep=_TIMESTEP, marker=True))
        self.data = mujoco.MjData(self.model)
        self.controller = DeltaEEFController(self.model, self.data)
        self._cam = self.model.camera("front").id
        mujoco.mj_forward(self.model, self.data)
        self.camera_matrix = camera_intrinsics(self.model, self._cam, self.width, self.height)
        self._cam_pos = self.data.cam_xpos[self._cam].copy()
        self._cam_rot = self.data.cam_xmat[self._cam].reshape(3, 3).copy()
        # the shape's plane faces the camera: in-plane motion maps to pixels at one scale, f / depth
        depth = -float(_exact.dot(STARTS[shape] - self._cam_pos, self._cam_rot[:, 2]))
        self.pixels_per_metre = float(self.camera_matrix[1, 1]) / depth
        self._q_start = self.controller.solve_ik(STARTS[shape], np.eye(3))
        self._renderer = None

        self.action_space = spaces.Box(
            low=np.array([-_MAX_DPOS] * 3 + [-_MAX_DROT] * 3 + [-1.0]),
            high=np.array([_MAX_DPOS] * 3 + [_MAX_DROT] * 3 + [1.0]), dtype=np.float64)
        obs = {
            "state": spaces.Box(low=np.array([-2, -2, -2, -np.pi, -np.pi, -np.pi, 0], np.float32),
                                high=np.array([2, 2, 2, np.pi, np.pi, np.pi, 0.08], np.float32), dtype=np.float32),
        }
        if self.include_instruction:
            obs["instruction"] = spaces.Text(max_length=96, charset=INSTRUCTION_CHARSET)
        if self.obs_mode == "image":
            obs["image"] = spaces.Box(0, 255, (self.height, self.width, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self._steps = self._reached = 0
        self._max_distance = self._phi = 0.0
        self._path = np.zeros((self.max_steps + 1, 3))
        self._pixels = np.zeros((self.max_steps + 1, 2))
        self._set_start(np.asarray(STARTS[shape], float))

    # -- helpers ----------------------------------------------------------------------
    def _set_start(self, start: np.ndarray) -> None:
        self.start = start
        self.vertices = shape_vertices(self.shape, start)
        self._last_vertex = len(self.vertices) - 1
        self._closed_path = shape_path(self.shape, start)

    def _potential(self) -> float:
        """The dense reward's ``phi``: the fraction of the lap done (see *Rewards*)."""
        return closed_polyline_potential(self._path[self._steps], self._closed_path, self._reached + 1)

    def _render_image(self) -> np.ndarray:
        if self._renderer is None:
            self._renderer = CameraRenderer(self.model, self._cam, self.width, self.height)
        return self._renderer.render(self.data)

    def _obs(self, state: np.ndarray | None = None) -> dict:
        """The observation; ``state`` is :func:`~dsd_bench.envs.core.controller.proprio_state`'s, if computed."""
        if state is None:
            state = proprio_state(self.controller)
        obs = {"state": state, "instruction": self.instruction} if self.include_instruction else {"state": state}
        if self.obs_mode == "image":
            obs["image"] = self._render_image()
        return obs

    def _record(self) -> None:
        n = self._steps
        self._path[n] = self.controller.tcp_pos
        self._pixels[n] = project_points(self._path[n], self._cam_pos, self._cam_rot, self.camera_matrix)

    @property
    def marker_path(self) -> np.ndarray:
        """``(t + 1, 3)`` marker positions (world, m) from the reset to now (a copy)."""
        return self._path[: self._steps + 1].copy()

    @property
    def marker_path_pixels(self) -> np.ndarray:
        """``(t + 1, 2)`` marker pixels ``(u, v)`` in the ``front`` camera image (a copy)."""
        return self._pixels[: self._steps + 1].copy()

    def _info(self, safety_stop: bool = False, success: bool = False, rot_dev: float = 0.0,
              done: bool = False, distance_to_start: float | None = None) -> dict:
        pos = self._path[self._steps]
        if distance_to_start is None:
            distance_to_start = float(_exact.norm(pos - self.start))
        info = {
            "marker_pos": pos.copy(), "marker_pixel": self._pixels[self._steps].copy(), "start": self.start.copy(),
            "waypoints_reached": self._reached, "path_covered": self._reached == self._last_vertex,
            "distance_to_start": distance_to_start,
            "left_start": self._max_distance >= self.leave_distance,
            "rotation_deviation": rot_dev, "safety_stop": safety_stop, "is_success": success,
        }
        if done:
            info["marker_path"] = self.marker_path
            info["marker_path_pixels"] = self.marker_path_pixels
            info.update(termination_rule=self.termination, return_radius=self.return_radius,
                        leave_distance=self.leave_distance, pixels_per_metre=self.pixels_per_metre)
        return info

    # -- gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            raise UnknownNameError(f"reset: expected no options, received {sorted(options)}")
        mujoco.mj_resetData(self.model, self.data)  # also clears solver warm starts
        offset = np.zeros(3)
        offset[1:] = self.np_random.uniform(-self.start_jitter, self.start_jitter, 2)
        q = self.controller.solve_ik(STARTS[self.shape] + offset, np.eye(3), q_init=self._q_start)
        self.controller.set_joints(q, gripper=-1.0)
        self._rot0 = self.controller.tcp_rot.copy()
        self._steps = 0
        self._reached = 0
        self._max_distance = 0.0
        self._set_start(self.controller.tcp_pos.copy())
        self._record()
        info = self._info()
        if self.reward_type == "dense":
            self._phi = info["potential"] = self._potential()
        return self._obs(), info

    def step(self, action):
        a = check_delta_action(action, self._steps, self.max_steps)
        ctrl = self.controller
        ctrl.apply_action(a, self.action_space.low, self.action_space.high)  # clipped to the bounds
        mujoco.mj_step(self.model, self.data, nstep=_SUBSTEPS)
        n = self._steps = self._steps + 1
        # one compiled call: the marker's record, the vertex reached, the distances, the rotation, the state
        self._reached, self._max_distance, to_start, rot_dev, state = ctrl._kernels.track_update(
            n, self._path, self._pixels, ctrl.tcp_pos, ctrl.tcp_rot, ctrl._qpos, ctrl.finger_qpos_idx,
            self._cam_pos, self._cam_rot, self.camera_matrix, self.vertices, self._reached, self.cover_tolerance,
            self.start, self._max_distance, self._rot0)
        pos = self._path[n]
        covered = self._reached == self._last_vertex
        safety_stop = rot_dev > self.max_rotation
        if self.termination == "paper":
            back = bool(paper_return(pos, self.start, self._max_distance, return_radius=self.return_radius,
                                     leave_distance=self.leave_distance))
        else:
            back = bool(covered and pos[2] < self.start[2] and to_start < self.return_radius)
        success = not safety_stop and back
        terminated = bool(safety_stop or success)
        truncated = bool(not terminated and n >= self.max_steps)
        info = self._info(safety_stop, success, rot_dev, done=terminated or truncated, distance_to_start=to_start)
        reward = float(success)
        if self.reward_type == "dense":
            phi = info["potential"] = self._potential()
            reward, self._phi = shaped_reward(reward, phi, self._phi), phi
        return self._obs(state), reward, terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._render_image()
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
