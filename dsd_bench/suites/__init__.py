"""The benchmark suites: :class:`Suite` objects, read from the ``dsd_bench.suites`` entry-point group.

* :mod:`~dsd_bench.suites.suite`: :class:`Suite`, :func:`get_suite`, :func:`register_suite`, :data:`SUITES`;
* :mod:`~dsd_bench.suites.builtin`: the built-in suites (LightTrack, LIBERO-style, Bridge, the ``oxe5``
  mixture, real LIBERO), registered through the same entry points as a plugin's;
* :mod:`~dsd_bench.suites.lighttrack_scorer`: LightTrack's DTW scorer and its reference paths.

>>> from dsd_bench.suites import get_suite
>>> get_suite("libero-spatial").n_tasks
10
"""

from dsd_bench.suites.suite import SUITES, Suite, get_suite, register_suite

__all__ = ["Suite", "SUITES", "get_suite", "register_suite"]
