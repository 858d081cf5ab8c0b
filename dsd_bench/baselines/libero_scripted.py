"""Deprecated: moved to :mod:`dsd_bench.experts.libero`; this alias is removed in dsd-bench 0.2.0."""

from dsd_bench._deprecated import moved_to

__getattr__ = moved_to("dsd_bench.experts.libero", ['ScriptedLiberoPolicy', 'LiberoSpatialScriptedPolicy', 'LiberoObjectScriptedPolicy', 'LiberoGoalScriptedPolicy', 'LiberoLongScriptedPolicy', 'PLANNERS', 'plan', 'grasp_height'], old=__name__)
