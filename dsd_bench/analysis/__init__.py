"""Reading finished runs: tables (:mod:`~dsd_bench.analysis.report`), plots (:mod:`~dsd_bench.analysis.plots`)
and the open-loop codec replay of scripted demos (:mod:`~dsd_bench.analysis.replay`, ``dsd-bench analyze
--replay``). The statistics they use (Wilson intervals, paired bootstrap, McNemar) are
:mod:`dsd_bench.metrics.stats`, which the harness's summary uses too.
"""
