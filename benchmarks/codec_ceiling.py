"""The codec ceiling on LIBERO-style suites, on held-out demos: open-loop replay through each codec.

    MUJOCO_GL=egl python benchmarks/codec_ceiling.py [--suites spatial object goal long]
        [--codecs none BIN DSD-BEAST DSD-BEAST[hold,fitdir] ...] [--fit-demos 20] [--held-demos 5]
        [--tasks 0 1 ...] [--in-sample] [--json out.json]
    python benchmarks/codec_ceiling.py --merge spatial.json object.json ...   # one table from earlier runs

Per task, the scripted expert (:mod:`dsd_bench.experts.libero`) plays training initial states 0, 1, 2, ... until
``fit + held`` episodes succeed (demo actions on the dataset grid, as ``dsd-bench demos`` writes them). Every codec
is fitted (normalizer and tokenizer) on every step's 20-step chunk of the first ``fit`` demos of every task; the
other ``held`` demos of each task, which no normalizer saw, are replayed open-loop: every 10 steps the demo's next
20-step chunk is encoded, decoded (``strict=False``) and its first 10 actions executed
(:class:`~dsd_bench.analysis.replay.ReplayPolicy`, the reference policy's loop with the demo standing in for
the network). ``--in-sample`` replays the fitting demos instead (the issue-31 table's setting).

Printed: success % per suite and codec (``none`` replays the raw actions), then, on every held-out chunk, the
executed 10 steps' reconstruction: translation error at step 10 (mm, accumulated), the moving steps'
(``|p| > 1 mm``) direction error p95 (deg), the rotating steps' (``|omega| > 0.01 rad``) share decoded more than
90 deg off, and the yaw error at step 10 (mrad, accumulated).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np

import dsd_bench  # noqa: F401  (registers the env ids)
from dsd_bench.codecs import make_codec
from dsd_bench.demos.content import ACTION_GRID
from dsd_bench.demos.libero_style import rollout_libero
from dsd_bench.envs.libero_tasks import SUITE_ENV_IDS

try:
    from dsd_bench.analysis.replay import DATASET, NO_CODEC, ReplayPolicy, demo_chunks
except ImportError:  # before the move of eval/replay.py
    from dsd_bench.eval.replay import DATASET, NO_CODEC, ReplayPolicy, demo_chunks
try:
    from dsd_bench.harness.workers import _termination, play_episode
except ImportError:  # before the move of eval/workers.py
    from dsd_bench.eval.workers import _termination, play_episode
from dsd_bench.experts.protocol import TaskInfo

SUITES = ["spatial", "object", "goal", "long"]
CODECS = [NO_CODEC, "BIN", "BIN[minmax]", "DSD-BIN", "DSD-BIN[hold]", "BEAST", "BEAST[minmax]", "DSD-BEAST",
          "DSD-BEAST[hold]", "DSD-BEAST[fitdir]", "DSD-BEAST[hold,fitdir]", "FAST", "DSD-FAST", "DSD-FAST[hold]"]


def scripted_demos(suite: str, task: int, n: int) -> list[tuple[int, np.ndarray]]:
    """``n`` successful ``(training init state, actions)`` of ``task``, from states 0, 1, ... (at most 2n + 10)."""
    import gymnasium as gym

    env = gym.make(SUITE_ENV_IDS[suite], task_id=task, obs_mode="state")
    kept = []
    try:
        for state in range(2 * n + 10):
            if len(kept) == n:
                break
            d = rollout_libero(env, suite, task, state, "train", action_grid=ACTION_GRID)
            if d.success:
                kept.append((state, d.actions))
    finally:
        env.close()
    return kept


def _angle(u, v) -> np.ndarray:
    c = (u * v).sum(-1) / np.maximum(np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-300)
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def reconstruction(codec, chunks: np.ndarray, horizon: int = 10) -> dict:
    """The executed ``horizon`` steps' errors of ``codec`` on raw ``chunks`` ``(N, T, 7)`` (see the docstring)."""
    if codec is None:
        y = chunks
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            y = codec.decode(codec.encode(chunks, dataset=DATASET), dataset=DATASET, strict=False)
    x, y = chunks[:, :horizon], y[:, :horizon]
    moving = np.linalg.norm(x[..., :3], axis=-1) > 1e-3
    rotating = np.linalg.norm(x[..., 3:6], axis=-1) > 0.01
    rot = _angle(x[..., 3:6], y[..., 3:6])[rotating]
    return {"trans_mm": float(np.linalg.norm((x[..., :3] - y[..., :3]).sum(1), axis=-1).mean() * 1e3),
            "dir_p95_deg": float(np.percentile(_angle(x[..., :3], y[..., :3])[moving], 95)),
            "rot_flip": float(np.mean(rot > 90)) if rot.size else 0.0,
            "yaw_mrad": float(np.abs((x[..., 5] - y[..., 5]).sum(1)).mean() * 1e3)}


def replay(suite: str, demos: dict, codecs: dict) -> dict:
    """``{codec name: [success per demo]}`` replaying ``demos`` ``{task: [(state, actions), ...]}``."""
    import gymnasium as gym

    out = {name: [] for name in codecs}
    for task, items in demos.items():
        env = gym.make(SUITE_ENV_IDS[suite], task_id=task, obs_mode="state")
        try:
            for state, actions in items:
                for name, codec in codecs.items():
                    info = TaskInfo(f"libero-{suite}", task, "", seed=int(state), action_dim=7,
                                    options={"init_state": int(state), "split": "train"})
                    res = play_episode(env, ReplayPolicy(actions, codec), info)
                    out[name].append(bool(_termination(res["terminated"], res["info"])[0]))
        finally:
            env.close()
    return out


def run_suite(suite: str, names, fit_n: int, held_n: int, tasks, in_sample: bool, log=print) -> dict:
    t0 = time.perf_counter()
    demos = {t: scripted_demos(suite, t, fit_n + held_n) for t in tasks}
    short = {t: len(d) for t, d in demos.items() if len(d) < fit_n + held_n}
    fit = {t: d[:fit_n] for t, d in demos.items()}
    held = fit if in_sample else {t: d[fit_n:] for t, d in demos.items()}
    chunks = np.concatenate([demo_chunks(a, 20) for d in fit.values() for _, a in d])
    codecs = {n: None if n == NO_CODEC else make_codec(n).fit({DATASET: chunks}) for n in names}
    log(f"{suite}: {sum(map(len, fit.values()))} fitting demos ({len(chunks)} chunks), "
        f"{sum(map(len, held.values()))} replayed, {time.perf_counter() - t0:.0f} s" +
        (f"; tasks with fewer successes {short}" if short else ""))
    held_chunks = np.concatenate([demo_chunks(a, 20) for d in held.values() for _, a in d])
    recon = {n: reconstruction(c, held_chunks) for n, c in codecs.items()}
    success = replay(suite, held, codecs)
    log(f"{suite}: replayed in {time.perf_counter() - t0:.0f} s")
    return {"success": {n: float(np.mean(v)) for n, v in success.items()},
            "n": {n: len(v) for n, v in success.items()}, "recon": recon,
            "codec_names": {n: (c.name if c is not None else n) for n, c in codecs.items()}}


def format_tables(results: dict, names) -> str:
    suites = list(results)
    lines = ["| codec | " + " | ".join(suites) + " |", "|---|" + "---|" * len(suites)]
    for n in names:
        lines.append(f"| {n} | " + " | ".join(f"{100 * results[s]['success'][n]:.0f}" for s in suites) + " |")
    lines += ["", "| suite | codec | trans err @10 (mm) | dir err p95 (deg) | rot > 90 deg | yaw err @10 (mrad) |",
              "|---|---|---|---|---|---|"]
    for s in suites:
        for n in names:
            r = results[s]["recon"][n]
            lines.append(f"| {s} | {n} | {r['trans_mm']:.2f} | {r['dir_p95_deg']:.2f} | {100 * r['rot_flip']:.1f} % "
                         f"| {r['yaw_mrad']:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suites", nargs="+", default=SUITES, choices=SUITES)
    ap.add_argument("--codecs", nargs="+", default=CODECS)
    ap.add_argument("--fit-demos", type=int, default=20, help="fitting demos per task (default 20)")
    ap.add_argument("--held-demos", type=int, default=5, help="held-out demos per task, replayed (default 5)")
    ap.add_argument("--tasks", nargs="+", type=int, default=list(range(10)))
    ap.add_argument("--in-sample", action="store_true", help="replay the fitting demos instead of held-out ones")
    ap.add_argument("--json", default=None)
    ap.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                    help="print one table from the --json files of earlier runs (one suite each, say) and exit")
    args = ap.parse_args(argv)
    if args.merge:
        saved = [json.load(open(p)) for p in args.merge]
        results = {s: r for d in saved for s, r in d["results"].items()}
        names = list(dict.fromkeys(n for d in saved for n in d["args"]["codecs"]))
        print(format_tables(results, names))
        return results
    names = list(dict.fromkeys(args.codecs))
    results = {s: run_suite(s, names, args.fit_demos, args.held_demos, args.tasks, args.in_sample, log=print)
               for s in args.suites}
    which = "fitting (in-sample)" if args.in_sample else "held-out"
    print(f"\nsuccess % of the open-loop replay of {which} demos ({args.held_demos if not args.in_sample else args.fit_demos}"
          f" per task, tasks {args.tasks}); codecs fitted on {args.fit_demos} demos per task\n")
    print(format_tables(results, names))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "results": results}, f, indent=1)
    return results


if __name__ == "__main__":
    main()
