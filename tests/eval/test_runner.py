"""The run harness: determinism across worker counts, resume after a crash, config checks."""

import json

import numpy as np
import pytest

from dsd_bench.errors import UnknownNameError
from dsd_bench.eval import runner
from dsd_bench.eval.records import RecordError, read_records
from dsd_bench.eval.runner import RunConfigError, episode_seeds, run

FAST = dict(max_steps=12, progress=False)


def comparable(records):
    return sorted((r["task_id"], r["episode"], r["seed"], r["success"], r["steps"], r["termination"], r["dtw"])
                  for r in records)


def test_episode_seeds_are_deterministic_and_distinct():
    a = episode_seeds(0, 0, 20)
    assert a == episode_seeds(0, 0, 20) and len(set(a)) == 20
    assert a[:5] == episode_seeds(0, 0, 5)  # more episodes extend, never reshuffle
    assert a != episode_seeds(1, 0, 20) and a != episode_seeds(0, 1, 20)
    expected = [int(s) for s in np.random.SeedSequence([0, 0]).generate_state(3)]
    assert episode_seeds(0, 0, 3) == expected


def test_one_and_two_workers_give_identical_results(tmp_path):
    one = run("lighttrack", "scripted", episodes=3, out=tmp_path / "w1", workers=1, **FAST)
    two = run("lighttrack", "scripted", episodes=3, out=tmp_path / "w2", workers=2, **FAST)
    r1, r2 = read_records(tmp_path / "w1/episodes.jsonl"), read_records(tmp_path / "w2/episodes.jsonl")
    assert len(r1) == 3 and comparable(r1) == comparable(r2)
    assert [r["path"] for r in sorted(r1, key=runner.episode_key)] == [r["path"] for r in sorted(r2, key=runner.episode_key)]
    assert one["overall"] == two["overall"]


def test_resume_after_a_crash_loses_nothing_and_duplicates_nothing(tmp_path, monkeypatch):
    out = tmp_path / "run"
    reference = tmp_path / "ref"
    run("lighttrack", "random", episodes=4, out=reference, **FAST)
    calls = {"n": 0}
    real = runner.make_record

    def crash_after_two(**kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # simulated kill while the third episode finishes
        return real(**kw)

    monkeypatch.setattr(runner, "make_record", crash_after_two)
    with pytest.raises(KeyboardInterrupt):
        run("lighttrack", "random", episodes=4, out=out, **FAST)
    assert len(read_records(out / "episodes.jsonl")) == 2
    monkeypatch.setattr(runner, "make_record", real)
    with pytest.raises(RunConfigError, match="already holds 2 episodes; pass --resume"):
        run("lighttrack", "random", episodes=4, out=out, **FAST)
    run("lighttrack", "random", episodes=4, out=out, resume=True, **FAST)
    records = read_records(out / "episodes.jsonl")
    assert len(records) == 4 and len({runner.episode_key(r) for r in records}) == 4
    assert comparable(records) == comparable(read_records(reference / "episodes.jsonl"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["overall"]["n"] == 4 and summary["schema_version"] == 1


def test_resume_with_other_settings_is_refused(tmp_path):
    run("lighttrack", "random", episodes=1, out=tmp_path, **FAST)
    with pytest.raises(RunConfigError, match=r"--resume with different settings \['seed'\]"):
        run("lighttrack", "random", episodes=1, out=tmp_path, seed=5, resume=True, **FAST)


def test_corrupt_line_is_reported_with_its_number(tmp_path):
    run("lighttrack", "random", episodes=1, out=tmp_path, **FAST)
    with open(tmp_path / "episodes.jsonl", "a") as f:
        f.write('{"task_id": 0, "epi')
    with pytest.raises(RecordError, match=r"episodes.jsonl:2: not a valid JSON record"):
        run("lighttrack", "random", episodes=2, out=tmp_path, resume=True, **FAST)


def test_lighttrack_records_carry_dtw_score_and_path(tmp_path):
    run("lighttrack", "scripted", episodes=1, out=tmp_path, progress=False)
    (rec,) = read_records(tmp_path / "episodes.jsonl")
    assert rec["termination"] == "success" and rec["success"] is True
    assert 0 < rec["dtw"] < 0.02 and 50 < rec["score"] <= 100
    assert np.asarray(rec["path"]).shape == (rec["steps"] + 1, 2)


@pytest.mark.parametrize(
    "kwargs, err, match",
    [
        (dict(suite="libero-nowhere", policy="random"), UnknownNameError,
         r"suite: expected one of \[.*'lighttrack'.*received 'libero-nowhere'"),
        (dict(suite="lighttrack", policy="telepathy"), UnknownNameError,
         r"policy: expected one of \['scripted', 'random'\], a checkpoint directory, or 'module:factory'"),
        (dict(suite="lighttrack", policy="nosuchmodule:make"), UnknownNameError, r"cannot import 'make' from module"),
        (dict(suite="lighttrack", policy="random", episodes=0), RunConfigError, r"expected >= 1, received episodes=0"),
        (dict(suite="lighttrack", policy="random", codec="DSD-ZIP"), UnknownNameError,
         r"codec: expected one of \['BIN', 'DSD-BIN', .*received 'DSD-ZIP'"),
    ],
)
def test_bad_arguments(tmp_path, kwargs, err, match):
    with pytest.raises(err, match=match):
        run(out=tmp_path, **FAST, **kwargs)
