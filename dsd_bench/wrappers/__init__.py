"""Gymnasium wrappers that expose DSD and tokenized action spaces over any delta-EEF env.

>>> from dsd_bench.wrappers import DSDActionWrapper, TokenizedActionWrapper
"""

from dsd_bench.wrappers.adapters import ActionAdapter, adapter_for
from dsd_bench.wrappers.dsd_action import DSDActionWrapper
from dsd_bench.wrappers.tokenized_action import TokenizedActionWrapper

__all__ = ["ActionAdapter", "adapter_for", "DSDActionWrapper", "TokenizedActionWrapper"]
