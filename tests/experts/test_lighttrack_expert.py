"""The scripted LightTrack baseline tracks the demos' path about as closely as the demos agree."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from dsd_bench.harness.lighttrack import evaluate_lighttrack  # noqa: E402
from dsd_bench.experts.lighttrack import LightTrackScriptedPolicy, demo_mean_path  # noqa: E402
from dsd_bench.demos.lighttrack import generate_demos  # noqa: E402
from dsd_bench.experts.tracker import OperatorStyle  # noqa: E402


@pytest.fixture(scope="module")
def demos():
    return generate_demos(n_speeds=3, reps=2, seed=0, progress=False)


@pytest.mark.parametrize("policy", [
    LightTrackScriptedPolicy(speed=0.01),
    LightTrackScriptedPolicy(speed=0.015, style=OperatorStyle()),
], ids=["exact", "operator-style"])
def test_scripted_policy_succeeds_near_d_demo(policy, demos):
    r = evaluate_lighttrack(policy, episodes=3, demos=demos)
    assert all(r["success"])
    assert 0 < r["d_demo"] < 0.02
    assert r["mean_dtw"] < 1.5 * r["d_demo"]
    assert r["mean_score"] > 90


def test_demo_mean_path_is_the_triangle_in_metres(demos):
    path = demo_mean_path(demos, n=64)
    assert path.shape == (64, 3)
    np.testing.assert_allclose(path[0], 0.0, atol=1e-9)
    # the lowest points lie near the triangle's base, 0.22 m below the start
    assert path[:, 2].min() == pytest.approx(-0.22, abs=0.01)
    assert np.ptp(path[:, 1]) == pytest.approx(0.26, abs=0.02)


def test_scripted_policy_with_the_corners_profile_succeeds(demos):
    r = evaluate_lighttrack(LightTrackScriptedPolicy(speed=0.01, style=OperatorStyle(profile="corners")),
                            episodes=2, demos=demos)
    assert all(r["success"]) and r["mean_dtw"] < 2 * r["d_demo"]


# -- the tracker's speed profiles ------------------------------------------------------------------------------

from dsd_bench.envs.light_track import shape_path  # noqa: E402
from dsd_bench.errors import OutOfRangeError, UnknownNameError  # noqa: E402
from dsd_bench.experts.tracker import PROFILES, PathTracer, corner_speed_factor, path_corners  # noqa: E402

TRIANGLE = shape_path("triangle", np.zeros(3))


def test_profiles_constant_is_the_default():
    assert PROFILES[0] == "constant" and OperatorStyle().profile == "constant"
    assert PathTracer(TRIANGLE, 0.01).profile == "constant"
    tracer = PathTracer(TRIANGLE, 0.01, style=OperatorStyle(), rng=np.random.default_rng(0))
    np.testing.assert_array_equal(tracer.speed_factor([0.0, 0.1, 0.3]), 1.0)


def test_corner_speed_factor_is_smooth_and_reaches_the_nominal_speed():
    s = np.linspace(0, 0.2, 2001)
    f = corner_speed_factor(s, [0.0, 0.2], min_fraction=0.3, radius=0.04)
    assert f[0] == pytest.approx(0.3) and f[-1] == pytest.approx(0.3)
    assert np.all(f[(s >= 0.04) & (s <= 0.16)] == 1.0)
    assert np.all(np.diff(f[s <= 0.04]) >= 0)  # monotone out of the corner
    df = np.abs(np.diff(f))
    assert df.max() <= 1.5 * 0.7 / 0.04 * 1e-4 * (1 + 1e-6)  # no jump: the smoothstep's largest slope
    assert df[0] < 0.01 * df.max() and df[399] < 0.01 * df.max()  # zero slope at the corner and at the radius


def test_path_corners_are_the_triangles_vertices():
    seg = np.linalg.norm(np.diff(TRIANGLE, axis=0), axis=1)
    np.testing.assert_allclose(path_corners(TRIANGLE), np.concatenate([[0], np.cumsum(seg)]))
    straight = np.array([[0, 0, 0], [0, 0.05, 0], [0, 0.1, 0.001]])  # a 1-degree bend is no corner
    np.testing.assert_allclose(path_corners(straight), [0.0, np.linalg.norm(np.diff(straight, axis=0), axis=1).sum()])


def test_corners_tracer_is_slow_at_the_vertices_and_seeded():
    style = OperatorStyle(profile="corners")
    a = PathTracer(TRIANGLE, 0.01, style=style, rng=np.random.default_rng(4))
    b = PathTracer(TRIANGLE, 0.01, style=style, rng=np.random.default_rng(4))
    c = PathTracer(TRIANGLE, 0.01, style=style, rng=np.random.default_rng(5))
    at = a.speed_factor(a.corners)
    mid = a.speed_factor(0.5 * (a.corners[1:] + a.corners[:-1]))
    assert np.all(at < 0.4) and np.all(at >= 0.3 * 0.8) and np.all(mid == 1.0)
    np.testing.assert_array_equal(a.speed_factor(np.linspace(0, a.length, 50)),
                                  b.speed_factor(np.linspace(0, a.length, 50)))
    assert a._corner != c._corner  # each repetition draws its own min fraction and radius
    # the draws before the profile's are those of the constant profile
    const = PathTracer(TRIANGLE, 0.01, style=OperatorStyle(), rng=np.random.default_rng(4))
    np.testing.assert_array_equal(const._factors, a._factors)
    np.testing.assert_array_equal(const._lat, a._lat)


def test_style_errors():
    with pytest.raises(UnknownNameError, match="profile: expected one of"):
        OperatorStyle(profile="sharp")
    with pytest.raises(OutOfRangeError, match=r"corner_min_fraction: expected a fraction in \(0, 1\], received 0"):
        OperatorStyle(profile="corners", corner_min_fraction=0)
    with pytest.raises(OutOfRangeError, match=r"corner_jitter: expected a fraction in \[0, 1\), received 1"):
        OperatorStyle(corner_jitter=1)
    with pytest.raises(OutOfRangeError, match="corner_radius: expected a finite number > 0"):
        OperatorStyle(corner_radius=0.0)
