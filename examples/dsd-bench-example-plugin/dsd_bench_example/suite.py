"""``example-waypoints``: a point that must visit a task's waypoints in order, driven by 7-D delta-EEF actions.

The env (``Example/Waypoints-v0``) is the smallest thing dsd-bench's harness plays: the translation of the raw
action ``(dx, dy, dz, roll, pitch, yaw, g)`` (m, clipped to +-2 cm per step) moves the point; rotation and
gripper are ignored. A waypoint counts as visited within 1 cm; the episode succeeds (and terminates) when the
last one is, and is truncated after ``max_steps`` (default 120). The start is drawn from the episode seed within
2 cm of the origin. Observation: ``Box(6)``, the point's position and the next waypoint's (m).

Tasks, as data: 0 a square's four corners (10 cm sides, in the x-y plane), 1 a zigzag rising in z, 2 one far
point (30 cm away, which the expert reaches at full speed). The scripted expert heads for the next waypoint at
1.5 cm per step (slowing within reach), so its demos have constant speed and changing direction.

>>> import numpy as np
>>> env = WaypointsEnv(task_id=0)
>>> obs, _ = env.reset(seed=1)
>>> expert = WaypointsExpert()
>>> for _ in range(120):
...     obs, reward, terminated, truncated, info = env.step(expert.act(obs)[0])
...     if terminated or truncated:
...         break
>>> info["success"], info["visited"]
(True, 4)
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from dsd_bench.suites.suite import Suite

__all__ = ["WaypointsEnv", "WaypointsExpert", "WAYPOINTS", "SUITE"]

WAYPOINTS = (
    ((0.1, 0.0, 0.0), (0.1, 0.1, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.0)),
    ((0.05, 0.0, 0.02), (0.1, 0.05, 0.04), (0.15, 0.0, 0.06), (0.2, 0.05, 0.08)),
    ((0.3, 0.0, 0.0),),
)
MAX_STEP, REACH = 0.02, 0.01


class WaypointsEnv(gym.Env):
    """A point visiting ``WAYPOINTS[task_id]`` in order (module docstring)."""

    metadata = {"render_modes": []}

    def __init__(self, task_id: int = 0, max_steps: int = 120):
        if task_id not in range(len(WAYPOINTS)):
            raise ValueError(f"task_id: expected one of 0..{len(WAYPOINTS) - 1}, received {task_id!r}")
        self.waypoints = np.asarray(WAYPOINTS[task_id], dtype=np.float64)
        self.max_steps = max_steps
        high = np.array([MAX_STEP] * 3 + [0.5] * 3 + [1.0])
        self.action_space = gym.spaces.Box(-high, high, dtype=np.float64)
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (6,), np.float64)

    def _obs(self) -> np.ndarray:
        target = self.waypoints[min(self.visited, len(self.waypoints) - 1)]
        return np.concatenate([self.pos, target])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos, self.visited, self.t = self.np_random.uniform(-0.02, 0.02, 3), 0, 0
        return self._obs(), {"visited": 0}

    def step(self, action):
        self.pos = self.pos + np.clip(np.asarray(action, dtype=np.float64)[:3], -MAX_STEP, MAX_STEP)
        self.t += 1
        if np.sqrt(((self.pos - self.waypoints[self.visited]) ** 2).sum()) < REACH:
            self.visited += 1
        success = self.visited == len(self.waypoints)
        info = {"success": success, "visited": self.visited}
        return self._obs(), float(success), success, self.t >= self.max_steps and not success, info


class WaypointsExpert:
    """Heads for the observed next waypoint at 1.5 cm per step, slowing down within reach; one-step chunks."""

    speed = 0.015

    def reset(self, task) -> None:
        pass

    def act(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float64)
        delta = obs[3:] - obs[:3]
        dist = float(np.sqrt((delta ** 2).sum()))
        step = delta if dist <= self.speed else delta * (self.speed / dist)
        return np.concatenate([step, np.zeros(3), [-1.0]])[None]


SUITE = Suite(
    name="example-waypoints", env_id="Example/Waypoints-v0",
    tasks=("visit the corners of the square", "follow the rising zigzag", "go to the far point"),
    task_kwargs=({"task_id": 0}, {"task_id": 1}, {"task_id": 2}), default_episodes=10,
    scripted="dsd_bench_example.suite:WaypointsExpert", env_entry_point="dsd_bench_example.suite:WaypointsEnv",
    rl=False)
