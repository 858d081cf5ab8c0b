"""Playing episodes: one episode (:func:`play_episode`) and a worker that plays many (:class:`EpisodeWorker`).

Every backend of :func:`dsd_bench.harness.runner.run` (``process``: the sub-envs of a
Gymnasium vector env; ``ray``: Ray actors) runs one :class:`EpisodeWorker` per
worker, built from the run's one :class:`EpisodeSpec`. A worker holds its own policy (built by
:func:`~dsd_bench.harness.policies.load_policy` on first use) and one env per task it
has seen, and plays whole episodes given as ``(task_id, episode, seed)`` - one at a time, or, for a policy with
``act_batch``, up to :data:`EPISODE_SLOTS` side by side (:meth:`EpisodeWorker.play_many`); its result
is what a record needs, or ``{"error": exc}`` (an input error, raised again by the
harness), or ``{"failed_to_run": message}``: the policy could not be called
(:class:`~dsd_bench.harness.policies.PolicyCallError`, e.g. a policy server that
cannot be reached). Such an episode is played again from its start once
(:data:`EPISODE_ATTEMPTS`) before it is given up; it is then no policy failure and
the harness records it apart (``failed.jsonl``), to be played on ``--resume``.

>>> from dsd_bench.suites.suite import get_suite
>>> worker = EpisodeWorker(EpisodeSpec(get_suite("lighttrack"), "scripted", env_options={"max_steps": 3}))
>>> result = worker.play((0, 0, 7))
>>> result["steps"], result["terminated"], sorted(worker.play((5, 0, 7))["error"].args[0].split(":")[:1])
(3, False, ['task_id'])
>>> worker.close()
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from dsd_bench._threads import one_torch_thread
from dsd_bench.errors import DSDBenchError, ShapeError
from dsd_bench.harness.policies import PolicyCallError, TaskInfo, load_policy
from dsd_bench.harness.timing import ChunkSchedule, null_action

__all__ = ["play_episode", "play_episodes", "EpisodeWorker", "EpisodeSpec", "EPISODE_ATTEMPTS", "EPISODE_SLOTS",
           "check_chunk", "task_info"]

EPISODE_ATTEMPTS = 2
EPISODE_SLOTS = 16
"""episodes a worker plays side by side, one env each, when its policy has ``act_batch``: every step at which some
of them need a chunk is one batched call (the reference VLA's one forward pass). A chunk depends only on its own
observation (:data:`dsd_bench.baselines.vla.policy.INFERENCE_ROWS`), so the records are the same as one at a time"""


def _termination(terminated: bool, info: dict) -> tuple[bool, str]:
    success = bool(info.get("is_success", info.get("success", False)))
    if success:
        return True, "success"
    if terminated:
        if info.get("sim_unstable"):
            return False, "sim_unstable"
        return False, "safety_stop" if info.get("safety_stop") else "terminated"
    return False, "truncated"


def check_chunk(out, dim: int, label: str) -> np.ndarray:
    """``out`` as a float64 ``(k, dim)`` chunk (a ``(dim,)`` action is one step), else a ShapeError naming ``label``."""
    try:
        out = np.asarray(out, np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"policy {label!r}: act() returned {type(out).__name__}, not a numeric array of shape "
                         f"(k, {dim}) ({exc})") from None
    chunk = out[None] if out.ndim == 1 else out
    if chunk.ndim != 2 or chunk.shape[0] < 1 or chunk.shape[1] != dim:
        raise ShapeError(f"policy {label!r}: act() returned a chunk of shape {out.shape}; expected (k, {dim}) with "
                         f"k >= 1 (or ({dim},)): {dim}-D actions for this suite's action space")
    return chunk


def _next_chunk(policy, obs, codec, dataset, dim: int, label: str):
    out = policy.act(obs)
    if getattr(policy, "outputs", "actions") == "tokens":
        out = np.asarray(codec.decode(np.asarray(out)[None], dataset=dataset))[0]
    return check_chunk(out, dim, label)


def play_episode(env, policy, task: TaskInfo, codec=None, dataset=None, label: str | None = None, *,
                 latency: int = 0, transition: str = "switch") -> dict:
    """Run one episode of ``env`` with ``policy`` (reset with ``task.seed``); return what a record needs.

    ``latency`` and ``transition`` say when each chunk's actions run (:class:`~dsd_bench.harness.timing.ChunkSchedule`;
    the defaults: each chunk at once, when the last is used up). A chunk that is not ``(k, action_dim)`` raises
    :class:`~dsd_bench.errors.ShapeError` naming the policy (``label``, default its ``name``), before any action is
    clipped.
    """
    t0 = time.perf_counter()
    space = env.action_space
    dim = int(np.prod(space.shape))
    label = label or str(getattr(policy, "name", type(policy).__name__))
    policy.reset(task)
    obs, info = env.reset(seed=task.seed, options=task.options)
    schedule = ChunkSchedule(latency, transition, null_action(space))
    steps, ret = 0, 0.0
    terminated = truncated = False
    while not (terminated or truncated):
        if schedule.wants_chunk():
            schedule.submit(_next_chunk(policy, obs, codec, dataset, dim, label))
        obs, reward, terminated, truncated, info = env.step(np.clip(schedule.next_action(), space.low, space.high))
        steps += 1
        ret += float(reward)
    return {"steps": steps, "return": ret, "terminated": bool(terminated), "info": info,
            "wall_time_s": round(time.perf_counter() - t0, 4)}


def play_episodes(envs, policy, tasks, codec=None, dataset=None, label: str | None = None, *, latency: int = 0,
                  transition: str = "switch") -> list[dict]:
    """Play ``len(tasks)`` episodes side by side, episode ``i`` in ``envs[i]`` (reset with ``tasks[i].seed``), with
    one ``policy.act_batch(observations, rngs)`` call for every step at which some need a chunk; what
    :func:`play_episode` returns for each (the policy's ``act_batch`` must give each observation the chunk its
    ``act`` would: ``rngs`` are the generators ``reset`` would seed)."""
    t0 = time.perf_counter()
    label = label or str(getattr(policy, "name", type(policy).__name__))
    spaces = [env.action_space for env in envs]
    dims = [int(np.prod(space.shape)) for space in spaces]
    obs, results = [None] * len(tasks), [None] * len(tasks)
    for i, (env, task) in enumerate(zip(envs, tasks)):
        obs[i], _ = env.reset(seed=task.seed, options=task.options)
    rngs = [np.random.default_rng(task.seed) for task in tasks]
    schedules = [ChunkSchedule(latency, transition, null_action(space)) for space in spaces]
    steps, returns = [0] * len(tasks), [0.0] * len(tasks)
    live = list(range(len(tasks)))
    while live:
        need = [i for i in live if schedules[i].wants_chunk()]
        if need:
            chunks = policy.act_batch([obs[i] for i in need], [rngs[i] for i in need])
            for i, chunk in zip(need, chunks):
                schedules[i].submit(check_chunk(chunk, dims[i], label))
        for i in list(live):
            space = spaces[i]
            obs[i], reward, terminated, truncated, info = envs[i].step(np.clip(schedules[i].next_action(), space.low,
                                                                               space.high))
            steps[i] += 1
            returns[i] += float(reward)
            if terminated or truncated:
                live.remove(i)
                results[i] = {"steps": steps[i], "return": returns[i], "terminated": bool(terminated), "info": info,
                              "wall_time_s": round(time.perf_counter() - t0, 4)}
    return results


def task_info(suite, item, space) -> TaskInfo:
    """The :class:`TaskInfo` of episode ``item = (task_id, episode, seed)`` in an env with action ``space``."""
    task_id, episode, seed = item
    low = tuple(np.asarray(space.low, float).tolist())
    high = tuple(np.asarray(space.high, float).tolist())
    return TaskInfo(suite.name, task_id, suite.tasks[task_id], seed, space.shape[0], low, high,
                    suite.reset_options(episode))


@dataclass(frozen=True)
class EpisodeSpec:
    """What every worker of a run needs to play its episodes: the same for all of them, sent once per worker."""

    suite: object
    """the :class:`~dsd_bench.suites.suite.Suite` (its envs, tasks and reset options)"""
    policy: str
    """the ``--policy`` to build with :func:`~dsd_bench.harness.policies.load_policy` (``ws://...`` for a served one)"""
    codec: object = None
    """the codec (or its name) that decodes a token policy's tokens"""
    dataset: str | None = None
    """the dataset whose statistics the codec decodes with"""
    decode: str = "argmax"
    """the requested decoding, passed to :func:`~dsd_bench.harness.policies.load_policy`"""
    temperature: float = 1.0
    """the requested temperature, passed to :func:`~dsd_bench.harness.policies.load_policy`"""
    state_clip: str = "none"
    """the run's state input bound (``RunConfig.state_clip``), passed to :func:`~dsd_bench.harness.policies.load_policy`"""
    env_options: dict = field(default_factory=dict)
    """``gym.make`` keywords of every env: the run's on top of the policy's own ``env_overrides``"""
    video: object = None
    """a :class:`~dsd_bench.harness.video.VideoSpec`: the episodes to film (``dsd-bench run --video``), or ``None``"""
    conversion: object = None
    """an :class:`~dsd_bench.actions.spec.ActionConversion` of the policy's chunks to the suite's conventions
    (``--convert-actions``), or ``None``"""
    latency: int = 0
    """the run's inference latency in control steps (:mod:`dsd_bench.harness.timing`)"""
    transition: str = "switch"
    """the run's chunk transition (:data:`~dsd_bench.harness.timing.TRANSITIONS`)"""

    def make_env(self, task_id: int):
        """The env of task ``task_id`` with :attr:`env_options`."""
        return self.suite.make_env(task_id, **self.env_options)

    def load_policy(self):
        """A new policy of this run (each worker holds its own), its chunks converted by :attr:`conversion`."""
        policy = load_policy(self.policy, self.suite, self.codec, decode=self.decode, temperature=self.temperature,
                             state_clip=self.state_clip)
        if self.conversion is None:
            return policy
        from dsd_bench.harness.spec_check import ConvertedPolicy

        return ConvertedPolicy(policy, self.conversion, self.codec, self.dataset)


class EpisodeWorker:
    """Plays whole episodes of ``spec`` with its own policy and one env per task (see the module docstring).

    ``envs``: envs already made, by task id (the vector env's own sub-env).
    """

    def __init__(self, spec: EpisodeSpec, envs: dict | None = None):
        self.spec = spec
        self._films: dict = {}   # (task_id, seed) -> the MP4 of a filmed episode that ended, until play_batch takes it
        self._envs = {task: self._filmed(task, env) for task, env in (envs or {}).items()}
        self._policy = None

    def _filmed(self, task_id: int, env):
        """``env``, wrapped to film the planned episodes when the run films (:attr:`EpisodeSpec.video`)."""
        if self.spec.video is None:
            return env
        from dsd_bench.harness.video import FilmedEnv

        return FilmedEnv(env, self.spec.video, self.spec.suite, task_id, self._films)

    def env(self, task_id: int, slot: int = 0):
        """This worker's env of task ``task_id`` for side-by-side slot ``slot`` (made on first use)."""
        key = task_id if slot == 0 else (task_id, slot)
        if key not in self._envs:
            self._envs[key] = self._filmed(task_id, self.spec.make_env(task_id))
        return self._envs[key]

    def play_batch(self, items) -> list[dict]:
        """:meth:`play_many` (what the backends call), each filmed episode's result with its MP4 as ``video_mp4``
        (bytes: a Ray actor on another machine needs no shared disk); the films of episodes that did not finish
        are dropped."""
        items = list(items)
        results = self.play_many(items)
        if self.spec.video is None:
            return results
        out = []
        for (task_id, _, seed), res in zip(items, results):
            data = self._films.pop((task_id, seed), None)
            out.append({**res, "video_mp4": data} if data is not None and "steps" in res else res)
        self._films.clear()
        return out

    @property
    def slots(self) -> int:
        """How many episodes :meth:`play_many` plays side by side: :data:`EPISODE_SLOTS` for a policy with
        ``act_batch``, else 1 (known once the policy is loaded: 1 before)."""
        return EPISODE_SLOTS if callable(getattr(self._policy, "act_batch", None)) else 1

    def play_many(self, items) -> list[dict]:
        """Play the episodes ``items`` (at most :attr:`slots` side by side); one result per item, as :meth:`play`."""
        items = list(items)
        if len(items) > 1 and self._policy is None:
            try:
                self._policy = self.spec.load_policy()
            except (PolicyCallError, DSDBenchError):
                pass   # play() reports it per episode
        if len(items) <= 1 or self.slots == 1:
            return [self.play(item) for item in items]
        try:
            with one_torch_thread():
                envs, counts = [], {}
                for item in items:
                    envs.append(self.env(item[0], counts.get(item[0], 0)))
                    counts[item[0]] = counts.get(item[0], 0) + 1
                tasks = [task_info(self.spec.suite, item, env.action_space) for item, env in zip(items, envs)]
                return play_episodes(envs, self._policy, tasks, self.spec.codec, self.spec.dataset,
                                     label=self.spec.policy, latency=self.spec.latency,
                                     transition=self.spec.transition)
        except PolicyCallError:
            return [self.play(item) for item in items]
        except DSDBenchError as exc:
            return [{"error": exc}] * len(items)

    def play(self, item) -> dict:
        """Play episode ``item = (task_id, episode, seed)``: a result, ``{"error": e}`` or ``{"failed_to_run": why}``."""
        last = None
        try:
            env = self.env(item[0])
            task = task_info(self.spec.suite, item, env.action_space)
            for _ in range(EPISODE_ATTEMPTS):
                try:
                    if self._policy is None:
                        self._policy = self.spec.load_policy()
                    with one_torch_thread():
                        return play_episode(env, self._policy, task, self.spec.codec, self.spec.dataset,
                                            label=self.spec.policy, latency=self.spec.latency,
                                            transition=self.spec.transition)
                except PolicyCallError as exc:
                    last = exc
            return {"failed_to_run": str(last)}
        except DSDBenchError as exc:   # raised again by the harness, without the worker's log
            return {"error": exc}

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        close = getattr(self._policy, "close", None)
        if callable(close):
            close()
