"""The Bridge-like suite's four tasks as data (no :mod:`mujoco` import; the harness reads them).

Each :class:`BridgeTask` names a source object and a target (both
:class:`~dsd_bench.envs.manipulation.ObjectSpec` s), the SimplerEnv step limit, the
allowed gap between the source's bottom and the target's top, and whether the source
may touch anything but the target at the final step.

>>> [t.instruction for t in BRIDGE_TASKS]
['put the carrot on the plate', 'put the spoon on the towel', 'stack the green block on the yellow block', 'put the eggplant in the basket']
>>> [t.max_steps for t in BRIDGE_TASKS]
[60, 60, 60, 120]
"""

from __future__ import annotations

from dataclasses import dataclass

from dsd_bench.envs.manipulation import ObjectSpec

__all__ = ["BridgeTask", "BRIDGE_TASKS", "PUSH_TASKS", "N_INIT_STATES", "INIT_STATE_SEED", "XY_TOLERANCE", "CONTROL_HZ"]

#: Initial configurations per task; configuration ``i`` of task ``t`` comes from
#: ``numpy.random.default_rng([INIT_STATE_SEED, t, i])``.
N_INIT_STATES = 25
INIT_STATE_SEED = 20240510
#: Added to the target's half-extent in the xy success check (m), SimplerEnv's 3 mm.
XY_TOLERANCE = 0.003
CONTROL_HZ = 5


@dataclass(frozen=True)
class BridgeTask:
    """``source`` goes on/in ``target``; success at the final step (see :class:`~dsd_bench.envs.bridge_like.BridgeLikeEnv`)."""

    name: str
    instruction: str
    source: ObjectSpec
    target: ObjectSpec
    max_steps: int
    gap: float = 0.02
    exclusive_contact: bool = False
    source_yaw: float = 0.4  # initial yaw jitter of the source (rad)
    kind: str = "place"  # "place": on/in the target; "push": slid along the table until it touches the target


BRIDGE_TASKS: tuple[BridgeTask, ...] = (
    BridgeTask("carrot", "put the carrot on the plate",
               ObjectSpec("carrot", "box", (0.04, 0.011, 0.022), (0.95, 0.45, 0.1, 1)),
               ObjectSpec("plate", "plate", (0.065, 0.012), (0.9, 0.9, 0.92, 1)), 60, exclusive_contact=True),
    BridgeTask("spoon", "put the spoon on the towel",
               ObjectSpec("spoon", "box", (0.045, 0.009, 0.02), (0.75, 0.75, 0.8, 1)),
               ObjectSpec("towel", "box", (0.06, 0.06, 0.004), (0.2, 0.45, 0.8, 1)), 60),
    BridgeTask("stack", "stack the green block on the yellow block",
               ObjectSpec("green_block", "box", (0.015, 0.015, 0.03), (0.2, 0.75, 0.25, 1)),
               ObjectSpec("yellow_block", "box", (0.02, 0.02, 0.03), (0.95, 0.85, 0.15, 1)), 60,
               exclusive_contact=True),
    BridgeTask("eggplant", "put the eggplant in the basket",
               ObjectSpec("eggplant", "box", (0.035, 0.013, 0.026), (0.45, 0.2, 0.55, 1)),
               ObjectSpec("basket", "basket", (0.07, 0.035), (0.8, 0.65, 0.4, 1)), 120, gap=0.06),
)

#: Related tasks of the other datasets of :mod:`dsd_bench.demos.mixture` (not in the suite): pushing motions.
PUSH_TASKS: tuple[BridgeTask, ...] = (
    BridgeTask("push_block", "push the yellow block to the plate",
               ObjectSpec("yellow_block", "box", (0.02, 0.02, 0.03), (0.95, 0.85, 0.15, 1)),
               ObjectSpec("plate", "plate", (0.065, 0.012), (0.9, 0.9, 0.92, 1)), 60, kind="push", source_yaw=0.0),
)
