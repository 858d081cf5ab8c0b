"""The suites' demo generators behind one signature, and ``dsd-bench demos --suite`` for suites without flags of
their own (bridge, oxe5): same request -> the same dataset, returned as it is; another -> refused unless
``--overwrite``; every error path."""

import json

import pytest

from dsd_bench.cli import main
from dsd_bench.demos.lighttrack import DatasetExistsError
from dsd_bench.demos.suite_demos import libero_demos, mixture_demos
from dsd_bench.errors import OutOfRangeError
from dsd_bench.suites.suite import get_suite


def test_demos_of_bridge_through_the_cli_and_again(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["demos", "--suite", "bridge", "--episodes", "2", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert f"dataset: {out}" in printed and "bridge-v0: content sha256: " in printed
    assert json.loads((out / "mixture.json").read_text())["datasets"] == ["bridge"]
    stamp = (out / "bridge-v0" / "generation.json").stat().st_mtime_ns
    assert main(["demos", "--suite", "bridge", "--episodes", "2", "--out", str(out), "--quiet"]) == 0
    assert (out / "bridge-v0" / "generation.json").stat().st_mtime_ns == stamp   # found, not generated again
    assert main(["demos", "--suite", "bridge", "--episodes", "3", "--out", str(out), "--quiet"]) == 2
    assert "bridge-v0: exists; pass overwrite=True (--overwrite) to replace it" in capsys.readouterr().err
    assert main(["demos", "--suite", "bridge", "--episodes", "3", "--out", str(out), "--quiet", "--overwrite"]) == 0
    assert json.loads((out / "bridge-v0" / "generation.json").read_text())["tried"] == 3


def test_libero_demos_come_from_the_training_states_and_are_found_again(tmp_path):
    path = get_suite("libero-goal").make_demos(tmp_path, episodes=1, progress=False)
    gen = json.loads((path / "generation.json").read_text())
    assert (gen["split"], gen["successes_per_task"], gen["kept"]) == ("train", 1, 10)
    assert libero_demos(tmp_path, suite="goal", episodes=1, progress=False) == path
    with pytest.raises(DatasetExistsError, match=r"libero-goal-scripted-v0: exists; pass overwrite=True"):
        libero_demos(tmp_path, suite="goal", episodes=2, progress=False)


def test_demo_generator_errors(tmp_path, capsys):
    with pytest.raises(OutOfRangeError, match=r"image_size: the oxe5 mixture stores no images; expected None, "
                                              r"received 64"):
        mixture_demos(tmp_path, image_size=64)
    assert main(["demos", "--suite", "libero-real-goal", "--out", str(tmp_path / "r")]) == 2
    assert "error: suite 'libero-real-goal' has no demo generator" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["demos", "--suite", "nope", "--out", str(tmp_path / "n")])
    assert "argument --suite: unknown suite 'nope': expected one of [" in capsys.readouterr().err
