"""Deprecated: moved to :mod:`dsd_bench.experts.bridge`; this alias is removed in dsd-bench 0.2.0."""

from dsd_bench._deprecated import moved_to

__getattr__ = moved_to("dsd_bench.experts.bridge", ['BridgeScriptedPolicy', 'pick_place'], old=__name__)
