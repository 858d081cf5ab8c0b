"""Representation studies: each trains the reference policies and evaluates them through the harness.

* :mod:`~dsd_bench.studies.common`: matched trials, paired comparisons, power, table formatting;
* :mod:`~dsd_bench.studies.lighttrack`: the LightTrack representation study (``dsd-bench study lighttrack``);
* :mod:`~dsd_bench.studies.bridge_mix`: the Bridge co-training study (``dsd-bench study bridge-mix``).

Studies sit on top of the import graph: nothing in the package below them imports them.
"""
