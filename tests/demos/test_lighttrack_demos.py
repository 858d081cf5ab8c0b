"""Scripted LightTrack demos: the tracer, generation, the Minari dataset on disk, the CLI."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import minari  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.actions import DatasetStatistics  # noqa: E402
from dsd_bench.cli import main  # noqa: E402
from dsd_bench.demos import lighttrack  # noqa: E402
from dsd_bench.demos.lighttrack import (  # noqa: E402
    DatasetExistsError, dataset_paths, demo_speeds, generate_demos, generate_lighttrack_dataset,
    load_lighttrack_dataset, rollout, write_minari_dataset)
from dsd_bench.experts.tracker import OperatorStyle, PathTracer  # noqa: E402
from dsd_bench.envs.light_track import shape_path  # noqa: E402
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, ShapeError, UnknownNameError  # noqa: E402

SMALL = dict(n_speeds=2, reps=1, max_steps=8, progress=False)


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("demos")
    return generate_lighttrack_dataset(out, seed=3, **SMALL)


def test_speeds_span_three_times():
    s = demo_speeds(5)
    assert s[-1] / s[0] == pytest.approx(3.0) and np.all(np.diff(s) > 0)


def test_full_demos_succeed_and_vary_like_an_operator():
    """Fastest speed, two repetitions: both return to the start; they differ; rotations carry signal."""
    demos = generate_demos(n_speeds=1, reps=2, seed=0, progress=False, speed_range=(0.015, 0.015))
    assert all(d.success and d.terminated for d in demos)
    a, b = demos
    assert len(a.actions) != len(b.actions) or not np.allclose(a.actions, b.actions)
    for d in demos:
        speeds = np.linalg.norm(d.actions[:, :3], axis=1)
        assert 0.5 * 0.015 < np.median(speeds) < 1.5 * 0.015
        assert np.abs(d.actions[:, 3:6]).max() > 1e-3
        assert np.abs(d.actions[:, 3:6]).max() <= 0.05 + 1e-12


def test_same_seed_same_demos():
    a = generate_demos(seed=5, n_speeds=2, reps=1, max_steps=10, progress=False)
    b = generate_demos(seed=5, n_speeds=2, reps=1, max_steps=10, progress=False)
    c = generate_demos(seed=6, n_speeds=2, reps=1, max_steps=10, progress=False)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.actions, y.actions)
        np.testing.assert_array_equal(x.marker_pixel, y.marker_pixel)
    assert not np.array_equal(a[0].actions, c[0].actions)


def test_tracer_without_style_follows_the_path_exactly():
    env = gym.make("DSD/LightTrack-v0", obs_mode="state")
    tracer = PathTracer(shape_path("triangle", np.zeros(3)), 0.01)
    demo = rollout(env, tracer, seed=0)
    assert demo.success
    # every marker position lies near the nominal triangle (distance to the closest edge)
    v = shape_path("triangle", demo.marker_pos[0])
    a, b = v[:-1], v[1:]
    p = demo.marker_pos[:, None]
    t = np.clip(((p - a) * (b - a)).sum(-1) / ((b - a) ** 2).sum(-1), 0, 1)
    dist = np.linalg.norm(p - (a + t[..., None] * (b - a)), axis=-1).min(1)
    assert dist.max() < 0.01
    assert np.abs(demo.actions[:, 3:6]).max() < 0.01  # only small corrections of the orientation


def test_dataset_loads_back_with_minari(small_dataset, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(small_dataset.parent))
    ds = minari.load_dataset(small_dataset.name)
    assert ds.total_episodes == 2 and ds.total_steps == 16
    demos = generate_demos(seed=3, n_speeds=2, reps=1, max_steps=8, progress=False)
    for ep, demo in zip(ds.iterate_episodes(), demos):
        assert set(ep.observations) == {"state", "instruction"}
        np.testing.assert_array_equal(ep.observations["state"], demo.states)
        np.testing.assert_array_equal(ep.actions, demo.actions)
        np.testing.assert_array_equal(ep.infos["marker_pixel"], demo.marker_pixel)
        assert ep.observations["instruction"][0] == "trace the triangle with the light and return to the start"
        assert ep.truncations[-1] and not ep.terminations.any()
        np.testing.assert_allclose(ep.infos["speed"], demo.speed)
    assert [len(p) for p in dataset_paths(ds, "world")] == [9, 9]


def test_statistics_json_matches_the_stored_actions(small_dataset):
    stats = DatasetStatistics.from_json(small_dataset / lighttrack.STATISTICS_FILE)
    ds = load_lighttrack_dataset(small_dataset)
    actions = np.concatenate([ep.actions for ep in ds.iterate_episodes()])
    assert stats.num_transitions == len(actions) == 16 and stats.num_trajectories == 2
    np.testing.assert_allclose(stats.action["q99"], np.quantile(actions, 0.99, axis=0))
    assert stats.proprio is not None and len(stats.proprio["mean"]) == 7


def test_images_are_stored_when_asked(tmp_path):
    path = generate_lighttrack_dataset(tmp_path, n_speeds=1, reps=1, max_steps=3, image_size=32, progress=False)
    ep = next(load_lighttrack_dataset(path).iterate_episodes())
    assert ep.observations["image"].shape == (4, 32, 32, 3) and ep.observations["image"].dtype == np.uint8
    with pytest.raises(OutOfRangeError, match="image_size: expected an integer >= 32, received 16"):
        generate_lighttrack_dataset(tmp_path / "small", n_speeds=1, reps=1, image_size=16, progress=False)


def test_rerun_resumes_and_other_settings_need_overwrite(small_dataset, monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("should not regenerate")

    monkeypatch.setattr(lighttrack, "generate_demos", fail)
    assert generate_lighttrack_dataset(small_dataset.parent, seed=3, **SMALL) == small_dataset
    with pytest.raises(DatasetExistsError, match="exists with other settings"):
        generate_lighttrack_dataset(small_dataset.parent, seed=4, **SMALL)


def test_failed_write_leaves_nothing_behind(tmp_path, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(minari, "create_dataset_from_buffers", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        generate_lighttrack_dataset(tmp_path, **SMALL)
    assert list(tmp_path.iterdir()) == []


def test_overwrite_replaces(tmp_path):
    generate_lighttrack_dataset(tmp_path, seed=1, **SMALL)
    path = generate_lighttrack_dataset(tmp_path, seed=2, overwrite=True, **SMALL)
    assert load_lighttrack_dataset(path).total_episodes == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lighttrack-triangle-v0"]


def test_cli_demos(tmp_path, capsys):
    argv = ["demos", "--suite", "lighttrack", "--speeds", "2", "--reps", "1", "--max-steps", "5",
            "--out", str(tmp_path), "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "episodes: 2, steps: 10" in out and "d_demo (camera image plane):" in out
    assert main(argv[:-1] + ["--seed", "9", "--quiet"]) == 1
    assert "exists with other settings" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["demos", "--speeds", "0", "--out", str(tmp_path)])
    assert "expected an integer >= 1, received 0" in capsys.readouterr().err


def test_errors(tmp_path):
    with pytest.raises(OutOfRangeError, match="n_speeds: expected an integer >= 1, received 0"):
        demo_speeds(0)
    with pytest.raises(OutOfRangeError, match="reps: expected an integer >= 1, received 0"):
        generate_demos(reps=0, progress=False)
    with pytest.raises(ShapeError, match=r"path: expected shape \(n >= 2, 3\), received \(3, 2\)"):
        PathTracer(np.zeros((3, 2)), 0.01)
    with pytest.raises(ShapeError, match="path: expected at least two distinct points, received 3 equal"):
        PathTracer(np.ones((3, 3)), 0.01)
    with pytest.raises(ArgumentTypeError, match="rng: expected a numpy.random.Generator"):
        PathTracer(np.eye(3), 0.01, style=OperatorStyle())
    with pytest.raises(ShapeError, match=r"state: expected shape \(7,\)"):
        PathTracer(np.eye(3), 0.01)(np.zeros(3))
    with pytest.raises(UnknownNameError, match="space: expected one of"):
        dataset_paths([], "camera")
    with pytest.raises(ShapeError, match="demos: expected at least one demo"):
        write_minari_dataset([], tmp_path, "x-v0", env=None)
    with pytest.raises(UnknownNameError, match="shape: expected one of"):
        generate_demos(shape="circle", progress=False)
