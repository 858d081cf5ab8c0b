"""Baseline policies. Importing this package imports neither torch nor mujoco.

* :mod:`~dsd_bench.baselines.scripted`: the scripted LightTrack policy (closed-loop
  tracking of the reference path) and :func:`~dsd_bench.baselines.scripted.evaluate_lighttrack`.
"""
