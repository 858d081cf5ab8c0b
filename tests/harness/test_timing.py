"""--latency and --transition: which action runs at each step, against timelines written out by hand."""

from pathlib import Path

import numpy as np
import pytest

from dsd_bench.errors import OutOfRangeError, ShapeError, UnknownNameError
from dsd_bench.harness.timing import ENSEMBLE_M, ChunkSchedule, null_action

NULL = -1.0


def _play(latency, transition, steps, length=4):
    """The first action component at each step; the chunk asked at step t is 10t, 10t + 1, ... (length actions)."""
    s, out, asked = ChunkSchedule(latency, transition, np.array([NULL])), [], []
    for t in range(steps):
        if s.wants_chunk():
            asked.append(t)
            s.submit(np.arange(float(length))[:, None] + 10 * t)
        out.append(float(s.next_action()[0]))
    return out, asked


def test_without_latency_each_chunk_runs_at_once_when_the_last_is_used_up():
    out, asked = _play(0, "switch", 9)
    assert asked == [0, 4, 8] and out == [0, 1, 2, 3, 40, 41, 42, 43, 80]
    assert _play(0, "skip", 9) == (out, asked)


def test_switch_plays_every_chunk_whole_and_late():
    out, asked = _play(4, "switch", 14, length=6)
    # null until step 4; chunk 0 (asked at 0) runs 4..9; chunk 6 asked when 4 of chunk 0 were left (step 6)
    assert asked == [0, 6, 12]
    assert out == [NULL] * 4 + [0, 1, 2, 3, 4, 5] + [60, 61, 62, 63]


def test_skip_drops_the_actions_whose_time_has_passed():
    out, asked = _play(2, "skip", 10)
    # chunk asked at t arrives at t + 2 starting from its action 2; the next is asked when 2 are left
    assert asked == [0, 2, 4, 6, 8] and out == [NULL, NULL, 2, 3, 22, 23, 42, 43, 62, 63]


def test_ensemble_averages_every_arrived_prediction_oldest_weighted_most():
    out, asked = _play(1, "ensemble", 4, length=3)
    assert asked == [0, 1, 2, 3]
    w = np.exp(-ENSEMBLE_M * np.arange(3))
    assert out[0] == NULL
    assert out[1] == pytest.approx(1.0)                                     # chunk 0's action 1 alone
    assert out[2] == pytest.approx((w[:2] * [2, 11]).sum() / w[:2].sum())   # chunks 0 and 1 predict step 2
    assert out[3] == pytest.approx((w[:2] * [12, 21]).sum() / w[:2].sum())  # chunk 0 ended; 1 and 2 remain


def test_the_null_action_holds_still_with_the_gripper_open():
    import gymnasium as gym

    space = gym.spaces.Box(-1, 1, (7,))
    assert null_action(space).tolist() == [0, 0, 0, 0, 0, 0, -1]
    assert null_action(gym.spaces.Box(0, 1, (3,))).tolist() == [0, 0, 0]


@pytest.mark.parametrize("kwargs, error, match", [
    ({"latency": -1}, OutOfRangeError, r"latency: expected a whole number of control steps >= 0, received -1"),
    ({"latency": 1.5}, OutOfRangeError, r"received 1.5"),
    ({"transition": "blend"}, UnknownNameError, r"transition: expected one of \['switch', 'skip', 'ensemble'\]"),
])
def test_bad_settings_are_refused(kwargs, error, match):
    with pytest.raises(error, match=match):
        ChunkSchedule(**kwargs)


def test_chunks_that_cannot_be_played_are_refused():
    s = ChunkSchedule(3, "skip", np.zeros(1))
    with pytest.raises(ShapeError, match=r"transition 'skip' drops the first 3 actions .* received a chunk of 3"):
        s.submit(np.zeros((3, 1)))
    with pytest.raises(ShapeError, match=r"chunk: expected a \(k, D\) array with k >= 1, received shape \(4,\)"):
        s.submit(np.zeros(4))
    with pytest.raises(ShapeError, match="no action for this step: .* give the schedule a null_action"):
        ChunkSchedule(2).next_action()


def test_a_latency_of_4_moves_a_trained_policy_as_the_timeline_says():
    """The golden DSD-BIN checkpoint on LightTrack, executing its whole 4-action chunks: the actions the env receives
    are the chunks the policy returned, placed by hand on the timeline (switch: chunk i runs from its ask + 4 until
    the next one arrives; the null action where none has)."""
    pytest.importorskip("torch")
    from dsd_bench.baselines.vla.policy import load_checkpoint_policy
    from dsd_bench.harness.workers import play_episode, task_info
    from dsd_bench.suites import get_suite

    suite = get_suite("lighttrack")
    ckpt = Path(__file__).resolve().parents[1] / "golden" / "checkpoints" / "dsd-bin"
    policy = load_checkpoint_policy(ckpt, horizon=4)
    env = suite.make_env(0, max_steps=40, **policy.env_overrides)
    sent, asked = [], []
    step, act = env.step, policy.act
    env.step = lambda a: (sent.append(np.array(a)), step(a))[1]
    policy.act = lambda obs: (asked.append((len(sent), act(obs))), asked[-1][1])[1]
    play_episode(env, policy, task_info(suite, (0, 0, 5), env.action_space), latency=4, transition="switch")
    space = env.action_space
    timeline = [null_action(space)] * len(sent)
    starts = [s + 4 for s, _ in asked] + [len(sent)]
    for (s, chunk), start, end in zip(asked, starts, starts[1:]):
        for u in range(start, min(end, start + len(chunk), len(sent))):
            timeline[u] = np.clip(chunk[u - start], space.low, space.high)
    np.testing.assert_array_equal(np.array(sent), np.array(timeline))
    assert [s for s, _ in asked][:3] == [0, 4, 8] and len(sent) == 40   # each asked when 4 actions were left
    assert not np.array_equal(sent[4], sent[0])
    env.close()


def test_a_late_run_records_its_timing_and_pairs_side_by_side_with_one_at_a_time(tmp_path, monkeypatch):
    pytest.importorskip("torch")
    import json

    from dsd_bench.harness import workers
    from dsd_bench.harness.config import Execution, RunConfig
    from dsd_bench.harness.records import episode_key, read_records
    from dsd_bench.harness.runner import run

    ckpt = Path(__file__).resolve().parents[1] / "golden" / "checkpoints" / "dsd-bin"

    def records(out, **timing):
        config = RunConfig("lighttrack", str(ckpt), episodes=3, env_options={"max_steps": 20}, **timing)
        run(config, out, execution=Execution(progress=False, log=lambda *a: None))
        return [{k: v for k, v in r.items() if k != "wall_time_s"}
                for r in sorted(read_records(out / "episodes.jsonl"), key=episode_key)], config

    late, config = records(tmp_path / "late", latency=1, transition="skip")
    assert json.loads((tmp_path / "late" / "run.json").read_text())["latency"] == 1
    assert all(r["latency"] == 1 and r["transition"] == "skip" for r in late)
    prompt, config0 = records(tmp_path / "prompt")
    assert "latency" not in prompt[0] and config.settings_hash() != config0.settings_hash()
    assert [r["path"] for r in late] != [r["path"] for r in prompt]
    monkeypatch.setattr(workers, "EPISODE_SLOTS", 1)
    assert records(tmp_path / "one-at-a-time", latency=1, transition="skip")[0] == late
    assert "--latency 1 --transition skip" in config.to_command()
