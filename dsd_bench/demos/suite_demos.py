"""The built-in suites' demo generators, behind one signature (a suite's :class:`~dsd_bench.suites.suite.DemoSource`).

Every generator is called ``generate(out, *, episodes, seed, image_size, overwrite, progress, **options)`` and
returns the dataset directory it wrote under ``out``; called again with the same request it returns the dataset it
wrote, without generating it again (a dataset of another request is replaced only with ``overwrite``) (``dsd-bench train --suite S`` caches its demos this way). ``episodes`` counts demos
per task (LightTrack: speed-varied demos; LIBERO-style: successful demos per task from the training initial
states, as the LIBERO study trains; a mixture: scripted tries per dataset).

>>> import tempfile
>>> with tempfile.TemporaryDirectory() as out:
...     path = lighttrack_demos(out, episodes=2, progress=False)
...     again = lighttrack_demos(out, episodes=2, progress=False)
...     (path.name, again == path)
('lighttrack-triangle-v0', True)
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from dsd_bench.envs.core.options import check_int
from dsd_bench.errors import OutOfRangeError

__all__ = ["lighttrack_demos", "libero_demos", "mixture_demos"]


def lighttrack_demos(out, *, episodes: int = 50, seed: int = 0, image_size: int | None = None,
                     overwrite: bool = False, progress: bool = True) -> Path:
    """``episodes`` speed-varied LightTrack demos: ``min(5, episodes)`` speeds x as many repetitions as it takes
    (the default 50: the 5 x 10 demos of ``dsd-bench demos --suite lighttrack``)."""
    from dsd_bench.demos.lighttrack import generate_lighttrack_dataset

    check_int(episodes, "episodes", minimum=1)
    n_speeds = min(5, episodes)
    return generate_lighttrack_dataset(out, n_speeds=n_speeds, reps=math.ceil(episodes / n_speeds), seed=seed,
                                       image_size=image_size, overwrite=overwrite, progress=progress)


def libero_demos(out, *, suite: str, episodes: int = 50, seed: int = 0, image_size: int | None = None,
                 overwrite: bool = False, progress: bool = True) -> Path:
    """``episodes`` successful scripted demos per task of LIBERO-style ``suite`` (``spatial``, ...), from its
    training initial states (disjoint from the 50 the harness plays); ``seed`` is unused (the states are fixed)."""
    from dsd_bench.demos.libero_style import generate_libero_dataset

    check_int(episodes, "episodes", minimum=1)
    request = {"suite": suite, "split": "train", "successes_per_task": episodes, "image_size": image_size}
    for done in sorted(Path(out).glob(f"libero-{suite}-scripted-*/generation.json")):
        if {k: json.loads(done.read_text()).get(k) for k in request} == request:
            return done.parent
    path, _, _ = generate_libero_dataset(out, suite, successes_per_task=episodes, split="train",
                                         image_size=image_size, overwrite=overwrite, progress=progress)
    return path


def mixture_demos(out, *, mixture: str = "oxe5", datasets=None, episodes: int = 100, seed: int = 0,
                  image_size: int | None = None, overwrite: bool = False, progress: bool = True) -> Path:
    """The ``datasets`` (default: all) of ``mixture``, ``episodes`` scripted tries each; returns ``out`` (the
    directory with ``mixture.json``). The mixtures store no images (``image_size`` must be None)."""
    from dsd_bench.demos.mixture import MIXTURES, dataset_id, generate_mixture

    if image_size is not None:
        raise OutOfRangeError(f"image_size: the {mixture} mixture stores no images; expected None, received "
                              f"{image_size!r}")
    root = Path(out)
    manifest = root / "mixture.json"
    if manifest.exists() and mixture in MIXTURES:
        info = json.loads(manifest.read_text())
        names = [d.name for d in MIXTURES[mixture]] if datasets is None else list(datasets)
        specs = [d for d in MIXTURES[mixture] if d.name in names]
        if (info.get("seed") == seed and set(names) <= set(info["datasets"]) and len(specs) == len(names)
                and all(json.loads((root / dataset_id(d) / "generation.json").read_text()).get("tried") == episodes
                        for d in specs)):
            return root
    generate_mixture(root, mixture, episodes=episodes, seed=seed, datasets=datasets, overwrite=overwrite,
                     progress=progress)
    return root
