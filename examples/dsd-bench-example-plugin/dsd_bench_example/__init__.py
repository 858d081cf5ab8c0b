"""An example dsd-bench plugin, registered through entry points only (see ``pyproject.toml``):

- ``LEGENDRE``: :class:`~dsd_bench_example.tokenizer.LegendreTokenizer`, which gives dsd-bench the codecs
  ``LEGENDRE``, ``LEGENDRE[minmax]``, ... and ``DSD-LEGENDRE``;
- ``example-waypoints``: :data:`~dsd_bench_example.suite.SUITE`, a point that must visit waypoints in order.
"""

__version__ = "0.1.0"
