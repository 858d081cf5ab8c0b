"""DSD/LightTrack-v0: API checks, determinism, episode-end rules on hand-driven paths, errors."""

from __future__ import annotations

import os
import subprocess
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import dsd_bench  # noqa: E402,F401
from dsd_bench.envs.core.options import EpisodeOverError  # noqa: E402
from dsd_bench.envs.light_track import TERMINATION_RULES, LightTrackEnv, paper_return, shape_vertices  # noqa: E402
from dsd_bench.errors import ArgumentTypeError, NonFiniteError, OutOfRangeError, ShapeError, UnknownNameError  # noqa: E402

ENV_ID = "DSD/LightTrack-v0"


def make(**kwargs) -> LightTrackEnv:
    kwargs.setdefault("obs_mode", "state")
    return gym.make(ENV_ID, **kwargs).unwrapped


def drive_to(env, obs, target, speed=0.01, max_steps=100, stop_inside=None):
    """Step straight towards ``target`` at ``speed`` m/step; returns (obs, terminated, truncated, info, infos)."""
    infos = []
    for _ in range(max_steps):
        delta = np.asarray(target) - obs["state"][:3]
        n = np.linalg.norm(delta)
        if n < 0.002:
            break
        a = np.zeros(7)
        a[:3] = delta * min(1.0, speed / n)
        a[6] = -1.0
        obs, _, terminated, truncated, info = env.step(a)
        infos.append(info)
        if terminated or truncated:
            return obs, terminated, truncated, info, infos
    return obs, False, False, infos[-1] if infos else None, infos


def cover_path(env, obs):
    """Visit every vertex after the start, in order; asserts the episode goes on."""
    for v in env.vertices[1:]:
        obs, term, trunc, info, _ = drive_to(env, obs, v)
        assert not (term or trunc)
    assert info["path_covered"] and info["waypoints_reached"] == len(env.vertices) - 1
    return obs


def test_registered_and_import_is_cheap():
    assert ENV_ID in gym.registry
    assert gym.registry[ENV_ID].entry_point == "dsd_bench.envs.light_track:LightTrackEnv"
    code = "import sys, dsd_bench; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_check_env_state_mode():
    check_env(make(), skip_render_check=True)


def test_check_env_image_mode_and_render():
    env = gym.make(ENV_ID, render_mode="rgb_array", width=32, height=24).unwrapped
    check_env(env)
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (24, 32, 3) and obs["image"].dtype == np.uint8
    assert env.render().shape == (24, 32, 3)
    env.close()


def test_marker_pixel_matches_rendered_light():
    """The projected marker pixel lands on the rendered light marker (an independent check)."""
    env = make(obs_mode="image", width=96, height=96)
    obs, info = env.reset(seed=3)
    img = obs["image"].astype(float)
    # the light is the only bright yellow object: high red+green, low blue
    score = img[..., 0] + img[..., 1] - 2 * img[..., 2]
    v, u = np.unravel_index(np.argmax(score), score.shape)
    assert np.hypot(u + 0.5 - info["marker_pixel"][0], v + 0.5 - info["marker_pixel"][1]) < 2.5
    env.close()


def test_seeded_determinism():
    actions = np.random.default_rng(0).uniform(-0.01, 0.01, (20, 7))
    runs = []
    for _ in range(2):
        env = make()
        obs, info = env.reset(seed=42)
        states = [obs["state"]]
        for a in actions:
            obs, *_ = env.step(a)
            states.append(obs["state"])
        runs.append((np.array(states), env.marker_path, env.marker_path_pixels))
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
    env = make()
    assert not np.allclose(env.reset(seed=42)[1]["start"], env.reset(seed=43)[1]["start"])


def test_start_jitter_and_shape_anchor():
    env = make(start_jitter=0.0)
    _, info = env.reset(seed=0)
    np.testing.assert_allclose(info["start"], [0.45, 0.0, 0.45], atol=1e-4)
    np.testing.assert_allclose(env.vertices, shape_vertices("triangle", info["start"]))
    env = make(start_jitter=0.02)
    starts = np.array([env.reset(seed=s)[1]["start"] for s in range(20)])
    assert np.ptp(starts[:, 1]) > 0.01 and np.abs(starts[:, 1:] - [0.0, 0.45]).max() <= 0.02 + 1e-4


@pytest.mark.parametrize("shape", ["triangle", "square"])
def test_success_on_return_from_below(shape):
    env = make(shape=shape)
    obs, info = env.reset(seed=1)
    start = info["start"]
    obs = cover_path(env, obs)
    obs, term, trunc, info, _ = drive_to(env, obs, start)  # the last side rises to the start
    assert term and not trunc and info["is_success"] and not info["safety_stop"]
    assert info["distance_to_start"] < 0.025 and info["marker_pos"][2] < start[2]
    assert info["marker_path"].shape == (env._steps + 1, 3)
    np.testing.assert_array_equal(info["marker_path"][-1], info["marker_pos"])


def test_no_termination_when_entering_from_above():
    env = make()
    obs, info = env.reset(seed=2)
    start = info["start"]
    obs = cover_path(env, obs)
    # go around, above the start, then come straight down through it
    for p in (start + [0, -0.12, 0.08], start + [0, 0, 0.08]):
        obs, term, trunc, info, _ = drive_to(env, obs, p)
        assert not (term or trunc)
    obs, term, trunc, info, infos = drive_to(env, obs, start - [0, 0, 0.05], speed=0.004)
    inside_above = [i for i in infos[:-1] if i["distance_to_start"] < 0.025 and i["marker_pos"][2] >= start[2]]
    assert inside_above, "the descent should pass through the ball above the start"
    assert term and info["is_success"] and info["marker_pos"][2] < start[2]


def test_no_termination_before_the_path_is_covered():
    env = make()
    obs, info = env.reset(seed=0)
    start = info["start"]
    obs, *_ = drive_to(env, obs, start - [0, 0, 0.06])
    obs, term, trunc, info, _ = drive_to(env, obs, start)
    assert not term and not info["path_covered"] and info["distance_to_start"] < 0.025


def test_safety_stop_on_excess_rotation():
    env = make(max_rotation=0.3)
    env.reset(seed=0)
    for _ in range(20):
        obs, reward, term, trunc, info = env.step(np.array([0, 0, 0, 0.1, 0, 0, -1.0]))
        if term:
            break
    assert term and not trunc and info["safety_stop"] and not info["is_success"] and reward == 0.0
    assert 0.3 < info["rotation_deviation"] < 0.5
    assert "marker_path" in info


def test_truncation_at_the_step_limit():
    env = make(max_steps=5)
    env.reset(seed=0)
    for t in range(5):
        obs, _, term, trunc, info = env.step(np.zeros(7))
        assert not term and trunc == (t == 4)
    assert info["marker_path"].shape == (6, 3) and info["marker_path_pixels"].shape == (6, 2)
    with pytest.raises(EpisodeOverError, match="already has its 5 steps"):
        env.step(np.zeros(7))
    env.reset(seed=0)
    env.step(np.zeros(7))  # a reset starts a new episode


def test_time_limit_of_make_leaves_the_path_on_the_env():
    env = gym.make(ENV_ID, obs_mode="state", max_episode_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        *_, trunc, info = env.step(np.zeros(7))
    assert trunc and "marker_path" not in info
    assert env.unwrapped.marker_path.shape == (4, 3) and env.unwrapped.marker_path_pixels.shape == (4, 2)


def test_actions_are_clipped_to_the_box():
    env = make()
    obs, info = env.reset(seed=0)
    obs, *_ = env.step(np.array([0, 1.0, 0, 0, 0, 0, -1.0]))
    moved = obs["state"][1] - info["start"][1]
    assert 0.03 < moved <= 0.05 + 1e-3


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(shape="circle"), UnknownNameError, r"shape: expected one of \['triangle', 'square'\], received 'circle'"),
    (dict(obs_mode="pixels"), UnknownNameError, "obs_mode: expected one of"),
    (dict(render_mode="human"), UnknownNameError, "render_mode: expected one of"),
    (dict(width=0), OutOfRangeError, "width: expected an integer >= 1, received 0"),
    (dict(height=64.0), ArgumentTypeError, "height: expected an integer, received float"),
    (dict(max_steps=0), OutOfRangeError, "max_steps: expected an integer >= 1"),
    (dict(start_jitter=0.1), OutOfRangeError, "start_jitter: expected at most 0.05 m"),
    (dict(start_jitter=-0.01), OutOfRangeError, "start_jitter: expected a finite number >= 0"),
    (dict(return_radius=0.0), OutOfRangeError, "return_radius: expected a finite number > 0"),
    (dict(max_rotation="big"), ArgumentTypeError, "max_rotation: expected a number, received str"),
    (dict(termination="papers"), UnknownNameError,
     r"termination: expected one of \['coverage', 'paper'\], received 'papers'"),
    (dict(termination=None), UnknownNameError, r"termination: expected one of \['coverage', 'paper'\], received None"),
    (dict(leave_distance=0.0), OutOfRangeError, "leave_distance: expected a finite number > 0, received 0.0"),
    (dict(leave_distance=0.02), OutOfRangeError,
     r"leave_distance: expected a distance above return_radius \(0.025 m\), received 0.02"),
    (dict(leave_distance=0.05, return_radius=0.05), OutOfRangeError,
     r"leave_distance: expected a distance above return_radius \(0.05 m\), received 0.05"),
])
def test_bad_options(kwargs, error, match):
    with pytest.raises(error, match=match):
        LightTrackEnv(**kwargs)


def test_task_id_like_the_other_suites():
    env = gym.make(ENV_ID, task_id=0, obs_mode="state")
    assert env.unwrapped.task_id == 0
    env.close()
    for bad in (1, -1, True, "0", 0.0):
        with pytest.raises(UnknownNameError, match=r"task_id: expected 0 \(LightTrack has a single task.*\), "
                                                   rf"received {bad!r}$"):
            gym.make(ENV_ID, task_id=bad, obs_mode="state")


@pytest.mark.parametrize("env_id", [ENV_ID, "DSD/LIBERO-Spatial-v0", "DSD/Bridge-v0"])
def test_exit_without_close_is_silent(env_id):
    """A camera env the script never closes: the atexit hook releases its renderers before EGL goes away."""
    code = f"import gymnasium as gym, dsd_bench; e = gym.make({env_id!r}); e.reset(seed=0)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "MUJOCO_GL": "egl"})
    assert out.returncode == 0 and out.stderr == ""


def test_close_after_the_exit_hook_is_harmless():
    from dsd_bench.envs.core import render

    env = gym.make(ENV_ID, width=16, height=16)
    env.reset(seed=0)
    renderer = env.unwrapped._renderer
    assert renderer in render._LIVE
    render._close_live_renderers()
    assert renderer not in render._LIVE
    env.close()


def test_bad_actions_and_reset_options():
    env = make()
    env.reset(seed=0)
    with pytest.raises(ShapeError, match=r"action: expected shape \(7,\).*received shape \(6,\)"):
        env.step(np.zeros(6))
    with pytest.raises(ShapeError, match=r"received shape \(1, 7\)"):
        env.step(np.zeros((1, 7)))
    with pytest.raises(NonFiniteError, match="action: expected finite values"):
        env.step(np.array([np.nan, 0, 0, 0, 0, 0, 0]))
    with pytest.raises(UnknownNameError, match=r"reset: expected no options, received \['speed'\]"):
        env.reset(options={"speed": 1})


# ------------------------------------------------------------- termination="paper"


def _far(path, start):
    return np.maximum.accumulate(np.linalg.norm(path - start, axis=-1), axis=-1)


def test_paper_return_predicate_on_scripted_paths():
    start = np.array([0.45, 0.0, 0.45])
    down = np.linspace(0.0, 0.12, 13)
    # 12 cm straight down and back up: back once inside 2.5 cm below the start (and not before)
    out_and_back = start + np.stack([np.zeros(25), np.zeros(25), -np.concatenate([down, down[-2::-1]])], axis=1)
    hits = paper_return(out_and_back, start, _far(out_and_back, start))
    assert hits.dtype == bool and hits.shape == (25,)
    assert np.flatnonzero(hits).tolist() == [22, 23]  # 2 cm and 1 cm below; the start itself (z = z_start) is not below
    # only 8 cm away: never a return, however close it comes
    short = start + np.stack([np.zeros(17), np.zeros(17), -np.concatenate([down[:9], down[7::-1]])], axis=1)
    assert not paper_return(short, start, _far(short, start)).any()
    # 12 cm sideways, then back from above: not a return until below the start
    above = np.array([start, start + [0, 0.12, 0], start + [0, 0.12, 0.05], start + [0, 0, 0.01], start + [0, 0, -0.01]])
    assert paper_return(above, start, _far(above, start)).tolist() == [False, False, False, False, True]
    # boundaries: "at least" 10 cm away, strictly inside 2.5 cm
    assert paper_return(start - [0, 0, 0.01], start, 0.10) and not paper_return(start - [0, 0, 0.01], start, 0.0999)
    assert not paper_return(start - [0, 0, 0.025], start, 0.2) and paper_return(start - [0, 0, 0.0249], start, 0.2)
    # batched over leading dims, radii as options
    batch = np.stack([out_and_back, out_and_back + [0, 0.03, 0]])
    got = paper_return(batch, start, _far(batch, start))
    assert got.shape == (2, 25) and not got[1].any()  # the second path's start is off by 3 cm: never within 2.5 cm
    assert paper_return(batch, start, _far(batch, start), return_radius=0.04)[1].any()
    assert not paper_return(out_and_back, start, _far(out_and_back, start), leave_distance=0.15).any()


def test_paper_termination_ends_at_the_return_without_coverage():
    assert TERMINATION_RULES == ("coverage", "paper")
    env = make(termination="paper")
    obs, info = env.reset(seed=0)
    start = info["start"]
    obs, term, trunc, info, _ = drive_to(env, obs, start - [0, 0.0, 0.12])  # 12 cm below: no vertex on the way
    assert not (term or trunc) and info["left_start"] and not info["path_covered"]
    obs, term, trunc, info, _ = drive_to(env, obs, start)
    assert term and not trunc and info["is_success"] and not info["safety_stop"] and not info["path_covered"]
    assert info["distance_to_start"] < 0.025 and info["marker_pos"][2] < start[2]
    assert info["termination_rule"] == "paper" and info["leave_distance"] == 0.10 and info["return_radius"] == 0.025
    path = info["marker_path"]
    far = _far(path, start)
    assert np.flatnonzero(paper_return(path, start, far)).tolist() == [len(path) - 1]  # the pure rule agrees
    # the default rule does not end the same drive: the path is not covered
    env = make()
    obs, info = env.reset(seed=0)
    obs, *_ = drive_to(env, obs, start - [0, 0.0, 0.12])
    obs, term, trunc, info, _ = drive_to(env, obs, start)
    assert not term and info["distance_to_start"] < 0.025 and not info["path_covered"]


def test_paper_termination_needs_ten_cm_away():
    env = make(termination="paper", max_steps=60)
    obs, info = env.reset(seed=0)
    start = info["start"]
    obs, *_ = drive_to(env, obs, start - [0, 0, 0.08])  # 8 cm: not far enough
    obs, term, trunc, info, infos = drive_to(env, obs, start)
    assert not (term or trunc) and not info["left_start"] and info["distance_to_start"] < 0.025
    assert any(i["marker_pos"][2] < start[2] and i["distance_to_start"] < 0.025 for i in infos)
    # a longer leave_distance is honoured too
    env = make(termination="paper", leave_distance=0.15)
    obs, info = env.reset(seed=0)
    obs, *_ = drive_to(env, obs, start - [0, 0, 0.12])
    obs, term, trunc, info, _ = drive_to(env, obs, start)
    assert not term and not info["left_start"]


@pytest.mark.parametrize("shape", ["triangle", "square"])
def test_paper_termination_also_ends_a_covered_lap(shape):
    env = make(shape=shape, termination="paper")
    obs, info = env.reset(seed=1)
    obs = cover_path(env, obs)
    obs, term, trunc, info, _ = drive_to(env, obs, info["start"])
    assert term and info["is_success"] and info["termination_rule"] == "paper"


def test_pixels_per_metre_is_the_in_plane_scale():
    env = make(start_jitter=0.0)
    obs, info = env.reset(seed=0)
    start = info["start"]
    obs, *_ = drive_to(env, obs, start + [0, 0.1, -0.1], max_steps=200)
    world, pixels = env.marker_path, env.marker_path_pixels
    metres = np.linalg.norm(world[-1, 1:] - world[0, 1:])
    assert np.linalg.norm(pixels[-1] - pixels[0]) == pytest.approx(env.pixels_per_metre * metres, rel=0.01)
    assert make(height=64).pixels_per_metre == pytest.approx(env.pixels_per_metre / 2)
