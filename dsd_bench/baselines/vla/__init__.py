"""The reference VLA policy: its network (:mod:`~dsd_bench.baselines.vla.model`), training
(:mod:`~dsd_bench.baselines.vla.config`, :mod:`~dsd_bench.baselines.vla.samples` and the per-suite samples,
:mod:`~dsd_bench.baselines.vla.train`, :mod:`~dsd_bench.baselines.vla.checkpoints`) and the harness policy of a
checkpoint (:mod:`~dsd_bench.baselines.vla.policy`, whose names are importable from here).
Importing it imports neither torch nor mujoco.

>>> from dsd_bench.baselines.vla import CHECKPOINT_FORMAT
>>> CHECKPOINT_FORMAT
'dsd-bench-vla'
"""

from dsd_bench.baselines.vla.policy import *  # noqa: F401,F403
from dsd_bench.baselines.vla.policy import __all__  # noqa: F401
