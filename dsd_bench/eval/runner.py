"""``dsd-bench run``: evaluate a policy on a suite, one JSONL record per finished episode.

Episode ``e`` of task ``t`` uses the seed ``episode_seeds(seed, t, n)[e]`` for both
the env reset and the policy, so the results do not depend on ``workers``: each
worker is one sub-env of a Gymnasium vector env (``AsyncVectorEnv`` for
``workers > 1``, autoreset disabled), and the harness resets a sub-env with the
next pending episode's seed as soon as it finishes one. Records are flushed per
episode; ``resume=True`` skips the episodes already in ``episodes.jsonl``.

>>> import tempfile
>>> from dsd_bench.eval.runner import run
>>> out = tempfile.mkdtemp()
>>> summary = run("lighttrack", "random", episodes=2, out=out, progress=False, max_steps=5)
>>> summary["overall"]["n"]
2
"""

from __future__ import annotations

import os
import subprocess
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsd_bench.errors import DSDBenchError
from dsd_bench.eval.policies import TaskInfo, load_policy
from dsd_bench.eval.records import RecordWriter, episode_key, make_record, read_records
from dsd_bench.eval.suites import get_suite

__all__ = ["run", "episode_seeds", "RunConfigError"]

RUN_FILE, EPISODES_FILE, SUMMARY_FILE = "run.json", "episodes.jsonl", "summary.json"


class RunConfigError(DSDBenchError, ValueError):
    """An output directory holds a different run, or results already exist without ``--resume``."""


def episode_seeds(seed: int, task_id: int, n: int) -> list[int]:
    """The ``n`` episode seeds of task ``task_id`` under run seed ``seed`` (``SeedSequence([seed, task_id])``)."""
    return [int(s) for s in np.random.SeedSequence([seed, task_id]).generate_state(n)]


@dataclass
class _Slot:
    """One sub-env's current episode."""

    key: tuple | None = None
    policy: object = None
    queue: deque | None = None
    steps: int = 0
    ret: float = 0.0
    t0: float = 0.0


def _git_commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                              cwd=Path(__file__).resolve().parent, check=True).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _index(obs, i):
    if isinstance(obs, dict):
        return {k: _index(v, i) for k, v in obs.items()}
    return obs[i]


def _info_at(infos: dict, i: int) -> dict:
    out = {}
    for k, v in infos.items():
        if k.startswith("_"):
            continue
        mask = infos.get("_" + k)
        if mask is None or mask[i]:
            out[k] = _info_at(v, i) if isinstance(v, dict) else v[i]
    return out


def _termination(terminated: bool, info: dict) -> tuple[bool, str]:
    success = bool(info.get("is_success", info.get("success", False)))
    if success:
        return True, "success"
    if terminated:
        return False, "safety_stop" if info.get("safety_stop") else "terminated"
    return False, "truncated"


def _next_chunk(policy, obs, codec, dataset):
    out = policy.act(obs)
    if getattr(policy, "outputs", "actions") == "tokens":
        out = np.asarray(codec.decode(np.asarray(out)[None], dataset=dataset))[0]
    out = np.asarray(out, np.float64)
    return out[None] if out.ndim == 1 else out


def _final_info_only(env):
    """Pass ``info`` on only at an episode's end: the harness reads nothing else, and per-step infos
    would cross the worker pipes and be merged by the vector env on every step."""
    import gymnasium as gym

    class FinalInfoOnly(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            return obs, reward, terminated, truncated, info if terminated or truncated else {}

    return FinalInfoOnly(env)


def _make_vector_env(suite, task_id: int, workers: int, env_overrides: dict):
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    threads = str(max(1, (os.cpu_count() or 1) // workers))

    def make():
        # Mesa's software rasterizer spreads each frame over every core; with several workers
        # that oversubscribes the machine, so each worker's GL context gets its share of threads.
        if workers > 1:
            os.environ.setdefault("LP_NUM_THREADS", threads)
        return _final_info_only(suite.make_env(task_id, **env_overrides))

    fns = [make] * workers
    if workers == 1:
        return gym.vector.SyncVectorEnv(fns, autoreset_mode=AutoresetMode.DISABLED)
    # forkserver: a fork of a threaded parent (tqdm, numba, BLAS threads) can deadlock its children.
    # No shared memory: gymnasium's shared-memory path for Text spaces blanks the instruction and is
    # ~10x slower per step here than pickling the (small) observations through the pipes.
    return gym.vector.AsyncVectorEnv(fns, autoreset_mode=AutoresetMode.DISABLED, context="forkserver",
                                     shared_memory=False)


def _run_task(suite, task_id, pending, policy_spec, codec, dataset, workers, env_overrides, writer, bar, meta):
    """Run ``pending`` ``(episode, seed)`` pairs of one task on ``workers`` sub-envs."""
    from tqdm.auto import tqdm  # noqa: F401  (bar is created by the caller)

    scorer = suite.make_scorer(task_id)
    workers = max(1, min(workers, len(pending)))
    policies = [load_policy(policy_spec, suite, codec) for _ in range(workers)]
    # a policy may need other observations than the suite's default (e.g. 64x64 images)
    env_overrides = {**getattr(policies[0], "env_overrides", {}), **env_overrides}
    envs = _make_vector_env(suite, task_id, workers, env_overrides)
    space = envs.single_action_space
    todo = deque(pending)
    slots = [_Slot(policy=p) for p in policies]
    done_records = []
    low = tuple(np.asarray(space.low, float).tolist())
    high = tuple(np.asarray(space.high, float).tolist())

    def start(indices, obs_holder):
        seeds = [None] * workers
        mask = np.zeros(workers, bool)
        for i in indices:
            slot = slots[i]
            if todo:
                episode, seed = todo.popleft()
                slot.key, slot.steps, slot.ret, slot.t0 = (task_id, episode, seed), 0, 0.0, time.perf_counter()
                slot.policy.reset(TaskInfo(suite.name, task_id, suite.tasks[task_id], seed, space.shape[0], low, high))
                slot.queue = deque()
                seeds[i] = seed
            else:
                slot.key = None
                seeds[i] = 0
            mask[i] = True
        obs, _ = envs.reset(seed=seeds, options={"reset_mask": mask})
        for i in indices:
            obs_holder[i] = _index(obs, i)

    current = [None] * workers
    try:
        start(range(workers), current)
        while any(s.key is not None for s in slots):
            actions = np.zeros((workers,) + space.shape, space.dtype)
            for i, slot in enumerate(slots):
                if slot.key is None:
                    continue
                if not slot.queue:
                    slot.queue.extend(_next_chunk(slot.policy, current[i], codec, dataset))
                actions[i] = np.clip(slot.queue.popleft(), space.low, space.high)
            obs, rewards, terms, truncs, infos = envs.step(actions)
            finished = []
            for i, slot in enumerate(slots):
                current[i] = _index(obs, i)
                if slot.key is None:
                    if terms[i] or truncs[i]:
                        finished.append(i)
                    continue
                slot.steps += 1
                slot.ret += float(rewards[i])
                if terms[i] or truncs[i]:
                    info = _info_at(infos, i)
                    success, why = _termination(bool(terms[i]), info)
                    extra = scorer(info) if scorer is not None else {}
                    rec = make_record(suite=suite.name, task=suite.tasks[task_id], task_id=task_id,
                                      episode=slot.key[1], seed=slot.key[2], success=success, steps=slot.steps,
                                      termination=why, policy=meta["policy"], codec=meta["codec"],
                                      wall_time_s=round(time.perf_counter() - slot.t0, 4),
                                      **{"return": slot.ret}, **extra)
                    writer.write(rec)
                    done_records.append(rec)
                    bar.update(1)
                    finished.append(i)
            if finished:
                start(finished, current)
    finally:
        envs.close()
    return done_records


def run(suite: str, policy: str, *, episodes: int | None = None, seed: int = 0, workers: int = 1,
        out="runs/latest", resume: bool = False, codec=None, dataset: str | None = None,
        progress: bool = True, command: str | None = None, **env_overrides) -> dict:
    """Evaluate ``policy`` on every task of ``suite``; write ``episodes.jsonl`` and ``summary.json`` in ``out``.

    ``codec``: a fitted codec (or its name, which then needs a policy that provides a
    fitted one) used to decode token-emitting policies. ``env_overrides`` go to
    ``gym.make`` (e.g. ``max_steps=...``, ``obs_mode="image"``), on top of the
    policy's own ``env_overrides`` attribute if it has one. ``command`` (the command
    line that started the run) is kept in the summary for leaderboard submissions.
    Returns the summary.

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
        from dsd_bench.codecs import CODEC_NAMES
        from dsd_bench.errors import UnknownNameError

        if codec not in CODEC_NAMES:
            raise UnknownNameError(f"codec: expected one of {list(CODEC_NAMES)}, received {codec!r}")
    codec_json = codec.to_json() if hasattr(codec, "to_json") else codec
    codec_name = getattr(codec, "name", codec)
    out = Path(out)
    config = {"suite": suite_obj.name, "policy": policy, "codec": codec_name, "seed": seed, "episodes_per_task": n,
              "env_overrides": env_overrides, "dataset": dataset}
    episodes_path, run_path = out / EPISODES_FILE, out / RUN_FILE
    existing = read_records(episodes_path) if episodes_path.exists() else []
    if existing and not resume:
        raise RunConfigError(f"{episodes_path}: already holds {len(existing)} episodes; pass --resume to continue "
                             "that run or choose another --out")
    if resume and run_path.exists():
        import json

        previous = json.loads(run_path.read_text())
        if previous != json.loads(json.dumps(config)):
            diff = sorted(k for k in config if previous.get(k) != json.loads(json.dumps(config)).get(k))
            raise RunConfigError(f"{run_path}: --resume with different settings {diff}: was {previous}")
    write_json_atomic(run_path, config)

    done = {episode_key(r) for r in existing}
    plan = {t: [(e, s) for e, s in enumerate(episode_seeds(seed, t, n)) if (t, e, s) not in done]
            for t in range(len(suite_obj.tasks))}
    meta = {"policy": policy, "codec": codec_name}
    total = sum(len(p) for p in plan.values())
    with RecordWriter(episodes_path) as writer, tqdm(total=total, desc=f"{suite_obj.name} / {policy}", unit="ep",
                                                     disable=not progress) as bar:
        for task_id, pending in plan.items():
            if pending:
                _run_task(suite_obj, task_id, pending, policy, codec, dataset, workers, env_overrides, writer, bar,
                          meta)

    records = sorted(read_records(episodes_path), key=episode_key)
    env_spec = None
    try:
        import gymnasium as gym

        env_spec = gym.spec(suite_obj.env_id).to_json()
    except Exception:  # a spec with non-JSON kwargs still runs; the summary just lacks it
        env_spec = None
    summary = summary_document(records, {
        "dsd_bench_version": __version__, "git_commit": _git_commit(), "suite": suite_obj.name, "policy": policy,
        "codec": codec_name, "codec_json": codec_json, "seed": seed, "episodes_per_task": n,
        "env_id": suite_obj.env_id, "env_spec": env_spec, "env_overrides": env_overrides,
        "seeds": {str(t): episode_seeds(seed, t, n) for t in plan}, "command": command,
    })
    write_json_atomic(out / SUMMARY_FILE, summary)
    return summary
