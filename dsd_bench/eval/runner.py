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

import json
import os
import sys
from collections import deque
from pathlib import Path

import numpy as np

from dsd_bench._threads import single_thread_blas
from dsd_bench.eval.policies import PolicyCallError, is_remote, load_policy
from dsd_bench.eval.records import RecordWriter, episode_key, make_record, read_records, settings_hash
from dsd_bench.eval.run_config import (ENVIRONMENT_FILE, EPISODES_FILE, RUN_FILE, SUMMARY_FILE,  # noqa: F401
                                       RunConfigError, check_out_dir, check_tasks, drop_tail, environment, git_commit,
                                       previous_records, record_environment, recorded_codec, recorded_decoding,
                                       resumed_settings)
from dsd_bench.eval.suites import get_suite
from dsd_bench.eval.workers import EpisodeWorker, _termination, play_episode  # noqa: F401  (re-exported)

__all__ = ["run", "episode_seeds", "RunConfigError", "play_episode"]


def episode_seeds(seed: int, task_id: int, n: int) -> list[int]:
    """The ``n`` episode seeds of task ``task_id`` under run seed ``seed`` (``SeedSequence([seed, task_id])``)."""
    return [int(s) for s in np.random.SeedSequence([seed, task_id]).generate_state(n)]


def _make_vector_env(suite, first_task: int, workers: int, env_overrides: dict, policy_spec, codec, dataset,
                     decoding: dict):
    import gymnasium as gym

    threads = str(max(1, (os.cpu_count() or 1) // workers))

    class EpisodeWorkerEnv(gym.Wrapper):
        """Lives in one vector-env worker and plays whole episodes there (an :class:`EpisodeWorker`).

        The harness sets ``pending`` (a ``(task_id, episode, seed)`` or ``None``) on every
        sub-env with ``set_attr`` and collects results with ``call("play_pending")``: one
        round trip per episode instead of one per step, so the workers really run in
        parallel. The worker keeps one env per task it has seen, so a multi-task suite
        starts its workers once per run.
        """

        def __init__(self, env):
            super().__init__(env)
            self.pending = None
            self._worker = EpisodeWorker(suite, policy_spec, codec, dataset, decoding, env_overrides,
                                         envs={first_task: env})

        def play_pending(self):
            item, self.pending = self.pending, None
            return None if item is None else self._worker.play(item)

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
        return EpisodeWorkerEnv(suite.make_env(first_task, **env_overrides))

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


class _ProcessBackend:
    """The ``process`` backend: the sub-envs of a vector env, each playing one episode at a time."""

    def __init__(self, suite, pending, workers, env_overrides, policy_spec, codec, dataset, decoding):
        self.envs = _make_vector_env(suite, pending[0][0], workers, env_overrides, policy_spec, codec, dataset,
                                     decoding)
        self.workers, self.queues = workers, _assign(pending, workers)
        self.parallel = hasattr(self.envs, "call_async")
        self.limiter = None if self.parallel else single_thread_blas()

    def _dispatch(self):
        batch = [q.popleft() if q else None for q in self.queues]
        self.envs.set_attr("pending", batch)
        if self.parallel:
            self.envs.call_async("play_pending")
        return batch

    def results(self):
        """``(item, result)`` pairs as the episodes finish."""
        batch = self._dispatch()
        while any(b is not None for b in batch):
            results = self.envs.call_wait() if self.parallel else self.envs.call("play_pending")
            done = [(b, res) for b, res in zip(batch, results) if b is not None]
            errors = [pair for pair in done if "error" in pair[1]]
            if errors:   # before the next batch is dispatched: no worker is busy when the envs close
                yield errors[0]
                return
            batch = self._dispatch() if any(self.queues) else [None] * self.workers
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


BACKENDS = ("process", "ray")
FAILED_FILE = "failed.jsonl"
MAX_FAILED_IN_A_ROW = 3
"""episodes in a row that fail to run (the policy cannot be called) before the run stops"""


def _run_episodes(suite, pending, policy_spec, probe, codec, dataset, workers, env_overrides, writer, bar, meta,
                  backend: str = "process", ray_address: str | None = None, failed: list | None = None):
    """Run ``pending`` ``(task_id, episode, seed)`` triples, one episode per worker at a time.

    Episodes that fail to run are appended to ``failed`` as ``{task_id, episode, seed, error}``.
    """
    scorers = {t: suite.make_scorer(t) for t in sorted({p[0] for p in pending})}
    for scorer in scorers.values():
        if scorer is not None and hasattr(scorer, "reference"):
            scorer.reference  # build cached reference data before the workers start
    workers = max(1, min(workers, len(pending)))
    decoding = {"decode": meta["requested_decode"], "temperature": meta["requested_temperature"]}
    # a policy may need other observations than the suite's default (e.g. 64x64 images)
    env_overrides = {**getattr(probe, "env_overrides", {}), **env_overrides}
    args = (suite, pending, workers, env_overrides, policy_spec, codec, dataset, decoding)
    if backend == "ray":
        from dsd_bench.eval.ray_backend import RayBackend

        runner = RayBackend(*args, address=ray_address)
    else:
        runner = _ProcessBackend(*args)
    failed = [] if failed is None else failed
    in_a_row = 0
    try:
        for (task_id, episode, seed), res in runner.results():
            if "error" in res:
                raise res["error"]
            if "failed_to_run" in res:
                failed.append({"task_id": task_id, "episode": episode, "seed": seed, "error": res["failed_to_run"]})
                in_a_row += 1
                if in_a_row >= MAX_FAILED_IN_A_ROW:
                    raise PolicyCallError(f"{in_a_row} episodes in a row failed to run (last: {res['failed_to_run']})"
                                          f"; {writer.written} episodes recorded in this call; rerun with --resume "
                                          "once the policy can be called")
                continue
            in_a_row = 0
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
        runner.close(terminate=True)
        runner = None
        raise
    finally:
        if runner is not None:
            runner.close()


def run(suite: str, policy: str, *, episodes: int | None = None, seed: int = 0, workers: int = 1,
        out="runs/latest", resume: bool = False, codec=None, dataset: str | None = None,
        decode: str = "argmax", temperature: float = 1.0, progress: bool = True, command: str | None = None,
        log=None, backend: str = "process", ray_address: str | None = None, shard=None, tasks=None,
        **env_overrides) -> dict:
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
    first episode is recorded removes the ``run.json`` it wrote. The versions, platform and CPU go to
    ``environment.json`` and the summary, never into the settings or their hash; ``--resume`` logs one line per
    difference from the recorded ones (:func:`~dsd_bench.eval.run_config.record_environment`).

    ``backend``: ``"process"`` (sub-envs of a vector env) or ``"ray"`` (Ray actors,
    :mod:`dsd_bench.eval.ray_backend`; a local Ray started on demand, or the cluster at
    ``ray_address``); the records do not depend on it. ``shard``: ``"I/N"`` plays shard
    ``I`` of ``N`` of the episodes (:mod:`dsd_bench.eval.shards`; ``dsd-bench merge``
    joins them). ``tasks``: the task ids to play (default every task of the suite), e.g. ``[3]`` for one
    LIBERO-style task; the run records them (``run.json``'s ``"tasks"``, only when given, so that runs of the
    whole suite keep their settings hash). ``policy="ws://HOST:PORT"`` plays against a served policy
    (:mod:`dsd_bench.eval.remote`), whose settings become the run's. Episodes whose
    policy could not be called are listed in ``failed.jsonl`` and the summary's
    ``failed_to_run`` (not recorded as episodes) and played on ``--resume``; after
    :data:`MAX_FAILED_IN_A_ROW` of them in a row the run stops with a
    :class:`~dsd_bench.eval.policies.PolicyCallError`.

    With ``workers > 1`` the sub-envs run in processes started by ``forkserver``:
    a script that calls :func:`run` must guard its entry point with
    ``if __name__ == "__main__":`` (as for any ``multiprocessing`` code), and
    ``python - <<EOF`` scripts cannot use workers.
    """
    from tqdm.auto import tqdm

    from dsd_bench import __version__
    from dsd_bench._io import exclusive_directory, write_json_atomic
    from dsd_bench.eval.summary import summary_document

    suite_obj = get_suite(suite)
    n = suite_obj.default_episodes if episodes is None else int(episodes)
    if n < 1 or workers < 1:
        raise RunConfigError(f"episodes and workers: expected >= 1, received episodes={n}, workers={workers}")
    if backend not in BACKENDS or (ray_address is not None and backend != "ray"):
        raise RunConfigError(f"backend: expected one of {list(BACKENDS)} (ray_address only with 'ray'), received "
                             f"backend={backend!r}, ray_address={ray_address!r}")
    if shard is not None:
        from dsd_bench.eval.shards import parse_shard, shard_items

        shard = parse_shard(shard)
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
    spec, probe = policy, None
    if is_remote(spec):   # a served policy's settings are the run's: ask the server before the config is built
        probe = load_policy(spec, suite_obj, codec, decode=decode, temperature=temperature)
        if dataset not in (None, probe.settings["dataset"]):
            raise RunConfigError(f"dataset: the policy server {spec} decodes with {probe.settings['dataset']!r}, "
                                 f"received {dataset!r}")
        policy, codec, dataset, decode, temperature = (probe.settings[k] for k in ("policy", "codec", "dataset",
                                                                                    "decode", "temperature"))
    config = {"suite": suite_obj.name, "env_id": suite_obj.env_id, "policy": policy,
              "codec": getattr(codec, "name", codec), "seed": seed,
              "episodes_per_task": n, "env_overrides": env_overrides, "dataset": dataset, "decode": decode,
              "temperature": temperature}
    tasks = check_tasks(suite_obj, tasks)
    if tasks != list(range(len(suite_obj.tasks))):
        config["tasks"] = tasks
    planned = [(t, e, s) for t in tasks for e, s in enumerate(episode_seeds(seed, t, n))]
    if shard is not None:
        total, planned = len(planned), shard_items(planned, *shard)
        if not planned:
            raise RunConfigError(f"--shard {shard[0]}/{shard[1]}: the run has {total} episodes, so this shard has "
                                 f"none; expected at most {total} shards")
    config = resumed_settings(out, config, resume)   # a run from before the env id was a setting keeps its hash
    existing, tail = previous_records(out, config, resume, set(planned))
    # the policy is built before anything is written: a run that cannot start leaves nothing behind
    if probe is None:
        probe = load_policy(spec, suite_obj, codec, decode=decode, temperature=temperature)
    meta = {"policy": policy, "codec": recorded_codec(codec, probe), "requested_decode": decode,
            "requested_temperature": temperature, "settings_hash": settings_hash(config),
            **recorded_decoding(probe, decode, temperature)}
    if spec != policy:
        probe.close()   # a served policy's probe has told its settings; an idle connection would hold up batches
    # one writer per run directory: a second `run` on the same --out (a stray process) would duplicate episodes
    with exclusive_directory(out, "--out") as release_lock:
        say = log or (lambda msg: print(msg, file=sys.stderr))
        drop_tail(out, tail, say)
        episodes_path, run_path = out / EPISODES_FILE, out / RUN_FILE
        new_run = not run_path.exists()
        write_json_atomic(run_path, config)
        env_changes = record_environment(out, resume, say)   # versions are recorded beside the settings, not hashed

        (out / FAILED_FILE).unlink(missing_ok=True)   # the episodes it listed are pending again
        done = {episode_key(r) for r in existing}
        pending = [p for p in planned if p not in done]
        writer, failed = RecordWriter(episodes_path), []
        try:
            with tqdm(total=len(pending), desc=f"{suite_obj.name} / {policy}", unit="ep", disable=not progress) as bar:
                if pending:
                    _run_episodes(suite_obj, pending, spec, probe, codec, dataset, workers, env_overrides, writer, bar,
                                  meta, backend, ray_address, failed)
            if failed and not existing and writer.written == 0:
                raise PolicyCallError(f"no episode could be played: all {len(failed)} failed to run (first: "
                                      f"{failed[0]['error']})")
        except BaseException:
            if new_run and not existing and writer.written == 0:  # nothing recorded: leave no run behind either
                writer.close()
                run_path.unlink(missing_ok=True)
                (out / ENVIRONMENT_FILE).unlink(missing_ok=True)
                release_lock()
                if episodes_path.exists() and episodes_path.stat().st_size == 0:
                    episodes_path.unlink()
            raise
        finally:
            writer.close()
            if hasattr(probe, "close"):
                probe.close()
            if failed and run_path.exists():
                (out / FAILED_FILE).write_text("".join(json.dumps({**f, "settings_hash": meta["settings_hash"]}) + "\n"
                                                       for f in failed))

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
            "settings": config, "settings_hash": meta["settings_hash"], "failed_to_run": failed,
            "environment": environment(), "environment_changes": env_changes,
            **({"shard": f"{shard[0]}/{shard[1]}"} if shard is not None else {}),
            **({"policy_server": spec} if spec != policy else {}),
        })
        write_json_atomic(out / SUMMARY_FILE, summary)
        return summary
