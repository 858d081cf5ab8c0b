"""A physics-free env that echoes the native action it receives into ``info`` (wrapper oracle)."""

import gymnasium as gym
import numpy as np

from dsd_bench.actions import ActionLayout
from dsd_bench.wrappers.adapters import ActionAdapter


class EchoEnv(gym.Env):
    """Native action = the raw physical 7-D action (this package's convention), in a box."""

    metadata = {"render_modes": []}

    def __init__(self, dim: int = 7, bound: float = 0.05, max_steps: int = 50, terminate_at: int | None = None):
        self.layout = ActionLayout() if dim == 7 else ActionLayout(rotation="none")
        low = np.full(dim, -bound, np.float32)
        high = np.full(dim, bound, np.float32)
        if dim == 7:
            low[3:6], high[3:6] = -np.pi, np.pi
        low[-1], high[-1] = -1.0, 1.0
        self.action_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float64)
        self.action_adapter = ActionAdapter.identity(self.layout, low, high, name="echo")
        self.max_steps, self.terminate_at = max_steps, terminate_at
        self._pos = np.zeros(3)
        self._t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._pos = self.np_random.uniform(-0.1, 0.1, 3)
        self._t = 0
        return self._pos.copy(), {}

    def step(self, action):
        self._t += 1
        self._pos = self._pos + np.asarray(action[:3], np.float64)
        terminated = self.terminate_at is not None and self._t >= self.terminate_at
        truncated = self._t >= self.max_steps
        reward = -float(np.linalg.norm(self._pos))
        return self._pos.copy(), reward, terminated, truncated, {"native": np.array(action, copy=True), "t": self._t}
