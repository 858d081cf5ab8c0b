"""The half of ``dsd-bench demos --format lerobot`` that runs inside the lerobot environment (``.venv-lerobot``).

:mod:`dsd_bench.interop.lerobot_export` reads a Minari dataset in dsd-bench's own environment, stages its frames as
one ``.npz`` per episode plus a ``spec.json`` (repo id, root, fps, the LeRobot features, each episode's task), and
runs this file by path with the lerobot environment's Python. This file imports nothing of dsd-bench (that
environment has numpy 2 and no dsd-bench), only the standard library, numpy and lerobot, at call time:

* ``write STAGE [--readback OUT.npz]``: writes the dataset with lerobot's own writer
  (``LeRobotDataset.create``, ``add_frame``, ``save_episode``, ``finalize``), then optionally reads it back as
  ``read`` does, in the same process;
* ``read ROOT REPO_ID OUT.npz [--videos]``: loads the dataset with ``LeRobotDataset(repo_id, root=ROOT)`` from disk
  (no hub) and writes every non-video column as lerobot loaded it (``hf_dataset`` as arrow: the stored dtype),
  the task of every frame, and, with ``--videos``, each camera's frames as ``ds[i]`` decodes them (lerobot's
  video decoder, torchcodec) back to uint8; ``OUT.json`` beside it holds the metadata lerobot loaded (fps,
  features, counts, codebase version).

>>> import subprocess, sys
>>> subprocess.run([sys.executable, __file__, "read"], capture_output=True, text=True).returncode
2
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def write(stage: Path) -> tuple[Path, str]:
    """Write the staged episodes of ``stage`` (its ``spec.json``) with lerobot's writer; returns ``(root, repo_id)``."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    spec = json.loads((stage / "spec.json").read_text())
    features = {k: {**f, "shape": tuple(f["shape"])} for k, f in spec["features"].items()}
    ds = LeRobotDataset.create(spec["repo_id"], fps=spec["fps"], features=features, root=spec["root"],
                               robot_type=spec["robot_type"], use_videos=True, vcodec=spec["vcodec"])
    for episode in spec["episodes"]:
        with np.load(stage / episode["file"]) as arrays:
            columns = {k: arrays[k] for k in arrays.files}
        for t in range(len(columns["action"])):
            ds.add_frame({**{k: v[t] for k, v in columns.items()}, "task": episode["task"]})
        ds.save_episode()
    ds.finalize()
    return Path(spec["root"]), spec["repo_id"]


def _column(column) -> np.ndarray:
    """A pyarrow column as numpy, a fixed-size list column as ``(n, size)``."""
    import pyarrow as pa

    column = column.combine_chunks()
    if pa.types.is_fixed_size_list(column.type):
        return column.flatten().to_numpy(zero_copy_only=False).reshape(len(column), column.type.list_size)
    return column.to_numpy(zero_copy_only=False)


def read(root: Path, repo_id: str, out: Path, *, videos: bool = False) -> dict:
    """Load ``root`` with ``LeRobotDataset`` and write its columns to ``out`` (npz) and its metadata beside it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(repo_id, root=root)
    meta = ds.meta
    table = ds.hf_dataset.with_format("arrow")[:]   # the stored dtypes (the numpy and torch formats give float32)
    arrays = {k: _column(table.column(k)) for k in table.column_names}
    tasks = list(meta.tasks.sort_values("task_index").index)
    arrays["task"] = np.asarray([tasks[i] for i in arrays["task_index"].reshape(-1)])
    if videos and meta.video_keys:   # ds[i] decodes each camera's frame at the frame's timestamp (torchcodec)
        items = [ds[i] for i in range(len(ds))]
        for key in meta.video_keys:   # (C, H, W) floats in [0, 1] -> (H, W, C) uint8, as the Minari copy stores them
            frames = np.stack([item[key].numpy() for item in items])
            arrays[f"video:{key}"] = np.rint(frames.transpose(0, 2, 3, 1) * 255).astype(np.uint8)
    np.savez(out, **arrays)
    info = {"fps": meta.fps, "features": meta.features, "total_episodes": meta.total_episodes,
            "total_frames": meta.total_frames, "video_keys": list(meta.video_keys), "tasks": tasks,
            "codebase_version": meta.info["codebase_version"], "len": len(ds), "root": str(ds.root),
            "repo_id": ds.repo_id}
    out.with_suffix(".json").write_text(json.dumps(info, indent=1, default=str))
    return info


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="lerobot_writer.py", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    w = sub.add_parser("write", help="write the staged episodes of STAGE with lerobot's writer")
    w.add_argument("stage", type=Path)
    w.add_argument("--readback", type=Path, default=None, help="then read the dataset back into this npz")
    r = sub.add_parser("read", help="load a LeRobot dataset from disk and write its columns to an npz")
    for name, kind in (("root", Path), ("repo_id", str), ("out", Path)):
        r.add_argument(name, type=kind)
    for p in (w, r):
        p.add_argument("--videos", action="store_true", help="also decode the camera frames")
    args = parser.parse_args(argv)
    if args.command == "write":
        root, repo_id = write(args.stage)
        if args.readback is not None:
            read(root, repo_id, args.readback, videos=args.videos)
    else:
        read(args.root, args.repo_id, args.out, videos=args.videos)
    return 0


if __name__ == "__main__":
    sys.exit(main())
