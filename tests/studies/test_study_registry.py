"""Studies come from the ``dsd_bench.studies`` entry-point group: the built-ins as pyproject declares them, a study
registered in process becomes ``dsd-bench study NAME`` with flags from its config, and a broken plugin study
breaks only its own sub-command."""

import json
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import pytest

from dsd_bench.cli import main
from dsd_bench.errors import ArgumentTypeError, UnknownNameError
from dsd_bench.studies.config import StudyConfig
from dsd_bench.studies.registry import (BUILTIN_STUDIES, STUDY_GROUP, Study, get_study, register_study, study_names,
                                        study_origins)

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class CountStudyConfig(StudyConfig):
    """The options of a toy study that counts to a number."""

    NAME: ClassVar[str] = "count"
    DEFAULT_OUT: ClassVar[str] = "runs/count"
    upto: int = 3
    """the number to count to"""


def run_count(config, out, *, progress=True, command=None):
    doc = {"numbers": list(range(1, config.upto + 1)), "command": command, "config": config.to_command()}
    Path(out).mkdir(parents=True, exist_ok=True)
    (Path(out) / "study.json").write_text(json.dumps(doc))
    return doc


def render_count(doc):
    return " ".join(map(str, doc["numbers"]))


@pytest.fixture
def count_study():
    register_study("count", Study(CountStudyConfig, run_count, render_count))
    yield
    import dsd_bench.studies.registry as registry

    registry._REGISTRY.unregister("count")


def test_the_builtins_are_the_pyproject_entry_points():
    table = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"][STUDY_GROUP]
    assert table == BUILTIN_STUDIES and study_names()[:4] == ["lighttrack", "bridge-mix", "libero", "rl"]
    assert get_study("rl").config_class().NAME == "rl"


def test_a_study_registered_in_process_is_a_sub_command_with_its_own_flags(count_study, tmp_path, capsys):
    assert "count" in study_names() and study_origins()["count"] == "registered in process"
    assert main(["study", "count", "--upto", "4", "--out", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[-1] == "1 2 3 4"
    assert json.loads((tmp_path / "c" / "study.json").read_text())["config"] == "dsd-bench study count --upto 4"
    with pytest.raises(SystemExit, match="2"):   # a flag of the libero, robustness and latency studies: a usage exit
        main(["study", "count", "--states", "3"])
    assert ("error: --states is a flag of `dsd-bench study libero | robustness | latency`, not of `dsd-bench study "
            "count`") in capsys.readouterr().err


def test_a_broken_plugin_study_breaks_only_its_sub_command(tmp_path, monkeypatch, capsys):
    (tmp_path / "broken_study_mod.py").write_text("raise RuntimeError('the plugin failed to import')\n")
    info = tmp_path / "broken_study-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-study\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{STUDY_GROUP}]\nbroken = broken_study_mod:STUDY\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        assert main(["study", "broken"]) == 2
        assert "cannot be loaded: RuntimeError: the plugin failed to import" in capsys.readouterr().err
        from dsd_bench.cli import build_parser   # the other studies still parse

        assert build_parser().parse_args(["study", "libero", "--seeds", "2"]).seeds == 2
    finally:
        sys.modules.pop("broken_study_mod", None)


def test_errors_name_what_was_received():
    with pytest.raises(ArgumentTypeError, match=r"Study.run: expected a 'module:attr' import string or a callable, "
                                                r"received 3"):
        Study(CountStudyConfig, 3, render_count)
    with pytest.raises(ArgumentTypeError, match=r"study 'x': expected a dsd_bench.studies.registry.Study, "
                                                r"received dict"):
        register_study("x", {})
    with pytest.raises(UnknownNameError, match=r"study 'nosuch': expected one of \[.*'lighttrack'"):
        get_study("nosuch")
