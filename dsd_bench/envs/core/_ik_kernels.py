"""The delta-EEF controller's compiled IK kernels, re-exported from :mod:`dsd_bench.envs.core._step_kernels`
(internal).

They live there beside the rest of the compiled env step, which inlines them: numba's cache tracks
only a kernel's own source file, so a kernel that called these from another module would run a
stale copy from its cache after this code changed. The BLAS-free rationale is in that module's
docstring.
"""

from __future__ import annotations

from dsd_bench.envs.core._step_kernels import _matmul, dls, goal_update, servo_targets

__all__ = ["goal_update", "dls", "servo_targets", "_matmul"]
