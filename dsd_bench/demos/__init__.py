"""Scripted demonstrations written as Minari datasets, from the scripted experts of :mod:`dsd_bench.experts`.

* :mod:`~dsd_bench.demos.lighttrack`: speed-varied ``DSD/LightTrack-v0`` demos and
  their Minari dataset (``dsd-bench demos --suite lighttrack``);
* :mod:`~dsd_bench.demos.libero_style`: LIBERO-style demos per suite;
* :mod:`~dsd_bench.demos.mixture`: the ``oxe5`` heterogeneous multi-dataset mixture;
* :mod:`~dsd_bench.demos.content`: the 1e-9 action grid every generator snaps to and the
  content hash (SHA-256) every generated dataset records.

:class:`PathTracer` and :class:`OperatorStyle` moved to :mod:`dsd_bench.experts.tracker`;
they stay importable from here.
"""

from dsd_bench.experts.tracker import OperatorStyle, PathTracer

__all__ = ["OperatorStyle", "PathTracer"]
