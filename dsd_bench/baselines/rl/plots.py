"""Learning curves of RL runs: success rate and evaluation return against environment steps.

>>> import tempfile, pathlib
>>> rows = lambda r: [{"steps": s, "success_rate": r * s / 2, "return_mean": s * r} for s in (0, 1, 2)]
>>> out = pathlib.Path(tempfile.mkdtemp()) / "curves.png"
>>> plot_curves({"ppo/raw": {0: rows(0.2), 1: rows(0.4)}, "ppo/dsd": {0: rows(0.5)}}, out).exists()
True
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_curves"]

PANELS = (("success_rate", "success rate"), ("return_mean", "evaluation return"))


def plot_curves(methods: dict, path, title: str | None = None) -> Path:
    """``methods[label][seed] = curve rows`` -> a PNG with one panel per metric of :data:`PANELS`: each seed
    thin, the mean over the seeds that reached each evaluation step thick."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0 * len(PANELS), 3.6), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(PANELS))
    colors = {label: f"C{i}" for i, label in enumerate(methods)}
    for ax, (key, name) in zip(np.atleast_1d(axes), PANELS):
        for label, seeds in methods.items():
            by_step: dict = {}
            for rows in seeds.values():
                pts = [(r["steps"], r[key]) for r in rows if r.get(key) is not None]
                if pts:
                    ax.plot(*zip(*pts), color=colors[label], lw=0.6, alpha=0.4)
                for s, v in pts:
                    by_step.setdefault(s, []).append(v)
            if by_step:
                steps = sorted(by_step)
                ax.plot(steps, [np.mean(by_step[s]) for s in steps], color=colors[label], lw=2,
                        label=f"{label} ({len(seeds)} seeds)")
        ax.set_xlabel("environment steps")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path
