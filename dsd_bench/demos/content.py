"""What a demo dataset holds, as one SHA-256, and the action grid the demo generators snap to.

**Action grid** (:data:`ACTION_GRID`, recorded as ``action_grid`` in every generated
dataset's ``generation.json``): the demo generators round each scripted action to
whole multiples of 1e-9 (m, rad; the gripper's +-1 stays +-1) before the env executes
and the dataset stores it - far above floating-point noise (a 1e-18 difference in
an expert's arithmetic no longer reaches the env, unless it straddles a grid point)
and far below anything the env resolves. Only the demo generators snap; a policy
evaluated by the harness (``dsd-bench run``, the scripted one included) is executed
as it commands.

**Content hash** (:func:`content_hash`, :func:`dataset_content_hash`): a SHA-256 over
a dataset's episodes in their order - per episode its actions, every non-image
observation (sorted by key), rewards, terminations and truncations, each as name,
little-endian dtype, shape and bytes - and over its ``generation.json`` (sorted-key
JSON). It does not read the HDF5 files' bytes (they hold timestamps) and leaves out
camera images (uint8 ``(T, H, W, 3)``: they depend on the renderer and are JPEG-
encoded by Minari). Two machines that generate the same demos give the same hash;
a different hash means different demos (see ``tests/demos/test_content_hash.py``).
:func:`record_content` writes it into the dataset's ``dataset_statistics.json``
block (``"content"``), with the BLAS, numpy and MuJoCo that made it.

>>> import numpy as np
>>> quantize_action([0.0123456789012, -1.0, 1e-12]).tolist()
[0.012345679, -1.0, 0.0]
>>> episode = {"actions": np.zeros((2, 7)), "observations": {"state": np.zeros((3, 7), np.float32)}}
>>> len(content_hash([episode], {"suite": "x"}))
64
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, ShapeError

__all__ = ["ACTION_GRID", "quantize_action", "content_hash", "dataset_content_hash", "record_content",
           "recorded_content", "COVERS"]

#: Demo actions are whole multiples of this (m, rad, and the gripper command).
ACTION_GRID = 1e-9
#: What :func:`content_hash` covers (recorded beside the hash).
COVERS = ("actions, non-image observations, rewards, terminations and truncations of every episode in order, "
          "and generation.json; not camera images")
_EPISODE_KEYS = ("actions", "rewards", "terminations", "truncations")


def quantize_action(action, grid: float | None = ACTION_GRID) -> np.ndarray:
    """``action`` rounded to whole multiples of ``grid`` (``None``: returned as float64, unrounded).

    The rounding is ``round(a / grid) * grid`` computed as ``round(a * n) / n`` with
    ``n = 1 / grid`` a whole number, so the result is the float nearest ``k / n`` (and
    ``-0.0`` becomes ``0.0``): the same bits wherever ``a`` lies within a grid cell.

    >>> quantize_action([0.1 + 2e-17, 0.1 - 2e-17]).tolist()
    [0.1, 0.1]
    """
    a = np.asarray(action, float)
    if grid is None:
        return a
    steps = _steps(grid)
    return np.round(a * steps) / steps + 0.0


def _steps(grid) -> float:
    if isinstance(grid, bool) or not isinstance(grid, (int, float)):
        raise ArgumentTypeError(f"action_grid: expected a float such as 1e-9 or None, received {type(grid).__name__}")
    steps = round(1.0 / grid) if grid > 0 else 0
    if not 0 < grid <= 1 or abs(steps * grid - 1.0) > 1e-12:
        raise OutOfRangeError(f"action_grid: expected 1 / n for a whole n >= 1 (e.g. 1e-9), received {grid!r}")
    return float(steps)


def _update_array(h, name: str, array) -> None:
    a = np.asarray(array)
    if a.dtype.kind in "USO":  # text (the instruction): its characters, JSON-encoded
        h.update(f"{name}:text:{json.dumps([str(x) for x in a.ravel()])};".encode())
        return
    a = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))
    h.update(f"{name}:{a.dtype.str}:{list(a.shape)}:".encode())
    h.update(a.tobytes())


def _is_image(array) -> bool:
    a = np.asarray(array)
    return a.dtype == np.uint8 and a.ndim == 4


def content_hash(episodes, metadata: dict | None) -> str:
    """SHA-256 (hex) of ``episodes`` (mappings with ``actions``, ``observations`` (a dict), and optionally
    ``rewards``, ``terminations``, ``truncations``) and ``metadata`` (JSON-serializable), in canonical order."""
    h = hashlib.sha256(b"dsd-bench demo content v1;")
    h.update(json.dumps(metadata or {}, sort_keys=True, separators=(",", ":")).encode())
    for i, ep in enumerate(episodes):
        if "actions" not in ep or not isinstance(ep.get("observations"), dict):
            raise ShapeError(f"episode {i}: expected a mapping with 'actions' and an 'observations' dict, "
                             f"received keys {sorted(ep)}")
        h.update(f";episode {i};".encode())
        for key in _EPISODE_KEYS:
            if key in ep:
                _update_array(h, key, ep[key])
        for key in sorted(ep["observations"]):
            value = ep["observations"][key]
            if not _is_image(value):
                _update_array(h, f"observations/{key}", value)
    return h.hexdigest()


def _generation(path: Path) -> dict:
    file = path / "generation.json"
    return json.loads(file.read_text()) if file.exists() else {}


def _minari_episodes(path: Path):
    import minari

    from dsd_bench.demos.lighttrack import _minari_root

    with _minari_root(path.parent):
        ds = minari.load_dataset(path.name)
    for ep in ds.iterate_episodes():
        yield {"actions": ep.actions, "observations": dict(ep.observations), "rewards": ep.rewards,
               "terminations": ep.terminations, "truncations": ep.truncations}


def dataset_content_hash(path) -> str:
    """:func:`content_hash` of the Minari dataset in directory ``path`` (read back, with its ``generation.json``).

    >>> import tempfile
    >>> from dsd_bench.demos.lighttrack import generate_lighttrack_dataset
    >>> with tempfile.TemporaryDirectory() as out:
    ...     path = generate_lighttrack_dataset(out, n_speeds=1, reps=1, max_steps=4, progress=False)
    ...     dataset_content_hash(path) == recorded_content(path)["sha256"]
    True
    """
    path = Path(path)
    if not (path / "data").is_dir():
        raise ArgumentTypeError(f"path: expected a Minari dataset directory (with data/), received {str(path)!r}")
    return content_hash(_minari_episodes(path), _generation(path))


def _made_with() -> dict:
    """numpy, MuJoCo and the BLAS libraries (with their kernel architecture) that made a dataset."""
    from dsd_bench.provenance import blas_libraries, package_versions

    versions = package_versions()
    return {"numpy": versions["numpy"], "mujoco": versions["mujoco"], "blas": blas_libraries()}


def record_content(path, name: str) -> str:
    """Hash the dataset in ``path`` and write ``{"sha256", "covers", "action_grid", "made_with"}`` as ``"content"``
    into block ``name`` of its ``dataset_statistics.json``; returns the hash."""
    from dsd_bench._io import write_json_atomic

    path = Path(path)
    digest = dataset_content_hash(path)
    file = path / "dataset_statistics.json"
    data = json.loads(file.read_text())
    data[name]["content"] = {"sha256": digest, "covers": COVERS, "action_grid": _generation(path).get("action_grid"),
                             "made_with": _made_with()}
    write_json_atomic(file, data)
    return digest


def recorded_content(path) -> dict:
    """The ``"content"`` record of a generated dataset directory (``{}`` for one written before hashes)."""
    file = Path(path) / "dataset_statistics.json"
    blocks = json.loads(file.read_text()) if file.exists() else {}
    return next((b["content"] for b in blocks.values() if isinstance(b, dict) and "content" in b), {})
