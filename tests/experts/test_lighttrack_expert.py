"""The scripted LightTrack baseline tracks the demos' path about as closely as the demos agree."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from dsd_bench.eval.lighttrack import evaluate_lighttrack  # noqa: E402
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
