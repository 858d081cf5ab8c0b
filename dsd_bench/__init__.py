"""dsd-bench: Gymnasium environments and benchmarks for the action representations of
discrete-token vision-language-action policies (raw delta-EEF vs. Direction-Scale
Decomposition, with BIN, BEAST and FAST tokenizers).

>>> import dsd_bench
>>> dsd_bench.__version__
'0.1.0'
"""

__version__ = "0.1.0"

from dsd_bench._deprecated import install_module_aliases as _install_module_aliases
from dsd_bench.envs import register_envs as _register_envs

_install_module_aliases()
_register_envs()
