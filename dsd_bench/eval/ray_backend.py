"""``dsd-bench run --backend ray``: the episodes played by Ray actors, on this machine or a Ray cluster.

Each of the ``workers`` actors (one CPU each) holds an
:class:`~dsd_bench.eval.workers.EpisodeWorker`, as a sub-env of the ``process``
backend does, and plays whole episodes ``(task_id, episode, seed)``, two queued per
actor so that it never waits for the driver. The driver (the ``dsd-bench run``
process) scores and writes every record as its episode finishes, so the records
equal the ``process`` backend's for the same seeds and a lost actor loses nothing
that was written. An actor that dies (its process killed, ``os._exit``, a crash in
the simulator) is replaced, and the episodes it held are played again on the new
one; an episode that has killed its actor :data:`MAX_WORKER_DEATHS` times stops
the run with a :class:`RayWorkerError` (``--resume`` continues it).

Ray is started on demand (``ray.init``: a local instance with at least ``workers``
CPUs, or a connection to the cluster at ``address``: ``"auto"``, ``"HOST:PORT"``) and
shut down (disconnected: a cluster keeps running) at the end; a Ray that the caller
has already initialized is used as it is and left running. On a
cluster every node needs dsd-bench installed; ``MUJOCO_GL`` and
``DSD_BENCH_API_KEY`` are passed to the actors when set. Needs the ``ray`` extra
(``pip install 'dsd-bench[ray]'``).
"""

from __future__ import annotations

import os
from collections import deque

from dsd_bench.errors import DSDBenchError
from dsd_bench.eval.extras import require
from dsd_bench.eval.workers import EpisodeWorker

__all__ = ["RayBackend", "RayWorkerError", "MAX_WORKER_DEATHS", "QUEUED_PER_ACTOR"]

MAX_WORKER_DEATHS = 3
QUEUED_PER_ACTOR = 2
_PASSED_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DSD_BENCH_API_KEY")


class RayWorkerError(DSDBenchError, RuntimeError):
    """An episode kept killing the Ray actor that played it."""


class _EpisodeActor:
    """The body of one Ray actor: an :class:`EpisodeWorker` with single-threaded BLAS (as every worker has)."""

    def __init__(self, suite, policy_spec, codec, dataset, decoding, env_overrides, threads: str):
        from dsd_bench._threads import single_thread_blas

        os.environ.setdefault("LP_NUM_THREADS", threads)
        self._limiter = single_thread_blas()
        self._worker = EpisodeWorker(suite, policy_spec, codec, dataset, decoding, env_overrides)

    def play(self, item):
        return self._worker.play(item)

    def close(self) -> None:
        self._worker.close()


class RayBackend:
    """``(item, result)`` pairs of episodes played by Ray actors (the interface of the ``process`` backend)."""

    def __init__(self, suite, pending, workers, env_overrides, policy_spec, codec, dataset, decoding,
                 address: str | None = None):
        self.ray = ray = require("ray", "ray", "--backend ray")
        self.started = not ray.is_initialized()
        if self.started:
            env = {k: os.environ[k] for k in _PASSED_ENV if k in os.environ}
            kwargs = {"address": address} if address else {"num_cpus": max(workers, os.cpu_count() or 1)}
            ray.init(include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env} if env else None,
                     **kwargs)
        threads = str(max(1, (os.cpu_count() or 1) // workers))
        self._actor_cls = ray.remote(num_cpus=1, max_restarts=0)(_EpisodeActor)
        self._args = (suite, policy_spec, codec, dataset, decoding, env_overrides, threads)
        self.queue = deque(pending)
        self.actors = [self._actor_cls.remote(*self._args) for _ in range(workers)]
        self.generation = [0] * workers
        self.inflight: dict = {}   # ref -> (slot, generation, item), in submission order
        self.deaths: dict = {}

    def _submit(self, slot: int) -> None:
        if self.queue:
            item = self.queue.popleft()
            self.inflight[self.actors[slot].play.remote(item)] = (slot, self.generation[slot], item)

    def _replace(self, slot: int, exc) -> list:
        """The actor in ``slot`` died: the episodes it finished are returned, those it did not go back to the front
        of the queue, and a new actor takes the slot."""
        from ray.exceptions import GetTimeoutError, RayActorError

        held = [(ref, item) for ref, (s, g, item) in self.inflight.items() if s == slot and g == self.generation[slot]]
        finished, lost = [], []
        for ref, item in held:   # in submission order: the first one not finished was playing
            del self.inflight[ref]
            try:
                finished.append((item, self.ray.get(ref, timeout=60)))
            except (RayActorError, GetTimeoutError):
                lost.append(item)
        culprit = lost[0]
        self.deaths[culprit] = self.deaths.get(culprit, 0) + 1
        if self.deaths[culprit] >= MAX_WORKER_DEATHS:
            raise RayWorkerError(f"episode (task_id, episode, seed) = {culprit} killed its Ray worker "
                                 f"{self.deaths[culprit]} times (last: {type(exc).__name__}: "
                                 f"{(str(exc).splitlines() or [''])[0][:200]}); rerun with --resume to continue")
        self.queue.extendleft(reversed(lost))
        self.ray.kill(self.actors[slot], no_restart=True)
        self.actors[slot] = self._actor_cls.remote(*self._args)
        self.generation[slot] += 1
        for _ in range(QUEUED_PER_ACTOR):
            self._submit(slot)
        return finished

    def results(self):
        """``(item, result)`` pairs as the episodes finish, in completion order."""
        from ray.exceptions import RayActorError

        ray = self.ray
        for slot in range(len(self.actors)):
            for _ in range(QUEUED_PER_ACTOR):
                self._submit(slot)
        while self.inflight:
            (ref,), _ = ray.wait(list(self.inflight), num_returns=1)
            slot, _, item = self.inflight[ref]
            try:
                result = ray.get(ref)
            except RayActorError as exc:
                done = self._replace(slot, exc)
            else:
                del self.inflight[ref]
                done = [(item, result)]
                if "error" not in result:
                    self._submit(slot)
            for item, result in done:
                yield item, result
                if "error" in result:
                    return

    def close(self, terminate: bool = False) -> None:
        ray = self.ray
        if not terminate:
            try:
                ray.get([a.close.remote() for a in self.actors], timeout=30)
            except Exception:   # an actor that is already gone has nothing to close
                pass
        for actor in self.actors:
            ray.kill(actor, no_restart=True)
        if self.started:
            ray.shutdown()
