"""The RL baselines (Stable-Baselines3 PPO and SAC over each action space, ``dsd-bench rl``):
:mod:`~dsd_bench.baselines.rl.env` (the training env of a task and codec), :mod:`~dsd_bench.baselines.rl.train`
(the loop and its curve, whose names are importable from here), :mod:`~dsd_bench.baselines.rl.policy` (the
harness policy of an agent checkpoint) and :mod:`~dsd_bench.baselines.rl.plots`.
Importing it imports neither Stable-Baselines3 nor torch.

>>> from dsd_bench.baselines.rl import ALGOS
>>> ALGOS
('ppo', 'sac')
"""

from dsd_bench.baselines.rl.train import *  # noqa: F401,F403
from dsd_bench.baselines.rl.train import __all__  # noqa: F401
