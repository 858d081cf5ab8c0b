"""Action representations: rotations, layouts, raw <-> DSD conversion, normalizers, statistics.

>>> import numpy as np
>>> from dsd_bench.actions import raw_to_dsd, dsd_to_raw
>>> raw = np.array([[0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])
>>> raw_to_dsd(raw)[0, :3]
array([0.01, 0.  , 1.  ])
"""

from dsd_bench.actions.dsd import dsd_to_raw, raw_to_dsd
from dsd_bench.actions.layout import ActionLayout, ArmSpec
from dsd_bench.actions.normalizers import PercentileNormalizer, ScaleNormalizer
from dsd_bench.actions.statistics import DatasetStatistics, load_statistics, save_statistics

__all__ = [
    "ActionLayout",
    "ArmSpec",
    "raw_to_dsd",
    "dsd_to_raw",
    "PercentileNormalizer",
    "ScaleNormalizer",
    "DatasetStatistics",
    "load_statistics",
    "save_statistics",
]
