"""The ``process`` backend of :func:`dsd_bench.harness.runner.run`: the sub-envs of a Gymnasium vector env, each an
:class:`~dsd_bench.harness.workers.EpisodeWorker` playing whole episodes, one at a time or, for a policy with
``act_batch``, :data:`~dsd_bench.harness.workers.EPISODE_SLOTS` side by side (``AsyncVectorEnv`` in
``forkserver`` processes for ``workers > 1``, else in this process); its interface is the ``ray`` backend's
(:class:`~dsd_bench.harness.ray_backend.RayBackend`): ``results()`` yields ``(item, result)`` pairs, ``close()``.
"""

from __future__ import annotations

import os
from collections import deque

from dsd_bench._threads import single_thread_blas
from dsd_bench.harness.workers import EpisodeSpec, EpisodeWorker

__all__ = ["ProcessBackend"]


def _make_vector_env(spec: EpisodeSpec, first_task: int, workers: int):
    import gymnasium as gym

    threads = str(max(1, (os.cpu_count() or 1) // workers))

    class EpisodeWorkerEnv(gym.Wrapper):
        """Lives in one vector-env worker and plays whole episodes there (an :class:`EpisodeWorker`).

        The harness sets ``pending`` (a list of ``(task_id, episode, seed)``, maybe empty) on every
        sub-env with ``set_attr`` and collects ``(results, slots)`` with ``call("play_pending")``: one
        round trip per batch of episodes instead of one per step, so the workers really run in
        parallel. A batch is one episode until the worker says it plays ``slots`` side by side
        (:meth:`~dsd_bench.harness.workers.EpisodeWorker.play_many`). The worker keeps its envs per task,
        so a multi-task suite starts its workers once per run.
        """

        def __init__(self, env):
            super().__init__(env)
            self.pending = []
            self._worker = EpisodeWorker(spec, envs={first_task: env})

        def play_pending(self):
            items, self.pending = self.pending, []
            return (self._worker.play_batch(items) if items else []), self._worker.slots

        def close(self):
            self._worker.close()

    def make():
        import multiprocessing
        import signal

        if multiprocessing.parent_process() is not None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the parent's to handle: one line, no traces
        if workers > 1:
            # Mesa's software rasterizer spreads each frame over every core; with several workers
            # that oversubscribes the machine, so each worker's GL context gets its share of threads.
            os.environ.setdefault("LP_NUM_THREADS", threads)
            single_thread_blas()  # for the whole life of the worker
        return EpisodeWorkerEnv(spec.make_env(first_task))

    fns = [make] * workers
    if workers == 1:
        return gym.vector.SyncVectorEnv(fns)
    # forkserver: a fork of a threaded parent (tqdm, numba, BLAS threads) can deadlock its children.
    return gym.vector.AsyncVectorEnv(fns, context="forkserver", shared_memory=False)


def _assign(pending, workers: int) -> list[deque]:
    """Per-worker queues: whole tasks per worker when there are enough tasks (each worker then
    builds only its own tasks' scenes), else episodes dealt round-robin."""
    tasks = sorted({p[0] for p in pending})
    queues = [deque() for _ in range(workers)]
    for i, item in enumerate(pending):
        w = tasks.index(item[0]) % workers if len(tasks) >= workers else i % workers
        queues[w].append(item)
    return queues


class ProcessBackend:
    """The ``process`` backend: the sub-envs of a vector env, each playing one episode at a time."""

    def __init__(self, spec: EpisodeSpec, pending, workers: int):
        self.envs = _make_vector_env(spec, pending[0][0], workers)
        self.workers, self.queues = workers, _assign(pending, workers)
        self.slots = [1] * workers   # each worker's side-by-side episodes, as it last reported
        self.parallel = hasattr(self.envs, "call_async")
        self.limiter = None if self.parallel else single_thread_blas()

    def _dispatch(self):
        batches = [[q.popleft() for _ in range(min(n, len(q)))] for q, n in zip(self.queues, self.slots)]
        self.envs.set_attr("pending", batches)
        if self.parallel:
            self.envs.call_async("play_pending")
        return batches

    def results(self):
        """``(item, result)`` pairs as the episodes finish."""
        batches = self._dispatch()
        while any(batches):
            replies = self.envs.call_wait() if self.parallel else self.envs.call("play_pending")
            self.slots = [max(1, int(slots)) for _, slots in replies]
            done = [pair for batch, (results, _) in zip(batches, replies) for pair in zip(batch, results)]
            errors = [pair for pair in done if "error" in pair[1]]
            if errors:   # before the next batch is dispatched: no worker is busy when the envs close
                yield errors[0]
                return
            batches = self._dispatch() if any(self.queues) else [[] for _ in range(self.workers)]
            yield from done   # the workers play the next batch while this one is scored and written

    def close(self, terminate: bool = False) -> None:
        if self.limiter is not None:
            self.limiter.restore_original_limits()
        if terminate and self.workers > 1:
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.envs.close(terminate=True)
        else:
            self.envs.close()
