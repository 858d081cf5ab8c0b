"""The run harness: determinism across worker counts, resume after a crash, config checks."""

import json

import numpy as np
import pytest

from dsd_bench.errors import UnknownNameError
from dsd_bench.harness import runner
from dsd_bench.harness.config import Execution, RunConfig
from dsd_bench.harness.records import RecordError, read_records
from dsd_bench.harness.runner import RunConfigError, episode_seeds, run

STEPS = {"max_steps": 12}
QUIET = Execution(progress=False)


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
    one = run(RunConfig("lighttrack", "scripted", episodes=3, env_options=STEPS), tmp_path / "w1",
              execution=Execution(progress=False, workers=1))
    two = run(RunConfig("lighttrack", "scripted", episodes=3, env_options=STEPS), tmp_path / "w2",
              execution=Execution(progress=False, workers=2))
    r1, r2 = read_records(tmp_path / "w1/episodes.jsonl"), read_records(tmp_path / "w2/episodes.jsonl")
    assert len(r1) == 3 and comparable(r1) == comparable(r2)
    assert [r["path"] for r in sorted(r1, key=runner.episode_key)] == [r["path"] for r in sorted(r2, key=runner.episode_key)]
    assert one["overall"] == two["overall"]


def test_resume_after_a_crash_loses_nothing_and_duplicates_nothing(tmp_path, monkeypatch):
    out = tmp_path / "run"
    reference = tmp_path / "ref"
    run(RunConfig("lighttrack", "random", episodes=4, env_options=STEPS), reference, execution=QUIET)
    calls = {"n": 0}
    real = runner.make_record

    def crash_after_two(**kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # simulated kill while the third episode finishes
        return real(**kw)

    monkeypatch.setattr(runner, "make_record", crash_after_two)
    with pytest.raises(KeyboardInterrupt):
        run(RunConfig("lighttrack", "random", episodes=4, env_options=STEPS), out, execution=QUIET)
    assert len(read_records(out / "episodes.jsonl")) == 2
    monkeypatch.setattr(runner, "make_record", real)
    with pytest.raises(RunConfigError, match="already holds 2 episodes; pass --resume"):
        run(RunConfig("lighttrack", "random", episodes=4, env_options=STEPS), out, execution=QUIET)
    run(RunConfig("lighttrack", "random", episodes=4, env_options=STEPS), out, resume=True, execution=QUIET)
    records = read_records(out / "episodes.jsonl")
    assert len(records) == 4 and len({runner.episode_key(r) for r in records}) == 4
    assert comparable(records) == comparable(read_records(reference / "episodes.jsonl"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["overall"]["n"] == 4 and summary["schema_version"] == 1


def test_an_interrupt_wrapped_by_a_compiled_extension_stops_the_run_as_ctrl_c_does(tmp_path, monkeypatch):
    out = tmp_path / "run"
    calls = {"n": 0}
    real = runner.make_record

    def numba_wrapped_interrupt_at_three(**kw):
        calls["n"] += 1
        if calls["n"] == 3:
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt as interrupt:
                raise SystemError("returned a result with an exception set") from interrupt
        return real(**kw)

    monkeypatch.setattr(runner, "make_record", numba_wrapped_interrupt_at_three)
    with pytest.raises(KeyboardInterrupt) as stopped:
        run(RunConfig("lighttrack", "random", episodes=4, env_options=STEPS), out, execution=QUIET)
    assert isinstance(stopped.value.__cause__, SystemError)
    assert len(read_records(out / "episodes.jsonl")) == 2
    monkeypatch.setattr(runner, "make_record", real)
    run(RunConfig("lighttrack", "random", episodes=4, env_options=STEPS), out, resume=True, execution=QUIET)
    assert len({runner.episode_key(r) for r in read_records(out / "episodes.jsonl")}) == 4


def test_resume_with_other_settings_is_refused(tmp_path):
    run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path, execution=QUIET)
    with pytest.raises(RunConfigError, match=r"--resume with different settings \['seed'\]"):
        run(RunConfig("lighttrack", "random", episodes=1, seed=5, env_options=STEPS), tmp_path, resume=True,
            execution=QUIET)


def test_corrupt_line_is_reported_with_its_number(tmp_path):
    run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path, execution=QUIET)
    with open(tmp_path / "episodes.jsonl", "a") as f:
        f.write('{"task_id": 0, "epi\n')   # a whole line (it ends) that is not JSON: damage, not a kill
    with pytest.raises(RecordError, match=r"episodes.jsonl:2: not a valid JSON record"):
        run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path, resume=True, execution=QUIET)


def test_lighttrack_records_carry_dtw_score_and_path(tmp_path):
    run(RunConfig("lighttrack", "scripted", episodes=1), tmp_path, execution=QUIET)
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
        run(RunConfig(**kwargs, env_options=STEPS), tmp_path, execution=QUIET)


# --- decoding is a recorded setting -------------------------------------------------------------------------

class _DecodingPolicy:
    """A stand-in token policy that takes decode=/temperature= and stands still."""

    def __init__(self, decode="argmax", temperature=1.0):
        self.decode, self.temperature = decode, temperature

    def reset(self, task):
        self.dim = task.action_dim

    def act(self, observation):
        return np.zeros((4, self.dim))


def _decoding_factory(suite, codec, decode="argmax", temperature=1.0):
    return _DecodingPolicy(decode, temperature)


def _plain_factory(suite, codec):
    return _DecodingPolicy.__new__(_DecodingPolicy)  # no decode attribute: decodes no tokens as far as we know


@pytest.fixture
def factories(monkeypatch):
    import sys
    import types

    mod = types.ModuleType("decoding_factories")
    mod.decoding, mod.plain = _decoding_factory, _plain_factory
    monkeypatch.setitem(sys.modules, "decoding_factories", mod)
    return "decoding_factories:decoding", "decoding_factories:plain"


def test_decoding_is_recorded_in_run_json_summary_and_every_record(tmp_path, factories):
    config = RunConfig("lighttrack", factories[0], episodes=2, decode="sample", temperature=0.5, env_options=STEPS)
    summary = run(config, tmp_path, execution=QUIET)
    assert summary["decode"] == "sample" and summary["temperature"] == 0.5
    assert json.loads((tmp_path / "run.json").read_text())["decode"] == "sample"
    records = read_records(tmp_path / "episodes.jsonl")
    assert len(records) == 2 and all(r["decode"] == "sample" and r["temperature"] == 0.5 for r in records)
    assert all(e["decode"] == "sample" for e in summary["episodes"])


def test_policies_that_decode_no_tokens_record_n_a(tmp_path, factories):
    summary = run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path / "r", execution=QUIET)
    assert summary["decode"] == "n/a" and summary["temperature"] is None
    assert read_records(tmp_path / "r/episodes.jsonl")[0]["decode"] == "n/a"
    # an old factory without decode parameters keeps working at the default decoding
    plain = run(RunConfig("lighttrack", factories[1], episodes=1, env_options=STEPS), tmp_path / "p", execution=QUIET)
    assert plain["decode"] == "n/a"


@pytest.mark.parametrize("policy", ["random", "scripted"])
def test_scripted_and_random_refuse_a_decoding(tmp_path, policy):
    from dsd_bench.tokenizers.decoding import DecodingError

    with pytest.raises(DecodingError, match=rf"decode: policy '{policy}' emits actions, not tokens, so "
                                            r"decode='median' \(temperature=1.0\) does not apply"):
        run(RunConfig("lighttrack", policy, episodes=1, decode="median", env_options=STEPS), tmp_path, execution=QUIET)
    assert not (tmp_path / "run.json").exists()   # refused before anything was written
    with pytest.raises(DecodingError, match=r"so decode='sample' \(temperature=2.0\) does not apply"):
        run(RunConfig("lighttrack", policy, episodes=1, decode="sample", temperature=2.0, env_options=STEPS),
            tmp_path / "t", execution=QUIET)
    with pytest.raises(DecodingError, match=r"temperature: argmax does not depend on it, expected 1.0, received 2.0"):
        run(RunConfig("lighttrack", policy, episodes=1, temperature=2.0, env_options=STEPS), tmp_path / "a",
            execution=QUIET)


def test_factory_without_decode_parameters_refuses_a_decoding(tmp_path, factories):
    from dsd_bench.tokenizers.decoding import DecodingError

    with pytest.raises(DecodingError, match=r"plain\(\) takes no decode= parameter, so \{'decode': 'sample'\}"):
        run(RunConfig("lighttrack", factories[1], episodes=1, decode="sample", env_options=STEPS), tmp_path,
            execution=QUIET)


def test_unknown_decoding_is_refused_before_anything_runs(tmp_path):
    with pytest.raises(UnknownNameError, match=r"decode: expected one of \('argmax', 'median', 'expectation', "
                                               r"'sample'\), received 'greedy'"):
        run(RunConfig("lighttrack", "random", episodes=1, decode="greedy", env_options=STEPS), tmp_path,
            execution=QUIET)
    assert not (tmp_path / "run.json").exists()


def test_resume_with_another_decoding_is_refused(tmp_path, factories):
    run(RunConfig("lighttrack", factories[0], episodes=1, decode="sample", env_options=STEPS), tmp_path,
        execution=QUIET)
    with pytest.raises(RunConfigError, match=r"--resume with different settings \['decode'\]"):
        run(RunConfig("lighttrack", factories[0], episodes=1, decode="median", env_options=STEPS), tmp_path,
            resume=True, execution=QUIET)
    with pytest.raises(RunConfigError, match=r"--resume with different settings \['temperature'\]"):
        run(RunConfig("lighttrack", factories[0], episodes=1, decode="sample", temperature=0.7, env_options=STEPS),
            tmp_path, resume=True, execution=QUIET)
    # nothing left to run: the summary still says how the records were decoded
    again = run(RunConfig("lighttrack", factories[0], episodes=1, decode="sample", env_options=STEPS), tmp_path,
                resume=True, execution=QUIET)
    assert again["decode"] == "sample"


def test_resume_of_a_run_from_before_decoding_was_recorded_is_argmax(tmp_path, factories):
    run(RunConfig("lighttrack", factories[0], episodes=1, env_options=STEPS), tmp_path, execution=QUIET)
    cfg = json.loads((tmp_path / "run.json").read_text())
    del cfg["decode"], cfg["temperature"]
    (rec,) = read_records(tmp_path / "episodes.jsonl")
    del rec["decode"], rec["temperature"]
    (tmp_path / "episodes.jsonl").write_text(json.dumps(rec) + "\n")
    for old in (cfg, {**cfg, "decode": "argmax"}):
        (tmp_path / "run.json").write_text(json.dumps(old))
        with pytest.raises(RunConfigError, match=r"different settings \['decode'\]"):
            run(RunConfig("lighttrack", factories[0], episodes=1, decode="sample", env_options=STEPS), tmp_path,
                resume=True, execution=QUIET)
    (tmp_path / "run.json").write_text(json.dumps(cfg))
    # records without a decoding: the summary asks the policy
    assert run(RunConfig("lighttrack", factories[0], episodes=1, env_options=STEPS), tmp_path, resume=True,
               execution=QUIET)["decode"] == "argmax"


def test_cli_run_decode_flags(tmp_path, capsys):
    from dsd_bench.cli import build_parser

    args = build_parser().parse_args(["run", "--suite", "lighttrack", "--policy", "random", "--out", str(tmp_path),
                                      "--episodes", "1", "--max-steps", "5", "--quiet"])
    assert args.decode == "argmax" and args.temperature == 1.0
    assert args.func(args) == 0
    assert json.loads((tmp_path / "summary.json").read_text())["decode"] == "n/a"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run", "--suite", "lighttrack", "--policy", "random", "--decode", "mode"])
    assert "invalid choice: 'mode'" in capsys.readouterr().err


def test_lighttrack_records_and_summary_carry_first_lap_dtw(tmp_path):
    from dsd_bench.harness.summary import format_overall
    from dsd_bench.metrics.path import score

    summary = run(RunConfig("lighttrack", "scripted", episodes=2), tmp_path / "coverage", execution=QUIET)
    records = read_records(tmp_path / "coverage/episodes.jsonl")
    d_demo = runner.get_suite("lighttrack").make_scorer(0).d_demo
    for rec in records:
        assert rec["termination"] == "success" and rec["termination_rule"] == "coverage"
        # one clean lap: its first lap is (nearly) all of it; the lap-length cut may clip a pixel at the end
        assert 0 < rec["first_lap_dtw"] < 0.02 and rec["first_lap_dtw"] == pytest.approx(rec["dtw"], rel=0.05)
        assert rec["first_lap_score"] == pytest.approx(score(rec["first_lap_dtw"], d_demo))
    for block in (summary["overall"], summary["tasks"][0]):
        assert block["n_first_lap_dtw"] == 2
        assert block["first_lap_dtw_mean"] == pytest.approx(np.mean([r["first_lap_dtw"] for r in records]))
        assert block["first_lap_dtw_best"] == min(r["first_lap_dtw"] for r in records)
        assert block["first_lap_score_mean"] == pytest.approx(np.mean([r["first_lap_score"] for r in records]))
    on_disk = json.loads((tmp_path / "coverage/summary.json").read_text())
    assert on_disk["overall"]["first_lap_dtw_mean"] == summary["overall"]["first_lap_dtw_mean"]
    assert all("first_lap_dtw" in e and e["termination_rule"] == "coverage" for e in on_disk["episodes"])
    assert f"first lap {100 * summary['overall']['first_lap_dtw_mean']:.3f}" in format_overall(summary)

    paper = run(RunConfig("lighttrack", "scripted", episodes=2, env_options={"termination": "paper"}),
                tmp_path / "paper", execution=QUIET)
    assert paper["env_overrides"] == {"termination": "paper"}
    assert json.loads((tmp_path / "paper/run.json").read_text())["env_overrides"] == {"termination": "paper"}
    assert [e["termination_rule"] for e in paper["episodes"]] == ["paper", "paper"]
    assert all(e["success"] and e["first_lap_dtw"] is not None for e in paper["episodes"])


def test_lighttrack_scorer_first_lap_cuts_extra_laps_in_the_episode_pixels(tmp_path):
    run(RunConfig("lighttrack", "scripted", episodes=1), tmp_path, execution=QUIET)
    (rec,) = read_records(tmp_path / "episodes.jsonl")
    scorer = runner.get_suite("lighttrack").make_scorer(0)
    ppm = scorer.pixels_per_metre
    lap = np.asarray(rec["path"])
    twice = np.concatenate([lap, lap[1:]])
    one = scorer({"marker_path_pixels": lap, "pixels_per_metre": ppm})
    two = scorer({"marker_path_pixels": twice, "pixels_per_metre": ppm, "termination_rule": "coverage"})
    assert two["dtw"] > 5 * one["dtw"] and two["score"] < one["score"]  # the second lap spoils the full-path DTW
    assert two["first_lap_dtw"] == one["first_lap_dtw"] and two["first_lap_score"] == one["first_lap_score"]
    assert one["termination_rule"] is None and two["termination_rule"] == "coverage"
    # the same episode at half the image size (64 x 64): radii and lap length scale with pixels_per_metre
    half = scorer({"marker_path_pixels": twice / 2, "pixels_per_metre": ppm / 2})
    assert half["first_lap_dtw"] == pytest.approx(one["first_lap_dtw"], rel=1e-9)
    # a path that never returns is cut at one reference lap of arc length
    t = np.linspace(0, 4 * np.pi, 400)
    spiral = 64 + np.stack([(5 + 4 * t) * np.cos(t), (5 + 4 * t) * np.sin(t)], axis=1)
    cut = scorer.first_lap({"marker_path_pixels": spiral, "pixels_per_metre": ppm})
    assert np.sqrt((np.diff(cut, axis=0) ** 2).sum(axis=1)).sum() == pytest.approx(scorer.lap_length_px)
    assert 150 < scorer.lap_length_px < 250  # the triangle's ~0.75 m perimeter at ~252 px/m (128 x 128)
    # an arm that never moves has no shape: no DTW, no score
    still = scorer({"marker_path_pixels": np.full((5, 2), 64.0), "pixels_per_metre": ppm})
    assert still["dtw"] is None and still["first_lap_dtw"] is None and still["first_lap_score"] == 0.0


# --- reliability (issue 22): records belong to one run, failed runs leave nothing, kills are resumable ---------

def _strip_hashes(path):
    """Make a run's records look like they were written before records carried their settings hash."""
    recs = [json.loads(line) for line in path.read_text().splitlines()]
    path.write_text("".join(json.dumps({k: v for k, v in r.items() if k != "settings_hash"}) + "\n" for r in recs))


def test_every_record_carries_the_settings_hash_of_run_json(tmp_path):
    from dsd_bench.harness.records import settings_hash

    summary = run(RunConfig("lighttrack", "random", episodes=2, env_options=STEPS), tmp_path, execution=QUIET)
    h = settings_hash(json.loads((tmp_path / "run.json").read_text()))
    assert {r["settings_hash"] for r in read_records(tmp_path / "episodes.jsonl")} == {h}
    assert summary["settings_hash"] == h and summary["settings"] == json.loads((tmp_path / "run.json").read_text())
    other = run(RunConfig("lighttrack", "random", episodes=2, seed=1, env_options=STEPS), tmp_path / "s1",
                execution=QUIET)
    assert other["settings_hash"] != h


def test_resume_without_run_json_refuses_another_policys_records(tmp_path):
    import shutil

    from dsd_bench.harness.records import RunMismatchError

    run(RunConfig("lighttrack", "scripted", episodes=2, env_options=STEPS), tmp_path / "scripted", execution=QUIET)
    copy = tmp_path / "copy"
    shutil.copytree(tmp_path / "scripted", copy)
    (copy / "run.json").unlink()
    before = (copy / "summary.json").read_text()
    with pytest.raises(RunMismatchError, match=r"episodes.jsonl:1: a record of another run: policy 'scripted', but "
                                               r"the run it is read into \(this run\) has 'random'.*--resume "
                                               r"continues only the run that wrote these records"):
        run(RunConfig("lighttrack", "random", episodes=2, env_options=STEPS), copy, resume=True, execution=QUIET)
    assert not (copy / "run.json").exists() and (copy / "summary.json").read_text() == before
    # the same policy with another seed: the settings hash differs
    with pytest.raises(RunMismatchError, match=r"episodes.jsonl:1: a record of another run: settings hash "
                                               r"'[0-9a-f]{16}', but the run it is read into \(this run\) has "
                                               r"'[0-9a-f]{16}' \(seed,"):
        run(RunConfig("lighttrack", "scripted", episodes=2, seed=3, env_options=STEPS), copy, resume=True,
            execution=QUIET)
    # records from before the hash: their suite, policy and episode keys
    _strip_hashes(copy / "episodes.jsonl")
    with pytest.raises(RunMismatchError, match=r"policy 'scripted', but the run it is read into \(this run\) has "
                                               r"'random'"):
        run(RunConfig("lighttrack", "random", episodes=2, env_options=STEPS), copy, resume=True, execution=QUIET)
    with pytest.raises(RunMismatchError, match=r"episodes.jsonl:1: episode \(task_id, episode, seed\) = \(0, 0, \d+\) "
                                               r"is not one of this run's episodes \(2 per task from run seed 3\)"):
        run(RunConfig("lighttrack", "scripted", episodes=2, seed=3, env_options=STEPS), copy, resume=True,
            execution=QUIET)
    recs = [json.loads(line) for line in (copy / "episodes.jsonl").read_text().splitlines()]
    (copy / "episodes.jsonl").write_text("".join(json.dumps({**r, "suite": "libero-spatial"}) + "\n" for r in recs))
    with pytest.raises(RunMismatchError, match=r"suite 'libero-spatial', but the run it is read into \(this run\) "
                                               r"has 'lighttrack'"):
        run(RunConfig("lighttrack", "scripted", episodes=2, env_options=STEPS), copy, resume=True, execution=QUIET)


def test_resume_accepts_records_from_before_the_hash_when_run_json_matches(tmp_path, monkeypatch):
    out = tmp_path / "run"
    real = runner.make_record
    calls = {"n": 0}

    def crash_after_two(**kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(**kw)

    monkeypatch.setattr(runner, "make_record", crash_after_two)
    with pytest.raises(KeyboardInterrupt):
        run(RunConfig("lighttrack", "random", episodes=4, env_options=STEPS), out, execution=QUIET)
    monkeypatch.setattr(runner, "make_record", real)
    _strip_hashes(out / "episodes.jsonl")   # an older dsd-bench wrote these two
    summary = run(RunConfig("lighttrack", "random", episodes=4, env_options=STEPS), out, resume=True, execution=QUIET)
    records = read_records(out / "episodes.jsonl")
    assert summary["overall"]["n"] == 4 and [("settings_hash" in r) for r in records] == [False, False, True, True]
    run(RunConfig("lighttrack", "random", episodes=4, env_options=STEPS), tmp_path / "ref", execution=QUIET)
    assert comparable(records) == comparable(read_records(tmp_path / "ref/episodes.jsonl"))


def test_a_wrongly_typed_field_is_named_and_nothing_is_appended(tmp_path):
    run(RunConfig("lighttrack", "random", episodes=2, env_options=STEPS), tmp_path, execution=QUIET)
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    bad = json.loads(lines[1])
    bad["task_id"] = "0"
    (tmp_path / "episodes.jsonl").write_text(lines[0] + "\n" + json.dumps(bad) + "\n")
    before = (tmp_path / "episodes.jsonl").read_text()
    with pytest.raises(RecordError, match=r"episodes.jsonl:2: field 'task_id': expected an integer >= 0, "
                                          r"received '0'"):
        run(RunConfig("lighttrack", "random", episodes=2, env_options=STEPS), tmp_path, resume=True, execution=QUIET)
    assert (tmp_path / "episodes.jsonl").read_text() == before


def test_a_repeated_episode_is_refused(tmp_path):
    run(RunConfig("lighttrack", "random", episodes=2, env_options=STEPS), tmp_path, execution=QUIET)
    first = (tmp_path / "episodes.jsonl").read_text().splitlines()[0]
    with open(tmp_path / "episodes.jsonl", "a") as f:
        f.write(first + "\n")
    with pytest.raises(RecordError, match=r"episodes.jsonl:3: episode \(task_id, episode, seed\) = \(0, 0, \d+\) is "
                                          r"already recorded at .*episodes.jsonl:1"):
        run(RunConfig("lighttrack", "random", episodes=2, env_options=STEPS), tmp_path, resume=True, execution=QUIET)


def test_resume_drops_a_truncated_last_line_says_so_and_replays_it(tmp_path):
    run(RunConfig("lighttrack", "random", episodes=3, env_options=STEPS), tmp_path / "ref", execution=QUIET)
    out = tmp_path / "run"
    run(RunConfig("lighttrack", "random", episodes=3, env_options=STEPS), out, execution=QUIET)
    data = (out / "episodes.jsonl").read_bytes()
    (out / "episodes.jsonl").write_bytes(data[:-40])   # killed while the third record was being written
    with pytest.raises(RecordError, match=r"episodes.jsonl:3: not a valid JSON record.*--resume drops it"):
        read_records(out / "episodes.jsonl")
    notices = []
    run(RunConfig("lighttrack", "random", episodes=3, env_options=STEPS), out, resume=True,
        execution=Execution(progress=False, log=notices.append))
    assert len(notices) == 1
    assert "episodes.jsonl:3: dropped a truncated last line (" in notices[0] and "\n" not in notices[0]
    replayed = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_records(out / "episodes.jsonl")]
    assert replayed == [{k: v for k, v in json.loads(line).items() if k != "wall_time_s"} for line in data.splitlines()]
    assert comparable(read_records(out / "episodes.jsonl")) == comparable(read_records(tmp_path / "ref/episodes.jsonl"))
    # a whole last record that only lacks its newline is kept, and the next one starts on its own line
    (out / "episodes.jsonl").write_bytes(b"\n".join(data.splitlines()[:2]))
    notices.clear()
    with pytest.raises(RunConfigError, match="already holds 2 episodes"):   # without --resume nothing changes
        run(RunConfig("lighttrack", "random", episodes=3, env_options=STEPS), out, execution=QUIET)
    run(RunConfig("lighttrack", "random", episodes=3, env_options=STEPS), out, resume=True,
        execution=Execution(progress=False, log=notices.append))
    assert notices == [] and comparable(read_records(out / "episodes.jsonl")) == comparable(
        read_records(tmp_path / "ref/episodes.jsonl"))


def test_a_failed_run_leaves_nothing_that_blocks_the_corrected_command(tmp_path):
    with pytest.raises(UnknownNameError, match="received 'scriptd'"):
        run(RunConfig("lighttrack", "scriptd", episodes=1, env_options=STEPS), tmp_path, execution=QUIET)
    assert not (tmp_path / "run.json").exists() and not (tmp_path / "episodes.jsonl").exists()
    assert run(RunConfig("lighttrack", "scripted", episodes=1, env_options=STEPS), tmp_path, resume=True,
               execution=QUIET)["overall"]["n"] == 1


def _six_dims(suite, codec):
    class SixDims:
        name = "six"

        def reset(self, task):
            pass

        def act(self, observation):
            return np.zeros((4, 6))

    return SixDims()


def test_a_chunk_of_the_wrong_width_names_the_policy_and_leaves_nothing(tmp_path, monkeypatch):
    import sys
    import types

    from dsd_bench.errors import ShapeError

    mod = types.ModuleType("six_dims")
    mod.make = _six_dims
    monkeypatch.setitem(sys.modules, "six_dims", mod)
    with pytest.raises(ShapeError, match=r"policy 'six_dims:make': act\(\) returned a chunk of shape \(4, 6\); "
                                         r"expected \(k, 7\) with k >= 1 \(or \(7,\)\)"):
        run(RunConfig("lighttrack", "six_dims:make", episodes=1, env_options=STEPS), tmp_path, execution=QUIET)
    assert not (tmp_path / "run.json").exists() and not (tmp_path / "episodes.jsonl").exists()


def test_out_naming_an_existing_file_is_refused(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(RunConfigError, match=r"--out '.*file': expected a directory \(new or a run's\), received an "
                                             "existing file"):
        run(RunConfig("lighttrack", "random", episodes=1, env_options=STEPS), tmp_path / "file", execution=QUIET)


def test_the_recorded_commit_is_the_code_loaded_not_a_later_head(monkeypatch):
    import subprocess

    from dsd_bench.harness import run_config

    loaded = run_config.git_commit()
    assert loaded is None or (len(loaded) == 40 and int(loaded, 16) >= 0)

    def later_head(*args, **kwargs):
        raise AssertionError("git_commit() asked git again; it must name the code this process loaded")

    monkeypatch.setattr(subprocess, "run", later_head)
    assert run_config.git_commit() == loaded
