"""When each predicted action runs: an inference latency counted in control steps, and the chunk transition.

A chunked policy on a robot keeps moving while its next chunk is computed. With latency ``K`` the chunk computed
from the observation at step ``t`` first acts at step ``t + K``; meanwhile the previous chunk continues, and before
the first chunk arrives the env's null action holds (zero motion, gripper open). ``K = 0`` is the synchronous
protocol every run used before (``--latency measured`` sets ``K`` from a served policy's timed round trip:
:mod:`dsd_bench.harness.measured_latency`). A chunk is asked for when the active one has ``K`` actions left, so that it
arrives as the old one runs out; three transitions say what happens then (``TRANSITIONS``):

* ``switch``: the new chunk's first action runs at ``t + K`` (it was predicted for ``t``: stale by ``K`` steps);
* ``skip``: its first ``K`` actions are dropped, as their time has passed: action ``j`` runs at ``t + j``
  (real-time chunking's simplest form);
* ``ensemble``: ACT's temporal ensembling: the policy is asked at every step, and the action at step ``u`` is the
  weighted mean of every arrived chunk's prediction for ``u`` (chunk issued at ``s`` predicts ``u`` with its
  action ``u - s``), weight ``exp(-ENSEMBLE_M * i)`` for the ``i``-th oldest (ACT's ``m = 0.01``: the oldest
  prediction weighs most).

Which action runs when, for 4-action chunks and ``K = 2`` (``a`` asked at step 0, ``-`` the null action)::

    step        0   1   2   3   4   5   6   7   8
    switch      -   -   a0  a1  a2  a3  b0  b1  b2     (b asked at 4, when a had 2 actions left)
    skip        -   -   a2  a3  b2  b3  c2  c3  d2     (b asked at 2, c at 4, ...: each arrives 2 steps late)

>>> import numpy as np
>>> def played(transition, steps=9):
...     s, out = ChunkSchedule(latency=2, transition=transition, null_action=np.array([-1.0])), []
...     for t in range(steps):
...         if s.wants_chunk():
...             s.submit(np.arange(4.0)[:, None] + 10 * t)   # the chunk asked at t: 10t, 10t + 1, ...
...         out.append(int(s.next_action()[0]))
...     return out
>>> played("switch"), played("skip")
([-1, -1, 0, 1, 2, 3, 40, 41, 42], [-1, -1, 2, 3, 22, 23, 42, 43, 62])
"""

from __future__ import annotations

from collections import deque

import numpy as np

from dsd_bench.errors import OutOfRangeError, ShapeError, UnknownNameError

__all__ = ["TRANSITIONS", "ENSEMBLE_M", "ChunkSchedule", "check_latency", "check_transition", "null_action"]

TRANSITIONS = ("switch", "skip", "ensemble")
ENSEMBLE_M = 0.01
"""ACT's temporal-ensembling weight: the ``i``-th oldest prediction of an action weighs ``exp(-ENSEMBLE_M * i)``"""


def check_latency(latency) -> int:
    """``latency`` as a number of control steps >= 0, else an error naming it."""
    if isinstance(latency, bool) or not isinstance(latency, (int, np.integer)):
        raise OutOfRangeError(f"latency: expected a whole number of control steps >= 0, received {latency!r}")
    if latency < 0:
        raise OutOfRangeError(f"latency: expected a whole number of control steps >= 0, received {latency}")
    return int(latency)


def check_transition(transition) -> str:
    if transition not in TRANSITIONS:
        raise UnknownNameError(f"transition: expected one of {list(TRANSITIONS)}, received {transition!r}")
    return transition


def null_action(space) -> np.ndarray:
    """The action that holds still: zero motion and, for a 7-D (or 7k-D) delta-EEF action, the gripper open
    (-1, the raw convention), clipped into ``space``."""
    dim = int(np.prod(space.shape))
    action = np.zeros(dim)
    if dim % 7 == 0:
        action[6::7] = -1.0
    return np.clip(action, space.low, space.high)


class ChunkSchedule:
    """Which action runs at each step, given the chunks a policy returns (see the module docstring).

    Each step: ``if schedule.wants_chunk(): schedule.submit(policy(observation))``, then
    ``env.step(schedule.next_action())``. With ``latency=0`` and ``switch`` (the defaults) this is the synchronous
    protocol: a chunk is asked for when the last one is used up and its first action runs at once.
    """

    def __init__(self, latency: int = 0, transition: str = "switch", null_action=None):
        self.latency, self.transition = check_latency(latency), check_transition(transition)
        self.null = None if null_action is None else np.asarray(null_action, np.float64)
        self.t = 0                # the step whose action next_action returns
        self.active = deque()     # switch / skip: the actions still to run of the chunk in use
        self.pending = None       # switch / skip: (arrival step, chunk) of the chunk asked for
        self.chunks = []          # ensemble: (issue step, chunk), oldest first

    def _arrive(self) -> None:
        if self.pending is not None and self.pending[0] <= self.t:
            _, issued, chunk = self.pending
            self.active = deque(chunk[self.t - issued:] if self.transition == "skip" else chunk)
            self.pending = None

    def wants_chunk(self) -> bool:
        """Whether the policy must be asked now (at step :attr:`t`, from the current observation)."""
        if self.transition == "ensemble":
            return True
        self._arrive()
        return self.pending is None and len(self.active) <= self.latency

    def submit(self, chunk) -> None:
        """The chunk the policy returned for the observation at step :attr:`t`; it arrives at ``t + latency``."""
        chunk = np.asarray(chunk, np.float64)
        if chunk.ndim != 2 or len(chunk) == 0:
            raise ShapeError(f"chunk: expected a (k, D) array with k >= 1, received shape {chunk.shape}")
        if self.transition == "skip" and len(chunk) <= self.latency:
            raise ShapeError(f"transition 'skip' drops the first {self.latency} actions (the latency) of each chunk; "
                             f"received a chunk of {len(chunk)}: expected more than {self.latency}")
        if self.transition == "ensemble":
            self.chunks.append((self.t, chunk))
        else:
            self.pending = (self.t + self.latency, self.t, chunk)

    def next_action(self) -> np.ndarray:
        """The action of step :attr:`t` (then ``t`` advances): the active chunk's next one, the ensemble's mean,
        or the null action while nothing has arrived."""
        if self.transition == "ensemble":
            self.t += 1
            return self._ensemble(self.t - 1)
        self._arrive()
        self.t += 1
        if self.active:
            return self.active.popleft()
        if self.null is None:
            raise ShapeError("no action for this step: a chunk arrives only after the latency; give the schedule a "
                             "null_action")
        return self.null.copy()

    def _ensemble(self, t: int) -> np.ndarray:
        self.chunks = [(s, c) for s, c in self.chunks if s + len(c) > t]   # drop the chunks that ended
        preds = [c[t - s] for s, c in self.chunks if s + self.latency <= t]
        if not preds:
            if self.null is None:
                raise ShapeError("no action for this step: a chunk arrives only after the latency; give the "
                                 "schedule a null_action")
            return self.null.copy()
        weights = np.exp(-ENSEMBLE_M * np.arange(len(preds)))
        return (weights[:, None] * np.stack(preds)).sum(axis=0) / weights.sum()
