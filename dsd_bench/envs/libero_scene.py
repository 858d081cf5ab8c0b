"""The scene of one LIBERO-style task: compiled model, data, controller, predicates, initial states, potential.

:class:`LiberoScene` is what :class:`~dsd_bench.envs.libero_style.LiberoStyleEnv` steps;
:meth:`LiberoScene.potential` is its ``reward_type="dense"`` potential (the goal
predicates' mean progress, :mod:`dsd_bench.envs.core.shaping`).

>>> import numpy as np
>>> from dsd_bench.envs.libero_tasks import get_task
>>> scene = LiberoScene(get_task("object", 3))
>>> scene.set_state(scene.sample_state(np.random.default_rng(0)))
>>> scene.spec.goal, scene.goal_status()
((('In', 'bbq_sauce', 'basket'),), [False])
>>> 0.0 < scene.potential() < 1.0
True
"""

from __future__ import annotations

import numpy as np

from dsd_bench import _exact
from dsd_bench.envs.core.controller import DeltaEEFController
from dsd_bench.envs.core.shaping import fraction_potential, reach_place_potential
from dsd_bench.envs.libero_tasks import FIXTURE_JOINTS, MAX_OBJECTS, TaskSpec
from dsd_bench.envs.manipulation import (DOOR_OPEN_THRESHOLD, DRAWERS, OPEN_THRESHOLD, TURN_ON_THRESHOLD, Predicates,
                                         scene_xml)
from dsd_bench.errors import OutOfRangeError

import mujoco  # noqa: E402,I001

__all__ = ["LiberoScene", "footprint_radius"]

_CONTROL_HZ, _TIMESTEP = 20, 0.005
_SUBSTEPS = round(1 / (_CONTROL_HZ * _TIMESTEP))
_SETTLE_STEPS = 10
_FINGER_KP = 800.0
_FINGER_DAMPING = 10.0
_FINGER_RATE = 0.008  # most a finger's servo target moves per control step (m): no tunnelling through walls
_WORKSPACE = ((0.25, -0.45, 0.005), (0.85, 0.45, 0.6))


def footprint_radius(o) -> float:
    """Radius (m) of a circle around an object's footprint that placements keep apart (a bowl's or basket's
    corners included)."""
    return (float(np.hypot(o.size[0], o.half_width)) if o.kind == "box" else
            float(o.size[0] * (1.42 if o.kind in ("bowl", "basket") else 1.0)))


class LiberoScene:
    """Compiled model + data + controller + predicates of one task."""

    def __init__(self, spec: TaskSpec, offscreen=(640, 480), fixture_joints=FIXTURE_JOINTS["spatial"],
                 extra_objects=()):
        """``extra_objects``: :class:`~dsd_bench.envs.manipulation.ObjectSpec` s added after the task's (the
        ``distractor`` perturbation's, :mod:`dsd_bench.envs.perturb_scene`); their free joints come after every
        other joint, and :meth:`objects_vector` shows them in the empty slots (as many as there are)."""
        self.spec = spec
        self.extra_objects = tuple(extra_objects)
        self.model = mujoco.MjModel.from_xml_string(scene_xml(tuple(spec.objects) + self.extra_objects,
                                                              spec.fixtures, regions=spec.regions,
                                                              offscreen=offscreen, timestep=_TIMESTEP))
        self.data = mujoco.MjData(self.model)
        self.controller = DeltaEEFController(self.model, self.data, workspace=_WORKSPACE)
        for a in self.controller.finger_act:  # a firmer squeeze than the core's default (no slip under gravity)
            self.model.actuator_gainprm[a, 0] = _FINGER_KP
            self.model.actuator_biasprm[a, 1] = -_FINGER_KP
        for side in ("left", "right"):  # damped fingers: a firm squeeze without chatter
            self.model.dof_damping[self.model.joint(f"finger_{side}").dofadr[0]] = _FINGER_DAMPING
        self.predicates = Predicates(self.model, self.data, spec.objects)
        m = self.model
        self.obj_qpos = [m.joint(f"{o.name}_joint").qposadr[0] for o in spec.objects]
        self.extra_qpos = [m.joint(f"{o.name}_joint").qposadr[0] for o in self.extra_objects]
        self.fixture_joints = []
        for name in fixture_joints:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            self.fixture_joints.append(m.jnt_qposadr[jid] if jid >= 0 else -1)
        # objects_vector as one gather: out[dst] = qpos[src] (each object's 7 values, then the fixture joints)
        shown = (self.obj_qpos + self.extra_qpos)[:MAX_OBJECTS]
        pairs = [(7 * i + j, a + j) for i, a in enumerate(shown) for j in range(7)]
        pairs += [(7 * MAX_OBJECTS + k, a) for k, a in enumerate(self.fixture_joints) if a >= 0]
        self._gather_dst, self._gather_src = (np.array(v, np.int64) for v in zip(*pairs))
        self._n_objects_vector = MAX_OBJECTS * 7 + len(self.fixture_joints)

    def objects_vector(self, limit: float = 0.0) -> np.ndarray:
        """``float32``: each object's ``qpos`` (position, quaternion) in ``spec.objects`` order (zeros in the
        empty slots up to :data:`MAX_OBJECTS`), then the fixture joints; clipped to ``[-limit, limit]`` where
        ``limit > 0`` (the env's ``"objects"`` observation: ``limit=10``)."""
        return self.controller._kernels.gather_objects(self.data.qpos, self._gather_src, self._gather_dst,
                                                       self._n_objects_vector, float(limit))

    def _surface(self, on: str, placed: dict):
        """(centre xy, surface z, rotation) of what an object is placed on."""
        d = self.data
        if on in placed:
            o = self.spec.object(on)
            pos = placed[on]
            return pos[:2], pos[2] + o.height, np.eye(3)
        sid = self.model.site(f"region_{on}").id
        c, size = d.site_xpos[sid], self.model.site_size[sid]
        if on in DRAWERS:  # the drawer's front half (outside the carcass when the drawer is open)
            return np.array([c[0] - size[0] * 0.5, c[1]]), c[2] - size[2] + 0.01, np.eye(3)
        return c[:2].copy(), c[2], np.eye(3)

    def sample_state(self, rng: np.random.Generator) -> np.ndarray:
        """Sample the placements, let the objects settle with the arm at home; returns qpos."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.controller.reset_to_home()
        for name, v in self.spec.joints.items():
            d.qpos[m.joint(name).qposadr[0]] = v
        mujoco.mj_forward(m, d)
        placed: dict[str, np.ndarray] = {}
        radius = {o.name: footprint_radius(o) for o in self.spec.objects}
        for p in self.spec.placements:
            for _ in range(100):
                xy = np.asarray(p.xy, float) + rng.uniform(-p.jitter, p.jitter, 2)
                yaw = p.heading + rng.uniform(-p.yaw, p.yaw)
                z = 0.0
                if p.on is not None:
                    c, z, _ = self._surface(p.on, placed)
                    xy = c + xy
                    break
                if all(_exact.norm(xy - placed[o][:2]) > radius[o] + radius[p.obj] + 0.005
                       for o in placed if self._on_table(o)):
                    break
            else:  # pragma: no cover - the layouts leave room
                raise OutOfRangeError(f"init state: no free spot for {p.obj!r} near {p.xy}")
            placed[p.obj] = np.array([xy[0], xy[1], z + 0.001])
            a = self.obj_qpos[self.spec.objects.index(self.spec.object(p.obj))]
            d.qpos[a:a + 3] = placed[p.obj]
            d.qpos[a + 3:a + 7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
            mujoco.mj_forward(m, d)
        self._placements_on = {p.obj: p.on for p in self.spec.placements}
        d.qvel[:] = 0
        for _ in range(_SETTLE_STEPS):
            self.controller.apply(np.zeros(3), np.eye(3), -1.0)
            mujoco.mj_step(m, d, nstep=_SUBSTEPS)
        return d.qpos.copy()

    def _on_table(self, name):
        return next(p.on for p in self.spec.placements if p.obj == name) is None

    def set_state(self, qpos: np.ndarray) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        self.controller.set_joints(qpos[self.controller.qpos_idx], gripper=-1.0)

    def goal_status(self) -> list[bool]:
        return [bool(self.predicates.evaluate(p)) for p in self.spec.goal]

    def success(self) -> bool:
        return all(self.goal_status())


    # -- the dense reward's potential (LiberoStyleEnv's *Rewards*) ---------------------------------
    def potential(self) -> float:
        """``phi`` in ``[0, 1]``: the mean over ``spec.goal`` of each predicate's potential (1 where it holds)."""
        return float(np.mean([self._predicate_potential(p) for p in self.spec.goal]))

    def _predicate_potential(self, predicate: tuple) -> float:
        preds = self.predicates
        if preds.evaluate(predicate):
            return 1.0
        name, *args = predicate
        if name in ("On", "In"):
            return reach_place_potential(self.controller.tcp_pos, preds.pos(args[0]), self.place_target(name, args[1]))
        if name == "TurnOn":
            return fraction_potential(preds.knob_angle(), TURN_ON_THRESHOLD)
        opened = fraction_potential(preds.drawer_opening(args[0]),
                                    DOOR_OPEN_THRESHOLD if args[0] == "microwave" else OPEN_THRESHOLD)
        return opened if name == "Open" else 1.0 - opened  # Close / Closed

    def place_target(self, kind: str, b: str) -> np.ndarray:
        """Where an object's bottom centre rests when ``On``/``In(., b)`` holds (world, m): ``On`` an object, on
        its top centre, ``On`` a region, its box's centre; ``In``, the floor centre of ``b``'s inner box
        (:meth:`~dsd_bench.envs.manipulation.ObjectSpec.inner_box`) or of the region's box."""
        d = self.data
        if b in self.predicates.objects:
            body, spec = d.body(b), self.predicates.objects[b]
            rot = body.xmat.reshape(3, 3)
            if kind == "On":
                return body.xpos + rot[:, 2] * spec.height
            offset, half = spec.inner_box()
            return body.xpos + _exact.matmul(rot, offset) - rot[:, 2] * half[2]
        site = d.site(f"region_{b}")
        if kind == "On":
            return site.xpos.copy()
        return site.xpos - site.xmat.reshape(3, 3)[:, 2] * self.model.site_size[site.id][2]
