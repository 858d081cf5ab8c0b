"""``dsd-bench run --backend ray``: the episodes played by Ray actors, on this machine or a Ray cluster.

Each of the ``workers`` actors (one CPU each) holds an
:class:`~dsd_bench.harness.workers.EpisodeWorker`, as a sub-env of the ``process``
backend does, and plays batches of whole episodes ``(task_id, episode, seed)``,
:data:`QUEUED_PER_ACTOR` batches queued per actor so that it never waits for the driver. A call
answers ``(results, slots)``: a batch is one episode until the actor has said how many it plays side
by side (``slots``: :data:`~dsd_bench.harness.workers.EPISODE_SLOTS` for a policy with ``act_batch``,
else 1), then up to ``slots`` of them, fewer near the end of the queue so that every actor gets a
share (:meth:`RayBackend.next_batch`). The driver (the ``dsd-bench run`` process) scores and writes
every record as its episode finishes, one by one, so the records equal the ``process`` backend's for
the same seeds (a chunk depends only on its own observation, whatever shares its batch) and a lost
actor loses nothing that was written.

An actor that dies (its process killed, ``os._exit``, a crash in the simulator, or
its node lost) is replaced, and the episodes it held and had not finished go back
to the front of the queue, to be played by whichever actor is free first: a new
actor is given episodes only once it has started, so a replacement that cannot be
placed (its node gone, the cluster's CPUs all held) holds nothing up, and every
episode is recorded once (a batch that finished is taken whole, one that did not is
played again whole). The driver never waits on Ray for more than
:data:`POLL_S` seconds at a time; between waits it looks up the nodes that died.

Which episode killed its actor: the batch that was playing (an actor plays its calls in order: the
first one not finished) is the culprit's. When it held one episode, the death counts against that
episode; when it held several, none is blamed, but each of them is marked *suspect*, and a suspect
episode is only ever played alone (a batch of one) until it is recorded. So a death counts against an
episode only when it was played alone, a poison episode in a batch of 16 costs one more death than
alone, and the episodes that shared its batch are replayed, one per call, and recorded. An episode
that has killed its actor :data:`MAX_WORKER_DEATHS` times (on a node that stays alive) stops the run
with a :class:`RayWorkerError` naming it, and so does an actor that fails to start that many times. A
lost node (or an actor that is only unavailable) blames no episode and marks none suspect.

When no actor is left (every one lost, and the live nodes have no CPU for a new one, or none has
started within :data:`WORKER_START_TIMEOUT_S` seconds), the run stops with a
:class:`RayWorkersLostError` that names the lost nodes and the episodes not recorded (``--resume``
plays them).

Ray is started on demand (``ray.init``: a local instance with at least ``workers``
CPUs, or a connection to the cluster at ``address``: ``"auto"``, ``"HOST:PORT"``) and
shut down (disconnected: a cluster keeps running) at the end; a Ray that the caller
has already initialized is used as it is and left running. On a
cluster every node needs dsd-bench installed; ``MUJOCO_GL`` and
``DSD_BENCH_API_KEY`` are passed to the actors when set. Needs the ``ray`` extra
(``pip install 'dsd-bench[ray]'``).

>>> from collections import deque
>>> backend = RayBackend.__new__(RayBackend)   # the batching rule alone, without Ray
>>> backend.queue, backend.suspects = deque([(0, e, e) for e in range(40)]), {(0, 5, 5)}
>>> [len(backend.next_batch(16, live=4)), backend.next_batch(16, live=4), len(backend.next_batch(16, live=1))]
[5, [(0, 5, 5)], 16]
"""
from __future__ import annotations

import math
import os
import time
from collections import deque

from dsd_bench.errors import DSDBenchError
from dsd_bench.harness.extras import require
from dsd_bench.harness.workers import EpisodeSpec, EpisodeWorker

__all__ = ["RayBackend", "RayWorkerError", "RayWorkersLostError", "MAX_WORKER_DEATHS", "QUEUED_PER_ACTOR",
           "POLL_S", "WORKER_START_TIMEOUT_S"]

MAX_WORKER_DEATHS = 3
QUEUED_PER_ACTOR = 2
POLL_S = 5.0
"""the longest the driver waits on Ray at once; the nodes that died are looked up between waits"""
WORKER_START_TIMEOUT_S = 300.0
"""how long the run waits for an actor to start while it has no live actor, before it stops"""
SHOWN_EPISODES = 10
"""episodes named in a :class:`RayWorkersLostError` (the rest are counted)"""
DEAD_ACTOR_REPLIES_S = 10.0
"""how long a dead actor's other futures may take to resolve: one that finished is kept, and only the first
that did not is blamed (on a loaded machine a finished reply can take over a second to arrive)"""
_PASSED_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DSD_BENCH_API_KEY")


class RayWorkerError(DSDBenchError, RuntimeError):
    """An episode kept killing the Ray actor that played it, or the actors could not start."""


class RayWorkersLostError(RayWorkerError):
    """No Ray actor is left to play the episodes (their nodes lost, or no new one could start)."""


class _EpisodeActor:
    """The body of one Ray actor: an :class:`EpisodeWorker` with single-threaded BLAS (as every worker has)."""

    def __init__(self, spec: EpisodeSpec, threads: str):
        from dsd_bench._threads import single_thread_blas

        os.environ.setdefault("LP_NUM_THREADS", threads)
        self._limiter = single_thread_blas()
        self._worker = EpisodeWorker(spec)

    def node(self) -> str:
        """The id of the node this actor runs on (its answer also says that the actor has started)."""
        import ray

        return ray.get_runtime_context().get_node_id()

    def play(self, items) -> tuple[list, int]:
        """The results of the episodes ``items``, and how many this actor plays side by side."""
        return self._worker.play_batch(items), self._worker.slots

    def close(self) -> None:
        self._worker.close()


class _Actor:
    """One actor as the driver knows it: ``node`` once it has started, the refs of the batches it holds, the
    episodes it plays side by side (``slots``, as it last said: 1 until it has)."""

    def __init__(self, handle):
        self.handle = handle
        self.ready = handle.node.remote()
        self.since = time.monotonic()
        self.node: str | None = None
        self.slots = 1
        self.held: list = []   # refs, in submission order: the first one not finished was playing


def _one_line(exc) -> str:
    return f"{type(exc).__name__}: {(str(exc).splitlines() or [''])[0][:200]}"


class RayBackend:
    """``(item, result)`` pairs of the ``pending`` episodes of ``spec`` played by ``workers`` Ray actors (the
    interface of the ``process`` backend)."""

    def __init__(self, spec: EpisodeSpec, pending, workers: int, address: str | None = None):
        self.ray = ray = require("ray", "ray", "--backend ray")
        from ray import exceptions as rex

        # what a future raises when its actor (or the actor's node) is gone: the episode is played again
        self._gone = (rex.RayActorError, rex.NodeDiedError, rex.WorkerCrashedError, rex.ObjectLostError)
        self._unavailable = rex.ActorUnavailableError   # may come back: not counted against the episode
        self.started = not ray.is_initialized()
        if self.started:
            env = {k: os.environ[k] for k in _PASSED_ENV if k in os.environ}
            kwargs = {"address": address} if address else {"num_cpus": max(workers, os.cpu_count() or 1)}
            ray.init(include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env} if env else None,
                     **kwargs)
        threads = str(max(1, (os.cpu_count() or 1) // workers))
        self._actor_cls = ray.remote(num_cpus=1, max_restarts=0)(_EpisodeActor)
        self._args = (spec, threads)
        self.queue = deque(pending)
        self.inflight: dict = {}   # ref -> (actor, batch): the batch a list of items
        self.deaths: dict = {}     # item -> times it killed its actor while played alone
        self.suspects: set = set()   # items of a batch that was playing when its actor died: played alone
        self.batches: list = []      # the size of every batch sent, in order
        self.start_failures = 0
        self.lost_nodes: dict = {}   # node id -> address, of the nodes whose actors were lost
        self.replayed: list = []     # items handed back to the queue by a lost actor
        self._addresses: dict = {}
        self._checked = time.monotonic()
        self.actors = [_Actor(self._actor_cls.remote(*self._args)) for _ in range(workers)]

    # -- the cluster's nodes -------------------------------------------------------------------------------------

    def _nodes(self) -> dict:
        """``{node id: alive}``, and the addresses of the nodes remembered for error messages."""
        alive = {}
        for n in self.ray.nodes():
            self._addresses.setdefault(n["NodeID"], n.get("NodeManagerAddress", "?"))
            alive[n["NodeID"]] = bool(n.get("Alive"))
        return alive

    def _free_cpus_possible(self) -> bool:
        """Whether a live node has a CPU at all (one an actor could be placed on)."""
        return any(n.get("Alive") and n.get("Resources", {}).get("CPU", 0) >= 1 for n in self.ray.nodes())

    # -- actors --------------------------------------------------------------------------------------------------

    def next_batch(self, slots: int, live: int) -> list:
        """The next batch, taken from the front of the queue for an actor that plays ``slots`` episodes side by
        side, ``live`` actors running: a suspect episode alone; else up to ``slots`` episodes, at most an even share
        of the queue among the ``live`` actors' :data:`QUEUED_PER_ACTOR` batches, and none that is suspect."""
        if self.queue[0] in self.suspects:
            return [self.queue.popleft()]
        n = min(slots, math.ceil(len(self.queue) / (live * QUEUED_PER_ACTOR)))
        batch = []
        while self.queue and len(batch) < n and self.queue[0] not in self.suspects:
            batch.append(self.queue.popleft())
        return batch

    def _submit(self, actor: _Actor, live: int) -> None:
        while self.queue and len(actor.held) < QUEUED_PER_ACTOR:
            batch = self.next_batch(actor.slots, live)
            ref = actor.handle.play.remote(batch)
            actor.held.append(ref)
            self.inflight[ref] = (actor, batch)
            self.batches.append(len(batch))

    def _replace(self, actor: _Actor) -> None:
        self.actors.remove(actor)
        try:
            self.ray.kill(actor.handle, no_restart=True)
        except Exception:   # an actor on a lost node may be beyond reach; it is gone either way
            pass
        self.actors.append(_Actor(self._actor_cls.remote(*self._args)))

    def _started(self, actor: _Actor) -> None:
        """``actor`` has answered ``node`` (it has started) or failed to start (it is replaced)."""
        try:
            actor.node = self.ray.get(actor.ready)
        except self._gone as exc:
            if getattr(exc, "actor_init_failed", False):
                self.start_failures += 1
                if self.start_failures >= MAX_WORKER_DEATHS:
                    raise RayWorkerError(f"a Ray worker failed to start {self.start_failures} times (last: "
                                         f"{_one_line(exc)}); fix the cause and rerun with --resume to continue") \
                        from None
            self._replace(actor)
        else:
            self._nodes()   # its address, for a message should the node be lost

    def _finished(self, ref, actor: _Actor, batch: list, reply) -> list:
        """The ``(item, result)`` pairs of ``batch``, finished (``reply``: ``(results, slots)``)."""
        results, slots = reply
        del self.inflight[ref]
        actor.held.remove(ref)
        actor.slots = max(1, int(slots))
        self.suspects.difference_update(batch)
        return list(zip(batch, results))

    def _lose(self, actor: _Actor, exc=None) -> list:
        """``actor`` is gone (``exc``: what its future raised; ``None``: its node was found dead): the episodes it
        finished are returned, those it did not go back to the front of the queue, and a new actor is started; the
        batch that was playing is blamed (one episode) or made suspect (several; see the module docstring)."""
        ray = self.ray
        held = [(ref, self.inflight[ref][1]) for ref in actor.held]
        refs = [ref for ref, _ in held]
        # the actor's death known from a future, Ray resolves the others soon; a dead node found by polling may not
        wait_s = DEAD_ACTOR_REPLIES_S if exc is not None else 1.0
        ready = set(ray.wait(refs, num_returns=len(refs), timeout=wait_s)[0]) if refs else set()
        finished, lost = [], []
        for ref, batch in held:
            if ref in ready:
                try:
                    finished += self._finished(ref, actor, batch, ray.get(ref, timeout=10))
                    continue
                except self._gone + (ray.exceptions.GetTimeoutError,):
                    pass
            del self.inflight[ref]
            lost.append(batch)
        actor.held = []
        node_dead = exc is None or actor.node is None or not self._nodes().get(actor.node, False) \
            or "node has died" in str(exc)
        if node_dead:
            if actor.node is not None:
                self.lost_nodes[actor.node] = self._addresses.get(actor.node, "?")
        elif lost and not isinstance(exc, self._unavailable):
            playing = lost[0]
            if len(playing) > 1:
                self.suspects.update(playing)
            else:
                culprit = playing[0]
                self.deaths[culprit] = self.deaths.get(culprit, 0) + 1
                if self.deaths[culprit] >= MAX_WORKER_DEATHS:
                    raise RayWorkerError(f"episode (task_id, episode, seed) = {culprit} killed its Ray worker "
                                         f"{self.deaths[culprit]} times (last: {_one_line(exc)}); rerun with "
                                         "--resume to continue")
        items = [item for batch in lost for item in batch]
        self.queue.extendleft(reversed(items))
        self.replayed.extend(items)
        self._replace(actor)
        return finished

    def _check_nodes(self) -> list:
        """Actors whose node is dead (though Ray has not yet failed their futures) are lost; their finished
        episodes are returned."""
        self._checked = time.monotonic()
        alive = self._nodes()
        done = []
        for actor in [a for a in self.actors if a.node is not None and not alive.get(a.node, False)]:
            done += self._lose(actor)
        return done

    def _check_left(self) -> None:
        """Raise :class:`RayWorkersLostError` when no actor is live and none can be expected to start."""
        if any(a.node is not None for a in self.actors):
            return
        waited = time.monotonic() - min(a.since for a in self.actors)
        if self._free_cpus_possible() and waited < WORKER_START_TIMEOUT_S:
            return
        why = ("no live node has a CPU for a new one" if waited < WORKER_START_TIMEOUT_S
               else f"none started within {WORKER_START_TIMEOUT_S:g} s")
        todo = sorted(set(self.queue) | {item for _, batch in self.inflight.values() for item in batch})
        shown = ", ".join(str(item) for item in todo[:SHOWN_EPISODES])
        more = f" and {len(todo) - SHOWN_EPISODES} more" if len(todo) > SHOWN_EPISODES else ""
        if self.lost_nodes:
            nodes = ", ".join(f"{addr} (node {nid[:8]})" for nid, addr in self.lost_nodes.items())
            head = f"Ray node{'s' if len(self.lost_nodes) > 1 else ''} lost: {nodes}; no Ray worker is left ({why})"
        else:
            head = f"no Ray worker is running ({why})"
        raise RayWorkersLostError(f"{head}: {len(todo)} episode{'s' if len(todo) != 1 else ''} not recorded, "
                                  f"(task_id, episode, seed) = {shown}{more}; rerun with --resume to play them")

    # -- the run -------------------------------------------------------------------------------------------------

    def results(self):
        """``(item, result)`` pairs as the episodes finish, in completion order."""
        ray = self.ray
        while self.queue or self.inflight:
            live = [a for a in self.actors if a.node is not None]
            for actor in live:
                self._submit(actor, len(live))
            self._check_left()
            starting = {a.ready: a for a in self.actors if a.node is None}
            ready, _ = ray.wait(list(self.inflight) + list(starting), num_returns=1, timeout=POLL_S)
            done = []
            if ready and ready[0] in starting:
                self._started(starting[ready[0]])
            elif ready:
                ref = ready[0]
                actor, batch = self.inflight[ref]
                try:
                    reply = ray.get(ref)
                except self._gone as exc:
                    done = self._lose(actor, exc)
                else:
                    done = self._finished(ref, actor, batch, reply)
            if time.monotonic() - self._checked >= POLL_S:
                done += self._check_nodes()
            for item, result in done:
                yield item, result
                if "error" in result:
                    return

    def close(self, terminate: bool = False) -> None:
        ray = self.ray
        live = [a for a in self.actors if a.node is not None]
        if not terminate and live:   # an actor that is already gone has nothing to close
            ray.wait([a.handle.close.remote() for a in live], num_returns=len(live), timeout=30)
        for actor in self.actors:
            try:
                ray.kill(actor.handle, no_restart=True)
            except Exception:
                pass
        if self.started:
            ray.shutdown()
