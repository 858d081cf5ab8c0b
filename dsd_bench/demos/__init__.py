"""Scripted demonstrations written as Minari datasets, from the scripted experts of :mod:`dsd_bench.experts`.

* :mod:`~dsd_bench.demos.lighttrack`: speed-varied ``DSD/LightTrack-v0`` demos and
  their Minari dataset (``dsd-bench demos --suite lighttrack``);
* :mod:`~dsd_bench.demos.libero_style`: LIBERO-style demos per suite;
* :mod:`~dsd_bench.demos.mixture`: the ``oxe5`` heterogeneous multi-dataset mixture.

:class:`PathTracer` and :class:`OperatorStyle` moved to :mod:`dsd_bench.experts.tracker`;
they stay importable from here.
"""

from dsd_bench.experts.tracker import OperatorStyle, PathTracer

__all__ = ["OperatorStyle", "PathTracer"]
