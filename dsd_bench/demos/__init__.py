"""Scripted demonstrations: closed-loop path tracking and Minari dataset generation.

* :mod:`~dsd_bench.demos.tracker`: :class:`PathTracer`, :class:`OperatorStyle`;
* :mod:`~dsd_bench.demos.lighttrack`: speed-varied ``DSD/LightTrack-v0`` demos and
  their Minari dataset (``dsd-bench demos --suite lighttrack``).
"""

from dsd_bench.demos.tracker import OperatorStyle, PathTracer

__all__ = ["OperatorStyle", "PathTracer"]
