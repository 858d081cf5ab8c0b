"""``dsd-bench run``: evaluate a policy on a suite, one JSONL record per finished episode.

Episode ``e`` of task ``t`` uses the seed ``episode_seeds(seed, t, n)[e]`` for both
the env reset and the policy (and, in a suite with fixed initial configurations
such as ``bridge``, the configuration ``e % n``: ``reset(options={"init_state": ...})``),
so the results do not depend on the :class:`~dsd_bench.harness.config.Execution`'s ``workers``: each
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

What is played is a :class:`~dsd_bench.harness.config.RunConfig` (what ``run.json`` holds), how it is played an
:class:`~dsd_bench.harness.config.Execution`; :func:`run` reads as plan (:func:`_plan`: nothing written yet),
prepare the directory (:func:`_prepare`), execute (:func:`_execute`) and summarize (:func:`_summarize`).

>>> import tempfile
>>> from dsd_bench.harness.config import Execution, RunConfig
>>> config = RunConfig("lighttrack", "random", episodes=2, env_options={"max_steps": 5})
>>> summary = run(config, tempfile.mkdtemp(), execution=Execution(progress=False))
>>> summary["overall"]["n"], summary["command"].split(" --out ")[0]
(2, 'dsd-bench run --suite lighttrack --policy random --episodes 2 --max-steps 5')
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from dsd_bench._deprecated import removal
from dsd_bench.errors import ArgumentTypeError, caused_by_ctrl_c
from dsd_bench.harness.config import BACKENDS, Execution, RunConfig  # noqa: F401  (BACKENDS re-exported)
from dsd_bench.harness.policies import PolicyCallError, is_remote
from dsd_bench.harness.process_backend import ProcessBackend
from dsd_bench.harness.records import RecordWriter, episode_key, make_record, read_records, settings_hash
from dsd_bench.harness.run_config import (ENVIRONMENT_FILE, EPISODES_FILE, RUN_FILE, SUMMARY_FILE,  # noqa: F401
                                       RunConfigError, check_out_dir, drop_tail, environment, git_commit,
                                       previous_records, record_environment, recorded_codec, recorded_decoding,
                                       resumed_settings)
from dsd_bench.harness.spec_check import check_action_spec
from dsd_bench.suites.suite import get_suite
from dsd_bench.harness.workers import EpisodeSpec, _termination, play_episode  # noqa: F401  (re-exported)

__all__ = ["run", "episode_seeds", "RunConfigError", "play_episode", "RunConfig", "Execution", "EpisodeSpec"]


def episode_seeds(seed: int, task_id: int, n: int) -> list[int]:
    """The ``n`` episode seeds of task ``task_id`` under run seed ``seed`` (``SeedSequence([seed, task_id])``)."""
    return [int(s) for s in np.random.SeedSequence([seed, task_id]).generate_state(n)]


FAILED_FILE = "failed.jsonl"
MAX_FAILED_IN_A_ROW = 3
"""episodes in a row that fail to run (the policy cannot be called) before the run stops"""


@dataclass
class _Plan:
    """What a run is about to do, decided before anything is written."""

    requested: RunConfig
    """the config as given (its ``policy`` the ``ws://`` address of a served one)"""
    config: RunConfig
    """the config the run goes on under: the requested one, or a served policy's settings"""
    settings: dict
    """``run.json``: ``config.to_dict()``, without ``env_id`` for a run from before it was a setting"""
    planned: list
    """the ``(task_id, episode, seed)`` of this call: the run's, or its shard's"""
    existing: list
    """the records ``episodes.jsonl`` already holds for this run"""
    tail: tuple | None
    """a truncated last line of ``episodes.jsonl`` (cut once the run is known good)"""
    probe: object
    """the policy built once, before anything is written (its env overrides, codec and decoding)"""
    meta: dict
    """what every record carries beside its outcome: policy, codec, decoding and settings hash"""
    spec_check: object = None
    """the policy's declared action conventions against the suite's (:mod:`dsd_bench.harness.spec_check`)"""

    @property
    def suite(self):
        return get_suite(self.config.suite)

    def episode_spec(self) -> EpisodeSpec:
        """What every worker plays with: the run's env options on top of the policy's own (e.g. 64x64 images)."""
        c = self.config
        return EpisodeSpec(self.suite, self.requested.policy, codec=c.codec, dataset=c.dataset, decode=c.decode,
                           temperature=c.temperature, env_options=_env_options(c, self.probe),
                           conversion=getattr(self.spec_check, "conversion", None), latency=c.latency,
                           transition=c.transition, state_clip=c.state_clip)


def _env_options(config: RunConfig, probe) -> dict:
    """``gym.make`` keywords of every env: the run's on top of the policy's own (``probe.env_overrides``), and a
    perturbed run's ``perturb`` (the env's own option; a setting of the run, in run.json and every record)."""
    perturb = {"perturb": dict(config.perturb)} if config.perturb else {}
    return {**getattr(probe, "env_overrides", {}), **config.env_options, **perturb}


def _served(config: RunConfig):
    """``(config, probe)``: a served policy's settings are the run's (asked of the server before anything else);
    ``probe`` is its connection, or ``None`` for a policy that runs here."""
    if not is_remote(config.policy):
        return config, None
    probe = config.load_policy()
    served = probe.settings
    if config.dataset not in (None, served["dataset"]):
        probe.close()
        raise RunConfigError(f"dataset: the policy server {config.policy} decodes with {served['dataset']!r}, "
                             f"received {config.dataset!r}")
    return RunConfig(config.suite, served["policy"], codec=served["codec"], dataset=served["dataset"],
                     decode=served["decode"], temperature=served["temperature"], seed=config.seed,
                     episodes=config.episodes, tasks=config.tasks, env_options=config.env_options,
                     shard=config.shard, convert_actions=config.convert_actions,
                     ignore_spec=config.ignore_spec, latency=config.latency, transition=config.transition,
                     perturb=config.perturb, latency_measured=config.latency_measured), probe


def _planned(config: RunConfig) -> list:
    """This call's ``(task_id, episode, seed)``: every episode of the run, or those of its shard."""
    from dsd_bench.harness.shards import parse_shard, shard_items

    planned = [(t, e, s) for t in config.task_ids for e, s in enumerate(episode_seeds(config.seed, t,
                                                                                      config.episodes))]
    if config.shard is None:
        return planned
    index, count = parse_shard(config.shard)
    mine = shard_items(planned, index, count)
    if not mine:
        raise RunConfigError(f"--shard {config.shard}: the run has {len(planned)} episodes, so this shard has none; "
                             f"expected at most {len(planned)} shards")
    return mine


def _plan(requested: RunConfig, out: Path, resume: bool, log) -> _Plan:
    """Everything decided before the directory is touched: the settings (a ``--latency measured`` resolved to K),
    the episodes, what is already recorded, and the policy (a run that cannot start leaves nothing behind)."""
    from dsd_bench.harness.measured_latency import resolve_latency

    check_out_dir(out)
    config, probe = _served(requested)
    try:
        planned = _planned(config)
        config = resolve_latency(config, out, resume, probe=probe, first=planned[0],
                                 env_options=_env_options(config, probe), log=log)
        settings = resumed_settings(out, config.to_dict(), resume)   # a run from before env_id keeps its hash
        existing, tail = previous_records(out, settings, resume, set(planned))
        if probe is None:
            probe = config.load_policy()
    except BaseException:
        if probe is not None:
            probe.close()
        raise
    meta = {"policy": config.policy, "codec": recorded_codec(config.codec, probe),
            "settings_hash": settings_hash(settings), **recorded_decoding(probe, config.decode, config.temperature),
            **{k: settings[k] for k in ("latency", "transition", "perturb") if k in settings}}
    plan = _Plan(requested, config, settings, planned, existing, tail, probe, meta)
    try:   # before anything is written: a policy whose declared conventions disagree runs only as the flags say
        plan.spec_check = check_action_spec(plan.suite, probe, convert=config.convert_actions,
                                            ignore=config.ignore_spec, label=requested.policy)
    except BaseException:
        if callable(getattr(probe, "close", None)):
            probe.close()
        raise
    if config is not requested:
        probe.close()   # a served policy's probe has told its settings; an idle connection would hold up batches
    return plan


def _prepare(plan: _Plan, out: Path, resume: bool, execution: Execution) -> tuple[list, list]:
    """``(pending, environment changes)``: cut a truncated tail, write ``run.json`` and ``environment.json``, and
    forget the episodes that failed to run (they are pending again)."""
    from dsd_bench._io import write_json_atomic

    drop_tail(out, plan.tail, execution.say)
    write_json_atomic(out / RUN_FILE, plan.settings)
    env_changes = record_environment(out, resume, execution.say)   # versions are recorded, not hashed
    (out / FAILED_FILE).unlink(missing_ok=True)
    done = {episode_key(r) for r in plan.existing}
    return [p for p in plan.planned if p not in done], env_changes


def _backend(spec: EpisodeSpec, pending: list, execution: Execution):
    workers = max(1, min(execution.workers, len(pending)))
    if execution.backend == "ray":
        from dsd_bench.harness.ray_backend import RayBackend

        return RayBackend(spec, pending, workers, address=execution.ray_address)
    return ProcessBackend(spec, pending, workers)


def write_video(out: Path, item, data: bytes) -> str:
    """Write the MP4 ``data`` of episode ``item`` under ``out`` (atomically: a video is whole or absent); return its
    path relative to ``out`` (:func:`~dsd_bench.harness.video.video_name`), what its record names."""
    import os

    from dsd_bench.harness.video import video_name

    name = video_name(item[0], item[1])
    path = out / name
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_suffix(".mp4.part")
    part.write_bytes(data)
    os.replace(part, path)
    return name


def _record(plan: _Plan, scorer, item, res: dict) -> dict:
    """The record of episode ``item`` from its worker's result ``res``."""
    task_id, episode, seed = item
    info, meta, suite = res["info"], plan.meta, plan.suite
    success, why = _termination(res["terminated"], info)
    extra = scorer(info) if scorer is not None else {}
    record = make_record(
        suite=suite.name, task=suite.tasks[task_id], task_id=task_id, episode=episode, seed=seed, success=success,
        steps=res["steps"], termination=why, policy=meta["policy"], codec=meta["codec"],
        wall_time_s=res["wall_time_s"], init_state=info.get("init_state"), **{"return": res["return"]}, **extra)
    # the decoding is a setting of the episode, beside its policy and codec; the hash names the run
    timing = {k: meta[k] for k in ("latency", "transition") if k in meta}   # only when not the synchronous default
    timing.update({"perturb": dict(meta["perturb"])} if "perturb" in meta else {})   # a perturbed run's axes, levels
    return {**record, "decode": meta["decode"], "temperature": meta["temperature"], **timing,
            "settings_hash": meta["settings_hash"]}


def _execute(plan: _Plan, pending: list, execution: Execution, writer: RecordWriter, bar, failed: list) -> None:
    """Play ``pending``, one episode per worker at a time, writing each record as it finishes; the episodes that
    fail to run go to ``failed`` as ``{task_id, episode, seed, error}``."""
    suite = plan.suite
    scorers = {t: suite.make_scorer(t) for t in sorted({p[0] for p in pending})}
    for scorer in scorers.values():
        if scorer is not None and hasattr(scorer, "reference"):
            scorer.reference  # build cached reference data before the workers start
    spec = plan.episode_spec()
    if execution.video:
        from dsd_bench.harness.video import check_filmable

        video = check_filmable(suite, execution.video, execution.video_size).filming(pending)
        spec = dataclasses.replace(spec, video=video)
    runner = _backend(spec, pending, execution)
    in_a_row = 0
    try:
        for item, res in runner.results():
            if "error" in res:
                raise res["error"]
            if "failed_to_run" in res:
                failed.append({"task_id": item[0], "episode": item[1], "seed": item[2], "error": res["failed_to_run"]})
                in_a_row += 1
                if in_a_row >= MAX_FAILED_IN_A_ROW:
                    raise PolicyCallError(f"{in_a_row} episodes in a row failed to run (last: {res['failed_to_run']})"
                                          f"; {writer.written} episodes recorded in this call; rerun with --resume "
                                          "once the policy can be called")
                continue
            in_a_row = 0
            record = _record(plan, scorers[item[0]], item, res)
            if res.get("video_mp4") is not None:   # the file first: a record never names a video that is not there
                record["video"] = write_video(writer.path.parent, item, res["video_mp4"])
            writer.write(record)
            bar.update(1)
    except BaseException as exc:
        if not caused_by_ctrl_c(exc):
            raise
        runner.close(terminate=True)
        runner = None
        if isinstance(exc, KeyboardInterrupt):
            raise
        raise KeyboardInterrupt from exc
    finally:
        if runner is not None:
            runner.close()


def _play(plan: _Plan, out: Path, pending: list, execution: Execution, new_run: bool, release_lock) -> list:
    """Execute ``pending`` into ``out``; the episodes that failed to run. A new run that fails before its first
    record leaves no run behind (its ``run.json``, ``environment.json`` and empty ``episodes.jsonl`` go)."""
    from tqdm.auto import tqdm

    episodes_path, run_path = out / EPISODES_FILE, out / RUN_FILE
    writer, failed = RecordWriter(episodes_path), []
    try:
        with tqdm(total=len(pending), desc=f"{plan.suite.name} / {plan.config.policy}", unit="ep",
                  disable=not execution.progress) as bar:
            if pending:
                _execute(plan, pending, execution, writer, bar, failed)
        if failed and not plan.existing and writer.written == 0:
            raise PolicyCallError(f"no episode could be played: all {len(failed)} failed to run (first: "
                                  f"{failed[0]['error']})")
    except BaseException:
        if new_run and not plan.existing and writer.written == 0:
            writer.close()
            run_path.unlink(missing_ok=True)
            (out / ENVIRONMENT_FILE).unlink(missing_ok=True)
            release_lock()
            if episodes_path.exists() and episodes_path.stat().st_size == 0:
                episodes_path.unlink()
        raise
    finally:
        writer.close()
        if hasattr(plan.probe, "close"):
            plan.probe.close()
        if failed and run_path.exists():
            (out / FAILED_FILE).write_text("".join(json.dumps({**f, "settings_hash": plan.meta["settings_hash"]}) + "\n"
                                                   for f in failed))
    return failed


def _env_spec(env_id: str):
    """The registered env's spec as JSON, or ``None`` (a spec with non-JSON kwargs still runs)."""
    try:
        import gymnasium as gym

        return gym.spec(env_id).to_json()
    except Exception:
        return None


def _command(plan: _Plan, out: Path, execution: Execution) -> str | None:
    if execution.command is not None:
        return execution.command
    try:
        return plan.requested.to_command(out=out)
    except RunConfigError:   # a config with options that no flag sets has no command line
        return None


def _summarize(plan: _Plan, out: Path, execution: Execution, failed: list, env_changes: list) -> dict:
    """Write ``summary.json`` from every record of the run in ``out`` and return it."""
    from dsd_bench import __version__
    from dsd_bench._io import write_json_atomic
    from dsd_bench.harness.summary import summary_document

    c, meta, suite = plan.config, plan.meta, plan.suite
    records = sorted(read_records(out / EPISODES_FILE, settings=plan.settings), key=episode_key)
    summary = summary_document(records, {
        "dsd_bench_version": __version__, "git_commit": git_commit(), "suite": suite.name, "policy": c.policy,
        "codec": meta["codec"], "decode": meta["decode"], "temperature": meta["temperature"], "codec_json": c.codec,
        "seed": c.seed, "episodes_per_task": c.episodes,
        "env_id": suite.env_id, "env_spec": _env_spec(suite.env_id), "env_overrides": dict(c.env_options),
        "seeds": {str(t): episode_seeds(c.seed, t, c.episodes) for t in c.task_ids},
        "command": _command(plan, out, execution),
        "settings": plan.settings, "settings_hash": meta["settings_hash"], "failed_to_run": failed,
        "action_spec": plan.spec_check.to_dict(),
        "environment": environment(), "environment_changes": env_changes,
        **({"shard": c.shard} if c.shard is not None else {}),
        **({"policy_server": plan.requested.policy} if plan.config is not plan.requested else {}),
    })
    write_json_atomic(out / SUMMARY_FILE, summary)
    return summary


def run(config: RunConfig, out=None, /, *, resume: bool = False, execution: Execution | None = None,
        **keywords) -> dict:
    """Play ``config`` (a :class:`~dsd_bench.harness.config.RunConfig`) into the directory ``out``, as ``execution``
    says (an :class:`~dsd_bench.harness.config.Execution`; default: one worker in this process, a progress bar);
    write ``episodes.jsonl`` and ``summary.json`` there and return the summary.

    ``run.json`` keeps the settings (:meth:`RunConfig.to_dict <dsd_bench.harness.config.RunConfig.to_dict>`, as
    requested) and every record their :func:`~dsd_bench.harness.records.settings_hash`; ``resume=True`` continues
    only the run those records belong to (:mod:`dsd_bench.harness.run_config`), drops a truncated last line (an
    episode cut short by a kill) and plays that episode again. The policy is built before ``run.json`` is
    written, and a run that fails before its first episode is recorded removes the ``run.json`` it wrote. The
    versions, platform and CPU go to ``environment.json`` and the summary, never into the settings or their hash;
    ``--resume`` logs one line per difference from the recorded ones
    (:func:`~dsd_bench.harness.run_config.record_environment`).

    The env options go to ``gym.make`` on top of the policy's own ``env_overrides`` attribute if it has one.
    ``policy="ws://HOST:PORT"`` plays against a served policy (:mod:`dsd_bench.serving.remote`), whose settings
    become the run's. The backends (``process``: sub-envs of a vector env; ``ray``: Ray actors,
    :mod:`dsd_bench.harness.ray_backend`) record the same. Episodes whose policy could not be called are listed in
    ``failed.jsonl`` and the summary's ``failed_to_run`` (not recorded as episodes) and played on ``--resume``;
    after :data:`MAX_FAILED_IN_A_ROW` of them in a row the run stops with a
    :class:`~dsd_bench.harness.policies.PolicyCallError`.

    With ``workers > 1`` the sub-envs run in processes started by ``forkserver``: a script that calls
    :func:`run` must guard its entry point with ``if __name__ == "__main__":`` (as for any ``multiprocessing``
    code), and ``python - <<EOF`` scripts cannot use workers.

    ``run(suite, policy, out=..., **keywords)``, the flat form from before :class:`RunConfig`, still works with a
    ``DeprecationWarning`` until dsd-bench 0.2.0 (:func:`_run_keywords`).
    """
    from dsd_bench._io import exclusive_directory

    if isinstance(config, str):
        return _run_keywords(config, out, resume=resume, **keywords)
    out, execution = _arguments(config, out, execution, keywords)
    if execution.video:   # the encoder and the suite's camera, before anything is written
        from dsd_bench.harness.video import check_filmable

        check_filmable(get_suite(config.suite), execution.video, execution.video_size)
    plan = _plan(config, out, resume, execution.say)
    # one writer per run directory: a second `run` on the same --out (a stray process) would duplicate episodes
    with exclusive_directory(out, "--out") as release_lock:
        new_run = not (out / RUN_FILE).exists()
        pending, env_changes = _prepare(plan, out, resume, execution)
        failed = _play(plan, out, pending, execution, new_run, release_lock)
        return _summarize(plan, out, execution, failed, env_changes)


def _arguments(config, out, execution, keywords: dict) -> tuple[Path, Execution]:
    """``(out, execution)`` of a :func:`run` call, checked."""
    if out is None and "out" in keywords:
        out = keywords.pop("out")
    if not isinstance(config, RunConfig) or keywords or out is None:
        raise ArgumentTypeError(f"run: expected run(RunConfig, out, *, resume=, execution=), received a "
                                f"{type(config).__name__}, out={out!r} and keywords {sorted(keywords)} (env options go "
                                "in RunConfig.env_options, workers and progress in Execution)")
    execution = Execution() if execution is None else execution
    if not isinstance(execution, Execution):
        raise ArgumentTypeError(f"run: execution: expected an Execution or None, received {execution!r}")
    return Path(out), execution


_CONFIG_KEYWORDS = frozenset(f.name for f in fields(RunConfig)) - {"suite", "policy", "env_options"}
_EXECUTION_KEYWORDS = frozenset(f.name for f in fields(Execution))


def _run_keywords(suite: str, policy: str, *, out="runs/latest", resume: bool = False, **keywords) -> dict:
    """The flat ``run(suite, policy, episodes=..., workers=..., max_steps=..., out=...)`` of before
    :class:`RunConfig` (deprecated; removed in dsd-bench 0.2.0): the keywords of a :class:`RunConfig` field go to the config,
    those of an :class:`Execution` field to the execution, every other one to ``env_options``."""
    warnings.warn(f"run(suite, policy, **keywords) is deprecated and {removal()}: use "
                  "run(RunConfig(suite, policy, ..., env_options={...}), out, execution=Execution(...))",
                  DeprecationWarning, stacklevel=3)
    config = {k: keywords.pop(k) for k in _CONFIG_KEYWORDS & set(keywords)}
    execution = Execution(**{k: keywords.pop(k) for k in _EXECUTION_KEYWORDS & set(keywords)})
    return run(RunConfig(suite, policy, **config, env_options=keywords), out, resume=resume, execution=execution)
