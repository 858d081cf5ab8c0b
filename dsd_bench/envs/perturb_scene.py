"""Applying a perturbation (:mod:`dsd_bench.envs.perturb`) to one env's scene: at its reset, step and observation.

An env with a non-empty ``perturb`` builds one :class:`ScenePerturbation` from a :class:`SceneHooks` (what the
axes need of it: model, data, controller, how to set a state, which objects stand on the table, its camera and
light, how its observations are laid out: :func:`libero_hooks`, :func:`bridge_hooks`) and calls it instead of
its own ``set_state`` in ``reset``, on each commanded action and on each observation. An unperturbed env never
builds one: its step runs no line of this module.

Each reset first sets the model's parameters (``dynamics``, ``camera``, ``lighting``; restored from the
compiled values, then drawn), then the state: the initial state, the ``layout`` shift, the ``distractor``
placement and the ``robot-init`` offset, each drawn from its own stream until the scene passes its check
(:func:`contact_pairs`: no body touches a body it did not touch in the initial state; objects on the reachable
table, the tcp inside the controller's workspace).

>>> import gymnasium as gym, numpy as np
>>> import dsd_bench
>>> env = gym.make("DSD/LIBERO-Object-v0", task_id=3, obs_mode="state", perturb={"layout": 2})
>>> base = gym.make("DSD/LIBERO-Object-v0", task_id=3, obs_mode="state")
>>> obs, _ = env.reset(seed=5, options={"init_state": 0})
>>> ref, _ = base.reset(seed=5, options={"init_state": 0})
>>> shift = np.hypot(*(obs["objects"][7:9] - ref["objects"][7:9]))   # the second object, on the table
>>> bool(abs(shift - 0.05) < 1e-6)
True
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from dsd_bench import _exact
from dsd_bench.envs.perturb import (ACTION_NOISE, AXES, CAMERA_SHIFT, CHANNEL_SPREAD, DISTRACTORS, DYNAMICS,
                                    IMAGE_NOISE, LAYOUT_SHIFT, LIGHTING, MAX_DRAWS, OBS_NOISE, PERTURB_SEED,
                                    ROBOT_INIT, EpisodeStreams, InfeasiblePerturbationError)

__all__ = ["ScenePerturbation", "SceneHooks", "libero_hooks", "bridge_hooks", "distractor_objects",
           "contact_pairs", "CLEARANCE"]

CLEARANCE = 0.005
"""least gap (m) between two objects' footprint circles after a layout shift or a distractor placement"""
_LIBERO_TABLE = ((0.28, -0.36), (0.72, 0.36))   # where a table object's centre may go (m): reachable, on the table
_LARGE_KINDS = ("basket", "pan", "plate")       # never distractors: too large to find a free spot reliably


@dataclass
class SceneHooks:
    """What the axes need of one env (built by :func:`libero_hooks` / :func:`bridge_hooks`)."""

    model: object
    data: object
    controller: object
    set_state: object
    """``set_state(qpos)``: the env's own (resets the data, teleports the arm)"""
    groups: list
    """layout: ``(radius, [qpos address of the standing object, then of each object stacked on it])``"""
    fixed: list
    """layout / distractor: ``(radius, qpos address)`` of the objects that do not move (on fixtures)"""
    table: tuple
    """``((x_lo, y_lo), (x_hi, y_hi))`` where a moved object's centre may go"""
    object_bodies: list
    """dynamics: the body ids of every free object"""
    camera: str
    light: str | None
    state_std: np.ndarray
    """obs-noise at fraction 1: the ``"state"`` channels' spreads"""
    objects_std: np.ndarray
    """obs-noise at fraction 1: the ``"objects"`` channels' spreads (0 in the empty slots)"""
    images: tuple
    """the observation keys of camera images"""
    distractors: list = field(default_factory=list)
    """``(radius, qpos address, body id)`` of each distractor (parked until placed)"""


def _spreads(n_slots: int, slots_used: int, fixture_kinds=()) -> np.ndarray:
    s = CHANNEL_SPREAD
    per_object = [s["position"]] * 3 + [s["quaternion"]] * 4
    return np.array(per_object * slots_used + [0.0] * 7 * (n_slots - slots_used)
                    + [s[k] if k else 0.0 for k in fixture_kinds])


_STATE_STD = np.array([CHANNEL_SPREAD["position"]] * 3 + [CHANNEL_SPREAD["angle"]] * 3 + [CHANNEL_SPREAD["opening"]])


def libero_hooks(env) -> SceneHooks:
    """The hooks of a :class:`~dsd_bench.envs.libero_style.LiberoStyleEnv` (its scene built, distractors in it)."""
    from dsd_bench.envs.libero_scene import footprint_radius
    from dsd_bench.envs.libero_tasks import FIXTURE_JOINTS, MAX_OBJECTS

    scene, spec = env._scene, env.spec_task
    adr = dict(zip((o.name for o in spec.objects), scene.obj_qpos))
    support = {p.obj: p.on for p in spec.placements}

    def stack(name):   # the object and everything stacked on it, bottom up
        return [adr[name]] + [a for o, on in support.items() if on == name for a in stack(o)]

    groups = [(footprint_radius(spec.object(n)), stack(n)) for n, on in support.items() if on is None]
    fixed = [(footprint_radius(spec.object(n)), adr[n]) for n, on in support.items()
             if on is not None and on not in adr]
    kinds = [None if a < 0 else "slide" if j.endswith("_slide") else "hinge"
             for j, a in zip(FIXTURE_JOINTS[env.suite], scene.fixture_joints)]
    shown = min(MAX_OBJECTS, len(spec.objects) + len(scene.extra_objects))
    return SceneHooks(scene.model, scene.data, scene.controller, scene.set_state, groups, fixed, _LIBERO_TABLE,
                      [scene.model.body(o.name).id for o in tuple(spec.objects) + scene.extra_objects],
                      "agentview", "key", _STATE_STD, _spreads(MAX_OBJECTS, shown, kinds), ("agentview", "wrist"),
                      [(footprint_radius(o), a, scene.model.body(o.name).id)
                       for o, a in zip(scene.extra_objects, scene.extra_qpos)])


def bridge_hooks(env) -> SceneHooks:
    """The hooks of a :class:`~dsd_bench.envs.bridge_like.BridgeLikeEnv` (source and target both stand)."""
    from dsd_bench.envs.libero_scene import footprint_radius

    scene, task = env._scene, env.task
    groups = [(footprint_radius(task.source), [scene.src_qpos]), (footprint_radius(task.target), [scene.tgt_qpos])]
    table = ((0.17 + scene.dx, -0.2), (0.40 + scene.dx, 0.2))
    return SceneHooks(scene.model, scene.data, scene.controller, scene.set_state, groups, [], table,
                      [scene.src_body, scene.tgt_body], "3rd_view", None, _STATE_STD, _spreads(2, 2), ("3rd_view",))


def distractor_objects(suite: str, task_id: int, level: int) -> tuple:
    """The ``distractor`` axis' objects of a LIBERO-style task at ``level``: :data:`~dsd_bench.envs.perturb.DISTRACTORS`
    ``[level]`` objects (named ``distractor_<i>``) copied from the suite's other tasks' objects (from every
    suite's where those are too few), none of a name the task has, no basket, pan or plate; the same for every
    episode (the model holds them), drawn from ``default_rng([PERTURB_SEED, suite index, task_id, axis code])``.
    """
    import dataclasses

    from dsd_bench.envs.libero_tasks import SUITE_MAX_STEPS, get_task, suite_tasks

    n = DISTRACTORS[level]
    if n == 0:
        return ()
    own = {o.name for o in get_task(suite, task_id).objects}

    def candidates(suites):
        seen = {}
        for s in suites:
            for t in suite_tasks(s):
                for o in t.objects:
                    if o.name not in own and o.kind not in _LARGE_KINDS:
                        seen.setdefault(o.name, o)
        return [seen[k] for k in sorted(seen)]

    pool = candidates([suite])
    if len(pool) < n:
        pool = candidates([s for s in ("spatial", "object", "goal", "long") if s in SUITE_MAX_STEPS])
    rng = np.random.default_rng([PERTURB_SEED, list(SUITE_MAX_STEPS).index(suite), task_id, AXES.index("distractor")])
    picks = rng.choice(len(pool), size=n, replace=False)
    return tuple(dataclasses.replace(pool[i], name=f"distractor_{k}") for k, i in enumerate(picks))


def contact_pairs(model, data) -> set:
    """The ``(body, body)`` pairs (ids, the smaller first) in contact in ``data`` (after ``mj_forward``)."""
    bodies = model.geom_bodyid[data.contact.geom[:data.ncon]] if data.ncon else np.zeros((0, 2), int)
    return {(int(min(a, b)), int(max(a, b))) for a, b in bodies}


def _unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / _exact.norm(v)


def _log_uniform(rng, top: float, size=None):
    return np.exp(rng.uniform(-np.log(top), np.log(top), size))


def _wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


class ScenePerturbation:
    """One env's perturbation ``levels`` (canonical, :func:`~dsd_bench.envs.perturb.check_perturb`) on ``hooks``."""

    def __init__(self, levels: dict, hooks: SceneHooks):
        self.levels, self.hooks = dict(levels), hooks
        self.streams = EpisodeStreams()
        m = hooks.model
        self._nominal = {"mass": m.body_mass.copy(), "inertia": m.body_inertia.copy(),
                         "friction": m.geom_friction.copy(), "cam_pos": m.cam_pos.copy(), "cam_quat": m.cam_quat.copy(),
                         "light_pos": m.light_pos.copy(), "light_diffuse": m.light_diffuse.copy(),
                         "head_diffuse": m.vis.headlight.diffuse.copy(), "head_ambient": m.vis.headlight.ambient.copy()}
        self._camera = m.camera(hooks.camera).id
        self._light = None if hooks.light is None else m.light(hooks.light).id
        self._obs_rng = self._action_rng = None

    def level(self, axis: str) -> int:
        return self.levels.get(axis, 0)

    # -- reset --------------------------------------------------------------------------------------------
    def reset(self, qpos: np.ndarray, seed: int | None) -> None:
        """Set the episode's model parameters and initial state ``qpos`` (the unperturbed env's), perturbed."""
        self.streams.reset(seed)
        self._parameters()
        h = self.hooks
        full = np.asarray(qpos, float)
        if h.distractors:   # the distractors' joints come last, parked where the model puts them
            full = np.concatenate([full, h.model.qpos0[len(full):]])
        h.set_state(full)
        baseline = contact_pairs(h.model, h.data)
        if self.level("layout"):
            self._draw("layout", lambda rng: self._layout(rng, baseline))
        if h.distractors:
            self._draw("distractor", lambda rng: self._distractors(rng, baseline))
        if self.level("robot-init"):
            self._draw("robot-init", lambda rng: self._robot_init(rng, baseline))
        self._obs_rng = self.streams.rng("obs-noise") if self.level("obs-noise") else None
        self._action_rng = self.streams.rng("action-noise") if self.level("action-noise") else None

    def _draw(self, axis: str, attempt) -> None:
        rng = self.streams.rng(axis)
        for _ in range(MAX_DRAWS):
            if attempt(rng):
                return
        raise InfeasiblePerturbationError(f"perturb: {axis}:{self.level(axis)}: no feasible draw in {MAX_DRAWS} "
                                          f"(seed {self.streams.seed}, reset {self.streams.k}); expected a lower level")

    def _parameters(self) -> None:
        m, nom = self.hooks.model, self._nominal
        if self.level("dynamics"):
            rng, top = self.streams.rng("dynamics"), DYNAMICS[self.level("dynamics")]
            bodies = np.asarray(self.hooks.object_bodies)
            scale = _log_uniform(rng, top, len(bodies))
            m.body_mass[:] = nom["mass"]
            m.body_inertia[:] = nom["inertia"]
            m.body_mass[bodies] *= scale
            m.body_inertia[bodies] *= scale[:, None]
            m.geom_friction[:] = nom["friction"] * _log_uniform(rng, top)
            mujoco.mj_setConst(m, self.hooks.data)
        if self.level("camera"):
            rng, (shift, degrees) = self.streams.rng("camera"), CAMERA_SHIFT[self.level("camera")]
            c = self._camera
            m.cam_pos[c] = nom["cam_pos"][c] + shift * _unit(rng)
            half, axis = np.deg2rad(degrees) / 2, _unit(rng)
            mujoco.mju_mulQuat(m.cam_quat[c], np.array([np.cos(half), *(np.sin(half) * axis)]), nom["cam_quat"][c])
        if self.level("lighting"):
            rng, (shift, top) = self.streams.rng("lighting"), LIGHTING[self.level("lighting")]
            if self._light is not None:
                m.light_pos[self._light] = nom["light_pos"][self._light] + shift * _unit(rng)
            factor = float(_log_uniform(rng, top))
            m.light_diffuse[:] = nom["light_diffuse"] * factor
            m.vis.headlight.diffuse[:] = nom["head_diffuse"] * factor
            m.vis.headlight.ambient[:] = nom["head_ambient"] * factor

    def _feasible(self, baseline: set) -> bool:
        mujoco.mj_forward(self.hooks.model, self.hooks.data)
        return contact_pairs(self.hooks.model, self.hooks.data) <= baseline

    def _free(self, xy, radius, placed) -> bool:
        (x_lo, y_lo), (x_hi, y_hi) = self.hooks.table
        return (x_lo <= xy[0] <= x_hi and y_lo <= xy[1] <= y_hi
                and all(_exact.norm(xy - p) > radius + r + CLEARANCE for r, p in placed))

    def _layout(self, rng, baseline) -> bool:
        """Move every standing object (and what it carries) by LAYOUT_SHIFT[level] in a random direction."""
        h, d = self.hooks, LAYOUT_SHIFT[self.level("layout")]
        q = h.data.qpos
        start = q.copy()
        placed = [(r, q[a:a + 2].copy()) for r, a in h.fixed]
        for radius, addresses in h.groups:
            angle = rng.uniform(0, 2 * np.pi)
            shift = d * np.array([np.cos(angle), np.sin(angle)])
            xy = start[addresses[0]:addresses[0] + 2] + shift
            if not self._free(xy, radius, placed):
                h.set_state(start)
                return False
            placed.append((radius, xy))
            for a in addresses:
                q[a:a + 2] = start[a:a + 2] + shift
        if self._feasible(baseline):
            return True
        h.set_state(start)
        return False

    def _distractors(self, rng, baseline) -> bool:
        """Place every distractor upright on the table, clear of every object, touching only the table."""
        h = self.hooks
        q = h.data.qpos
        start = q.copy()
        placed = [(r, q[a:a + 2].copy()) for r, a in h.fixed]
        placed += [(r, q[adr[0]:adr[0] + 2].copy()) for r, adr in h.groups]
        (x_lo, y_lo), (x_hi, y_hi) = h.table
        for radius, a, _ in h.distractors:
            xy = np.array([rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)])
            if not self._free(xy, radius, placed):
                h.set_state(start)
                return False
            placed.append((radius, xy))
            yaw = rng.uniform(-np.pi, np.pi)
            q[a:a + 7] = [xy[0], xy[1], 0.0005, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        if self._feasible(baseline | {(0, body) for _, _, body in h.distractors}):
            return True
        h.set_state(start)
        return False

    def _robot_init(self, rng, baseline) -> bool:
        """Offset each arm joint uniformly within +-ROBOT_INIT[level] rad (inside its range)."""
        c, delta = self.hooks.controller, ROBOT_INIT[self.level("robot-init")]
        q0 = self.hooks.data.qpos[c.qpos_idx].copy()
        q = np.clip(q0 + rng.uniform(-delta, delta, len(q0)), c.joint_ranges[:, 0], c.joint_ranges[:, 1])
        c.set_joints(q, gripper=-1.0)
        lo, hi = c.workspace
        if contact_pairs(self.hooks.model, self.hooks.data) <= baseline and np.all((c.tcp_pos >= lo) & (c.tcp_pos <= hi)):
            return True
        c.set_joints(q0, gripper=-1.0)
        return False

    # -- step and observation ----------------------------------------------------------------------------
    def action(self, a: np.ndarray) -> np.ndarray:
        """The commanded action with execution noise (a new array; ``a`` itself unchanged)."""
        if self._action_rng is None:
            return a
        pos, rot = ACTION_NOISE[self.level("action-noise")]
        noisy = np.array(a, dtype=np.float64)
        noisy[:3] += self._action_rng.normal(0.0, pos, 3)
        noisy[3:6] += self._action_rng.normal(0.0, rot, 3)
        return noisy

    def observe(self, obs: dict) -> dict:
        """``obs`` with observation noise (state channels, then each camera image, in that order)."""
        rng = self._obs_rng
        if rng is None:
            return obs
        level = self.level("obs-noise")
        h, frac = self.hooks, OBS_NOISE[level]
        s = obs["state"].astype(np.float64) + rng.normal(size=7) * h.state_std * frac
        s[3:6] = _wrap(s[3:6])
        obs["state"] = np.clip(s, [-2, -2, -2, -np.pi, -np.pi, -np.pi, 0.0], [2, 2, 2, np.pi, np.pi, np.pi, 0.08]
                               ).astype(np.float32)
        o = obs["objects"].astype(np.float64) + rng.normal(size=len(h.objects_std)) * h.objects_std * frac
        obs["objects"] = np.clip(o, -10.0, 10.0).astype(np.float32)
        for key in h.images:
            if key in obs:
                img = obs[key].astype(np.float64) + rng.normal(0.0, IMAGE_NOISE[level], obs[key].shape)
                obs[key] = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        return obs
