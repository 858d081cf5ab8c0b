"""``DSDActionWrapper``: act in the Direction-Scale Decomposition space of any delta-EEF env."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from dsd_bench.actions import ActionLayout, ScaleNormalizer
from dsd_bench.actions._single import dsd_to_raw_one
from dsd_bench.actions.dsd import MIN_DIRECTION_NORM
from dsd_bench.errors import AdapterError, ArgumentTypeError, NonFiniteError, ShapeError
from dsd_bench.wrappers.adapters import ActionAdapter, adapter_for

__all__ = ["DSDActionWrapper"]


class DSDActionWrapper(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """Makes the action space the DSD space, per arm ``(s_pos, s_ori, g, n_pos[3], n_ori[3])``.

    Translation-only envs (Meta-World, Fetch) get ``(s_pos, g, n_pos[3])``. The
    action space is a float32 ``Box``:

    * scales: ``[-1, 1]`` when a ``scale_normalizer`` is given (the wrapper
      denormalizes them), otherwise physical ``[0, s_max]`` with ``s_max`` the
      largest magnitude the env can execute (:meth:`ActionAdapter.max_scales`);
    * gripper: the native gripper range expressed in raw units (-1 open, +1 close);
    * directions: ``[-1, 1]``; they are renormalized, and a direction of norm
      below 1e-6 is an error.

    ``action()`` converts DSD -> raw physical (:func:`~dsd_bench.actions.dsd_to_raw`)
    -> native through the env's :class:`~dsd_bench.wrappers.adapters.ActionAdapter`
    (found by :func:`~dsd_bench.wrappers.adapters.adapter_for` unless ``adapter=`` is given).

    >>> import gymnasium as gym, numpy as np
    >>> from dsd_bench.actions import ActionLayout
    >>> from dsd_bench.wrappers import DSDActionWrapper
    >>> from dsd_bench.wrappers.adapters import ActionAdapter
    >>> class Echo(gym.Env):  # stands in for any translation-only env
    ...     metadata = {}
    ...     action_space = gym.spaces.Box(-1, 1, (4,))
    ...     observation_space = gym.spaces.Box(-1, 1, (1,))
    ...     def step(self, a): return np.zeros(1, np.float32), 0.0, False, False, {"native": a}
    ...     def reset(self, *, seed=None, options=None): return np.zeros(1, np.float32), {}
    >>> adapter = ActionAdapter.linear("xyz-cm", ActionLayout(rotation="none"), units=[0.01, 0.01, 0.01, 1.0])
    >>> env = DSDActionWrapper(Echo(), adapter=adapter)
    >>> env.action_space.shape
    (5,)
    >>> _, _, _, _, info = env.step(np.array([0.005, 1.0, 0.0, 0.0, 1.0]))  # 5 mm straight up, close
    >>> info["native"]
    array([0. , 0. , 0.5, 1. ], dtype=float32)
    """

    def __init__(self, env: gym.Env, layout: ActionLayout | None = None,
                 scale_normalizer: ScaleNormalizer | None = None, adapter: ActionAdapter | None = None):
        gym.utils.RecordConstructorArgs.__init__(self, layout=layout, scale_normalizer=scale_normalizer,
                                                 adapter=adapter)
        gym.ActionWrapper.__init__(self, env)
        if adapter is not None and not isinstance(adapter, ActionAdapter):
            raise ArgumentTypeError(f"adapter: expected an ActionAdapter, received {type(adapter).__name__}")
        self.adapter = adapter if adapter is not None else adapter_for(env)
        if layout is not None and layout != self.adapter.layout:
            raise AdapterError(f"layout: {layout} does not match the env adapter's {self.adapter.layout}")
        self.layout = self.adapter.layout
        if scale_normalizer is not None:
            if not isinstance(scale_normalizer, ScaleNormalizer):
                raise ArgumentTypeError(f"scale_normalizer: expected a ScaleNormalizer, received "
                                        f"{type(scale_normalizer).__name__}")
            if scale_normalizer.layout != self.layout:
                raise AdapterError(f"scale_normalizer: is for {scale_normalizer.layout}, the env is {self.layout}")
        self.scale_normalizer = scale_normalizer
        self.action_space = self._dsd_space()
        self._native_dtype = env.action_space.dtype

    def _dsd_space(self) -> gym.spaces.Box:
        layout = self.layout
        low = np.full(layout.dsd_dim, -1.0)
        high = np.ones(layout.dsd_dim)
        scales = layout.dsd_scale_index
        if self.scale_normalizer is None:
            low[scales], high[scales] = 0.0, self.adapter.max_scales()
        raw_lo, raw_hi = self.adapter.raw_bounds()
        low[layout.dsd_gripper_index] = raw_lo[layout.raw_gripper_index]
        high[layout.dsd_gripper_index] = raw_hi[layout.raw_gripper_index]
        return gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)

    def dsd_to_native(self, dsd: np.ndarray) -> np.ndarray:
        """A DSD action (normalized if the wrapper has a normalizer) -> the env's native action."""
        a = np.asarray(dsd, dtype=np.float64)
        if a.shape != (self.layout.dsd_dim,):
            raise ShapeError(f"action: expected shape ({self.layout.dsd_dim},) "
                             f"(DSD {', '.join(self.layout.dsd_names)}), received {a.shape}")
        values = a.tolist()
        if not all(map(math.isfinite, values)):
            raise NonFiniteError(f"action: expected finite values, received {values}")
        if self.scale_normalizer is not None:
            values = self.scale_normalizer.denormalize_list(values)
        raw = dsd_to_raw_one(values, self.layout, MIN_DIRECTION_NORM)
        return np.array(self.adapter.to_native_list(raw), dtype=self._native_dtype)

    def action(self, action):
        return self.dsd_to_native(action)
