"""The scripted experts under every perturbation axis and level: success per suite, axis and level.

    MUJOCO_GL=egl python benchmarks/sweep_perturb_scripted.py [--suites libero-spatial libero-object libero-goal
        libero-long bridge] [--axes layout robot-init ...] [--levels 1 2 3] [--episodes 5] [--tasks 0 1 ...]
        [--workers 1] [--json out.json]

Each cell plays the suite's scripted expert (state observations) on ``--episodes`` episodes of every task, as
``dsd-bench run --policy scripted --perturb AXIS:LEVEL`` plays them (episode ``e`` of task ``t``: the seed
``episode_seeds(0, t, n)[e]``, the suite's fixed initial state ``e % 50`` / ``e % 25``), and the control row
(level 0) the same episodes unperturbed. The bar (issue 33): >= 80 % at levels 1 and 2 on every axis. The experts
read neither images nor the instruction, so ``language``, ``camera`` and ``lighting`` must equal the control
there (a check that the perturbation changes nothing else); ``infeasible`` counts episodes whose scene found no
feasible draw (:class:`~dsd_bench.envs.perturb.InfeasiblePerturbationError`), counted as failures.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from dsd_bench.envs.perturb import AXES, ENV_AXES, InfeasiblePerturbationError

SUITES = ["libero-spatial", "libero-object", "libero-goal", "libero-long", "bridge"]


def play_cell(job) -> dict:
    """``{successes, episodes, infeasible, seconds}`` of one (suite, axis, level) over ``tasks`` x ``episodes``."""
    suite_name, axis, level, tasks, episodes = job
    from dsd_bench.harness.runner import episode_seeds
    from dsd_bench.harness.workers import play_episode, task_info
    from dsd_bench.suites.suite import get_suite

    suite = get_suite(suite_name)
    t0, ok, infeasible, n = time.perf_counter(), 0, 0, 0
    for t in tasks:
        env = suite.make_env(t, **({"perturb": {axis: level}} if level else {}))
        policy = suite.make_scripted_policy()
        for e, seed in enumerate(episode_seeds(0, t, episodes)):
            n += 1
            try:
                res = play_episode(env, policy, task_info(suite, (t, e, seed), env.action_space))
            except InfeasiblePerturbationError:
                infeasible += 1
                continue
            ok += bool(res["info"].get("is_success"))
        env.close()
    return {"suite": suite_name, "axis": axis, "level": level, "successes": ok, "episodes": n,
            "infeasible": infeasible, "seconds": round(time.perf_counter() - t0, 1)}


def format_table(cells: list, levels) -> str:
    """One row per suite and axis: success % per level, then the control's."""
    by = {(c["suite"], c["axis"], c["level"]): c for c in cells}
    lines = [f"{'suite':15s} {'axis':13s} " + " ".join(f"{'L' + str(lv):>14s}" for lv in levels) + "   control"]
    for suite in dict.fromkeys(c["suite"] for c in cells):
        control = by.get((suite, "control", 0))
        ctext = f"{100 * control['successes'] / control['episodes']:5.1f}% /{control['episodes']}" if control else "-"
        for axis in dict.fromkeys(c["axis"] for c in cells if c["suite"] == suite and c["axis"] != "control"):
            row = []
            for lv in levels:
                c = by.get((suite, axis, lv))
                row.append("-" if c is None else f"{100 * c['successes'] / c['episodes']:5.1f}% /{c['episodes']}"
                           + (f" i{c['infeasible']}" if c["infeasible"] else ""))
            lines.append(f"{suite:15s} {axis:13s} " + " ".join(f"{r:>14s}" for r in row) + f"   {ctext}")
    return "\n".join(lines)


def main(argv=None) -> list:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suites", nargs="+", default=SUITES, choices=SUITES)
    ap.add_argument("--axes", nargs="+", default=list(AXES), choices=list(AXES))
    ap.add_argument("--levels", nargs="+", type=int, default=[1, 2, 3], choices=[1, 2, 3])
    ap.add_argument("--episodes", type=int, default=5, help="episodes per task (default 5)")
    ap.add_argument("--tasks", nargs="+", type=int, default=None, help="default: every task of each suite")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    from dsd_bench.suites.suite import get_suite

    jobs = []
    for s in args.suites:
        suite = get_suite(s)
        tasks = args.tasks if args.tasks is not None else list(range(suite.n_tasks))
        jobs.append((s, "control", 0, tasks, args.episodes))
        jobs += [(s, a, lv, tasks, args.episodes) for a in args.axes if a in ENV_AXES[suite.env_id]
                 for lv in args.levels]
    cells = []
    with ProcessPoolExecutor(args.workers) as pool:
        for cell in pool.map(play_cell, jobs):
            cells.append(cell)
            rate = 100 * cell["successes"] / cell["episodes"]
            print(f"{cell['suite']:15s} {cell['axis']:13s} L{cell['level']} {rate:5.1f}% of {cell['episodes']} "
                  f"(infeasible {cell['infeasible']}, {cell['seconds']:.0f} s)", flush=True)
    print(f"\nscripted success per level (episodes per task: {args.episodes}; state observations)\n")
    print(format_table(cells, args.levels))
    worst = [c for c in cells if c["level"] in (1, 2) and c["successes"] < 0.8 * c["episodes"]]
    print(f"\nbelow 80 % at level 1-2: {[(c['suite'], c['axis'], c['level']) for c in worst] or 'none'}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"cells": cells, "episodes_per_task": args.episodes, "mean_rate": float(np.mean(
                [c["successes"] / c["episodes"] for c in cells]))}, f, indent=1)
    return cells


if __name__ == "__main__":
    main()
