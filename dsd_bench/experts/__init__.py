"""Scripted experts: closed-loop policies that read their phase from the observation.

They follow the policy protocol of :mod:`dsd_bench.experts.protocol`, import only
:mod:`dsd_bench.actions`, :mod:`dsd_bench.envs` and :mod:`dsd_bench.metrics`, and are
used by the demo generators (:mod:`dsd_bench.demos`), the harness (``dsd-bench run
--policy scripted``) and the studies. Importing this package imports no simulator.

* :mod:`~dsd_bench.experts.protocol`: :class:`TaskInfo`, the policy protocol;
* :mod:`~dsd_bench.experts.tracker`: :class:`PathTracer`, :class:`OperatorStyle` (path tracking);
* :mod:`~dsd_bench.experts.lighttrack`: :class:`LightTrackScriptedPolicy` for ``DSD/LightTrack-v0``;
* :mod:`~dsd_bench.experts.libero`: primitive-based policies for the LIBERO-style suites;
* :mod:`~dsd_bench.experts.bridge`: pick-and-place for the Bridge-like suite;

Their action path is BLAS-free (:mod:`dsd_bench._exact`: ``norm``/``dot``/``matmul`` in a fixed
order), so the same observations give the same actions on every CPU.
"""

from dsd_bench.experts.protocol import TaskInfo
from dsd_bench.experts.tracker import OperatorStyle, PathTracer

__all__ = ["TaskInfo", "OperatorStyle", "PathTracer"]
