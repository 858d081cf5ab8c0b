"""``dsd-bench run``: evaluate a policy on a suite, one JSONL record per finished episode.

Episode ``e`` of task ``t`` uses the seed ``episode_seeds(seed, t, n)[e]`` for both
the env reset and the policy (and, in a suite with fixed initial configurations
such as ``bridge``, the configuration ``e % n``: ``reset(options={"init_state": ...})``),
so the results do not depend on ``workers``: each
worker is one sub-env of a Gymnasium vector env (``AsyncVectorEnv`` for
``workers > 1``) that holds its own policy and plays whole episodes
(``call("play_pending")``: one round trip per episode, not per step, so the
workers run in parallel even for envs that step in a fraction of a millisecond).
Records are written and flushed per episode in the main process; ``resume=True``
skips the episodes already in ``episodes.jsonl``.

Decoding (``decode``, ``temperature``; :mod:`dsd_bench.tokenizers.decoding`) is a
recorded setting of every run: ``run.json`` keeps the requested one (``--resume``
with another is refused like any other setting), ``summary.json`` and every episode
record the one the policy used, ``"n/a"`` (and temperature ``None``) for policies
that emit actions rather than decode tokens (``scripted``, ``random``).

>>> import tempfile
>>> from dsd_bench.eval.runner import run
>>> out = tempfile.mkdtemp()
>>> summary = run("lighttrack", "random", episodes=2, out=out, progress=False, max_steps=5)
>>> summary["overall"]["n"]
2
"""

from __future__ import annotations

import os
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

from dsd_bench.errors import DSDBenchError, ShapeError
from dsd_bench.eval.policies import TaskInfo, load_policy
from dsd_bench.eval.records import RecordWriter, episode_key, make_record, read_records, settings_hash
from dsd_bench.eval.run_config import (EPISODES_FILE, RUN_FILE, SUMMARY_FILE, RunConfigError,  # noqa: F401
                                       check_out_dir, drop_tail, git_commit, previous_records, recorded_codec,
                                       recorded_decoding)
from dsd_bench.eval.suites import get_suite

__all__ = ["run", "episode_seeds", "RunConfigError", "play_episode"]


def episode_seeds(seed: int, task_id: int, n: int) -> list[int]:
    """The ``n`` episode seeds of task ``task_id`` under run seed ``seed`` (``SeedSequence([seed, task_id])``)."""
    return [int(s) for s in np.random.SeedSequence([seed, task_id]).generate_state(n)]


def _termination(terminated: bool, info: dict) -> tuple[bool, str]:
    success = bool(info.get("is_success", info.get("success", False)))
    if success:
        return True, "success"
    if terminated:
        return False, "safety_stop" if info.get("safety_stop") else "terminated"
    return False, "truncated"


def _next_chunk(policy, obs, codec, dataset, dim: int, label: str):
    out = policy.act(obs)
    if getattr(policy, "outputs", "actions") == "tokens":
        out = np.asarray(codec.decode(np.asarray(out)[None], dataset=dataset))[0]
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


def play_episode(env, policy, task: TaskInfo, codec=None, dataset=None, label: str | None = None) -> dict:
    """Run one episode of ``env`` with ``policy`` (reset with ``task.seed``); return what a record needs.

    A chunk that is not ``(k, action_dim)`` raises :class:`~dsd_bench.errors.ShapeError`
    naming the policy (``label``, default its ``name``), before any action is clipped.
    """
    t0 = time.perf_counter()
    space = env.action_space
    dim = int(np.prod(space.shape))
    label = label or str(getattr(policy, "name", type(policy).__name__))
    policy.reset(task)
    obs, info = env.reset(seed=task.seed, options=task.options)
    steps, ret, queue = 0, 0.0, deque()
    terminated = truncated = False
    while not (terminated or truncated):
        if not queue:
            queue.extend(_next_chunk(policy, obs, codec, dataset, dim, label))
        obs, reward, terminated, truncated, info = env.step(np.clip(queue.popleft(), space.low, space.high))
        steps += 1
        ret += float(reward)
    return {"steps": steps, "return": ret, "terminated": bool(terminated), "info": info,
            "wall_time_s": round(time.perf_counter() - t0, 4)}


def _make_vector_env(suite, first_task: int, workers: int, env_overrides: dict, policy_spec, codec, dataset,
                     decoding: dict):
    import gymnasium as gym

    threads = str(max(1, (os.cpu_count() or 1) // workers))

    class EpisodeWorkerEnv(gym.Wrapper):
        """Lives in one vector-env worker and plays whole episodes there with its own policy.

        The harness sets ``pending`` (a ``TaskInfo`` or ``None``) on every sub-env with
        ``set_attr`` and collects results with ``call("play_pending")``: one round trip
        per episode instead of one per step, so the workers really run in parallel. The
        worker keeps one env per task it has seen, so a multi-task suite starts its
        workers once per run.
        """

        def __init__(self, env):
            super().__init__(env)
            self.pending = None
            self._policy = None
            self._envs = {first_task: env}

        def play_pending(self):
            task, self.pending = self.pending, None
            if task is None:
                return None
            try:
                if self._policy is None:
                    self._policy = load_policy(policy_spec, suite, codec, **decoding)
                if task.task_id not in self._envs:
                    self._envs[task.task_id] = suite.make_env(task.task_id, **env_overrides)
                return play_episode(self._envs[task.task_id], self._policy, task, codec, dataset, label=policy_spec)
            except DSDBenchError as exc:   # raised again by the harness, without the vector env's worker log
                return {"error": exc}

        def close(self):
            for env in self._envs.values():
                env.close()

    def make():
        import multiprocessing
        import signal

        if multiprocessing.parent_process() is not None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the parent's to handle: one line, no traces
        if workers > 1:
            # Mesa's software rasterizer spreads each frame over every core; with several workers
            # that oversubscribes the machine, so each worker's GL context gets its share of threads.
            os.environ.setdefault("LP_NUM_THREADS", threads)
            _single_thread_blas()  # for the whole life of the worker
        return EpisodeWorkerEnv(suite.make_env(first_task, **env_overrides))

    fns = [make] * workers
    if workers == 1:
        return gym.vector.SyncVectorEnv(fns)
    # forkserver: a fork of a threaded parent (tqdm, numba, BLAS threads) can deadlock its children.
    return gym.vector.AsyncVectorEnv(fns, context="forkserver", shared_memory=False)


def _single_thread_blas():
    """Limit BLAS to one thread; returns the limiter (a context manager) to undo it.

    Episodes run with single-threaded BLAS in every configuration: the thread count
    changes the float summation order of small solves (so results would depend on the
    number of workers), and idle BLAS threads spin and steal the other workers' cores.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _assign(pending, workers: int) -> list[deque]:
    """Per-worker queues: whole tasks per worker when there are enough tasks (each worker then
    builds only its own tasks' scenes), else episodes dealt round-robin."""
    tasks = sorted({p[0] for p in pending})
    queues = [deque() for _ in range(workers)]
    for i, item in enumerate(pending):
        w = tasks.index(item[0]) % workers if len(tasks) >= workers else i % workers
        queues[w].append(item)
    return queues


def _run_episodes(suite, pending, policy_spec, probe, codec, dataset, workers, env_overrides, writer, bar, meta):
    """Run ``pending`` ``(task_id, episode, seed)`` triples, one episode per worker at a time."""
    scorers = {t: suite.make_scorer(t) for t in sorted({p[0] for p in pending})}
    for scorer in scorers.values():
        if scorer is not None and hasattr(scorer, "reference"):
            scorer.reference  # build cached reference data before the workers start
    workers = max(1, min(workers, len(pending)))
    decoding = {"decode": meta["requested_decode"], "temperature": meta["requested_temperature"]}
    # a policy may need other observations than the suite's default (e.g. 64x64 images)
    env_overrides = {**getattr(probe, "env_overrides", {}), **env_overrides}
    envs = _make_vector_env(suite, pending[0][0], workers, env_overrides, policy_spec, codec, dataset, decoding)
    space = envs.single_action_space
    low = tuple(np.asarray(space.low, float).tolist())
    high = tuple(np.asarray(space.high, float).tolist())
    queues = _assign(pending, workers)
    parallel = hasattr(envs, "call_async")

    def dispatch():
        batch = [q.popleft() if q else None for q in queues]
        envs.set_attr("pending", [None if b is None else TaskInfo(
            suite.name, b[0], suite.tasks[b[0]], b[2], space.shape[0], low, high, suite.reset_options(b[1]))
            for b in batch])
        if parallel:
            envs.call_async("play_pending")
        return batch

    limiter = None if parallel else _single_thread_blas()
    try:
        batch = dispatch()
        while any(b is not None for b in batch):
            results = envs.call_wait() if parallel else envs.call("play_pending")
            errors = [res["error"] for b, res in zip(batch, results) if b is not None and "error" in res]
            if errors:   # before the next batch is dispatched: no worker is busy when the envs close
                raise errors[0]
            done_batch, batch = batch, (dispatch() if any(queues) else [None] * workers)
            # the workers play the next batch while this one is scored and written
            for b, res in zip(done_batch, results):
                if b is None:
                    continue
                task_id, episode, seed = b
                info = res["info"]
                success, why = _termination(res["terminated"], info)
                scorer = scorers[task_id]
                extra = scorer(info) if scorer is not None else {}
                record = make_record(
                    suite=suite.name, task=suite.tasks[task_id], task_id=task_id, episode=episode, seed=seed,
                    success=success, steps=res["steps"], termination=why, policy=meta["policy"],
                    codec=meta["codec"], wall_time_s=res["wall_time_s"], init_state=info.get("init_state"),
                    **{"return": res["return"]}, **extra)
                # the decoding is a setting of the episode, beside its policy and codec; the hash names the run
                writer.write({**record, "decode": meta["decode"], "temperature": meta["temperature"],
                              "settings_hash": meta["settings_hash"]})
                bar.update(1)
    except KeyboardInterrupt:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            envs.close(terminate=True) if workers > 1 else envs.close()
        envs = None
        raise
    finally:
        if limiter is not None:
            limiter.restore_original_limits()
        if envs is not None:
            envs.close()


def run(suite: str, policy: str, *, episodes: int | None = None, seed: int = 0, workers: int = 1,
        out="runs/latest", resume: bool = False, codec=None, dataset: str | None = None,
        decode: str = "argmax", temperature: float = 1.0, progress: bool = True, command: str | None = None,
        log=None, **env_overrides) -> dict:
    """Evaluate ``policy`` on every task of ``suite``; write ``episodes.jsonl`` and ``summary.json`` in ``out``.

    ``codec``: a fitted codec (or its name, which then needs a policy that provides a
    fitted one) used to decode token-emitting policies. ``env_overrides`` go to
    ``gym.make`` (e.g. ``max_steps=...``, ``obs_mode="image"``), on top of the
    policy's own ``env_overrides`` attribute if it has one. ``command`` (the command
    line that started the run) is kept in the summary for leaderboard submissions.
    ``decode``/``temperature``: how a token policy reads tokens from its predicted
    distributions (one of :data:`~dsd_bench.tokenizers.decoding.DECODINGS`; passed to
    :func:`~dsd_bench.eval.policies.load_policy`, which refuses a non-default one for
    ``scripted``/``random``). ``log``: where one-line notices go (default: stderr).
    Returns the summary.

    ``run.json`` keeps the settings (as requested) and every record their
    :func:`~dsd_bench.eval.records.settings_hash`; ``resume=True`` continues only the
    run those records belong to (:mod:`dsd_bench.eval.run_config`), drops a truncated
    last line (an episode cut short by a kill) and plays that episode again. The
    policy is built before ``run.json`` is written, and a run that fails before its
    first episode is recorded removes the ``run.json`` it wrote.

    With ``workers > 1`` the sub-envs run in processes started by ``forkserver``:
    a script that calls :func:`run` must guard its entry point with
    ``if __name__ == "__main__":`` (as for any ``multiprocessing`` code), and
    ``python - <<EOF`` scripts cannot use workers.
    """
    from tqdm.auto import tqdm

    from dsd_bench import __version__
    from dsd_bench._io import write_json_atomic
    from dsd_bench.eval.summary import summary_document

    suite_obj = get_suite(suite)
    n = suite_obj.default_episodes if episodes is None else int(episodes)
    if n < 1 or workers < 1:
        raise RunConfigError(f"episodes and workers: expected >= 1, received episodes={n}, workers={workers}")
    if isinstance(codec, str):
        from dsd_bench.codecs import CODEC_NAMES, is_codec_name
        from dsd_bench.errors import UnknownNameError

        if not is_codec_name(codec):
            raise UnknownNameError(f"codec: expected one of {list(CODEC_NAMES)}, raw ones optionally with bounds "
                                   f"such as 'BIN[minmax]', received {codec!r}")
    from dsd_bench.tokenizers.decoding import check_decoding, check_temperature

    temperature = check_temperature(temperature)
    decode = check_decoding(decode, codec if hasattr(codec, "tokenizer") else None, temperature=temperature)
    out = Path(out)
    check_out_dir(out)
    config = {"suite": suite_obj.name, "policy": policy, "codec": getattr(codec, "name", codec), "seed": seed,
              "episodes_per_task": n, "env_overrides": env_overrides, "dataset": dataset, "decode": decode,
              "temperature": temperature}
    tasks = range(len(suite_obj.tasks))
    planned = [(t, e, s) for t in tasks for e, s in enumerate(episode_seeds(seed, t, n))]
    existing, tail = previous_records(out, config, resume, set(planned))
    # the policy is built before anything is written: a run that cannot start leaves nothing behind
    probe = load_policy(policy, suite_obj, codec, decode=decode, temperature=temperature)
    meta = {"policy": policy, "codec": recorded_codec(codec, probe), "requested_decode": decode,
            "requested_temperature": temperature, "settings_hash": settings_hash(config),
            **recorded_decoding(probe, decode, temperature)}
    drop_tail(out, tail, log or (lambda msg: print(msg, file=sys.stderr)))
    episodes_path, run_path = out / EPISODES_FILE, out / RUN_FILE
    new_run = not run_path.exists()
    write_json_atomic(run_path, config)

    done = {episode_key(r) for r in existing}
    pending = [p for p in planned if p not in done]
    writer = RecordWriter(episodes_path)
    try:
        with tqdm(total=len(pending), desc=f"{suite_obj.name} / {policy}", unit="ep", disable=not progress) as bar:
            if pending:
                _run_episodes(suite_obj, pending, policy, probe, codec, dataset, workers, env_overrides, writer, bar,
                              meta)
    except BaseException:
        if new_run and not existing and writer.written == 0:  # nothing recorded: leave no run behind either
            writer.close()
            run_path.unlink(missing_ok=True)
            if episodes_path.exists() and episodes_path.stat().st_size == 0:
                episodes_path.unlink()
        raise
    finally:
        writer.close()

    records = sorted(read_records(episodes_path, settings=config), key=episode_key)
    env_spec = None
    try:
        import gymnasium as gym

        env_spec = gym.spec(suite_obj.env_id).to_json()
    except Exception:  # a spec with non-JSON kwargs still runs; the summary just lacks it
        env_spec = None
    codec_json = codec.to_json() if hasattr(codec, "to_json") else codec
    summary = summary_document(records, {
        "dsd_bench_version": __version__, "git_commit": git_commit(), "suite": suite_obj.name, "policy": policy,
        "codec": meta["codec"], "decode": meta["decode"], "temperature": meta["temperature"], "codec_json": codec_json,
        "seed": seed, "episodes_per_task": n,
        "env_id": suite_obj.env_id, "env_spec": env_spec, "env_overrides": env_overrides,
        "seeds": {str(t): episode_seeds(seed, t, n) for t in tasks}, "command": command,
        "settings": config, "settings_hash": meta["settings_hash"],
    })
    write_json_atomic(out / SUMMARY_FILE, summary)
    return summary
