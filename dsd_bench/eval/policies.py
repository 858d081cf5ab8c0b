"""The policy protocol the harness runs, and the built-in policies.

A policy is any object with

* ``reset(task: TaskInfo) -> None``: called before each episode with the task and
  the episode's seed (all of the policy's randomness must come from it);
* ``act(observation) -> array``: given one observation (the env's, un-batched),
  return either a **raw action chunk** ``(k, D)`` (or one action ``(D,)``) in raw
  physical units (m, rad, gripper -1 open / +1 close) - the harness executes the
  ``k`` actions before asking again - or, when the policy has an attribute
  ``outputs = "tokens"`` and a ``codec``, one chunk of **tokens** ``(L,)``, which
  the harness decodes with ``policy.codec`` (and ``policy.dataset`` statistics).

>>> import numpy as np
>>> class StandStill:
...     def reset(self, task):
...         self.dim = task.action_dim
...     def act(self, observation):
...         return np.zeros((5, self.dim))     # a 5-step chunk of zero motion
>>> p = StandStill(); p.reset(TaskInfo("lighttrack", 0, "trace", seed=1, action_dim=7)); p.act(None).shape
(5, 7)

``dsd-bench run --policy module:factory`` calls ``factory(suite=..., codec=...)`` to
build a user's policy.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsd_bench.errors import UnknownNameError

__all__ = ["TaskInfo", "RandomPolicy", "load_policy", "BUILTIN_POLICIES"]

BUILTIN_POLICIES = ("scripted", "random")


@dataclass(frozen=True)
class TaskInfo:
    """What a policy learns at ``reset``: suite, task, instruction, the episode seed and the ``reset`` options."""

    suite: str
    task_id: int
    task: str
    seed: int
    action_dim: int = 7
    action_low: tuple | None = None
    action_high: tuple | None = None
    options: dict | None = None


class RandomPolicy:
    """Uniform random raw actions inside the env's action box, one chunk of ``chunk_len`` at a time."""

    name = "random"

    def __init__(self, chunk_len: int = 1):
        self.chunk_len = chunk_len
        self._rng = None

    def reset(self, task: TaskInfo) -> None:
        self._rng = np.random.default_rng(task.seed)
        self._low = np.asarray(task.action_low if task.action_low is not None else [-1.0] * task.action_dim)
        self._high = np.asarray(task.action_high if task.action_high is not None else [1.0] * task.action_dim)

    def act(self, observation) -> np.ndarray:
        return self._rng.uniform(self._low, self._high, (self.chunk_len, self._low.shape[0]))


def load_policy(spec: str, suite, codec=None):
    """Build a policy from ``--policy``: ``scripted``, ``random``, a checkpoint directory, or ``module:factory``."""
    if spec == "random":
        return RandomPolicy()
    if spec == "scripted":
        return suite.make_scripted_policy()
    if Path(spec).is_dir():
        from dsd_bench.baselines import load_checkpoint_policy  # torch, lazily

        return load_checkpoint_policy(spec)
    if ":" in spec:
        module, _, attr = spec.partition(":")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise UnknownNameError(f"policy {spec!r}: cannot import {attr!r} from module {module!r} ({exc})") from exc
        return factory(suite=suite.name, codec=codec)
    raise UnknownNameError(f"policy: expected one of {list(BUILTIN_POLICIES)}, a checkpoint directory, or "
                           f"'module:factory', received {spec!r}")
