"""The ``dsd-bench`` command line: :func:`main` (:mod:`~dsd_bench.cli.main`) and one module per sub-command.

>>> from dsd_bench.cli import main
>>> main(["--version"])  # doctest: +SKIP
"""

from dsd_bench.cli.main import build_parser, main

__all__ = ["main", "build_parser"]
