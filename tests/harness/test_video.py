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


# ----------------------------------------------------------------------------- filmed runs

from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.records import episode_key, read_records  # noqa: E402
from dsd_bench.harness.runner import RunConfigError, run  # noqa: E402

STEPS = {"max_steps": 30}


def records(out, drop=("wall_time_s",)):
    return [{k: v for k, v in r.items() if k not in drop}
            for r in sorted(read_records(out / "episodes.jsonl"), key=episode_key)]


def filmed_run(out, episodes=3, video=2, policy="scripted", **execution):
    run(RunConfig("lighttrack", policy, episodes=episodes, env_options=STEPS), out,
        execution=Execution(progress=False, video=video, video_size=64, **execution))
    return records(out)


def test_a_filmed_run_records_what_an_unfilmed_one_does_but_the_video_paths(tmp_path):
    filmed = filmed_run(tmp_path / "filmed")
    plain = filmed_run(tmp_path / "plain", video=0)
    assert [{k: v for k, v in r.items() if k != "video"} for r in filmed] == plain
    assert [r.get("video") for r in filmed] == [video.video_name(0, 0), video.video_name(0, 1), None]
    for rec in filmed[:2]:
        meta, frames = decode((tmp_path / "filmed" / rec["video"]).read_bytes(), tmp_path)
        assert len(frames) == rec["steps"] + 1 + 20 and meta["size"] == (64, 64 + HEADER + FOOTER)
    assert sorted(p.name for p in (tmp_path / "filmed" / "videos").iterdir()) == [
        "task000-episode0000.mp4", "task000-episode0001.mp4"]


def test_a_resumed_run_does_not_film_finished_episodes_again(tmp_path):
    out = tmp_path / "run"
    filmed_run(out, video=3)
    first = [(out / video.video_name(0, e)).stat().st_mtime_ns for e in range(2)]
    lines = (out / "episodes.jsonl").read_text().splitlines(keepends=True)
    (out / "episodes.jsonl").write_text("".join(lines[:2]))   # episode 2 unfinished: played and filmed again
    (out / video.video_name(0, 2)).unlink()
    run(RunConfig("lighttrack", "scripted", episodes=3, env_options=STEPS), out, resume=True,
        execution=Execution(progress=False, video=3, video_size=64))
    assert [(out / video.video_name(0, e)).stat().st_mtime_ns for e in range(2)] == first
    assert (out / video.video_name(0, 2)).is_file() and len(records(out)) == 3


def test_two_workers_film_what_one_films(tmp_path):
    two = filmed_run(tmp_path / "two", workers=2)
    assert two == filmed_run(tmp_path / "one")
    assert (tmp_path / "two" / two[1]["video"]).is_file()


def test_episodes_played_side_by_side_are_filmed_each(tmp_path):
    pytest.importorskip("torch")
    from pathlib import Path

    ckpt = str(Path(__file__).resolve().parents[1] / "golden" / "checkpoints" / "dsd-bin")
    filmed = filmed_run(tmp_path / "filmed", episodes=3, video=2, policy=ckpt)
    plain = filmed_run(tmp_path / "plain", episodes=3, video=0, policy=ckpt)
    assert [{k: v for k, v in r.items() if k != "video"} for r in filmed] == plain
    for rec in filmed[:2]:
        assert len(decode((tmp_path / "filmed" / rec["video"]).read_bytes(), tmp_path)[1]) == rec["steps"] + 21


def test_shards_film_their_episodes_and_merge_copies_the_videos(tmp_path):
    from dsd_bench.harness.shards import MergeError, merge_runs

    for i in range(2):
        run(RunConfig("lighttrack", "scripted", episodes=3, env_options=STEPS, shard=f"{i}/2"), tmp_path / f"s{i}",
            execution=Execution(progress=False, video=2, video_size=64))
    merge_runs([tmp_path / "s0", tmp_path / "s1"], tmp_path / "merged")
    merged = records(tmp_path / "merged")
    assert merged == filmed_run(tmp_path / "whole")
    assert all((tmp_path / "merged" / r["video"]).is_file() for r in merged if r.get("video"))
    (tmp_path / "s1" / video.video_name(0, 1)).unlink()
    with pytest.raises(MergeError, match=r"merge: 1 videos the shards' records name are not there \(first: .*s1/"):
        merge_runs([tmp_path / "s0", tmp_path / "s1"], tmp_path / "again")


def test_a_served_policy_is_filmed_where_the_env_runs(tmp_path):
    pytest.importorskip("websockets")
    from dsd_bench.serving.serve import PolicyServer

    server = PolicyServer("scripted", "lighttrack", port=0).start()
    try:
        served = filmed_run(tmp_path / "served", policy=server.url)
    finally:
        server.stop()
    assert [r.get("video") for r in served] == [video.video_name(0, 0), video.video_name(0, 1), None]
    assert all((tmp_path / "served" / r["video"]).is_file() for r in served[:2])


def test_without_the_encoder_a_filmed_run_stops_before_writing_anything(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'dsd-bench\[video\]'"):
        filmed_run(tmp_path / "run")
    assert not (tmp_path / "run" / "run.json").exists()


def test_execution_video_and_the_cli_flags(tmp_path, capsys):
    from dsd_bench.cli import main

    with pytest.raises(RunConfigError, match=r"video: expected >= 0, received video=-1"):
        Execution(video=-1)
    with pytest.raises(OutOfRangeError, match=r"video size: expected an even number of pixels in 64..480"):
        run(RunConfig("lighttrack", "scripted", episodes=1, env_options=STEPS), tmp_path / "odd",
            execution=Execution(progress=False, video=1, video_size=65))
    assert not (tmp_path / "odd" / "run.json").exists()
    assert main(["run", "--suite", "lighttrack", "--policy", "scripted", "--episodes", "2", "--max-steps", "20",
                 "--video", "1", "--video-size", "64", "--out", str(tmp_path / "cli"), "--quiet"]) == 0
    assert f"videos: 1 in {tmp_path / 'cli'}/videos" in capsys.readouterr().out
