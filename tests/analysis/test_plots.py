import matplotlib.image
import numpy as np
import pytest

from dsd_bench.errors import ShapeError
from dsd_bench.analysis.plots import bar_chart, plot_paths, plot_success_rates
from dsd_bench.harness.records import make_record
from dsd_bench.analysis.report import Run


def _triangle(n=120, noise=0.0, seed=0, stop_at=1.0):
    """A closed image-plane triangle in pixels (v grows downward), optionally cut short."""
    corners = np.array([[320.0, 100.0], [420.0, 300.0], [220.0, 300.0], [320.0, 100.0]])
    t = np.linspace(0, 3 * stop_at, n)
    k = np.minimum(t.astype(int), 2)
    pts = corners[k] + (t - k)[:, None] * (corners[k + 1] - corners[k])
    return pts + np.random.default_rng(seed).normal(0, noise, pts.shape)


def _records(codec, n=4, stops=()):
    recs = []
    for i in range(n):
        stop = i in stops
        path = _triangle(noise=2.0, seed=i, stop_at=0.6 if stop else 1.0).tolist()
        recs.append(make_record(suite="lighttrack", task="trace", task_id=0, episode=i, seed=i, success=not stop,
                                steps=len(path), termination="safety_stop" if stop else "success", path=path,
                                codec=codec, policy="ref"))
    return recs


def _png_shape(path):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return matplotlib.image.imread(path).shape


def test_plot_paths_one_panel_per_run(tmp_path):
    recs = _records("BIN", stops={1})
    recs.append(make_record(suite="lighttrack", task="trace", task_id=0, episode=9, seed=9, success=False, steps=1,
                            termination="truncated", path=None))  # not drawn, still counted
    recs.append(make_record(suite="lighttrack", task="trace", task_id=0, episode=10, seed=10, success=False, steps=2,
                            termination="truncated", path=[[5, 5], [5, 5]]))  # no shape to normalize
    out = plot_paths([("BIN", recs), Run("DSD-BIN", tmp_path, _records("DSD-BIN"))], _triangle(), tmp_path / "p.png",
                     title="lighttrack")
    assert out == tmp_path / "p.png"
    assert _png_shape(out) == (390, 640, 4)  # 3.2 in per panel x 3.9 in x 100 dpi


def test_plot_paths_accepts_mapping_and_rejects_empty(tmp_path):
    assert _png_shape(plot_paths({"only": _records("BIN")}, _triangle(), tmp_path / "one.png")) == (390, 320, 4)
    with pytest.raises(ShapeError, match="at least one run"):
        plot_paths([], _triangle(), tmp_path / "none.png")
    with pytest.raises(ShapeError, match=r"expected an array shaped \(N, 2\) or \(N, 3\)"):
        plot_paths({"x": _records("BIN")}, np.zeros(5), tmp_path / "bad.png")


def test_plot_success_rates(tmp_path):
    recs = [make_record(suite="s", task=f"t{t}", task_id=t, episode=e, seed=e, success=(e + t) % 3 == 0, steps=5,
                        termination="success" if (e + t) % 3 == 0 else "truncated")
            for t in range(4) for e in range(6)]
    out = plot_success_rates([("a", recs), ("b", recs[:12])], tmp_path / "sub" / "s.png")
    h, w, c = _png_shape(out)
    assert h == 360 and w > 300 and c == 4
    with pytest.raises(ShapeError, match="at least one run"):
        plot_success_rates([], tmp_path / "x.png")


def test_bar_chart_checks_series_length(tmp_path):
    assert _png_shape(bar_chart(["x", "y"], {"r": [(0.5, 0.2, 0.8), None]}, tmp_path / "b.png"))[2] == 4
    with pytest.raises(ShapeError, match=r"series 'r' has 1 values, expected one per category \(2\)"):
        bar_chart(["x", "y"], {"r": [(0.5, 0.2, 0.8)]}, tmp_path / "c.png")


@pytest.mark.parametrize("values", [[(0.5, 0.2, 0.8), None], [None, (1.0, 0.7, 1.0)], [None, None],
                                    [(0.5, 0.2, 0.8), (0.1, 0.0, 0.3)]])
def test_bar_chart_no_deprecation_warning_with_one_bar(tmp_path, values):
    """A series with a single bar (one LightTrack task) used to hit NumPy's ndim > 0 to scalar DeprecationWarning."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        assert _png_shape(bar_chart(["x", "y"], {"r": values}, tmp_path / "b.png"))[2] == 4
        recs = [make_record(suite="lighttrack", task="trace", task_id=0, episode=e, seed=e, success=e == 0, steps=5,
                            termination="success" if e == 0 else "truncated") for e in range(3)]
        assert plot_success_rates([("a", recs), ("b", recs[:1])], tmp_path / "s.png").exists()
