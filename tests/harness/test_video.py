"""Rollout videos (dsd_bench.harness.video): what a Film renders and encodes, and every error it raises."""

import sys

import numpy as np
import pytest

from dsd_bench.errors import ArgumentTypeError, MissingDependencyError, OutOfRangeError, UsageError
from dsd_bench.harness import video
from dsd_bench.harness.video import FOOTER, HEADER, Film, VideoError, VideoSpec, check_filmable, encode_mp4
from dsd_bench.suites.suite import get_suite

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")


def decode(data: bytes, tmp_path):
    """``(meta, frames)`` of MP4 bytes, decoded by ffmpeg."""
    path = tmp_path / "v.mp4"
    path.write_bytes(data)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return meta, [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]


def test_encode_mp4_writes_h264_that_decodes_to_its_frames(tmp_path):
    frames = [np.full((32, 48, 3), 40 * i, np.uint8) for i in range(6)]
    meta, back = decode(encode_mp4(frames, fps=10), tmp_path)
    assert meta["codec"].startswith("h264") and meta["fps"] == 10 and meta["size"] == (48, 32)
    assert len(back) == 6 and abs(int(back[5].mean()) - 200) < 6


def test_encode_mp4_refuses_what_it_cannot_encode():
    with pytest.raises(VideoError, match=r"expected one or more \(h, w, 3\) uint8 frames of one size, received"):
        encode_mp4([np.zeros((4, 4, 3)), np.zeros((6, 4, 3))], fps=5)
    with pytest.raises(VideoError, match=r"expected an even width and height \(yuv420p\), received 5 x 4"):
        encode_mp4([np.zeros((4, 5, 3))], fps=5)


def test_a_video_spec_checks_its_fields():
    assert VideoSpec(1, "front").size == 256
    with pytest.raises(OutOfRangeError, match=r"video episodes: expected an integer >= 1 .* received 0"):
        VideoSpec(0, "front")
    with pytest.raises(ArgumentTypeError, match=r"video camera: expected a camera name, received ''"):
        VideoSpec(1, "")
    with pytest.raises(OutOfRangeError, match=r"video size: expected an even number of pixels in 64..480 .* 255"):
        VideoSpec(1, "front", 255)
    with pytest.raises(OutOfRangeError, match=r"received 1024"):
        VideoSpec(1, "front", 1024)


def test_without_the_encoder_video_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(MissingDependencyError, match=r"--video needs imageio-ffmpeg: pip install 'dsd-bench\[video\]'"):
        check_filmable(get_suite("lighttrack"), 1)


def test_a_suite_without_a_render_camera_is_not_filmed():
    with pytest.raises(UsageError, match=r"suite 'libero-real-spatial' names no render camera"):
        check_filmable(get_suite("libero-real-spatial"), 1)
    assert [check_filmable(get_suite(s), 1).camera for s in ("lighttrack", "libero-goal", "bridge")] == \
        ["front", "agentview", "3rd_view"]


def _filmed(env, film, steps):
    env.reset(seed=3)
    film.frame(env, 0)
    for i in range(steps):
        env.step(np.zeros(env.action_space.shape))
        film.frame(env, i + 1)


def test_a_film_of_a_state_only_lighttrack_episode_has_every_step_the_overlays_and_the_outcome(tmp_path):
    suite = get_suite("lighttrack")
    env = suite.make_env(0, max_steps=6)
    assert env.unwrapped.obs_mode == "state"   # the policy sees no image; the film renders its own
    film = Film(VideoSpec(1, "front", 64), suite, (0, 0, 3))
    _filmed(env, film, 6)
    meta, frames = decode(film.finish(False, "truncated"), tmp_path)
    assert meta["size"] == (64, 64 + HEADER + FOOTER) and meta["fps"] == 20
    assert len(frames) == 7 + 20   # the reset, 6 steps, then one second of the outcome
    last = frames[-1][HEADER + 1, 1:4].astype(int)   # the red outcome border
    assert last[:, 0].min() > 150 and last[:, 1].max() < 140
    image = frames[0][HEADER:HEADER + 64].astype(int)
    cyan = (image[..., 2] > 180) & (image[..., 1] > 150) & (image[..., 0] < 90)
    assert cyan.sum() > 20   # the target triangle drawn over the camera image
    env.close()


def test_a_film_refuses_a_camera_the_env_does_not_have_and_a_finish_without_frames():
    suite = get_suite("lighttrack")
    env = suite.make_env(0, max_steps=2)
    env.reset(seed=0)
    film = Film(VideoSpec(1, "nowhere", 64), suite, (0, 0, 0))
    with pytest.raises(VideoError, match=r"has no camera 'nowhere' \(its cameras: \['front'"):
        film.frame(env, 0)
    with pytest.raises(VideoError, match=r"episode \(0, 0, 0\) has no frame to finish"):
        film.finish(True, "success")
    film.close()
    film.close()   # twice is fine
    env.close()


def test_a_film_refuses_an_env_without_a_mujoco_model():
    class Plain:
        unwrapped = object()

    film = Film(VideoSpec(1, "front", 64), get_suite("lighttrack"), (0, 0, 0))
    with pytest.raises(VideoError, match=r"the env object has no MuJoCo model and data to film camera 'front'"):
        film.frame(Plain(), 0)


def test_video_names_sort_by_task_and_episode():
    names = [video.video_name(t, e) for t, e in ((1, 0), (0, 10), (0, 2))]
    assert sorted(names) == [video.video_name(0, 2), video.video_name(0, 10), video.video_name(1, 0)]
