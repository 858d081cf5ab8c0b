"""Scripted pick-and-place for the Bridge-like suite (``DSD/Bridge-v0``), reading the state observation.

:func:`pick_place` is a generator (``obs = yield action``): above the source with the
gripper's yaw on the source's, down, close, lift, across to the target, down to just
above its top, open, back up, then hold still until the episode ends (success is
judged at the final step). ``speed`` is the largest tcp move per 5 Hz step (m), so
the same plan doubles as a slower or faster operator (:mod:`dsd_bench.demos.mixture`).

>>> import gymnasium as gym
>>> import dsd_bench
>>> from dsd_bench.experts.protocol import TaskInfo
>>> env = gym.make("DSD/Bridge-v0", task_id=0, obs_mode="state")
>>> policy = BridgeScriptedPolicy()
>>> policy.reset(TaskInfo("bridge", 0, "put the carrot on the plate", seed=0))
>>> obs, info = env.reset(options={"init_state": 0})
>>> truncated = False
>>> while not truncated:
...     obs, reward, terminated, truncated, info = env.step(policy.act(obs)[0])
>>> info["is_success"]
True
"""

from __future__ import annotations

import numpy as np

from dsd_bench import _libm
from dsd_bench._exact import norm

__all__ = ["BridgeScriptedPolicy", "pick_place"]

_SPEED = 0.04  # m per step at 5 Hz


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def _yaw(quat) -> float:
    w, x, y, z = quat
    return float(_libm.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def pick_place(task, speed: float = _SPEED, control_hz: float = 5.0, progress: dict | None = None):
    """The plan for one :class:`~dsd_bench.envs.bridge_tasks.BridgeTask` (send the first observation).

    ``control_hz`` sets how many steps the gripper gets to close/open (0.4 s); a
    ``progress`` dict gets ``progress["done"] = True`` once the object is released.
    A ``kind="push"`` task is pushed instead (:func:`push`).
    """
    if task.kind == "push":
        yield from push(task, speed, control_hz, progress)
        return
    obs = yield None
    src, tgt = task.source, task.target
    objects = np.asarray(obs["objects"], float)
    yaw = _yaw(objects[3:7])
    yaw = _wrap(yaw + np.pi) if abs(_wrap(yaw + np.pi)) < abs(yaw) else yaw  # the symmetric grasp nearer 0

    def act(target, g, yaw_goal):
        nonlocal obs
        s = np.asarray(obs["state"], float)
        e = np.asarray(target, float) - s[:3]
        n = norm(e)
        a = np.zeros(7)
        a[:3] = e * min(1.0, speed / n) if n > 0 else 0.0
        a[3] = np.clip(-s[3], -0.3, 0.3)
        a[4] = np.clip(-s[4], -0.3, 0.3)
        a[5] = np.clip(_wrap(yaw_goal - s[5]), -0.3, 0.3)
        a[6] = g
        obs = yield a
        return n

    def move(target, g, yaw_goal, tol=0.006, max_steps=max(30, round(8 * control_hz))):
        for _ in range(max_steps):
            s = np.asarray(obs["state"], float)
            if norm(np.asarray(target) - s[:3]) < tol and abs(_wrap(yaw_goal - s[5])) < 0.05:
                return
            yield from act(target, g, yaw_goal)

    def hold(target, g, yaw_goal, steps):
        for _ in range(steps):
            yield from act(target, g, yaw_goal)

    p = objects[:3]
    grasp_z = max(0.011, src.height * 0.5)
    yield from move([p[0], p[1], src.height + 0.05], -1.0, yaw, tol=0.01)
    p = np.asarray(obs["objects"][:3], float)
    yield from move([p[0], p[1], grasp_z], -1.0, yaw, tol=0.005)
    grip_steps = max(2, round(0.4 * control_hz))
    yield from hold([p[0], p[1], grasp_z], 1.0, yaw, grip_steps)
    lift = max(0.09, tgt.height + src.height + 0.04)
    yield from move([p[0], p[1], lift], 1.0, yaw, tol=0.015)
    t = np.asarray(obs["objects"][7:10], float)
    yield from move([t[0], t[1], lift], 1.0, yaw, tol=0.008)
    held_offset = float(obs["state"][2]) - float(obs["objects"][2])  # tcp above the source's bottom
    drop = t[2] + tgt.height + held_offset + (0.004 if tgt.kind != "basket" else -tgt.height + 0.012)
    yield from move([t[0], t[1], drop], 1.0, yaw, tol=0.005)
    yield from hold([t[0], t[1], drop], -1.0, yaw, grip_steps)
    if progress is not None:
        progress["done"] = True
    while True:
        yield from act([t[0], t[1], lift], -1.0, yaw)


def push(task, speed: float = _SPEED, control_hz: float = 5.0, progress: dict | None = None):
    """Push ``task.source`` along the table towards ``task.target`` with the closed gripper until they touch."""
    obs = yield None
    o = np.asarray(obs["objects"], float)
    src, tgt = o[:2], o[7:9]
    d = (tgt - src) / max(norm(tgt - src), 1e-9)
    r_src = float(np.hypot(*task.source.size[:2]))
    r_tgt = float(task.target.size[0])
    behind = src - d * (r_src + 0.03)
    z_low = 0.015

    def go(target, g, tol, max_steps=max(30, round(8 * control_hz)), step=speed):
        nonlocal obs
        for _ in range(max_steps):
            s = np.asarray(obs["state"], float)
            e = np.asarray(target, float) - s[:3]
            n = norm(e)
            if n < tol:
                return
            a = np.zeros(7)
            a[:3] = e * min(1.0, step / n)
            a[3:6] = np.clip(-s[3:6], -0.3, 0.3)
            a[6] = g
            obs = yield a

    yield from go([behind[0], behind[1], 0.08], 1.0, 0.01)
    yield from go([behind[0], behind[1], z_low], 1.0, 0.006)
    end = tgt - d * (r_tgt + r_src * 0.5)
    yield from go([end[0], end[1], z_low], 1.0, 0.006, step=0.6 * speed)
    if progress is not None:
        progress["done"] = True
    while True:
        yield from go([end[0], end[1], 0.08], 1.0, 0.0, max_steps=1)


class BridgeScriptedPolicy:
    """Harness policy (``reset(task)``, ``act(obs) -> (1, 7)``) for ``DSD/Bridge-v0`` (``obs_mode="state"`` suffices)."""

    name = "scripted"

    def __init__(self, speed: float = _SPEED):
        self.speed = float(speed)
        self._gen = None

    def reset(self, task) -> None:
        from dsd_bench.envs.bridge_tasks import BRIDGE_TASKS

        self.task = BRIDGE_TASKS[task.task_id]
        self._gen = None

    def act(self, observation) -> np.ndarray:
        if self._gen is None:
            self._gen = pick_place(self.task, self.speed)
            next(self._gen)
        return self._gen.send(observation)[None]
