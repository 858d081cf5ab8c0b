"""Where an episode's time goes: cProfile of one harness run per env, grouped by part of the action's path.

Run: ``MUJOCO_GL=egl python benchmarks/profile_episode.py [--cases libero lighttrack lighttrack-vla]
[--episodes 1] [--out benchmarks/profiles] [--top 30]``

Each case is ``dsd_bench.harness.runner.run(RunConfig(suite, policy, episodes=N, tasks=(0,)), out,
execution=Execution(progress=False))`` (one worker: the episode is played in this process), run once
unprofiled to warm caches (imports, scene generators, the LightTrack scorer's reference demos) and
then once under :mod:`cProfile`. Cases:

* ``libero``: ``libero-spatial`` task 0, the scripted expert, state observations (the suite's default);
* ``lighttrack``: ``lighttrack``, the scripted expert, state observations;
* ``lighttrack-vla``: ``lighttrack`` with the tiny committed reference-VLA checkpoint
  ``tests/golden/checkpoints/dsd-bin`` (DSD-BIN, state obs; needs torch).

The profile's time is grouped (table below) by assigning each function's own time (``tottime``) to a
group: a function that a rule names belongs to that group; any other (numpy, a MuJoCo builtin other
than ``mj_step``, Gymnasium internals) inherits the groups of its callers in proportion to the
cumulative time each caller edge spent in it (the call graph of ``pstats``). ``setup`` and ``env reset``
are sticky: everything under them (their physics too) counts there. cProfile inflates the cost of Python
calls relative to C (``mj_step`` is one call), so the Python groups read somewhat high; read the table
for the order, the env-limit benchmark (``bench_env_limit.py``) for the rates.

Writes ``<out>/<date>-<case>.txt`` (the grouped table, then the top ``--top`` functions by cumulative
and by own time) and prints the grouped tables.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import platform
import pstats
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.runner import run  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "libero": dict(suite="libero-spatial", policy="scripted", tasks=(0,)),
    "lighttrack": dict(suite="lighttrack", policy="scripted"),
    "lighttrack-vla": dict(suite="lighttrack", policy=str(ROOT / "tests/golden/checkpoints/dsd-bin")),
}
CASE_FILES = {"libero": "libero-spatial-scripted", "lighttrack": "lighttrack-scripted",
              "lighttrack-vla": "lighttrack-vla-dsd-bin"}

PHYSICS = "env step: physics (mj_step)"
SETUP = "setup (make env/vector env, load policy, scorer)"
RESET = "env reset (sticky, its physics too)"
GROUPS = [PHYSICS, "controller (controller.py, _ik_kernels)", "observation + info building",
          "predicates / success checks", "env step body (action checks, clip, bookkeeping)",
          "wrappers / adapters (gymnasium, dsd_bench.wrappers)", "policy forward", "decoding (codecs, tokenizers)",
          "harness loop (play_episode, chunk checks)", "records / IO / scoring", RESET, SETUP, "other"]
STICKY = (SETUP, RESET)

_OBS_FUNCS = {"_obs", "_info", "_record", "proprio_state", "objects_vector", "_render", "_render_image",
              "marker_path", "marker_path_pixels", "project_points"}
_PRED_FUNCS = {"goal_status", "success", "potential", "_predicate_potential", "instability_count", "paper_return",
               "closed_polyline_potential", "shaped_reward", "_potential"}
#: the kernels of dsd_bench/envs/core/_step_kernels.py -> their group (others: the step body)
_STEP_KERNELS = {**{k: "controller (controller.py, _ik_kernels)" for k in ("goal_update", "dls", "servo_targets")},
                 "apply_action": "controller (controller.py, _ik_kernels)",
                 "proprio": "observation + info building", "gather_objects": "observation + info building",
                 "track_update": "observation + info building", "touching": "predicates / success checks",
                 "distance_xy": "predicates / success checks", "box_contains": "predicates / success checks",
                 "rotate": "predicates / success checks"}
_SETUP_FUNCS = {"make_env", "load_policy", "_make_vector_env", "make_scorer", "_plan", "_prepare", "environment",
                "record_environment", "git_commit"}


def group_of(key) -> str | None:
    """The group a rule gives function ``key = (file, line, name)``, or None (it inherits its callers')."""
    file, _, name = key
    f = file.replace(os.sep, "/")
    if file == "~":
        return PHYSICS if name.endswith("mj_step>") else None
    if "/dsd_bench/" in f:
        if name in _SETUP_FUNCS or (name == "__init__" and "/envs/" in f):
            return SETUP
        if "/envs/" in f and name == "reset":
            return RESET
        if f.endswith("envs/core/_step_kernels.py"):  # the compiled step: each kernel in its part of the path
            return _STEP_KERNELS.get(name, "env step body (action checks, clip, bookkeeping)")
        if f.endswith(("envs/core/controller.py", "envs/core/_ik_kernels.py")):
            return "controller (controller.py, _ik_kernels)"
        if name in _OBS_FUNCS or "/envs/core/render.py" in f:
            return "observation + info building"
        if name in _PRED_FUNCS or f.endswith(("envs/manipulation.py", "envs/core/stability.py",
                                                "envs/core/shaping.py")):
            return "predicates / success checks"
        if "/envs/" in f or f.endswith("envs/core/options.py") or "/actions/rotations" in f:
            return "env step body (action checks, clip, bookkeeping)"
        if "/wrappers/" in f:
            return "wrappers / adapters (gymnasium, dsd_bench.wrappers)"
        if "/experts/" in f or "/baselines/" in f:
            return "policy forward"
        if "/codecs/" in f or "/tokenizers/" in f or "/actions/" in f:
            return "decoding (codecs, tokenizers)"
        if f.endswith(("eval/workers.py", "eval/process_backend.py", "harness/workers.py",
                       "harness/process_backend.py")):
            return "harness loop (play_episode, chunk checks)"
        if any(part in f for part in ("/eval/", "/harness/", "/suites/", "/metrics/")):
            return "records / IO / scoring"
        return None
    if "/gymnasium/" in f:
        return "wrappers / adapters (gymnasium, dsd_bench.wrappers)" if name != "__init__" else None
    if "/torch/" in f:
        return "policy forward"
    if "/json/" in f or name in ("<method 'write' of '_io.TextIOWrapper' objects>",):
        return "records / IO / scoring"
    return None


def grouped(stats: pstats.Stats) -> dict[str, float]:
    """Seconds per group (see the module docstring for the rule)."""
    raw = stats.stats  # key -> (cc, nc, tt, ct, callers{key: (cc, nc, tt, ct)})
    idx = {g: i for i, g in enumerate(GROUPS)}
    own = {k: group_of(k) for k in raw}
    dist = {k: _onehot(idx[own[k]] if own[k] else idx["other"]) for k in raw}
    for _ in range(60):  # fixed point over the call graph (cycles converge)
        new = {}
        for k, (_, _, _, _, callers) in raw.items():
            inherited = [0.0] * len(GROUPS)
            weight = sum(e[3] for c, e in callers.items() if c in dist) if callers else 0.0
            if weight > 0:
                for c, e in callers.items():
                    if c in dist:
                        w = e[3] / weight
                        for i, v in enumerate(dist[c]):
                            inherited[i] += w * v
            sticky = sum(inherited[idx[g]] for g in STICKY)
            if own[k] is None:  # inherits its callers' groups (a root: other)
                new[k] = inherited if weight > 0 else _onehot(idx["other"])
            elif own[k] in STICKY:
                new[k] = _onehot(idx[own[k]])
            else:  # its own group, except the share of it that runs under a sticky group
                new[k] = [inherited[i] if GROUPS[i] in STICKY else 0.0 for i in range(len(GROUPS))]
                new[k][idx[own[k]]] += 1 - sticky
        dist = new
    out = dict.fromkeys(GROUPS, 0.0)
    for k, (_, _, tt, _, _) in raw.items():
        for i, v in enumerate(dist[k]):
            out[GROUPS[i]] += tt * v
    return out


def _onehot(i: int) -> list[float]:
    v = [0.0] * len(GROUPS)
    v[i] = 1.0
    return v


def table(groups: dict[str, float], steps: int) -> str:
    total = sum(groups.values())
    loop = total - groups[SETUP]
    lines = [f"{'group':52s} {'s':>8s} {'% all':>6s} {'% loop':>7s} {'us/step':>8s}"]
    for g in GROUPS:
        t = groups[g]
        pct_loop = "" if g == SETUP else f"{100 * t / loop:6.1f}%"
        lines.append(f"{g:52s} {t:8.3f} {100 * t / total:5.1f}% {pct_loop:>7s} {1e6 * t / steps:8.1f}")
    lines.append(f"{'total (profiled)':52s} {total:8.3f} 100.0%         {1e6 * total / steps:8.1f}")
    lines.append(f"{'episode loop (total - setup)':52s} {loop:8.3f}        100.0% {1e6 * loop / steps:8.1f}")
    return "\n".join(lines)


def profile_case(name: str, episodes: int, top: int, out_dir: Path) -> str:
    cfg = RunConfig(episodes=episodes, **CASES[name])
    with tempfile.TemporaryDirectory() as tmp:
        run(cfg, Path(tmp) / "warmup", execution=Execution(progress=False, log=lambda *a: None))
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.enable()
        run(cfg, Path(tmp) / "run", execution=Execution(progress=False, log=lambda *a: None))
        prof.disable()
        wall = time.perf_counter() - t0
        records = [json.loads(line) for line in (Path(tmp) / "run" / "episodes.jsonl").read_text().splitlines()]
    steps = sum(r["steps"] for r in records)
    stats = pstats.Stats(prof)
    head = (f"{time.strftime('%Y-%m-%d')} {platform.machine()} {os.cpu_count()} cores, load average "
            f"{os.getloadavg()[0]:.2f} ({'loaded: other jobs share the cores' if os.getloadavg()[0] >= 1 else 'idle'})\n"
            f"case {name}: run(RunConfig({', '.join(f'{k}={v!r}' for k, v in CASES[name].items())}, "
            f"episodes={episodes}), execution=Execution(progress=False)); {len(records)} episode(s), {steps} steps, "
            f"outcome(s) {[r.get('outcome', r.get('success')) for r in records]}; wall under cProfile {wall:.2f} s "
            f"(warm-up run first, not profiled)\n")
    text = head + "\n" + table(grouped(stats), steps) + "\n"
    for sort in ("cumulative", "tottime"):
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).strip_dirs().sort_stats(sort).print_stats(top)
        text += f"\n==== top {top} by {sort} ====\n" + buf.getvalue().strip() + "\n"
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{time.strftime('%Y-%m-%d')}-{CASE_FILES[name]}.txt"
    path.write_text(text)
    return head + "\n" + table(grouped(stats), steps) + f"\n(written to {path})\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--episodes", type=int, default=1, help="episodes per profiled run")
    parser.add_argument("--top", type=int, default=30)
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "profiles")
    args = parser.parse_args(argv)
    for name in args.cases:
        if name == "lighttrack-vla":
            try:
                import torch  # noqa: F401
            except ImportError:
                print("lighttrack-vla: torch is not installed; skipped")
                continue
        print(profile_case(name, args.episodes, args.top, args.out))


if __name__ == "__main__":
    main()
