"""Baseline policies. Importing this package imports neither torch nor mujoco.

* :mod:`~dsd_bench.baselines.scripted`: the scripted LightTrack policy (closed-loop
  tracking of the reference path) and :func:`~dsd_bench.baselines.scripted.evaluate_lighttrack`.
* :mod:`~dsd_bench.baselines.vla`: the reference VLA policy (torch, imported lazily:
  ``pip install 'dsd-bench[torch]'``); :mod:`~dsd_bench.baselines.train` trains it
  (``dsd-bench train``); :func:`load_checkpoint_policy` loads a checkpoint directory
  for the harness (``dsd-bench run --policy DIR``).
* :mod:`~dsd_bench.baselines.study`: the LightTrack representation study (``dsd-bench study``).
"""

__all__ = ["load_checkpoint_policy"]


def load_checkpoint_policy(path, horizon=None):
    """The harness policy of a ``dsd-bench train`` checkpoint directory (safetensors + JSON only).

    See :class:`dsd_bench.baselines.vla.VLAPolicy`; ``horizon`` (actions executed per
    predicted chunk) defaults to the checkpoint's (10 of 20).
    """
    from dsd_bench.baselines.vla import load_checkpoint_policy as _load

    return _load(path, horizon=horizon)
