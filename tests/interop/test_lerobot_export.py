"""dsd-bench demos as LeRobotDataset v3 (dsd_bench.interop.lerobot_export): written by lerobot's own writer in the
lerobot environment, loaded back with the real ``LeRobotDataset(repo_id, root=...)`` from disk, the actions equal to
the Minari copy bit for bit and the DSD feature equal to dsd_bench.actions' conversion.

The tests that run lerobot need its environment (``bash .ci/lerobot-venv .venv-lerobot``, or
``$DSD_BENCH_LEROBOT_PYTHON``); they skip without it, unless ``DSD_BENCH_LEROBOT_REQUIRED=1`` (``.ci/run`` sets it,
having built it) makes a missing one a failure. The error paths need no lerobot."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from dsd_bench.actions import ActionLayout, raw_to_dsd
from dsd_bench.cli import main
from dsd_bench.errors import MissingDependencyError, OutOfRangeError, UsageError
from dsd_bench.interop import lerobot_export as lx
from dsd_bench.interop.lerobot_export import LeRobotExportError, export_lerobot, lerobot_python

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def venv_python() -> Path:
    candidate = os.environ.get(lx.PYTHON_ENV) or str(ROOT / lx.DEFAULT_VENV / "bin" / "python")
    if not Path(candidate).is_file():
        reason = f"the lerobot environment is absent ({candidate}); build it with bash .ci/lerobot-venv .venv-lerobot"
        if os.environ.get("DSD_BENCH_LEROBOT_REQUIRED") == "1":
            pytest.fail(f"{reason}; DSD_BENCH_LEROBOT_REQUIRED=1 says this machine must have it")
        pytest.skip(reason)
    return Path(candidate)


@pytest.fixture(scope="module")
def lighttrack(tmp_path_factory) -> Path:
    """Two short LightTrack demos with 32x32 camera images (a Minari dataset)."""
    from dsd_bench.demos.lighttrack import generate_lighttrack_dataset

    return generate_lighttrack_dataset(tmp_path_factory.mktemp("minari"), n_speeds=2, reps=1, max_steps=40,
                                       image_size=32, progress=False)


def _minari_episodes(path: Path):
    return list(lx._minari(path).iterate_episodes())


def _read(python: Path, root: Path, repo_id: str, out: Path) -> tuple[dict, dict]:
    """What the real LeRobotDataset loads from ``root`` (lerobot_writer.py read, in the lerobot environment)."""
    subprocess.run([str(python), str(lx.WRITER), "read", str(root), repo_id, str(out), "--videos"], check=True)
    with np.load(out) as arrays:
        return {k: arrays[k] for k in arrays.files}, json.loads(out.with_suffix(".json").read_text())


def test_lerobot_loads_the_minari_actions_bit_for_bit(venv_python, lighttrack, tmp_path):
    result = export_lerobot(lighttrack, tmp_path / "lerobot", fps=20, python=venv_python, videos=True)
    assert (result.root, result.repo_id, result.fps, result.verified) == (
        tmp_path / "lerobot" / lighttrack.name, f"dsd-bench/{lighttrack.name}", 20, True)
    cols, info = _read(venv_python, result.root, result.repo_id, tmp_path / "read.npz")
    episodes = _minari_episodes(lighttrack)
    actions = np.concatenate([ep.actions for ep in episodes])
    assert cols["action"].dtype == actions.dtype == np.float64
    assert cols["action"].tobytes() == actions.tobytes()   # bit for bit
    layout = ActionLayout()
    assert cols["dsd.action"].tobytes() == raw_to_dsd(actions, layout).tobytes()
    states = np.concatenate([ep.observations["state"][:-1] for ep in episodes])
    assert cols["observation.state"].tobytes() == states.tobytes()
    assert list(cols["task"]) == [ep.observations["instruction"][0] for ep in episodes for _ in ep.actions]
    assert list(cols["episode_index"]) == [i for i, ep in enumerate(episodes) for _ in ep.actions]
    assert (info["fps"], info["codebase_version"], info["total_episodes"]) == (20, "v3.0", len(episodes))
    assert info["total_frames"] == info["len"] == len(actions) == result.frames
    dsd = info["features"]["dsd.action"]
    assert dsd["layout"] == layout.to_dict() and dsd["names"] == list(layout.dsd_names)
    assert info["features"]["action"]["names"] == list(layout.raw_names)
    # the camera as video (lossy: AV1 of JPEG-decoded 32x32 frames), as ds[i] decodes it, one frame per step
    video = cols["video:observation.images.image"]
    images = np.concatenate([ep.observations["image"][:-1] for ep in episodes])
    assert info["features"]["observation.images.image"]["dtype"] == "video" and video.shape == images.shape
    assert np.abs(video.astype(int) - images.astype(int)).mean() < 12


def test_cli_demos_format_lerobot_writes_each_part_at_its_control_rate(venv_python, tmp_path, capsys):
    out = tmp_path / "demos"
    assert main(["demos", "--suite", "bridge", "--episodes", "1", "--out", str(out), "--quiet", "--format",
                 "lerobot", "--lerobot-python", str(venv_python)]) == 0
    printed = capsys.readouterr().out
    assert f"lerobot: {out / 'lerobot' / 'bridge-v0'} (repo id dsd-bench/bridge-v0" in printed
    assert "at 5 fps" in printed and "bit for bit" in printed
    cols, info = _read(venv_python, out / "lerobot" / "bridge-v0", "dsd-bench/bridge-v0", tmp_path / "b.npz")
    actions = np.concatenate([ep.actions for ep in _minari_episodes(out / "bridge-v0")])
    assert info["fps"] == 5 and cols["action"].tobytes() == actions.tobytes()
    assert "observation.objects" in info["features"] and info["video_keys"] == []
    # without cameras ds[i] (what training code reads) works: lerobot's transform makes torch.tensor of the stored
    # float64 list, the float32 rounding of the Minari actions; the parquet keeps all 64 bits
    code = ("import json, sys; from lerobot.datasets.lerobot_dataset import LeRobotDataset\n"
            "ds = LeRobotDataset(sys.argv[1], root=sys.argv[2])\n"
            "print(json.dumps([[str(ds[i]['action'].dtype), ds[i]['action'].tolist(), ds[i]['task']] "
            "for i in range(len(ds))]))")
    proc = subprocess.run([str(venv_python), "-c", code, "dsd-bench/bridge-v0", str(out / "lerobot" / "bridge-v0")],
                          check=True, capture_output=True, text=True)
    items = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {dtype for dtype, _, _ in items} == {"torch.float32"}
    assert np.array_equal(np.array([a for _, a, _ in items], np.float32), actions.astype(np.float32))
    assert [task for _, _, task in items] == list(cols["task"])


# --- error paths (no lerobot needed) ----------------------------------------------------------------------------

def test_a_missing_environment_says_how_to_build_it(tmp_path, monkeypatch):
    monkeypatch.delenv(lx.PYTHON_ENV, raising=False)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MissingDependencyError, match=r"the default names \.venv-lerobot/bin/python.*bash "
                                                     r"\.ci/lerobot-venv \.venv-lerobot"):
        lerobot_python()
    monkeypatch.setenv(lx.PYTHON_ENV, str(tmp_path / "nowhere" / "python"))
    with pytest.raises(MissingDependencyError, match=r"\$DSD_BENCH_LEROBOT_PYTHON names .*nowhere/python"):
        lerobot_python()
    with pytest.raises(MissingDependencyError, match=r"python= names .*other/python, expected its Python there"):
        lerobot_python(tmp_path / "other" / "python")
    assert lerobot_python(sys.executable) == Path(sys.executable).absolute()


@pytest.mark.parametrize("fps", [0, 12.5, True, -3])
def test_fps_must_be_a_whole_positive_number(lighttrack, tmp_path, fps):
    with pytest.raises(OutOfRangeError, match=rf"fps: .*expected an integer >= 1 .*received {fps!r}"):
        export_lerobot(lighttrack, tmp_path, fps=fps, python=sys.executable)


def test_the_source_must_be_a_minari_dataset(tmp_path):
    with pytest.raises(UsageError, match=r"expected a Minari dataset directory written by dsd-bench demos"):
        export_lerobot(tmp_path, tmp_path / "out", fps=20, python=sys.executable)


def test_an_existing_dataset_is_replaced_only_with_overwrite(lighttrack, tmp_path):
    (tmp_path / lighttrack.name).mkdir()
    with pytest.raises(UsageError, match=r"exists; expected a new directory \(pass overwrite=True"):
        export_lerobot(lighttrack, tmp_path, fps=20, python=sys.executable)


def test_a_failing_writer_is_one_line_naming_the_environment(lighttrack, tmp_path):
    """dsd-bench's own environment has no lerobot: the writer fails there, and the error says so."""
    with pytest.raises(LeRobotExportError, match=r"the lerobot environment \(.*\) failed to write .*"
                                                 r"No module named 'lerobot'"):
        export_lerobot(lighttrack, tmp_path, fps=20, python=sys.executable)


def _fake_writer(monkeypatch, change):
    """Replace the subprocess with one that 'reads back' the staged columns, changed by ``change``."""
    def run(python, args, what):
        stage, readback = Path(args[1]), Path(args[3])
        spec = json.loads((stage / "spec.json").read_text())
        cols = {}
        for ep in spec["episodes"]:
            with np.load(stage / ep["file"]) as arrays:
                for k in arrays.files:
                    cols.setdefault(k, []).append(arrays[k])
        cols = {k: np.concatenate(v) for k, v in cols.items()}
        info = {"fps": spec["fps"], "total_episodes": len(spec["episodes"]), "total_frames": len(cols["action"]),
                "video_keys": [k for k, f in spec["features"].items() if f["dtype"] == "video"]}
        change(cols, info)
        np.savez(readback, **cols)
        readback.with_suffix(".json").write_text(json.dumps(info))
    monkeypatch.setattr(lx, "_run", run)


def test_actions_that_come_back_changed_are_refused(lighttrack, tmp_path, monkeypatch):
    def nudge(cols, info):
        cols["action"] = cols["action"].astype(np.float32)
    _fake_writer(monkeypatch, nudge)
    with pytest.raises(LeRobotExportError, match=r"action: lerobot read back float32\[\d+, 7\] that differs from "
                                                 r"the Minari copy's float64\[\d+, 7\] \(expected bit for bit\)"):
        export_lerobot(lighttrack, tmp_path, fps=20, python=sys.executable)
    _fake_writer(monkeypatch, lambda cols, info: None)
    assert export_lerobot(lighttrack, tmp_path, fps=20, python=sys.executable, overwrite=True).verified


def test_a_video_missing_frames_is_refused(lighttrack, tmp_path, monkeypatch):
    def drop(cols, info):
        cols["video:observation.images.image"] = cols.pop("observation.images.image")[1:]
    _fake_writer(monkeypatch, drop)
    with pytest.raises(LeRobotExportError, match=r"observation\.images\.image: lerobot's video holds \d+ frames, "
                                                 r"expected \d+"):
        export_lerobot(lighttrack, tmp_path, fps=20, python=sys.executable, videos=True)


def test_actions_that_do_not_fit_the_layout_are_refused():
    episode = SimpleNamespace(actions=np.zeros((3, 5)), observations={}, rewards=[0, 0, 0],
                              terminations=[False] * 3, truncations=[False] * 3)
    with pytest.raises(LeRobotExportError, match=r"do not convert to DSD under the dataset's layout \{'arms': 1"):
        lx._columns(episode, ActionLayout())


def test_cli_checks_the_environment_before_generating(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(lx.PYTHON_ENV, raising=False)
    out = tmp_path / "demos"
    assert main(["demos", "--suite", "bridge", "--episodes", "1", "--out", str(out), "--format", "lerobot",
                 "--lerobot-python", str(tmp_path / "none" / "python")]) != 0
    assert "bash .ci/lerobot-venv .venv-lerobot" in capsys.readouterr().err and not (out / "bridge-v0").exists()
    with pytest.raises(SystemExit):
        main(["demos", "--format", "parquet", "--out", str(out)])


def test_cli_refuses_lerobot_with_a_mixture(tmp_path, capsys):
    assert main(["demos", "--mixture", "oxe5", "--out", str(tmp_path), "--format", "lerobot"]) != 0
    assert "--format lerobot: not with --mixture (use --suite oxe5" in capsys.readouterr().err
