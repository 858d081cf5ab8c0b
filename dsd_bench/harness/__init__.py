"""The evaluation harness: a run's config, its plan, the workers and backends that play its episodes, the
records and shards it writes, and the summary it ends with.

* :mod:`~dsd_bench.harness.config`: :class:`RunConfig` (what ``run.json`` holds) and :class:`Execution` (how it runs);
* :mod:`~dsd_bench.harness.runner`: :func:`run`, plan -> prepare the directory -> execute -> summarize;
* :mod:`~dsd_bench.harness.workers`, :mod:`~dsd_bench.harness.process_backend`,
  :mod:`~dsd_bench.harness.ray_backend`: who steps the envs;
* :mod:`~dsd_bench.harness.policies`: the policy protocol and ``--policy`` loading (checkpoint formats);
* :mod:`~dsd_bench.harness.records`, :mod:`~dsd_bench.harness.shards`, :mod:`~dsd_bench.harness.summary`:
  what a run writes, how shards merge, and its ``summary.json``.

Serving lives in :mod:`dsd_bench.serving`, tables and plots in :mod:`dsd_bench.analysis`, the suites in
:mod:`dsd_bench.suites`.

>>> from dsd_bench.harness import RunConfig
>>> RunConfig(suite="lighttrack", policy="scripted", episodes=2).episodes
2
"""

__all__ = ["RunConfig", "Execution", "run"]


def __getattr__(name):
    if name in ("RunConfig", "Execution"):
        from dsd_bench.harness import config

        return getattr(config, name)
    if name == "run":
        from dsd_bench.harness.runner import run

        return run
    raise AttributeError(f"module 'dsd_bench.harness' has no attribute {name!r}")
