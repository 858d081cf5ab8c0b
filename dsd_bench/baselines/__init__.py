"""Learned policies. Importing this package imports neither torch nor mujoco.

* :mod:`~dsd_bench.baselines.vla.policy`: the reference VLA policy (torch, imported lazily:
  ``pip install 'dsd-bench[torch]'``) and reading its checkpoints;
  :func:`load_checkpoint_policy` loads a checkpoint directory for the harness
  (``dsd-bench run --policy DIR``; registered as the ``dsd-bench-vla`` checkpoint
  format through the ``dsd_bench.checkpoint_formats`` entry point, so the harness
  never imports this package);
* its training, ``dsd-bench train``: :mod:`~dsd_bench.baselines.vla.config` (the
  configuration), :mod:`~dsd_bench.baselines.vla.samples` (samples and chunk padding),
  :mod:`~dsd_bench.baselines.vla.mixture_samples` (co-training samples),
  :mod:`~dsd_bench.baselines.vla.checkpoints` (checkpoint files) and
  :mod:`~dsd_bench.baselines.vla.train` (the loop).

The scripted experts live in :mod:`dsd_bench.experts`, the studies in :mod:`dsd_bench.studies`.
"""

__all__ = ["load_checkpoint_policy"]


def load_checkpoint_policy(path, **kwargs):
    """The harness policy of a ``dsd-bench train`` checkpoint directory (safetensors + JSON only).

    See :class:`dsd_bench.baselines.vla.policy.VLAPolicy`; keyword arguments (``horizon``:
    actions executed per predicted chunk, default the checkpoint's, 10 of 20) go to
    :func:`dsd_bench.baselines.vla.policy.load_checkpoint_policy`.
    """
    from dsd_bench.baselines.vla.policy import load_checkpoint_policy as _load

    return _load(path, **kwargs)
