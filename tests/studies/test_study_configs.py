"""The study sub-commands: every committed command line parses to the settings it ran with; the old call works."""

import json
import shlex
from pathlib import Path

import pytest

from dsd_bench.cli import build_parser
from dsd_bench.cli.study import config_of
from dsd_bench.errors import ArgumentTypeError
from dsd_bench.studies.bridge_mix import BridgeMixStudyConfig
from dsd_bench.studies.config import study_call
from dsd_bench.studies.latency import LatencyStudyConfig
from dsd_bench.studies.libero import LiberoStudyConfig
from dsd_bench.studies.lighttrack import LighttrackStudyConfig
from dsd_bench.studies.rl import RLStudyConfig
from dsd_bench.studies.robustness import RobustnessStudyConfig

ROOT = Path(__file__).resolve().parents[2]
SPATIAL = ("one suite (Spatial) of the default four, all four codecs, two training seeds, to fit the sessions; the "
           "rest is the same command without --suites and resumes from this one")
ROBUSTNESS = ("Spatial only; 4 fixed initial states per task instead of 10 (40 trials per arm and training seed, 120 "
              "over the LIBERO-style study's 3 seeds), to fit the 150-minute budget with both state inputs")
#: study folder -> (config, --out, --quiet) its recorded command means (what the one flat parser read)
COMMITTED = {
    "bridge_mix_study": (BridgeMixStudyConfig(codecs=("BIN", "DSD-BIN"), seeds=3), None, True),
    # grown from its seed-0 run by the bounds rival and seeds 1-2 (issue 31)
    "bridge_mix_study_v2": (BridgeMixStudyConfig(codecs=("BIN", "BIN[minmax]", "DSD-BIN"), seeds=3), None, True),
    "libero_study": (LiberoStudyConfig(), None, True),
    # issue 31's powered study, seed-major (run in a worktree, its --out written as the folder it is committed in)
    "libero_study_v3": (LiberoStudyConfig(codecs=("BIN", "BIN[minmax]", "DSD-BIN", "BEAST", "DSD-BEAST",
                                                  "DSD-BIN/w_min=1", "BEAST/degree=2", "DSD-BEAST[hold,fitdir]",
                                                  "DSD-BEAST[hold,fitdir]/degree=2"),
                                          seeds=3),
                        "leaderboard/libero_study_v3", True),
    # the four codecs of the study's default before BIN[minmax] joined it (issue 31), written out in its command
    "libero_study_spatial_seeds": (LiberoStudyConfig(suites=("spatial",), seeds=2, reduction=SPATIAL,
                                                     codecs=("BIN", "DSD-BIN", "BEAST", "DSD-BEAST")), None, True),
    "lighttrack_study": (LighttrackStudyConfig(codecs=("BIN", "DSD-BIN", "BEAST", "DSD-BEAST"), seeds=3), None,
                         True),
    "lighttrack_study_v2": (LighttrackStudyConfig(), "leaderboard/lighttrack_study_v2", False),
    "rl_study": (RLStudyConfig(), None, False),
    # issue 34: LightTrack policies trained here, Spatial seed 0 reused from the v3 study (its seed 1 trained here)
    "latency_study": (LatencyStudyConfig(checkpoints=("leaderboard/libero_study_v3",), analysis=True),
                      "leaderboard/latency_study", True),
    # issue 33: the v3 checkpoints' 3 seeds, both state inputs (run in a worktree with the repository's paths)
    "robustness_study": (RobustnessStudyConfig(suites=("spatial",), seeds=3, states=4, state_clips=("none", "range"),
                                               reduction=ROBUSTNESS),
                         "leaderboard/robustness_study", True),
}


def _parse(command: str):
    words = shlex.split(command)
    assert words[:2] == ["dsd-bench", "study"], command
    args = build_parser().parse_args(words[1:])
    return config_of(args), args.out, args.quiet


@pytest.mark.parametrize("folder", sorted(COMMITTED))
def test_each_committed_study_command_parses_to_its_settings(folder):
    command = json.loads((ROOT / "leaderboard" / folder / "study.json").read_text())["command"]
    assert _parse(command) == COMMITTED[folder]
    assert f"Command: `{command}`" in (ROOT / "leaderboard" / folder / "study.md").read_text()


def test_every_committed_study_has_a_case():
    assert {p.parent.name for p in (ROOT / "leaderboard").glob("*/study.json")} == set(COMMITTED)


def test_the_readme_plugin_command_parses():
    config, out, _ = _parse("dsd-bench study libero --suites goal --codecs BIN DSD-BIN BIN[minmax] DSD-BEAST --seeds 1 "
                            "--demos-per-task 2 --states 2 --steps 4 --config mlp --out runs/study-legendre")
    assert config == LiberoStudyConfig(suites=("goal",), codecs=("BIN", "DSD-BIN", "BIN[minmax]", "DSD-BEAST"),
                                       seeds=1, demos_per_task=2, states=2, steps=4)
    assert config.overrides() == {"steps": 4} and out == "runs/study-legendre"


@pytest.mark.parametrize("config", [LighttrackStudyConfig(codecs=["BIN", "DSD-BIN/pad=zero"], seeds=2, ceiling=False,
                                                          termination="coverage", eval_seed=3, reduction="a b"),
                                    BridgeMixStudyConfig(config="mlp", bridge_weight=0.25, configs=5),
                                    LiberoStudyConfig(suites=["goal"], image=True, decodings=["median"]),
                                    RLStudyConfig(seeds=1, jobs=1)])
def test_to_command_parses_back_to_the_same_config(config):
    assert _parse(config.to_command())[0] == config


def test_the_old_keyword_call_builds_the_config_with_a_warning():
    with pytest.warns(DeprecationWarning, match=r"run_study\(<options>...\) is deprecated and removed in dsd-bench "
                                                r"0\.2\.0; pass a LighttrackStudyConfig"):
        config, out = study_call(LighttrackStudyConfig, ["BIN"], (2, "o"), {"episodes": 4}, caller="run_study",
                                 positional=("codecs", "seeds", "out"), renames={"methods": "codecs"})
    assert config == LighttrackStudyConfig(codecs=("BIN",), seeds=2, episodes=4) and out == "o"
    new, out = study_call(LighttrackStudyConfig, config, (), {}, positional=(), renames={}, caller="run_study")
    assert new is config and out == "leaderboard/lighttrack_study_v2"


def test_bad_calls_name_what_was_received():
    with pytest.raises(ArgumentTypeError, match=r"run_study: expected \(LighttrackStudyConfig, out\), received also "
                                                r"2 positional and the keywords \['seeds'\]"):
        study_call(LighttrackStudyConfig, LighttrackStudyConfig(), ("a", "b"), {"seeds": 1}, positional=(),
                   renames={}, caller="run_study")
    with pytest.warns(DeprecationWarning), pytest.raises(ArgumentTypeError, match=r"unknown options \['bogus'\]; "
                                                                                  r"expected fields of RLStudyConfig"):
        study_call(RLStudyConfig, 2, (), {"bogus": 1}, positional=("seeds", "out"), renames={}, caller="run_rl_study")


@pytest.mark.parametrize("make, message", [
    (lambda: LighttrackStudyConfig(termination="x"), r"termination: expected one of \[.*received 'x'"),
    (lambda: LighttrackStudyConfig(eval_seed=-1), r"eval_seed: expected an integer >= 0, received -1"),
    (lambda: RLStudyConfig(jobs=0), r"jobs: expected an integer >= 1, received 0"),
    (lambda: BridgeMixStudyConfig(bridge_weight=1.0), r"bridge_weight: expected a fraction in \(0, 1\)")])
def test_configs_check_their_options(make, message):
    with pytest.raises(ValueError, match=message):
        make()
