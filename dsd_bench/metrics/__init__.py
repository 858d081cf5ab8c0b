"""Metrics: the LightTrack path metric (normalized DTW distance and Score).

Importing this package is cheap: numba is imported, and the DTW kernel compiled
(or loaded from its on-disk cache), on the first call of
:func:`~dsd_bench.metrics.path.dtw`.

>>> import numpy as np
>>> from dsd_bench.metrics import path_distance, score
>>> square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
>>> score(path_distance(square + 0.5, square), d_demo=0.005768)
100.0
"""

from dsd_bench.metrics import path
from dsd_bench.metrics.path import *  # noqa: F403 - the public API of dsd_bench.metrics.path

__all__ = ["path", *path.__all__]
