"""Training samples of the reference VLA policy: observation + target action chunk per demo step.

**Samples.** Every timestep ``t`` of every demo gives one sample: the observation at
``t`` (image, state, instruction) and the next ``chunk_len`` (20) actions
``a[t : t + 20]``. Past a demo's end the chunk must be padded; how is a recorded
training choice (:data:`PAD_MODES`, ``dsd-bench train --pad``), the same for every codec:

* ``"mask"`` (the default): the padded steps repeat the last action and get **no
  loss** (:func:`token_validity` maps the per-step validity onto token positions),
  so the policy is never taught to stop;
* ``"last"``: the last action is repeated and trained on ("keep going");
* ``"zero"``: zero motion carrying the last gripper value, trained on ("stay put":
  the behaviour before protocol v2, which makes bin 0 of the DSD scale a learned
  "stop" label).

The codec is fitted on all training chunks (padding included) per dataset.

>>> import numpy as np
>>> a = np.arange(3 * 7, dtype=float).reshape(3, 7)
>>> chunk_targets(a, 4, pad="zero")[2].tolist()  # last step: a[2], then zero motion with the last gripper value
[[14.0, 15.0, 16.0, 17.0, 18.0, 19.0, 20.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 20.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 20.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 20.0]]
>>> chunk_targets(a, 4, pad="last")[2, :, 0].tolist()
[14.0, 14.0, 14.0, 14.0]
>>> step_validity(3, 4)[1:].astype(int).tolist()   # steps past the end of the 3-step demo are padding
[[1, 1, 0, 0], [1, 0, 0, 0]]
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dsd_bench.baselines.vla.policy import STATS_FILE
from dsd_bench.errors import DSDBenchError, ShapeError, UnknownNameError

if TYPE_CHECKING:
    from dsd_bench.baselines.vla.config import TrainConfig

__all__ = ["DATASET_NAME", "PAD_MODES", "DemosError", "chunk_targets", "step_validity", "token_validity", "Samples", "samples_from_episodes", "default_demos",
           "load_samples"]

DATASET_NAME = "lighttrack"
#: How chunks are padded past a demo's end; the first is the default.
PAD_MODES = ("mask", "last", "zero")


class DemosError(DSDBenchError, ValueError):
    """The demonstrations lack what the training config needs (e.g. images)."""


def chunk_targets(actions, chunk_len: int, pad: str = "mask") -> np.ndarray:
    """``(T, chunk_len, D)``: for every step ``t`` the actions ``t .. t + chunk_len - 1``, padded at the end
    by ``pad`` (:data:`PAD_MODES`): the last action repeated (``mask``, ``last``) or zero motion with the
    last gripper value, the last column (``zero``)."""
    a = np.asarray(actions, np.float64)
    if a.ndim != 2 or len(a) == 0:
        raise ShapeError(f"actions: expected a non-empty (T, D) array, received shape {a.shape}")
    if pad not in PAD_MODES:
        raise UnknownNameError(f"pad: expected one of {list(PAD_MODES)}, received {pad!r}")
    pad_rows = np.repeat(a[-1:], chunk_len - 1, axis=0)
    if pad == "zero":
        pad_rows[:, :-1] = 0.0
    padded = np.concatenate([a, pad_rows])
    idx = np.arange(len(a))[:, None] + np.arange(chunk_len)[None]
    return padded[idx]


def step_validity(n_steps: int, chunk_len: int) -> np.ndarray:
    """``(n_steps, chunk_len)`` bool: True where step ``k`` of the chunk starting at ``t`` is inside the demo."""
    return (np.arange(n_steps)[:, None] + np.arange(chunk_len)[None]) < n_steps


def token_validity(codec, valid) -> np.ndarray:
    """Per-token loss factors ``(..., L)`` in [0, 1] from per-step validity ``(..., T)`` of a chunk
    (:meth:`Codec.steps_to_tokens <dsd_bench.codecs.Codec.steps_to_tokens>`, so a plugin tokenizer's too).

    A token gets the validity of the steps it encodes: BIN tokens are per step
    (time-major), so a padded step's tokens get 0; a BEAST control point gets
    the basis-weighted mean of the validity of the steps it shapes (0 only when
    every such step is padding); FAST's DCT coefficients each depend on every step,
    so its tokens keep 1 (``mask`` then trains like ``last``).
    """
    v = np.asarray(valid, np.float64)
    if v.shape[-1] != codec.chunk_len:
        raise ShapeError(f"valid: expected (..., {codec.chunk_len}) step flags, received shape {v.shape}")
    return codec.steps_to_tokens(v)


@dataclass
class Samples:
    """Training samples: per step the observation and its target chunk; ``episode`` names the demo."""

    chunks: np.ndarray        # (N, T, 7) raw
    states: np.ndarray        # (N, 7) float32
    instructions: list        # N strings
    episode: np.ndarray       # (N,) int
    images: np.ndarray | None = None  # (N, H, W, 3) uint8
    dataset: np.ndarray | None = None  # (N,) str: the dataset of each sample (None: all DATASET_NAME)
    valid: np.ndarray | None = None    # (N, T) bool: chunk steps inside the demo (None: all)

    def __len__(self) -> int:
        return len(self.chunks)

    def take(self, idx) -> "Samples":
        idx = np.asarray(idx)
        return Samples(self.chunks[idx], self.states[idx], [self.instructions[i] for i in idx], self.episode[idx],
                       None if self.images is None else self.images[idx],
                       None if self.dataset is None else self.dataset[idx],
                       None if self.valid is None else self.valid[idx])

    def step_valid(self) -> np.ndarray:
        """``(N, T)`` bool: which chunk steps are inside their demo (all True when not recorded)."""
        return np.ones(self.chunks.shape[:2], bool) if self.valid is None else self.valid

    def dataset_names(self) -> np.ndarray:
        """``(N,)`` dataset name of every sample."""
        return np.full(len(self), DATASET_NAME, dtype=object) if self.dataset is None else self.dataset

    def by_dataset(self) -> dict[str, np.ndarray]:
        """``{dataset: sample indices}`` in first-appearance order."""
        names = self.dataset_names()
        order = list(dict.fromkeys(names.tolist()))
        return {n: np.flatnonzero(names == n) for n in order}


def samples_from_episodes(episodes, chunk_len: int, need_images: bool, pad: str = "mask") -> Samples:
    """Samples from ``(actions (T, 7), states (>= T, 7), instructions, images or None)`` tuples."""
    chunks, states, words, eps, images, valid = [], [], [], [], [], []
    for i, (actions, st, instr, img) in enumerate(episodes):
        n = len(actions)
        chunks.append(chunk_targets(actions, chunk_len, pad))
        valid.append(step_validity(n, chunk_len))
        states.append(np.asarray(st, np.float32)[:n])
        words += list(instr[:n]) if not isinstance(instr, str) else [instr] * n
        eps.append(np.full(n, i))
        if need_images:
            images.append(np.asarray(img)[:n])
    return Samples(np.concatenate(chunks), np.concatenate(states), words, np.concatenate(eps),
                   np.concatenate(images) if need_images else None, valid=np.concatenate(valid))


def default_demos(image_size: int | None = 64, progress: bool = True) -> Path:
    """The 50 speed-varied LightTrack demos (5 x 10, seed 0) cached under :func:`~dsd_bench.suites.suite.cache_dir`,
    with ``image_size`` images (None: state only); generated on first use, and again when the code that makes
    them changes (:meth:`~dsd_bench.suites.suite.Suite.cached_demos` of ``lighttrack``: the folder is keyed by
    :data:`~dsd_bench.suites.suite.REFERENCE_SOURCES`' fingerprint)."""
    from dsd_bench.suites.suite import get_suite

    return get_suite("lighttrack").cached_demos(image_size=image_size, progress=progress)


def load_samples(path, cfg: TrainConfig) -> tuple[Samples, dict]:
    """Samples and the statistics JSON dict from a dataset written by ``dsd-bench demos``."""
    from dsd_bench.demos.lighttrack import load_lighttrack_dataset

    path = Path(path)
    if not path.is_dir():
        raise DemosError(f"--demos: expected a dataset directory written by `dsd-bench demos --suite lighttrack "
                         f"--image-size {cfg.image_size} --out DIR` (DIR/lighttrack-triangle-v0), received {str(path)!r}")
    ds = load_lighttrack_dataset(path)
    need_images = cfg.obs != "state"
    episodes = []
    for ep in ds.iterate_episodes():
        obs = ep.observations
        img = obs.get("image")
        if need_images:
            if img is None:
                raise DemosError(
                    f"{path}: the demos store no images, but obs={cfg.obs!r} needs {cfg.image_size}x{cfg.image_size} "
                    f"images; generate them with `dsd-bench demos --suite lighttrack --image-size {cfg.image_size} "
                    "--out DIR` (or omit --demos to use the cached ones), or train with --obs state")
            if tuple(img.shape[1:]) != (cfg.image_size, cfg.image_size, 3):
                raise DemosError(f"{path}: the demos store images of shape {tuple(img.shape[1:])}, but the config "
                                 f"asks for image_size={cfg.image_size}; pass --image-size {img.shape[1]} or "
                                 f"regenerate the demos with --image-size {cfg.image_size}")
        episodes.append((np.asarray(ep.actions), obs["state"], obs["instruction"], img))
    stats_file = path / STATS_FILE
    stats = json.loads(stats_file.read_text()) if stats_file.exists() else None
    return samples_from_episodes(episodes, cfg.chunk_len, need_images, cfg.pad), stats
