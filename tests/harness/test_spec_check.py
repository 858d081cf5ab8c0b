"""Declared action conventions before the first episode: refused, converted or ignored, as the flags say."""

import json
import sys
import types

import numpy as np
import pytest

from dsd_bench.actions.spec import CONVERTIBLE, ActionConversion, ActionSpec
from dsd_bench.errors import ArgumentTypeError
from dsd_bench.experts.lighttrack import LightTrackScriptedPolicy
from dsd_bench.harness.config import Execution, RunConfig
from dsd_bench.harness.records import read_records
from dsd_bench.harness.runner import run
from dsd_bench.harness.spec_check import ActionSpecError, ConvertedPolicy, check_action_spec, declared_spec
from dsd_bench.suites.suite import get_suite

STEPS = {"max_steps": 12}
QUIET = Execution(progress=False)
LIGHTTRACK = get_suite("lighttrack")


class Declared(LightTrackScriptedPolicy):
    """The scripted expert emitting its actions in the (convertible) conventions ``action_spec`` declares."""

    def __init__(self, action_spec):
        super().__init__()
        self.action_spec = action_spec
        convertible = ActionSpec(**{k: v for k, v in action_spec.declared().items() if k in CONVERTIBLE})
        self._to_mine = ActionConversion(LIGHTTRACK.action_spec, convertible.filled(LIGHTTRACK.action_spec))

    def act(self, observation):
        return self._to_mine(super().act(observation))


SPECS = {"flipped": ActionSpec(gripper=(1.0, -1.0)), "rotvec": ActionSpec(rotation="rotvec", gripper=(1.0, 0.0)),
         "tcp": ActionSpec(frame="tcp"), "absolute": ActionSpec(mode="absolute"), "slow": ActionSpec(control_hz=5),
         "cm": ActionSpec(position_unit="cm"), "agrees": LIGHTTRACK.action_spec,
         "mixed": ActionSpec(gripper=(1.0, -1.0), frame="tcp")}


@pytest.fixture(autouse=True)
def policies(monkeypatch):
    mod = types.ModuleType("declared_policies")
    for name, spec in SPECS.items():
        setattr(mod, name, lambda suite, codec, spec=spec: Declared(spec))
    monkeypatch.setitem(sys.modules, mod.__name__, mod)


def comparable(out):
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "policy", "settings_hash")}
            for r in read_records(out / "episodes.jsonl")]


@pytest.mark.parametrize("name, field", [("tcp", "frame"), ("absolute", "mode"), ("slow", "control_hz"),
                                         ("cm", "position_unit"), ("flipped", "gripper"), ("rotvec", "rotation")])
def test_each_mismatch_is_refused_in_one_line_naming_the_field_and_nothing_is_written(tmp_path, name, field):
    with pytest.raises(ActionSpecError, match=rf"^action spec: policy 'declared_policies:{name}' declares {field}="
                                              rf"[^\n]*for suite 'lighttrack'; [^\n]*--ignore-spec[^\n]*$"):
        run(RunConfig("lighttrack", f"declared_policies:{name}", episodes=1, env_options=STEPS), tmp_path / name,
            execution=QUIET)
    assert not (tmp_path / name).exists() or list((tmp_path / name).iterdir()) == []


def test_a_chunk_longer_than_the_suites_limit_is_refused_and_a_shorter_one_plays():
    import dataclasses

    limited = dataclasses.replace(LIGHTTRACK, action_spec=dataclasses.replace(LIGHTTRACK.action_spec, chunk=10))
    with pytest.raises(ActionSpecError, match=r"declares chunk=20 \(suite: 10\) for suite 'lighttrack'; chunk cannot "
                                              r"be converted"):
        check_action_spec(limited, Declared(ActionSpec(chunk=20)), label="vla")
    assert check_action_spec(limited, Declared(ActionSpec(chunk=5)), label="vla").outcome == "match"
    assert check_action_spec(limited, Declared(ActionSpec(chunk=20)), ignore=True).outcome == "ignored"


def test_a_convertible_mismatch_says_so_and_a_fixed_one_says_it_cannot_be_converted(tmp_path):
    with pytest.raises(ActionSpecError, match=r"rotation='rotvec' \(suite: 'rpy'\), gripper=\(1.0, 0.0\) \(suite: "
                                              r"\(-1.0, 1.0\)\) for suite 'lighttrack'; convertible: pass "
                                              r"--convert-actions to convert them, or --ignore-spec"):
        run(RunConfig("lighttrack", "declared_policies:rotvec", episodes=1, env_options=STEPS), tmp_path / "a",
            execution=QUIET)
    with pytest.raises(ActionSpecError, match=r"control_hz cannot be converted: fix the policy or its declaration, "
                                              r"or pass --ignore-spec"):
        run(RunConfig("lighttrack", "declared_policies:slow", episodes=1, env_options=STEPS), tmp_path / "b",
            execution=QUIET)
    with pytest.raises(ActionSpecError, match=r"--convert-actions: none of these can be converted"):
        run(RunConfig("lighttrack", "declared_policies:slow", episodes=1, env_options=STEPS, convert_actions=True),
            tmp_path / "c", execution=QUIET)
    with pytest.raises(ActionSpecError, match=r"frame cannot be converted"):   # converting the gripper is not enough
        run(RunConfig("lighttrack", "declared_policies:mixed", episodes=1, env_options=STEPS, convert_actions=True),
            tmp_path / "d", execution=QUIET)


def test_a_converted_gripper_sign_plays_exactly_the_suites_own_actions_and_is_recorded(tmp_path):
    scripted = run(RunConfig("lighttrack", "scripted", episodes=2, env_options=STEPS), tmp_path / "s", execution=QUIET)
    config = RunConfig("lighttrack", "declared_policies:flipped", episodes=2, env_options=STEPS, convert_actions=True)
    summary = run(config, tmp_path / "c", execution=QUIET)
    assert comparable(tmp_path / "c") == comparable(tmp_path / "s")   # -g back to g: bit for bit
    assert json.loads((tmp_path / "c/run.json").read_text())["convert_actions"] is True
    assert "convert_actions" not in json.loads((tmp_path / "s/run.json").read_text())
    assert summary["settings_hash"] != scripted["settings_hash"] and "--convert-actions" in summary["command"]
    block = summary["action_spec"]
    assert block["outcome"] == "converted" and block["policy"]["gripper"] == [1.0, -1.0]
    assert block["mismatches"] == [{"field": "gripper", "policy": [1.0, -1.0], "suite": [-1.0, 1.0],
                                    "convertible": True}]
    assert scripted["action_spec"]["outcome"] == "not declared" and scripted["action_spec"]["policy"] is None
    assert scripted["action_spec"]["suite"] == LIGHTTRACK.action_spec.to_dict()


def test_converted_rotation_vectors_and_units_play_the_same_episodes_and_ignored_units_do_not(tmp_path):
    run(RunConfig("lighttrack", "scripted", episodes=1, env_options=STEPS), tmp_path / "s", execution=QUIET)
    for name in ("rotvec", "cm"):
        run(RunConfig("lighttrack", f"declared_policies:{name}", episodes=1, env_options=STEPS, convert_actions=True),
            tmp_path / name, execution=QUIET)
    ignored = run(RunConfig("lighttrack", "declared_policies:cm", episodes=1, env_options=STEPS, ignore_spec=True),
                  tmp_path / "i", execution=QUIET)
    (s,), (rotvec,), (cm,), (i,) = (read_records(tmp_path / n / "episodes.jsonl") for n in ("s", "rotvec", "cm", "i"))
    for converted in (rotvec, cm):
        assert converted["steps"] == s["steps"] and converted["dtw"] == pytest.approx(s["dtw"], abs=1e-9)
    assert i["dtw"] != pytest.approx(s["dtw"], abs=1e-4)   # centimetres read as metres: clipped, another path
    assert ignored["action_spec"]["outcome"] == "ignored"
    assert json.loads((tmp_path / "i/run.json").read_text())["ignore_spec"] is True


def test_ignore_spec_plays_a_mismatch_that_cannot_be_converted_and_both_flags_convert_the_rest(tmp_path):
    summary = run(RunConfig("lighttrack", "declared_policies:tcp", episodes=1, env_options=STEPS, ignore_spec=True),
                  tmp_path / "t", execution=QUIET)
    assert summary["action_spec"]["outcome"] == "ignored" and summary["overall"]["n"] == 1
    both = run(RunConfig("lighttrack", "declared_policies:mixed", episodes=1, env_options=STEPS, convert_actions=True,
                         ignore_spec=True), tmp_path / "m", execution=QUIET)
    assert both["action_spec"]["outcome"] == "converted, rest ignored"


def test_a_flag_with_nothing_to_do_is_refused(tmp_path):
    with pytest.raises(ActionSpecError, match=r"^--convert-actions: policy 'scripted' declares no action spec, so "
                                              r"there is nothing to convert; drop --convert-actions$"):
        run(RunConfig("lighttrack", "scripted", episodes=1, env_options=STEPS, convert_actions=True), tmp_path / "a",
            execution=QUIET)
    with pytest.raises(ActionSpecError, match=r"^--ignore-spec: policy 'declared_policies:agrees' declares the "
                                              r"suite's action conventions, so there is nothing to ignore"):
        run(RunConfig("lighttrack", "declared_policies:agrees", episodes=1, env_options=STEPS, ignore_spec=True),
            tmp_path / "b", execution=QUIET)
    with pytest.raises(ActionSpecError, match=r"--ignore-spec: --convert-actions converts all of these, so there is "
                                              r"nothing left to ignore"):
        run(RunConfig("lighttrack", "declared_policies:flipped", episodes=1, env_options=STEPS, convert_actions=True,
                      ignore_spec=True), tmp_path / "c", execution=QUIET)
    agrees = run(RunConfig("lighttrack", "declared_policies:agrees", episodes=1, env_options=STEPS), tmp_path / "d",
                 execution=QUIET)
    assert agrees["action_spec"]["outcome"] == "match" and agrees["action_spec"]["mismatches"] == []


def test_the_flags_are_settings_that_round_trip_and_must_be_booleans():
    config = RunConfig("lighttrack", "x:y", convert_actions=True, ignore_spec=True)
    assert RunConfig.from_dict(config.to_dict()) == config
    assert config.to_command().endswith("--convert-actions --ignore-spec")
    with pytest.raises(ArgumentTypeError, match=r"^convert_actions: expected True or False, received 'yes'$"):
        RunConfig("lighttrack", "scripted", convert_actions="yes")


def test_cli_refuses_a_mismatch_in_one_error_line_and_converts_with_the_flag(tmp_path, capsys):
    from dsd_bench.cli import main

    argv = ["run", "--suite", "lighttrack", "--policy", "declared_policies:flipped", "--episodes", "1",
            "--max-steps", "5", "--quiet", "--out"]
    assert main(argv + [str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: action spec: policy 'declared_policies:flipped' declares "
                                               "gripper=(1.0, -1.0)")
    assert main(argv + [str(tmp_path / "b"), "--convert-actions"]) == 0
    assert json.loads((tmp_path / "b/summary.json").read_text())["action_spec"]["outcome"] == "converted"


def test_a_declaration_as_a_dict_is_read_and_anything_else_is_refused():
    assert declared_spec(type("P", (), {"action_spec": {"gripper": [1, -1]}})()) == ActionSpec(gripper=(1.0, -1.0))
    with pytest.raises(ArgumentTypeError, match=r"^policy 'odd': action_spec: expected an ActionSpec, its dict or "
                                                r"None, received str$"):
        check_action_spec(LIGHTTRACK, type("P", (), {"action_spec": "rpy"})(), label="odd")


def test_a_converted_policy_decodes_tokens_first_and_converts_each_batched_chunk():
    class Tokens:
        outputs = "tokens"
        name = "tok"

        def reset(self, task):
            pass

        def act(self, observation):
            return np.array([3])

        def act_batch(self, observations, rngs=None):
            return [np.array([[0.0] * 6 + [1.0]]) for _ in observations]

    class Codec:
        def decode(self, tokens, dataset=None):
            return np.full((1, 1, 7), float(tokens[0, 0]) / 3)

    wrapped = ConvertedPolicy(Tokens(), ActionConversion(ActionSpec(gripper=(1.0, -1.0)), LIGHTTRACK.action_spec),
                              Codec())
    assert wrapped.act(None)[0].tolist() == [1.0] * 6 + [-1.0] and wrapped.name == "tok" and wrapped.outputs == "actions"
    assert [c[0, 6] for c in wrapped.act_batch([None, None])] == [-1.0, -1.0]
    assert not hasattr(ConvertedPolicy(object(), None), "act_batch")
