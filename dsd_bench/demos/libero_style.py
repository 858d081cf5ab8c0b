"""Scripted demonstrations for the LIBERO-style suites, written as a Minari dataset.

For every task of a suite and each of its first ``states_per_task`` fixed initial states,
the scripted policy (:mod:`dsd_bench.experts.libero`) runs one episode in
``obs_mode="state"`` (or with images); only successful episodes are kept (LIBERO's
demos are successful teleoperations too). The same arguments give the same dataset:
the initial states are fixed and the policy is deterministic.

**What a dataset stores** (Minari HDF5, ``<out>/<dataset_id>/``): ``observations``
``state`` (float32 ``(T + 1, 7)``), ``objects`` (float32 ``(T + 1, 60)``),
``instruction`` (text) and, with ``image_size``, ``agentview``/``wrist`` (uint8, JPEG-
encoded by Minari: lossy); ``actions`` (raw 7-D delta-EEF, float64 ``(T, 7)``);
``rewards``, ``terminations``, ``truncations``; ``infos`` ``task_id`` and
``init_state`` per step; ``dataset_statistics.json`` beside Minari's files (actions,
with the state as ``proprio``, and the content hash, :mod:`dsd_bench.demos.content`);
``generation.json`` with the arguments, the env id (with its version) and the action grid. ``suite="long"`` runs ``DSD/LIBERO-Long-v1`` (LIBERO-10; ``objects``
then has 61 values) and its default dataset id ends in ``-v1``.

>>> import tempfile
>>> with tempfile.TemporaryDirectory() as out:
...     path, kept, tried = generate_libero_dataset(out, "goal", states_per_task=1, tasks=[7], progress=False)
...     (kept, tried, path.name)
(1, 1, 'libero-goal-scripted-v0')
"""

from __future__ import annotations

import json
import shutil
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsd_bench._threads import one_blas_thread
from dsd_bench.demos.content import ACTION_GRID, quantize_action, record_content
from dsd_bench.envs.core.options import check_choice, check_int
from dsd_bench.errors import OutOfRangeError
from dsd_bench.envs.libero_tasks import SUITE_ENV_IDS

__all__ = ["LiberoDemo", "rollout_libero", "generate_libero_dataset"]

_IDS = {k: SUITE_ENV_IDS[k] for k in ("spatial", "object", "goal", "long")}


@dataclass
class LiberoDemo:
    """One scripted episode: observations (dict of per-step arrays), actions, rewards, outcome."""

    task_id: int
    init_state: int
    instruction: str
    observations: dict
    actions: np.ndarray
    rewards: np.ndarray
    success: bool
    truncated: bool


def rollout_libero(env, suite: str, task_id: int, init_state: int, split: str = "eval", *,
                   action_grid: float | None = None) -> LiberoDemo:
    """Run the scripted policy from ``init_state`` (of ``split``: the evaluation or training states) until the
    episode ends; with ``action_grid`` each action is snapped to it
    (:func:`~dsd_bench.demos.content.quantize_action`) before it is executed."""
    from dsd_bench.experts.libero import ScriptedLiberoPolicy
    from dsd_bench.experts.protocol import TaskInfo

    policy = ScriptedLiberoPolicy(suite)
    policy.reset(TaskInfo(f"libero-{suite}", task_id, "", seed=init_state))
    obs, info = env.reset(options={"init_state": init_state, "split": split})
    keys = [k for k in obs if k != "instruction"]
    frames = {k: [obs[k]] for k in keys}
    actions, rewards = [], []
    terminated = truncated = False
    while not (terminated or truncated):
        a = quantize_action(policy.act(obs)[0], action_grid)
        obs, r, terminated, truncated, info = env.step(a)
        actions.append(a)
        rewards.append(r)
        for k in keys:
            frames[k].append(obs[k])
    return LiberoDemo(task_id, init_state, obs["instruction"], {k: np.asarray(v) for k, v in frames.items()},
                      np.asarray(actions), np.asarray(rewards), bool(info["is_success"]), bool(truncated))


def _buffer(i: int, d: LiberoDemo):
    from minari.data_collector import EpisodeBuffer

    n = len(d.actions) + 1
    obs = {**d.observations, "instruction": [d.instruction] * n}
    terms = np.zeros(n - 1, bool)
    truncs = np.zeros(n - 1, bool)
    terms[-1], truncs[-1] = d.success, d.truncated
    infos = {"task_id": np.full(n, d.task_id, np.int64), "init_state": np.full(n, d.init_state, np.int64)}
    return EpisodeBuffer(id=i, seed=d.init_state, observations=obs, actions=d.actions, rewards=d.rewards.tolist(),
                         terminations=terms.tolist(), truncations=truncs.tolist(), infos=infos)


@one_blas_thread
def generate_libero_dataset(out, suite: str, states_per_task: int = 10, *, tasks=None, image_size: int | None = None,
                            dataset_id: str | None = None, overwrite: bool = False, progress: bool = True,
                            split: str = "eval", successes_per_task: int | None = None,
                            action_grid: float | None = ACTION_GRID, first_state: int = 0) -> tuple[Path, int, int]:
    """Scripted demos of ``suite`` (successful episodes only) under ``out``.

    ``split``: start from the evaluation initial states (``"eval"``: the 50 fixed ones,
    ``states_per_task`` of them) or from training states disjoint from them (``"train"``).
    ``successes_per_task``: instead of a fixed number of tries, try training states
    0, 1, 2, ... of each task until that many episodes succeed (at most twice as many
    tries, plus 10). ``action_grid``: the scripted actions are snapped to it before they are
    executed (:mod:`dsd_bench.demos.content`). ``first_state``: the first state index tried (default 0),
    so that demo sets from ``first_state=k`` and from 0 start from different states (a study's other demo
    seeds; ``generation.json`` records it when it is not 0). Returns ``(dataset directory, episodes kept,
    episodes tried)``; the content hash is in the statistics' ``"content"`` block.
    """
    import gymnasium as gym
    import minari

    import dsd_bench  # noqa: F401  (registers the ids)
    from dsd_bench.actions import DatasetStatistics
    from dsd_bench.demos.lighttrack import STATISTICS_FILE, DatasetExistsError, _minari_root

    check_choice(suite, "suite", _IDS)
    check_choice(split, "split", ("eval", "train"))
    check_int(states_per_task, "states_per_task", minimum=1)
    check_int(first_state, "first_state", minimum=0)
    if successes_per_task is not None:
        check_int(successes_per_task, "successes_per_task", minimum=1)
        if split != "train":
            raise OutOfRangeError("successes_per_task: tries states until enough succeed, so it needs "
                                     f"split='train' (the evaluation states are only 50), received split={split!r}")
    tasks = list(range(10)) if tasks is None else list(tasks)
    dataset_id = dataset_id or f"libero-{suite}-scripted-{_IDS[suite].rsplit('-', 1)[1]}"
    final = Path(out) / dataset_id
    if final.exists() and not overwrite:
        raise DatasetExistsError(f"{final}: exists; pass overwrite=True (--overwrite) to replace it")
    kwargs = {"obs_mode": "state"} if image_size is None else {"width": image_size, "height": image_size}
    if image_size is not None:
        check_int(image_size, "image_size", minimum=32)  # Minari 0.5 decodes no smaller JPEG images
    demos, tried = [], 0
    want = states_per_task if successes_per_task is None else successes_per_task
    from tqdm.auto import tqdm

    bar = tqdm(total=want * len(tasks), desc=f"libero-{suite} demos", disable=not progress)
    envs = {}
    for task_id in tasks:
        envs[task_id] = gym.make(_IDS[suite], task_id=task_id, **kwargs)
        limit = states_per_task if successes_per_task is None else 2 * successes_per_task + 10
        kept = 0
        for state in range(first_state, first_state + limit):
            if successes_per_task is not None and kept == successes_per_task:
                break
            d = rollout_libero(envs[task_id], suite, task_id, state, split, action_grid=action_grid)
            tried += 1
            if d.success:
                demos.append(d)
                kept += 1
            bar.update(1 if successes_per_task is None or d.success else 0)
    bar.close()
    if not demos:
        raise DatasetExistsError(f"libero-{suite}: no successful scripted episode out of {tried}")
    env = envs[tasks[0]]
    Path(out).mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dataset_id}.", dir=out))
    try:
        with _minari_root(tmp), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="`author_email` is set to None", category=UserWarning)
            minari.create_dataset_from_buffers(
                dataset_id=dataset_id, buffer=[_buffer(i, d) for i, d in enumerate(demos)], env=env, eval_env=env,
                algorithm_name="dsd_bench.experts.libero (scripted primitives)", author="dsd-bench",
                code_permalink="https://github.com/dsd-bench/dsd-bench", data_format="hdf5",
                description=f"Scripted demos of libero-{suite} ({_IDS[suite]}), tasks {tasks}, init states "
                            f"{first_state}..{first_state + states_per_task - 1}; "
                            f"successful episodes only ({len(demos)} of {tried}).")
        stats = DatasetStatistics.from_actions(np.concatenate([d.actions for d in demos]), name=dataset_id,
                                               num_trajectories=len(demos),
                                               proprio=np.concatenate([d.observations["state"] for d in demos]))
        stats.to_json(tmp / dataset_id / STATISTICS_FILE)
        (tmp / dataset_id / "generation.json").write_text(json.dumps(
            {"suite": suite, "env_id": _IDS[suite], "tasks": tasks, "states_per_task": states_per_task,
             "image_size": image_size, "split": split, "successes_per_task": successes_per_task,
             "kept": len(demos), "tried": tried, "action_grid": action_grid,
             **({"first_state": first_state} if first_state else {})}, indent=1))
        record_content(tmp / dataset_id, dataset_id)
        if final.exists():
            shutil.rmtree(final)
        final.parent.mkdir(parents=True, exist_ok=True)
        (tmp / dataset_id).replace(final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        for e in envs.values():
            e.close()
    return final, len(demos), tried
