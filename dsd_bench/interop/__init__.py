"""dsd-bench in the field's own tools: the top layer of the package, below the command line.

* :mod:`~dsd_bench.interop.vla_eval`: dsd-bench's suites as benchmarks of vla-eval (allenai's
  vla-evaluation-harness), on its own ``StepBenchmark`` ABC;
* :mod:`~dsd_bench.interop.vla_eval_server`: the bridge model server that puts a dsd-bench policy (in this
  process, or served by ``dsd-bench serve``) behind vla-eval's model-server protocol;
* :mod:`~dsd_bench.interop.vla_eval_export`: a dsd-bench run as vla-eval's result files
  (``dsd-bench export RUN --format vla-eval``);
* :mod:`~dsd_bench.interop.lerobot_export`: dsd-bench demos as LeRobotDataset v3 (``dsd-bench demos --format
  lerobot``), written by lerobot's own writer through :mod:`~dsd_bench.interop.lerobot_writer`, which runs in the
  lerobot environment (``.venv-lerobot``), not in this one.

The vla-eval modules need ``pip install 'dsd-bench[vla-eval]'``; importing one without it raises
:class:`~dsd_bench.errors.MissingDependencyError` naming the extra. The LeRobot export needs no extra here; a
missing lerobot environment raises the same error, saying how to build it. Nothing else in the package imports
this one.
"""
