"""Training data of any suite for the reference VLA policy: ``dsd-bench train --suite S``.

A suite's :class:`~dsd_bench.suites.suite.DemoSource` makes its demos (when none are given: generated once into
the cache, :meth:`~dsd_bench.suites.suite.Suite.cached_demos`) and names their format; this module reads each
format as the studies do and gives :func:`~dsd_bench.baselines.vla.train.train` what that format needs:

* ``lighttrack``: the dataset directory, read by :func:`~dsd_bench.baselines.vla.samples.load_samples` (images or
  state, as the config asks);
* ``libero-style``: :func:`~dsd_bench.baselines.vla.libero_samples.load_libero_samples`, the policy state being the
  proprioception and the objects (as the LIBERO study trains);
* ``mixture``: :func:`~dsd_bench.baselines.vla.mixture_samples.load_mixture_samples` of the source's datasets, each
  with its own statistics and DSD scale factors, decoding with the ``target`` dataset's (as the Bridge study).

The last two store no images: they train with ``obs="state"``.

>>> from dsd_bench.baselines.vla.config import TrainConfig
>>> from dsd_bench.suites.suite import get_suite
>>> suite_training_data(get_suite("bridge"), TrainConfig(obs="both"))
Traceback (most recent call last):
...
dsd_bench.baselines.vla.samples.DemosError: obs='both': the demos of suite 'bridge' (mixture) store no images; expected obs='state' (--obs state)
"""

from __future__ import annotations

from dsd_bench.baselines.vla.samples import DemosError

__all__ = ["suite_training_data", "train_suite"]


def suite_training_data(suite, cfg, demos=None, *, episodes: int | None = None, progress: bool = True):
    """``(demos, train keywords)`` for :func:`~dsd_bench.baselines.vla.train.train` on ``suite``'s demos: ``demos`` (a
    directory in the suite's demo format) or, when None, ``episodes`` demos per task generated into the cache."""
    src = suite.demo_source()
    if src.format != "lighttrack" and cfg.obs != "state":
        raise DemosError(f"obs={cfg.obs!r}: the demos of suite {suite.name!r} ({src.format}) store no images; "
                         "expected obs='state' (--obs state)")
    if demos is None:
        image_size = None if cfg.obs == "state" or not src.images else cfg.image_size
        demos = suite.cached_demos(episodes=episodes, image_size=image_size, progress=progress)
    if src.format == "lighttrack":
        return demos, {}
    if src.format == "libero-style":
        from dsd_bench.baselines.vla.libero_samples import STATE_KEYS, load_libero_samples

        return (load_libero_samples(demos, chunk_len=cfg.chunk_len, pad=cfg.pad), None), {"state_keys": STATE_KEYS}
    from dsd_bench.baselines.vla.mixture_samples import STATE_KEYS, load_mixture_samples

    samples, factors = load_mixture_samples(demos, src.datasets, chunk_len=cfg.chunk_len, pad=cfg.pad)
    return (samples, None), {"target": src.target, "scale_factors": factors, "state_keys": STATE_KEYS}


def train_suite(cfg, out, suite, demos=None, *, episodes: int | None = None, progress: bool = True, **kwargs) -> dict:
    """Train (or resume) the policy of ``cfg`` on ``suite``'s demos in ``out`` (see :func:`suite_training_data`);
    ``kwargs`` go to :func:`~dsd_bench.baselines.vla.train.train`. Returns the final trainer state."""
    from dsd_bench.baselines.vla.train import train

    data, extra = suite_training_data(suite, cfg, demos, episodes=episodes, progress=progress)
    return train(cfg, out, demos=data, progress=progress, **extra, **kwargs)
