"""Training samples from a LIBERO-style demo dataset (``dsd-bench demos --suite libero-*``) for a multi-task policy.

The policy's state is the proprioception followed by the objects vector
(``STATE_KEYS``: the poses of the scene's objects and fixture joints, the state
observation of :class:`~dsd_bench.envs.libero_style.LiberoStyleEnv`); each sample keeps
its episode's instruction, so one policy serves the ten tasks of a suite. Actions
are the env's raw 7-D delta-EEF commands (m, rad, gripper -1 open / +1 closed).

>>> import tempfile
>>> from dsd_bench.demos.libero_style import generate_libero_dataset
>>> with tempfile.TemporaryDirectory() as out:
...     path, _, _ = generate_libero_dataset(out, "goal", states_per_task=1, tasks=[7], progress=False)
...     samples = load_libero_samples(path, chunk_len=4)
>>> samples.states.shape[1], samples.chunks.shape[1:], sorted(set(samples.instructions))
(67, (4, 7), ['turn on the stove'])
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dsd_bench.baselines.vla.samples import DemosError, Samples, samples_from_episodes

__all__ = ["STATE_KEYS", "load_libero_samples"]

STATE_KEYS = ("state", "objects")


def load_libero_samples(path, chunk_len: int = 20, pad: str = "mask") -> Samples:
    """Samples of every episode of the LIBERO-style Minari dataset at ``path`` (``pad``: the chunk padding)."""
    import minari

    from dsd_bench.demos.lighttrack import _minari_root

    path = Path(path)
    if not (path / "data").is_dir():
        raise DemosError(f"{path}: expected a dataset directory written by `dsd-bench demos --suite libero-SUITE "
                         "--out DIR` (DIR/libero-SUITE-scripted-v0, with a data/ folder)")
    with _minari_root(path.parent):
        dataset = minari.load_dataset(path.name)
        episodes = [(np.asarray(ep.actions), np.concatenate([ep.observations[k] for k in STATE_KEYS], axis=1),
                     ep.observations["instruction"], None) for ep in dataset.iterate_episodes()]
    if not episodes:
        raise DemosError(f"{path}: holds no episodes")
    return samples_from_episodes(episodes, chunk_len, need_images=False, pad=pad)
