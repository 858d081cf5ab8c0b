"""dsd-bench demos as a LeRobotDataset v3, written by lerobot's own writer (``dsd-bench demos --format lerobot``).

lerobot (0.4.4, the newest pip offers on Python 3.11) cannot live in dsd-bench's environment: it needs numpy 2
(dsd-bench pins numpy < 2 for robosuite) and a torchvision, and PyPI's torchvision builds are CUDA builds that do
not import beside the CPU torch dsd-bench uses. So it runs in an environment of its own, ``.venv-lerobot``
(``bash .ci/lerobot-venv .venv-lerobot``; ``requirements/lock-lerobot-py311.txt``: torch 2.14.1 and torchvision
0.29.1, lerobot installed without its ``torch<2.11`` pin). :func:`export_lerobot` reads the Minari dataset here,
stages its frames, and runs :mod:`dsd_bench.interop.lerobot_writer` there by subprocess; the Python it uses is
``python=``, else ``$DSD_BENCH_LEROBOT_PYTHON``, else ``.venv-lerobot/bin/python`` in the current directory.

What goes where, per step ``t`` of each episode (Minari keeps ``T + 1`` observations; the last has no action):

* ``action``: the stored action, dtype and bits unchanged, its names from the dataset's action layout;
* ``dsd.action``: :func:`dsd_bench.actions.raw_to_dsd` of it under that layout (float64), the feature's
  ``names`` the DSD channels and its ``layout`` the layout (``ActionLayout.to_dict``): it does not start with
  ``action``, so lerobot's policies keep ``action`` as their output unless told otherwise;
* ``observation.state`` (and any other 1-D numeric observation as ``observation.<key>``);
* ``observation.images.<key>``: each camera as video (lerobot's encoder, AV1 by default) where the demos
  have images;
* ``next.reward``, ``next.done``; the task is the episode's instruction; fps is the suite's control rate.

After writing, the environment reads the dataset back with ``LeRobotDataset(repo_id, root=...)`` and the
actions (raw and DSD) must equal the Minari copy's bit for bit, or :class:`LeRobotExportError` is raised.

>>> import tempfile
>>> from dsd_bench.demos.suite_demos import lighttrack_demos
>>> out = Path(tempfile.mkdtemp())
>>> path = lighttrack_demos(out, episodes=1, progress=False)
>>> sorted(lerobot_features(path))
['action', 'dsd.action', 'next.done', 'next.reward', 'observation.state']
>>> try:
...     result = export_lerobot(path, out / "lerobot", fps=20)   # needs .venv-lerobot
... except MissingDependencyError:
...     result = None
>>> result is None or (result.episodes, result.fps, result.verified) == (1, 20, True)
True
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsd_bench.errors import DSDBenchError, MissingDependencyError, OutOfRangeError, UsageError

__all__ = ["export_lerobot", "lerobot_features", "lerobot_python", "recorded_control_hz", "LeRobotExport", "LeRobotExportError",
           "PYTHON_ENV", "DEFAULT_VENV", "WRITER", "BUILD_HINT"]

PYTHON_ENV = "DSD_BENCH_LEROBOT_PYTHON"
DEFAULT_VENV = Path(".venv-lerobot")
WRITER = Path(__file__).with_name("lerobot_writer.py")
BUILD_HINT = "build it with: bash .ci/lerobot-venv .venv-lerobot (README, 'LeRobot datasets')"
DSD_KEY = "dsd.action"
IMAGE_PREFIX = "observation.images."


class LeRobotExportError(DSDBenchError, RuntimeError):
    """The lerobot environment failed to write or read the dataset, or what it read differs from the Minari copy."""


@dataclass(frozen=True)
class LeRobotExport:
    """Where :func:`export_lerobot` wrote a dataset and what lerobot read back."""

    root: Path
    repo_id: str
    fps: int
    episodes: int
    frames: int
    video_keys: tuple[str, ...]
    verified: bool


def lerobot_python(python=None) -> Path:
    """The lerobot environment's Python: ``python``, else ``$DSD_BENCH_LEROBOT_PYTHON``, else
    ``.venv-lerobot/bin/python``; a missing one raises :class:`MissingDependencyError` saying how to build it."""
    if python is not None:
        source, path = "python=", Path(python)
    elif os.environ.get(PYTHON_ENV):
        source, path = f"${PYTHON_ENV}", Path(os.environ[PYTHON_ENV])
    else:
        source, path = "the default", DEFAULT_VENV / "bin" / "python"
    if not path.is_file():
        raise MissingDependencyError(f"the LeRobot export needs the lerobot environment; {source} names {path}, "
                                     f"expected its Python there: {BUILD_HINT}")
    return path.absolute()


def _minari(path: Path):
    import minari

    from dsd_bench.demos.lighttrack import _minari_root

    if not (path / "data" / "metadata.json").is_file():
        raise UsageError(f"{path}: expected a Minari dataset directory written by dsd-bench demos "
                         "(with data/metadata.json)")
    with _minari_root(path.parent):
        return minari.load_dataset(path.name)


def recorded_control_hz(path) -> float | None:
    """The control rate a dataset records in its episodes' infos (the mixture parts' ``control_hz``), else None."""
    infos = next(iter(_minari(Path(path)).iterate_episodes())).infos
    return float(np.asarray(infos["control_hz"]).reshape(-1)[0]) if "control_hz" in infos else None


def _layout(path: Path):
    from dsd_bench.actions import ActionLayout

    stats_file = path / "dataset_statistics.json"
    stats = json.loads(stats_file.read_text()) if stats_file.is_file() else {}
    block = stats.get(path.name) or next(iter(stats.values()), {})
    return ActionLayout.from_dict(block["layout"]) if "layout" in block else ActionLayout()


def _columns(episode, layout) -> dict[str, np.ndarray]:
    """The LeRobot columns of one Minari episode (``T`` frames)."""
    from dsd_bench.actions import raw_to_dsd

    actions = np.asarray(episode.actions)
    n = len(actions)
    cols = {"action": actions}
    try:
        cols[DSD_KEY] = raw_to_dsd(actions.astype(np.float64), layout)
    except DSDBenchError as exc:
        raise LeRobotExportError(f"the actions do not convert to DSD under the dataset's layout "
                                 f"{layout.to_dict()}: {exc}") from None
    for key, value in episode.observations.items():
        if key == "instruction":
            continue
        value = np.asarray(value)[:n]
        if value.dtype == np.uint8 and value.ndim == 4:
            cols[IMAGE_PREFIX + key] = value
        elif value.ndim == 2 and np.issubdtype(value.dtype, np.number):
            cols[f"observation.{key}"] = value
    cols["next.reward"] = np.asarray(episode.rewards, np.float64).reshape(n, 1)
    done = np.zeros((n, 1), bool)
    done[-1] = bool(episode.terminations[-1] or episode.truncations[-1])
    cols["next.done"] = done
    return cols


def _features(cols: dict[str, np.ndarray], layout) -> dict:
    features = {}
    for key, value in cols.items():
        if key.startswith(IMAGE_PREFIX):
            features[key] = {"dtype": "video", "shape": list(value.shape[1:]), "names": ["height", "width", "channels"]}
            continue
        names = None
        if key == "action" and value.shape[1] == layout.raw_dim:
            names = list(layout.raw_names)
        features[key] = {"dtype": str(value.dtype), "shape": [value.shape[1]], "names": names}
    features[DSD_KEY].update(names=list(layout.dsd_names), layout=layout.to_dict())
    return features


def lerobot_features(path) -> dict:
    """The LeRobot features :func:`export_lerobot` writes for the Minari dataset at ``path`` (its first episode)."""
    path = Path(path)
    layout = _layout(path)
    return _features(_columns(next(iter(_minari(path).iterate_episodes())), layout), layout)


def _run(python: Path, args: list, what: str) -> None:
    proc = subprocess.run([str(python), str(WRITER), *map(str, args)], capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise LeRobotExportError(f"the lerobot environment ({python}) failed to {what}: {tail}")


def _check_equal(name: str, got: np.ndarray, expected: np.ndarray) -> None:
    if got.dtype != expected.dtype or got.shape != expected.shape or got.tobytes() != expected.tobytes():
        raise LeRobotExportError(f"{name}: lerobot read back {got.dtype}{list(got.shape)} that differs from the "
                                 f"Minari copy's {expected.dtype}{list(expected.shape)} (expected bit for bit)")


def export_lerobot(path, out, *, fps: int, repo_id: str | None = None, python=None, vcodec: str = "libsvtav1",
                   overwrite: bool = False, videos: bool = False) -> LeRobotExport:
    """Write the Minari dataset at ``path`` as LeRobotDataset v3 ``out/<dataset-id>`` (repo id
    ``dsd-bench/<dataset-id>`` unless given), at ``fps`` frames per second, through lerobot's writer in the
    lerobot environment (:func:`lerobot_python`); read it back there and check the actions bit for bit
    (``videos=True`` also decodes every camera frame and checks the counts)."""
    path = Path(path)
    if isinstance(fps, bool) or not float(fps).is_integer() or fps < 1:
        raise OutOfRangeError(f"fps: LeRobot stores a whole number of frames per second; expected an integer >= 1 "
                              f"(the suite's control rate), received {fps!r}")
    python = lerobot_python(python)
    source = _minari(path)
    root = Path(out) / path.name
    repo_id = repo_id or f"dsd-bench/{path.name}"
    if root.exists():
        if not overwrite:
            raise UsageError(f"{root} exists; expected a new directory (pass overwrite=True, --overwrite, to "
                             "replace it)")
        shutil.rmtree(root)
    root.parent.mkdir(parents=True, exist_ok=True)
    layout = _layout(path)
    expected: dict[str, list] = {}
    with tempfile.TemporaryDirectory(prefix="dsd-lerobot-") as stage_dir:
        stage = Path(stage_dir)
        episodes = []
        for i, episode in enumerate(source.iterate_episodes()):
            cols = _columns(episode, layout)
            np.savez(stage / f"episode_{i:06d}.npz", **cols)
            episodes.append({"file": f"episode_{i:06d}.npz", "task": str(episode.observations["instruction"][0])})
            for key, value in cols.items():
                expected.setdefault(key, []).append(value)
        if not episodes:
            raise UsageError(f"{path}: the dataset has no episodes; expected at least one")
        spec = {"repo_id": repo_id, "root": str(root.absolute()), "fps": int(fps), "vcodec": vcodec,
                "robot_type": source.spec.env_spec.id if source.spec.env_spec else None,
                "features": _features({k: v[0] for k, v in expected.items()}, layout), "episodes": episodes}
        (stage / "spec.json").write_text(json.dumps(spec))
        readback = stage / "readback.npz"
        _run(python, ["write", stage, "--readback", readback] + (["--videos"] if videos else []),
             f"write {root}")
        info = json.loads(readback.with_suffix(".json").read_text())
        with np.load(readback) as got:
            for key in ("action", DSD_KEY):
                _check_equal(key, got[key], np.concatenate(expected[key]))
            for key in info["video_keys"] if videos else ():
                if len(got[f"video:{key}"]) != info["total_frames"]:
                    raise LeRobotExportError(f"{key}: lerobot's video holds {len(got[f'video:{key}'])} frames, "
                                             f"expected {info['total_frames']}")
    return LeRobotExport(root, repo_id, info["fps"], info["total_episodes"], info["total_frames"],
                         tuple(info["video_keys"]), True)


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use dsd-bench demos --format lerobot, or dsd_bench.interop.lerobot_export.export_lerobot")
