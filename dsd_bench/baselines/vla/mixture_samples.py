"""Training samples from a mixture directory (``dsd-bench demos --mixture oxe5 --out DIR``) for co-training.

Each dataset keeps its **stored** translation and rotation units (cm, x 1/0.05, ...),
so a raw codec normalizes each with its own percentile statistics and a DSD codec
converts its scales to m / rad with the dataset's ``scale_factor`` (as the paper
does). The gripper alone is standardized to dsd-bench's convention (-1 open, +1
closed) in every dataset, as the Open X-Embodiment data pipelines of OpenVLA and
Octo do before training; the four stored gripper encodings would otherwise give
one gripper token four meanings under either codec. The policy state is the
proprioception followed by the two objects' poses (``STATE_KEYS``).

>>> import numpy as np
>>> from dsd_bench.demos.mixture import get_dataset
>>> spec = get_dataset("taco_play")
>>> standardize_gripper(spec, spec.to_stored([[0.01, 0, 0, 0, 0, 0.1, -1.0]])).tolist()
[[1.0, 0.0, 0.0, 0.0, 0.0, 0.1, -1.0]]
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dsd_bench.baselines.vla.samples import DemosError, Samples, samples_from_episodes

__all__ = ["STATE_KEYS", "standardize_gripper", "load_mixture_samples"]

STATE_KEYS = ("state", "objects")


def standardize_gripper(spec, stored) -> np.ndarray:
    """Stored actions with the gripper column in dsd-bench's convention (translation, rotation untouched)."""
    out = np.array(stored, float)
    out[..., 6] = spec.to_physical(out)[..., 6]
    return out


def load_mixture_samples(root, datasets=None, chunk_len: int = 10, pad: str = "mask") -> tuple[Samples, dict]:
    """``(samples, scale_factors)`` of the named ``datasets`` (default: all of ``mixture.json``) under ``root``.

    ``samples.dataset`` names each sample's dataset; episode numbers run on across
    datasets; ``scale_factors`` is ``{dataset: (translation, rotation)}`` stored -> m, rad;
    ``pad`` is the chunk padding (:data:`~dsd_bench.baselines.vla.samples.PAD_MODES`).
    """
    import minari

    from dsd_bench.demos.lighttrack import _minari_root
    from dsd_bench.demos.mixture import dataset_id, get_dataset

    root = Path(root)
    manifest = root / "mixture.json"
    if not manifest.exists():
        raise DemosError(f"{root}: no mixture.json; expected a directory written by "
                         "`dsd-bench demos --mixture oxe5 --out DIR`")
    info = json.loads(manifest.read_text())
    names = list(info["datasets"]) if datasets is None else list(datasets)
    missing = sorted(set(names) - set(info["datasets"]))
    if missing:
        raise DemosError(f"datasets: {missing} are not in {manifest} (it lists {info['datasets']})")
    parts, factors = [], {}
    for name in names:
        spec = get_dataset(name, info["mixture"])
        factors[name] = spec.scale_factor
        with _minari_root(root):
            episodes = [(standardize_gripper(spec, ep.actions),
                         np.concatenate([ep.observations[k] for k in STATE_KEYS], axis=1),
                         ep.observations["instruction"], None)
                        for ep in minari.load_dataset(dataset_id(spec)).iterate_episodes()]
        part = samples_from_episodes(episodes, chunk_len, need_images=False, pad=pad)
        part.dataset = np.full(len(part), name, dtype=object)
        parts.append(part)
    offsets = np.cumsum([0] + [int(p.episode.max()) + 1 for p in parts[:-1]])
    samples = Samples(np.concatenate([p.chunks for p in parts]), np.concatenate([p.states for p in parts]),
                      [w for p in parts for w in p.instructions],
                      np.concatenate([p.episode + o for p, o in zip(parts, offsets)]),
                      dataset=np.concatenate([p.dataset for p in parts]),
                      valid=np.concatenate([p.step_valid() for p in parts]))
    return samples, factors
