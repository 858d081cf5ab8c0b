"""Scripted LightTrack demos: the tracer, generation, the Minari dataset on disk, the CLI."""

from __future__ import annotations

import json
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
    assert main(argv[:-1] + ["--seed", "9", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "exists with other settings" in err and err.count("\n") == 1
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


# -- the operator's speed profile ------------------------------------------------------------------------------

from dsd_bench.demos.lighttrack import PROFILES, dataset_settings, load_demos  # noqa: E402
from dsd_bench.envs.light_track import shape_vertices  # noqa: E402


def _near_and_mid_speed(demo, near=0.015, mid=0.08):
    """Mean action speed (fraction of the demo's speed) where the marker is within ``near`` of a vertex, and where
    it is more than ``mid`` from every vertex."""
    v = shape_vertices("triangle", demo.marker_pos[0])
    dist = np.linalg.norm(demo.marker_pos[:-1, None] - v[None], axis=-1).min(axis=1)  # before each action
    speed = np.linalg.norm(demo.actions[:, :3], axis=1) / demo.speed
    return speed[dist < near].mean(), speed[dist > mid].mean()


@pytest.fixture(scope="module")
def paired_demos():
    """The same seeds traced with both profiles: 5 speeds x 2 repetitions."""
    return {p: generate_demos(n_speeds=5, reps=2, seed=0, progress=False, profile=p) for p in PROFILES}


def test_corners_profile_slows_near_the_vertices(paired_demos):
    for const, corners in zip(paired_demos["constant"], paired_demos["corners"]):
        assert corners.success and corners.terminated and corners.profile == "corners"
        near, mid = _near_and_mid_speed(corners)
        c_near, c_mid = _near_and_mid_speed(const)
        assert near < 0.6 * mid, (corners.speed, corners.repetition, near, mid)
        assert near / mid < c_near / c_mid  # slower into the corners than the constant tracker's own lag
        assert mid == pytest.approx(c_mid, rel=0.25)  # along the edges both run at about the level's speed
    steps = {p: sum(len(d.actions) for d in demos) for p, demos in paired_demos.items()}
    assert steps["corners"] > 1.1 * steps["constant"]  # slowing down takes time


def test_corners_profile_keeps_the_speed_ordering(paired_demos):
    for profile, demos in paired_demos.items():
        per_demo = np.array([np.linalg.norm(d.actions[:, :3], axis=1).mean() for d in demos]).reshape(5, 2)
        assert np.all(per_demo[1:].min(axis=1) > per_demo[:-1].max(axis=1)), (profile, per_demo)


def test_profile_is_seeded_and_constant_is_the_default(paired_demos):
    again = generate_demos(n_speeds=5, reps=2, seed=0, progress=False, profile="corners")
    default = generate_demos(n_speeds=5, reps=2, seed=0, progress=False)
    other = generate_demos(n_speeds=1, reps=1, seed=1, progress=False, profile="corners")
    for a, b, c, d in zip(again, paired_demos["corners"], default, paired_demos["constant"]):
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(c.actions, d.actions)
        assert c.profile == "constant"
    assert not np.array_equal(other[0].actions[:50], paired_demos["corners"][4].actions[:50])
    # a style's own profile, or replaced by the profile argument
    own = generate_demos(n_speeds=1, reps=1, seed=0, max_steps=20, progress=False,
                         style=OperatorStyle(profile="corners"))
    replaced = generate_demos(n_speeds=1, reps=1, seed=0, max_steps=20, progress=False,
                              style=OperatorStyle(profile="corners"), profile="constant")
    assert own[0].profile == "corners" and replaced[0].profile == "constant"


def test_dataset_records_the_profile(tmp_path):
    path = generate_lighttrack_dataset(tmp_path, seed=3, profile="corners", **SMALL)
    assert path.name == "lighttrack-triangle-corners-v0"
    assert dataset_settings(path)["profile"] == "corners"
    block = json.loads((path / lighttrack.STATISTICS_FILE).read_text())[path.name]
    assert block["generation"]["profile"] == "corners" and block["generation"]["n_speeds"] == 2
    assert DatasetStatistics.from_json(path / lighttrack.STATISTICS_FILE).num_trajectories == 2
    assert "speed profile 'corners'" in load_lighttrack_dataset(path).storage.metadata["description"]
    demos = load_demos(path)
    fresh = generate_demos(seed=3, n_speeds=2, reps=1, max_steps=8, progress=False, profile="corners")
    for d, f in zip(demos, fresh):
        assert d.profile == "corners" and d.seed == f.seed and d.speed == f.speed
        np.testing.assert_array_equal(d.actions, f.actions)
        np.testing.assert_array_equal(d.marker_pixel, f.marker_pixel)


def test_dataset_from_before_the_profile_resumes_as_constant(small_dataset, monkeypatch):
    settings = small_dataset / "generation.json"
    old = json.loads(settings.read_text())
    assert old.pop("profile") == "constant"
    settings.write_text(json.dumps(old))

    def fail(*args, **kwargs):
        raise AssertionError("should not regenerate")

    monkeypatch.setattr(lighttrack, "generate_demos", fail)
    assert generate_lighttrack_dataset(small_dataset.parent, seed=3, **SMALL) == small_dataset
    assert dataset_settings(small_dataset)["profile"] == "constant"
    assert {d.profile for d in load_demos(small_dataset)} == {"constant"}


def test_cli_demos_profile(tmp_path, capsys):
    argv = ["demos", "--suite", "lighttrack", "--speeds", "2", "--reps", "1", "--max-steps", "5",
            "--out", str(tmp_path), "--quiet", "--profile", "corners"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "speed profile: corners" in out and "lighttrack-triangle-corners-v0" in out
    assert main(["demos", "--suite", "libero-spatial", "--out", str(tmp_path), "--profile", "corners"]) == 2
    assert "--profile corners: only for --suite lighttrack" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["demos", "--out", str(tmp_path), "--profile", "sharp"])
    assert "invalid choice: 'sharp'" in capsys.readouterr().err


def test_profile_errors():
    with pytest.raises(UnknownNameError, match="profile: expected one of"):
        generate_demos(profile="sharp", progress=False)
    with pytest.raises(ArgumentTypeError, match="style: profile='corners' .* needs an OperatorStyle"):
        generate_demos(style=None, profile="corners", progress=False)
    with pytest.raises(UnknownNameError, match="profile: expected one of"):
        generate_lighttrack_dataset("unused", profile="sharp", progress=False)
    demo = generate_demos(n_speeds=1, reps=1, max_steps=2, progress=False)
    with pytest.raises(ArgumentTypeError, match="statistics_extra: expected a dict or None, received str"):
        write_minari_dataset(demo, "unused", "x-v0", env=None, statistics_extra="corners")
