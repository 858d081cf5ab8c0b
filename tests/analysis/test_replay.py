"""The codec ceiling: open-loop replay of the demos' own chunks through a codec."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from dsd_bench.codecs import make_codec  # noqa: E402
from dsd_bench.demos.lighttrack import generate_demos  # noqa: E402
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, ShapeError, UnknownNameError  # noqa: E402
from dsd_bench.analysis.replay import (NO_CODEC, ReplayPolicy, demo_chunks, fit_codecs, format_ceiling,  # noqa: E402
                                   replay_ceiling, replay_demo)
from dsd_bench.suites.suite import LightTrackScorer, get_suite  # noqa: E402


@pytest.fixture(scope="module")
def demos():
    return generate_demos(n_speeds=3, reps=1, seed=0, progress=False)


@pytest.fixture(scope="module")
def scorer():
    return LightTrackScorer(n_speeds=3, reps=1, seed=0)  # the reference of exactly these demos


@pytest.fixture(scope="module")
def table(demos, scorer):
    return replay_ceiling(demos, ["BIN", "DSD-BEAST", "BIN[minmax]"], scorer=scorer, progress=False)


def test_none_reproduces_the_demo(demos):
    env = get_suite("lighttrack").make_env(0)
    try:
        for demo in demos:
            res = replay_demo(env, demo)
            assert res["success"] and res["termination"] == "success" and res["decode_repairs"] == 0
            assert res["steps"] == len(demo.actions)
            np.testing.assert_allclose(res["info"]["marker_path"], demo.marker_pos, atol=1e-9)
            np.testing.assert_allclose(res["info"]["marker_path_pixels"], demo.marker_pixel, atol=1e-6)
    finally:
        env.close()


def test_a_row_per_codec_and_none_scores_like_the_demos(table, demos, scorer):
    assert [r["codec"] for r in table["rows"]] == [NO_CODEC, "BIN", "DSD-BEAST", "BIN[minmax]"]
    for r in table["rows"]:
        assert r["n"] == 3 and len(r["dtw"]) == len(r["success"]) == len(r["steps"]) == 3
        assert set(r) >= {"dtw_mean", "first_lap_dtw_mean", "score_mean", "success_rate", "termination"}
    none = table["rows"][0]
    assert none["success_rate"] == 1.0 and none["dtw_mean"] < 0.01  # tiny: the demos' own spread
    own = [scorer({"marker_path_pixels": d.marker_pixel})["dtw"] for d in demos]
    np.testing.assert_allclose(none["dtw"], own, rtol=1e-9)
    bin_row = table["rows"][1]
    assert bin_row["dtw_mean"] < 0.05 and bin_row["success_rate"] > 0  # quantization moves the path a little
    assert table["settings"] == {"suite": "lighttrack", "chunk_len": 20, "horizon": 10, "dataset": "lighttrack",
                                 "n_demos": 3, "profiles": ["constant"], "env_kwargs": {}, "demo_success_rate": 1.0}
    text = format_ceiling(table)
    assert text.count("\n") == 5 and "| BIN[minmax] |" in text and "100 % (3/3)" in text


def test_replay_follows_the_policy_loop(demos):
    """Every horizon steps the next chunk from where the replay is; a codec's decoded chunk, its first steps."""
    codec = fit_codecs(demos, ["BIN"])["BIN"]
    policy = ReplayPolicy(demos[0].actions, codec, chunk_len=20, horizon=10)
    policy.reset(None)
    first, second = policy.act(None), policy.act(None)
    assert first.shape == second.shape == (10, 7) and policy.t == 20
    chunk = demo_chunks(demos[0].actions, 20, [10])
    np.testing.assert_array_equal(second, codec.decode(codec.encode(chunk, dataset="lighttrack"),
                                                       dataset="lighttrack")[0, :10])
    raw = ReplayPolicy(demos[0].actions, chunk_len=20, horizon=5)
    np.testing.assert_array_equal(raw.act(None), demos[0].actions[:5])
    end = ReplayPolicy(demos[0].actions[:3], horizon=4, chunk_len=4)
    end.act(None)
    np.testing.assert_array_equal(end.act(None), np.repeat(demos[0].actions[2:3], 4, axis=0))  # padded


def test_codecs_are_fitted_on_every_steps_chunk(demos):
    codecs = fit_codecs(demos, [NO_CODEC, "BIN[minmax]"])
    assert codecs[NO_CODEC] is None and codecs["BIN[minmax]"].datasets == ["lighttrack"]
    chunks = np.concatenate([demo_chunks(d.actions, 20) for d in demos])
    assert len(chunks) == sum(len(d.actions) for d in demos)
    ref = make_codec("BIN[minmax]").fit({"lighttrack": chunks})
    np.testing.assert_array_equal(codecs["BIN[minmax]"].encode(chunks[:5], dataset="lighttrack"),
                                  ref.encode(chunks[:5], dataset="lighttrack"))


def test_errors(demos):
    with pytest.raises(ShapeError, match="demos: expected at least one demo"):
        replay_ceiling([], ["BIN"], progress=False)
    with pytest.raises(ArgumentTypeError, match="codecs: expected a list of codec names, received the string 'BIN'"):
        replay_ceiling(demos, "BIN", progress=False)
    with pytest.raises(UnknownNameError, match="FOO"):
        replay_ceiling(demos, ["FOO"], progress=False)
    with pytest.raises(OutOfRangeError, match=r"horizon: expected 1 <= horizon <= chunk_len \(20\), received 21"):
        ReplayPolicy(demos[0].actions, horizon=21)
    with pytest.raises(ShapeError, match="codec: expected a codec of chunk_len 10, received BIN of chunk_len 20"):
        ReplayPolicy(demos[0].actions, make_codec("BIN"), chunk_len=10, horizon=5)
    with pytest.raises(ShapeError, match=r"actions: expected a non-empty \(T, D\) array, received shape \(0,\)"):
        demo_chunks(np.zeros(0), 20)
