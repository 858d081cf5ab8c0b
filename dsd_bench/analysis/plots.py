"""Figures of finished runs (matplotlib, Agg canvas, PNG), drawn without pyplot's global state.

* :func:`plot_paths`: LightTrack executed image-plane paths against the reference path,
  each normalized as the metric does (bounding-box centre, largest span, 256 arc-length
  points), one panel per run; episodes ended by the safety guard end in a red cross.
* :func:`plot_success_rates`: success rate per task and run, with Wilson 95 % intervals.

>>> import tempfile, pathlib
>>> import numpy as np
>>> from dsd_bench.harness.records import make_record
>>> t = np.linspace(0, 1, 30)[:, None]
>>> recs = [make_record(suite="lighttrack", task="trace", task_id=0, episode=i, seed=i, success=i == 0, steps=30,
...                     termination=("success", "safety_stop")[i], path=np.hstack([t, (0.1 + i) * t ** 2]).tolist())
...         for i in range(2)]
>>> out = pathlib.Path(tempfile.mkdtemp())
>>> plot_paths([("demo run", recs)], np.hstack([t, t ** 2]), out / "paths.png").name
'paths.png'
>>> plot_success_rates([("demo run", recs)], out / "success.png").exists()
True
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dsd_bench.errors import ShapeError
from dsd_bench.harness.summary import summarize

__all__ = ["plot_paths", "plot_success_rates", "bar_chart"]


def _figure(width: float, height: float, layout: str | None = None):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, out_path) -> Path:
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, format="png", metadata={"Software": None})
    return out_path


def _labelled(runs) -> list[tuple[str, list]]:
    """``runs`` as ``(label, records)`` pairs: accepts those, a ``{label: records}`` mapping or report ``Run``s."""
    if isinstance(runs, dict):
        return list(runs.items())
    return [(r.label, r.records) if hasattr(r, "records") else (r[0], r[1]) for r in runs]


def plot_paths(runs, reference, out_path, n: int = 256, title: str | None = None) -> Path:
    """One panel per run: every episode's normalized path over the normalized ``reference`` (dashed black).

    ``runs``: ``(label, records)`` pairs (or a mapping, or :class:`~dsd_bench.analysis.report.Run` objects);
    records without a ``path``, or whose path has fewer than two distinct points, are
    counted in the panel title but not drawn. The vertical axis points down, as image
    rows do. Returns ``out_path``.
    """
    from dsd_bench.metrics.path import normalize_path, resample_arc_length

    runs = _labelled(runs)
    if not runs:
        raise ShapeError("plot_paths: expected at least one run, received none")
    ref = resample_arc_length(normalize_path(reference), n)
    fig = _figure(3.2 * len(runs), 3.9, layout="constrained")  # constrained: titles never clip
    axes = fig.subplots(1, len(runs), squeeze=False)[0]
    for ax, (label, records) in zip(axes, runs):
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.6, label="reference", zorder=3)
        drawn = stops = 0
        for rec in records:
            try:
                p = resample_arc_length(normalize_path(rec["path"]), n)
            except (TypeError, ValueError):  # no path, or no shape to normalize
                continue
            drawn += 1
            ax.plot(p[:, 0], p[:, 1], lw=0.9, alpha=0.75)
            if rec.get("termination") == "safety_stop":
                stops += 1
                ax.plot(p[-1, 0], p[-1, 1], "x", color="red", ms=9, mew=2, zorder=4)
        head = f"{label}\n{drawn}/{len(records)} paths"
        ax.set_title(head + (f", {stops} safety stop{'s' * (stops != 1)} (x)" if stops else ""), fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-0.62, 0.62)
        ax.set_ylim(0.62, -0.62)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0].legend(loc="lower left", fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    return _save(fig, out_path)


def bar_chart(categories, series, out_path, ylabel: str = "success rate (%)", title: str | None = None) -> Path:
    """Grouped bars: ``series`` maps a label to one ``(rate, low, high)`` (fractions) or ``None`` per category."""
    categories = list(categories)
    series = dict(series)
    for label, vals in series.items():
        if len(vals) != len(categories):
            raise ShapeError(f"bar_chart: series {label!r} has {len(vals)} values, expected one per category "
                             f"({len(categories)})")
    fig = _figure(max(4.0, 1.0 + 0.9 * len(categories) * max(1, len(series)) ** 0.5), 3.6, layout="constrained")
    ax = fig.subplots()
    width = 0.8 / max(1, len(series))
    x = np.arange(len(categories))
    for i, (label, vals) in enumerate(series.items()):
        have = [j for j, v in enumerate(vals) if v is not None]
        rate = np.array([vals[j][0] for j in have]) * 100
        err = np.array([[vals[j][0] - vals[j][1], vals[j][2] - vals[j][0]] for j in have]).reshape(-1, 2).T * 100
        xs = x[have] + (i - (len(series) - 1) / 2) * width
        ax.bar(xs, rate, width, label=label)
        # errorbar with an ndarray yerr: bar(yerr=...) converts it into a list whose one-bar (2, 1) case trips
        # matplotlib's scalar check (NumPy's "ndim > 0 to a scalar" DeprecationWarning)
        if have:
            ax.errorbar(xs, rate, yerr=err, fmt="none", ecolor="k", capsize=3)
    crowded = len(categories) > 3
    ax.set_xticks(x, categories, rotation=20 if crowded else 0, ha="right" if crowded else "center", fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel(ylabel)
    if title:
        fig.suptitle(title, fontsize=10)
    if len(series) > 1:
        fig.legend(loc="outside lower center", ncol=min(4, len(series)), fontsize=8, frameon=False)
    return _save(fig, out_path)


def plot_success_rates(runs, out_path, title: str | None = "success rate with Wilson 95 % intervals") -> Path:
    """Bars of the success rate per ``suite/task`` (x) and run (colour), Wilson 95 % error bars."""
    runs = _labelled(runs)
    if not runs:
        raise ShapeError("plot_success_rates: expected at least one run, received none")
    blocks = {label: {(t["suite"], t["task_id"]): t for t in summarize(records)["tasks"]} for label, records in runs}
    keys = sorted({k for b in blocks.values() for k in b}, key=lambda k: (str(k[0]), k[1]))
    series = {label: [(b[k]["success_rate"], b[k]["wilson_low"], b[k]["wilson_high"]) if k in b else None
                      for k in keys] for label, b in blocks.items()}
    return bar_chart([f"{s}/{t}" for s, t in keys], series, out_path, title=title)
