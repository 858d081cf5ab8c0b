"""The codec ceiling on held-out demos, for every suite with a scripted expert.

:func:`held_out_ceiling` asks of a codec what a policy trained with it can at best do on demos it never saw: per
task, the suite's scripted expert plays until ``demos_per_task + held_out`` episodes succeed
(:func:`scripted_demos`); every codec is fitted (normalizer and tokenizer) on every step's ``chunk_len``-step chunk
of the first ``demos_per_task`` demos of every task (as ``dsd-bench train`` fits it), and the other ``held_out``
demos of each task, which no normalizer saw, are replayed open-loop in the env
(:class:`~dsd_bench.analysis.replay.ReplayPolicy`: every ``horizon`` steps the demo's next chunk is encoded,
decoded with ``strict=False`` and its first ``horizon`` actions executed, the reference policy's loop with the demo
standing in for the network). ``none`` replays the raw actions (it reproduces the demo). ``in_sample=True``
replays the fitting demos instead.

The demos, per suite (:data:`CEILING_SUITES`):

* ``lighttrack``: :func:`~dsd_bench.demos.lighttrack.generate_demos` with 5 speeds (fewer below 5 demos) and as
  many repetitions as it takes, ordered repetition-major, so that the fitting and the held-out demos each span the
  speeds; scored also by the suite's scorer (DTW against the reference path);
* ``libero-{spatial,object,goal,long}``: the successful episodes from training initial states 0, 1, 2, ... (at
  most ``2 n + 10`` tries), as ``dsd-bench demos`` writes them (actions on the dataset grid); replayed from the
  demo's own state;
* ``bridge``: the ``bridge`` dataset's scripted episodes of :mod:`dsd_bench.demos.mixture` (episode ``i`` draws
  layout and operator speed from ``default_rng([seed, 0, i])``; a task's episodes are ``i = task, task + 4, ...``,
  as the mixture assigns them), successful ones only; replayed in DSD/Bridge-v0 started from the demo's own scene
  state (:class:`_SceneStart`).

Besides success, each codec's reconstruction of every held-out chunk (:func:`reconstruction`): the executed
``horizon`` steps' translation error at the last of them (mm, accumulated), the moving steps' (``|p| > 1 mm``)
direction error p95 (deg), the rotating steps' (``|omega| > 0.01 rad``) share decoded more than 90 deg off and the
yaw error at the last step (mrad, accumulated). :func:`format_held_out` prints one or several suites' tables;
:func:`study_ceiling_section` is the section a study puts in its ``study.md``.

>>> table = held_out_ceiling("libero-spatial", ["BIN"], demos_per_task=1, held_out=1, tasks=[0])
>>> [(r["codec"], r["n"], r["success_rate"]) for r in table["rows"]]
[('none', 1, 1.0), ('BIN', 1, 1.0)]
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsd_bench.analysis.replay import DATASET, NO_CODEC, ReplayPolicy, _check_horizon, demo_chunks
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, ShapeError, UnknownNameError
from dsd_bench.harness.policies import TaskInfo
from dsd_bench.harness.workers import _termination, play_episode
from dsd_bench.suites.suite import get_suite

__all__ = ["CEILING_SUITES", "CODEC_OPTIONS", "CeilingDemo", "make_ceiling_codec", "scripted_demos", "reconstruction", "held_out_ceiling",
           "format_held_out", "study_ceiling_section"]

#: The suites :func:`held_out_ceiling` makes demos for.
CEILING_SUITES = ("lighttrack", "libero-spatial", "libero-object", "libero-goal", "libero-long", "bridge")


@dataclass(frozen=True)
class CeilingDemo:
    """One scripted demo to replay: its task, raw actions ``(T, 7)`` and how its episode starts (the reset's
    ``seed`` and ``options``; Bridge: the scene's ``qpos``)."""

    task_id: int
    actions: np.ndarray
    seed: int = 0
    options: dict | None = None
    qpos: np.ndarray | None = None


#: The codec options a ceiling's codec name may carry after its name, ``CODEC/field=value`` (the study methods'
#: syntax): BEAST's control points and degree (``BEAST/degree=2``; the training's ``TrainConfig.n_ctrl``/``degree``).
CODEC_OPTIONS = {"n_ctrl": int, "degree": int}


def make_ceiling_codec(name: str, chunk_len: int = 20):
    """The unfitted codec of a ceiling row's name: a codec name, optionally followed by ``/field=value`` options of
    :data:`CODEC_OPTIONS`.

    >>> make_ceiling_codec("BEAST/degree=2").options, make_ceiling_codec("BIN[minmax]").name
    ({'n_ctrl': 10, 'degree': 2}, 'BIN[minmax]')
    """
    from dsd_bench.codecs import make_codec

    base, *opts = str(name).split("/")
    pairs = [opt.partition("=") for opt in opts]
    bad = [opt for opt, (key, sep, _) in zip(opts, pairs) if not sep or key not in CODEC_OPTIONS]
    if bad:
        raise UnknownNameError(f"codec {name!r}: expected options field=value with field in {sorted(CODEC_OPTIONS)}, "
                               f"received {bad}")
    try:
        options = {key: CODEC_OPTIONS[key](value) for key, _, value in pairs}
    except ValueError:
        raise ArgumentTypeError(f"codec {name!r}: {sorted(CODEC_OPTIONS)}: expected integers, received "
                                f"{[value for _, _, value in pairs]}") from None
    codec = make_codec(base, chunk_len=chunk_len, **options)
    if options and "n_ctrl" not in codec.options:
        raise UnknownNameError(f"codec {name!r}: {sorted(options)} are options of the BEAST codecs only")
    return codec


def _check_suite(suite: str) -> None:
    if suite not in CEILING_SUITES:
        raise UnknownNameError(f"suite: expected one of {list(CEILING_SUITES)}, received {suite!r}")


def _check_count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise OutOfRangeError(f"{name}: expected an integer >= {minimum}, received {value!r}")
    return int(value)


def _lighttrack_demos(n: int, seed: int, profile: str | None) -> list[CeilingDemo]:
    from dsd_bench.demos.lighttrack import generate_demos

    n_speeds = min(5, n)
    reps = math.ceil(n / n_speeds)
    demos = generate_demos(n_speeds=n_speeds, reps=reps, seed=seed, profile=profile, progress=False)
    order = [i * reps + k for k in range(reps) for i in range(n_speeds)]  # repetition-major: every speed early
    return [CeilingDemo(0, demos[j].actions, seed=int(demos[j].seed)) for j in order[:n]]


def _libero_demos(suite: str, task: int, n: int) -> list[CeilingDemo]:
    from dsd_bench.demos.content import ACTION_GRID
    from dsd_bench.demos.libero_style import rollout_libero

    env = get_suite(suite).make_env(task)
    kept = []
    try:
        for state in range(2 * n + 10):
            if len(kept) == n:
                break
            d = rollout_libero(env, suite.removeprefix("libero-"), task, state, "train", action_grid=ACTION_GRID)
            if d.success:
                kept.append(CeilingDemo(task, d.actions, seed=state, options={"init_state": state, "split": "train"}))
    finally:
        env.close()
    return kept


def _bridge_demos(task: int, n: int, seed: int) -> list[CeilingDemo]:
    from dsd_bench.demos.content import ACTION_GRID
    from dsd_bench.demos.mixture import get_dataset, rollout_mixture
    from dsd_bench.envs.bridge_like import _Scene
    from dsd_bench.envs.bridge_tasks import BRIDGE_TASKS

    spec = get_dataset("bridge")
    name = BRIDGE_TASKS[task].name
    step = len(spec.tasks)
    first = spec.tasks.index(name)
    scenes: dict = {}
    kept = []
    for i in range(first, first + step * (2 * n + 10), step):
        if len(kept) == n:
            break
        _, actions, ok, _ = rollout_mixture(spec, name, np.random.default_rng([seed, 0, i]), scenes, ACTION_GRID)
        if ok:  # the rollout's first draw is its layout: the same generator gives its start again
            qpos = _Scene(BRIDGE_TASKS[task]).sample_state(np.random.default_rng([seed, 0, i]))
            kept.append(CeilingDemo(task, actions, seed=i, qpos=qpos))
    return kept


def scripted_demos(suite: str, task: int, n: int, *, seed: int = 0, profile: str | None = None) -> list[CeilingDemo]:
    """Up to ``n`` successful scripted demos of ``task`` of ``suite`` (see the module docstring); fewer when the
    expert fails too often. ``seed``: LightTrack's and Bridge's generation seed (LIBERO's states are fixed);
    ``profile``: LightTrack's speed profile (default ``constant``)."""
    _check_suite(suite)
    get_suite(suite).check_task(task)
    n = _check_count(n, "n", 1)
    if profile is not None and suite != "lighttrack":
        raise ArgumentTypeError(f"profile: only LightTrack's demos have a speed profile; expected None for {suite}, "
                                f"received {profile!r}")
    if suite == "lighttrack":
        return _lighttrack_demos(n, seed, profile)
    if suite == "bridge":
        return _bridge_demos(task, n, seed)
    return _libero_demos(suite, task, n)


def _angle(u, v) -> np.ndarray:
    c = (u * v).sum(-1) / np.maximum(np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-300)
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def reconstruction(codec, chunks, horizon: int = 10) -> dict:
    """The executed ``horizon`` steps' errors of ``codec`` (``None``: the raw actions) on raw ``chunks``
    ``(N, T, 7)`` (fitted under :data:`~dsd_bench.analysis.replay.DATASET`): ``trans_mm``, ``dir_p95_deg``,
    ``rot_flip``, ``yaw_mrad`` (see the module docstring).

    >>> reconstruction(None, np.ones((2, 20, 7)))
    {'trans_mm': 0.0, 'dir_p95_deg': 0.0, 'rot_flip': 0.0, 'yaw_mrad': 0.0}
    """
    chunks = np.asarray(chunks, np.float64)
    if chunks.ndim != 3 or chunks.shape[-1] != 7 or not len(chunks):
        raise ShapeError(f"chunks: expected a non-empty (N, T, 7) array, received shape {chunks.shape}")
    _check_horizon(horizon, chunks.shape[1])
    if codec is None:
        y = chunks
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            y = codec.decode(codec.encode(chunks, dataset=DATASET), dataset=DATASET, strict=False)
    x, y = chunks[:, :horizon], np.asarray(y, np.float64)[:, :horizon]
    moving = np.linalg.norm(x[..., :3], axis=-1) > 1e-3
    rotating = np.linalg.norm(x[..., 3:6], axis=-1) > 0.01
    direction = _angle(x[..., :3], y[..., :3])[moving]
    rot = _angle(x[..., 3:6], y[..., 3:6])[rotating]
    return {"trans_mm": float(np.linalg.norm((x[..., :3] - y[..., :3]).sum(1), axis=-1).mean() * 1e3),
            "dir_p95_deg": float(np.percentile(direction, 95)) if direction.size else 0.0,
            "rot_flip": float(np.mean(rot > 90)) if rot.size else 0.0,
            "yaw_mrad": float(np.abs((x[..., 5] - y[..., 5]).sum(1)).mean() * 1e3)}


def _bridge_start(env, qpos):
    import gymnasium as gym

    from dsd_bench.envs.core.stability import instability_count

    class _SceneStart(gym.Wrapper):
        """DSD/Bridge-v0 reset to a demo's own scene state (the env's resets offer its 25 evaluation layouts only):
        the env's reset, then its scene set to ``qpos`` and the observation and info read again."""

        def reset(self, *, seed=None, options=None):
            self.env.reset(seed=seed, options={"init_state": 0})
            u = self.env.unwrapped
            u._scene.set_state(qpos)
            u._instabilities = instability_count(u._scene.data)
            info = u._info(u._scene.status())
            u._phi = info.get("potential", 0.0)
            return u._obs(), info

    return _SceneStart(env)


def _replay(suite: str, demos: list, codecs: dict, chunk_len: int, horizon: int, scorer, progress: bool) -> dict:
    """``{codec name: row}`` of the open-loop replays of ``demos`` through every codec (one env per task)."""
    from tqdm.auto import tqdm

    suite_obj = get_suite(suite)
    keys = ("success", "termination", "steps", "decode_repairs", "scores")
    rows = {name: {k: [] for k in keys} for name in codecs}
    with tqdm(total=len(demos) * len(codecs), desc=f"replay {suite}", unit="ep", disable=not progress) as bar:
        for task in sorted({d.task_id for d in demos}):
            env = suite_obj.make_env(task)
            score = suite_obj.make_scorer(task) if scorer is None else scorer
            space = env.action_space
            try:
                for demo in (d for d in demos if d.task_id == task):
                    play_env = env if demo.qpos is None else _bridge_start(env, demo.qpos)
                    info = TaskInfo(suite, task, suite_obj.tasks[task], seed=demo.seed, action_dim=7,
                                    action_low=tuple(np.asarray(space.low, float).tolist()),
                                    action_high=tuple(np.asarray(space.high, float).tolist()), options=demo.options)
                    for name, codec in codecs.items():
                        policy = ReplayPolicy(demo.actions, codec, chunk_len=chunk_len, horizon=horizon)
                        res = play_episode(play_env, policy, info)
                        ok, why = _termination(res["terminated"], res["info"])
                        row = rows[name]
                        for k, v in zip(keys, (ok, why, res["steps"], policy.decode_repairs,
                                               None if score is None else score(res["info"]))):
                            row[k].append(v)
                        bar.update(1)
            finally:
                env.close()
    return rows


def _score_means(scores: list) -> dict:
    if not scores or scores[0] is None:
        return {}
    out = {}
    for k in ("dtw", "first_lap_dtw", "score"):
        v = [s.get(k) for s in scores if s.get(k) is not None]
        out[f"{k}_mean"] = float(np.mean(v)) if v else None
    return out


def held_out_ceiling(suite: str, codecs, *, demos_per_task: int = 20, held_out: int = 5, tasks=None,
                     chunk_len: int = 20, horizon: int = 10, in_sample: bool = False, seed: int = 0,
                     profile: str | None = None, include_none: bool = True, scorer=None, progress: bool = False,
                     log=None) -> dict:
    """The codec ceiling of ``codecs`` (names, raw bounds allowed: ``"BIN[minmax]"``; BEAST options after a slash:
    ``"BEAST/degree=2"``, :func:`make_ceiling_codec`) on ``suite``'s held-out demos
    (see the module docstring); ``tasks`` default to all of the suite's. ``scorer``: maps an episode's final info
    to scores (default: the suite's scorer of the task, LightTrack's DTW; the other suites have none). ``log``: a
    callable given one line per stage.

    Returns ``{"settings": {...}, "rows": [row, ...]}``, :data:`~dsd_bench.analysis.replay.NO_CODEC` first unless
    ``include_none=False``; a row holds ``codec`` (the name asked for), ``codec_name`` (the fitted codec's),
    ``n``, the per-replay lists ``success``, ``termination``, ``steps``, ``decode_repairs``, ``success_rate``,
    ``recon`` (:func:`reconstruction` on every held-out chunk) and, with a scorer, ``dtw_mean``,
    ``first_lap_dtw_mean``, ``score_mean``. ``settings`` counts the demos per task (``short``: tasks whose expert
    gave fewer than asked).
    """
    _check_suite(suite)
    if isinstance(codecs, str):
        raise ArgumentTypeError(f"codecs: expected a list of codec names, received the string {codecs!r}")
    fit_n, held_n = _check_count(demos_per_task, "demos_per_task", 1), _check_count(held_out, "held_out", 0)
    if held_n == 0 and not in_sample:
        raise OutOfRangeError("held_out: expected at least 1 held-out demo per task (or in_sample=True), received 0")
    _check_horizon(horizon, chunk_len)
    suite_obj = get_suite(suite)
    tasks = list(range(suite_obj.n_tasks)) if tasks is None else [int(t) for t in tasks]
    for t in tasks:
        suite_obj.check_task(t)
    names = list(dict.fromkeys(([NO_CODEC] if include_none else []) + list(codecs)))
    unfitted = {n: None if n == NO_CODEC else make_ceiling_codec(n, chunk_len) for n in names}  # names checked first
    log = log or (lambda line: None)
    t0 = time.perf_counter()
    made = {t: scripted_demos(suite, t, fit_n + (0 if in_sample else held_n), seed=seed, profile=profile)
            for t in tasks}
    fit = [d for t in tasks for d in made[t][:fit_n]]
    held = fit if in_sample else [d for t in tasks for d in made[t][fit_n:]]
    if not fit or not held:
        raise ShapeError(f"{suite}: the scripted expert gave {sum(map(len, made.values()))} successful demos for "
                         f"tasks {tasks}; expected fitting and {'fitting' if in_sample else 'held-out'} ones")
    chunks = np.concatenate([demo_chunks(d.actions, chunk_len) for d in fit])
    fitted = {n: None if c is None else c.fit({DATASET: chunks}) for n, c in unfitted.items()}
    log(f"{suite}: {len(fit)} fitting demos ({len(chunks)} chunks), {len(held)} replayed; demos in "
        f"{time.perf_counter() - t0:.0f} s")
    held_chunks = np.concatenate([demo_chunks(d.actions, chunk_len) for d in held])
    replays = _replay(suite, held, fitted, chunk_len, horizon, scorer, progress)
    rows = []
    for name in names:
        r = replays[name]
        scores = r.pop("scores")
        rows.append({"codec": name, "codec_name": name if fitted[name] is None else fitted[name].name,
                     "n": len(r["success"]), **r, "success_rate": float(np.mean(r["success"])),
                     "recon": reconstruction(fitted[name], held_chunks, horizon), **_score_means(scores)})
    log(f"{suite}: replayed in {time.perf_counter() - t0:.0f} s")
    per_task = {str(t): len(made[t]) for t in tasks}
    settings = {"suite": suite, "tasks": tasks, "demos_per_task": fit_n, "held_out": held_n,
                "in_sample": bool(in_sample), "chunk_len": int(chunk_len), "horizon": int(horizon), "seed": int(seed),
                "profile": profile if suite == "lighttrack" else None, "dataset": DATASET, "n_fit": len(fit),
                "n_replayed": len(held), "fit_chunks": int(len(chunks)), "held_chunks": int(len(held_chunks)),
                "short": {t: k for t, k in per_task.items() if k < fit_n + (0 if in_sample else held_n)}}
    return {"settings": settings, "rows": rows}


def _as_tables(tables) -> dict:
    if isinstance(tables, dict) and "rows" in tables:
        return {tables["settings"]["suite"]: tables}
    if not isinstance(tables, dict) or not tables:
        raise ArgumentTypeError("tables: expected held_out_ceiling's result or a non-empty {suite: result} dict, "
                                f"received {type(tables).__name__}")
    return tables


def format_held_out(tables) -> str:
    """Markdown of :func:`held_out_ceiling`'s result, or of ``{suite: result}``: success % per codec (a column
    per suite; a codec a suite lacks is ``-``), DTW where a suite was scored, then the reconstruction table."""
    tables = _as_tables(tables)
    suites = list(tables)
    names = list(dict.fromkeys(r["codec"] for t in tables.values() for r in t["rows"]))
    by = {s: {r["codec"]: r for r in t["rows"]} for s, t in tables.items()}
    lines = ["| codec | " + " | ".join(suites) + " |", "|---|" + "---|" * len(suites)]
    for n in names:
        cells = [f"{100 * by[s][n]['success_rate']:.0f}" if n in by[s] else "-" for s in suites]
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    scored = [s for s in suites if any(r.get("dtw_mean") is not None for r in by[s].values())]
    for s in scored:
        lines += ["", f"{s}, scored like the harness:", "",
                  "| codec | DTW mean (x1e-2) | first-lap DTW mean (x1e-2) | score mean |", "|---|---|---|---|"]
        for n, r in by[s].items():
            cells = ["n/a" if r.get(k) is None else f"{r[k] * (100 if 'dtw' in k else 1):.{1 if k == 'score_mean' else 3}f}"
                     for k in ("dtw_mean", "first_lap_dtw_mean", "score_mean")]
            lines.append(f"| {n} | " + " | ".join(cells) + " |")
    lines += ["", "| suite | codec | trans err @h (mm) | dir err p95 (deg) | rot > 90 deg | yaw err @h (mrad) |",
              "|---|---|---|---|---|---|"]
    for s in suites:
        for n, row in by[s].items():
            r = row["recon"]
            lines.append(f"| {s} | {n} | {r['trans_mm']:.2f} | {r['dir_p95_deg']:.2f} | {100 * r['rot_flip']:.1f} % "
                         f"| {r['yaw_mrad']:.2f} |")
    return "\n".join(lines)


def _describe(tables: dict) -> str:
    st = next(iter(tables.values()))["settings"]
    counts = ", ".join(f"{s} {t['settings']['n_replayed']}" for s, t in tables.items())
    which = "the fitting demos (in-sample)" if st["in_sample"] else f"{st['held_out']} held-out demos per task"
    return (f"Open-loop replay of {which} ({counts} replays); every codec fitted (normalizer and tokenizer) on every "
            f"step's {st['chunk_len']}-step chunk of {st['demos_per_task']} scripted demos per task; every "
            f"{st['horizon']} steps the demo's next chunk is encoded, decoded and its first {st['horizon']} actions "
            f"executed; `none` replays the raw actions. Success %; then the executed steps' reconstruction on every "
            f"replayed chunk (`dsd_bench.analysis.ceiling`).")


def study_ceiling_section(suites, codecs, *, cache=None, demos_per_task: int = 20, held_out: int = 5, tasks=None,
                          chunk_len: int = 20, horizon: int = 10, title: str = "## Codec ceiling (held-out demos)",
                          progress: bool = False, log=None, measure: bool = True) -> str | None:
    """The markdown section of a study's ``study.md``: :func:`held_out_ceiling` of ``codecs`` on each of ``suites``
    under a ``title`` heading, a sentence saying how it was measured, and :func:`format_held_out`'s tables.

    ``cache``: a JSON file (a study's folder holds it, say ``ceiling.json``) of the suites already measured with the
    same settings: a codec found there for a suite is not measured again (a study resumes, or grows by a codec:
    each codec is fitted and replayed on its own, so only the new ones are measured), a new one is added to it.
    ``measure=False`` measures nothing: the section from the cache alone, or ``None`` while a codec is missing.
    """
    if isinstance(suites, str):
        raise ArgumentTypeError(f"suites: expected a list of suite names, received the string {suites!r}")
    for s in suites:
        _check_suite(s)
    codecs = list(codecs)
    request = {"demos_per_task": demos_per_task, "held_out": held_out, "tasks": tasks, "chunk_len": chunk_len,
               "horizon": horizon}
    saved = {}
    if cache is not None and Path(cache).is_file():
        held = json.loads(Path(cache).read_text())
        same = {k: v for k, v in held.get("request", {}).items() if k != "codecs"} == request   # "codecs": before
        saved = held.get("tables", {}) if same else {}

    def missing(suite: str) -> list:
        have = {r["codec"] for r in saved.get(suite, {}).get("rows", [])}
        return [c for c in [NO_CODEC, *codecs] if c not in have]

    if not measure and any(missing(s) for s in suites):
        return None
    tables = {}
    for s in suites:
        todo = missing(s)
        if todo:
            got = held_out_ceiling(s, [c for c in todo if c != NO_CODEC], demos_per_task=demos_per_task,
                                   held_out=held_out, tasks=tasks, chunk_len=chunk_len, horizon=horizon,
                                   progress=progress, log=log, include_none=NO_CODEC in todo)
            saved[s] = {**got, "rows": saved.get(s, {}).get("rows", []) + got["rows"]}
            if cache is not None:
                tmp = Path(str(cache) + ".tmp")
                tmp.write_text(json.dumps({"request": request, "tables": saved}, indent=1))
                tmp.replace(cache)
        rows = {r["codec"]: r for r in saved[s]["rows"]}
        tables[s] = {**saved[s], "rows": [rows[c] for c in [NO_CODEC, *codecs]]}
    return f"{title}\n\n{_describe(tables)}\n\n{format_held_out(tables)}\n"
