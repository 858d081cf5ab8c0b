"""The policy protocol every policy follows (scripted experts, learned policies, users' own).

A policy is any object with

* ``reset(task: TaskInfo) -> None``: called before each episode with the task and
  the episode's seed (all of the policy's randomness must come from it);
* ``act(observation) -> array``: given one observation (the env's, un-batched),
  return either a **raw action chunk** ``(k, D)`` (or one action ``(D,)``) in raw
  physical units (m, rad, gripper -1 open / +1 close) - the harness executes the
  ``k`` actions before asking again - or, when the policy has an attribute
  ``outputs = "tokens"`` and a ``codec``, one chunk of **tokens** ``(L,)``, which
  the harness decodes with ``policy.codec`` (and ``policy.dataset`` statistics);
* optionally ``act_batch(observations, rngs) -> list of chunks``: the chunk ``act`` would return for each
  observation (``rngs``: per observation, the generator ``numpy.random.default_rng(task.seed)`` that ``reset``
  would seed), from one call. A worker then plays several episodes side by side and asks once per step for all
  that need a chunk (the reference VLA: one forward pass).

The protocol lives here, at the bottom of the policy layers, so that the scripted
experts, the demo generators and the harness (:mod:`dsd_bench.harness.policies`, which
re-exports :class:`TaskInfo`) share it without importing each other upwards.

>>> import numpy as np
>>> class StandStill:
...     def reset(self, task):
...         self.dim = task.action_dim
...     def act(self, observation):
...         return np.zeros((5, self.dim))     # a 5-step chunk of zero motion
>>> p = StandStill(); p.reset(TaskInfo("lighttrack", 0, "trace", seed=1, action_dim=7)); p.act(None).shape
(5, 7)
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["TaskInfo"]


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
