"""Action adapters of known envs, and :func:`adapter_for`, which finds an env's adapter.

An :class:`ActionAdapter` (defined in :mod:`dsd_bench.actions.adapter`, re-exported
here) maps dsd-bench's raw physical action (metres, radians, gripper -1 open / +1
close) to an env's native action vector and back. The wrappers only ever talk to
adapters, never to a specific env. Known envs (this package's, robosuite 1.5 with an
OSC_POSE arm controller, Meta-World v3, Gymnasium-Robotics Fetch v4) are found by
:func:`adapter_for`; for anything else, build an :class:`ActionAdapter` and pass it
as ``adapter=``.

>>> import numpy as np
>>> from dsd_bench.actions.adapter import ActionAdapter as defined
>>> from dsd_bench.wrappers.adapters import ActionAdapter, bridge_v2_adapter
>>> ActionAdapter is defined, type(bridge_v2_adapter()) is defined
(True, True)
"""

from __future__ import annotations

import numpy as np

from dsd_bench.actions import ActionLayout
from dsd_bench.actions.adapter import ActionAdapter
from dsd_bench.errors import AdapterError

__all__ = ["ActionAdapter", "adapter_for", "dsd_bench_adapter", "robosuite_adapter", "metaworld_adapter",
           "fetch_adapter"]


def robosuite_adapter(env) -> ActionAdapter:
    """robosuite 1.5 ``GymWrapper`` env, single-arm, OSC_POSE arm controller (axis-angle deltas).

    Reads ``output_max`` / ``input_max`` from the arm controller (defaults 0.05 m and
    0.5 rad per unit input); gripper -1 open, +1 close.
    """
    rs_env = getattr(env, "env", env)
    robots = getattr(rs_env, "robots", None)
    if not robots or len(robots) != 1:
        raise AdapterError("robosuite env: expected a single-robot env; pass adapter=ActionAdapter(...) for others")
    controllers = getattr(robots[0], "part_controllers", {})
    arm = [c for k, c in controllers.items() if "gripper" not in k]
    if len(arm) != 1 or type(arm[0]).__name__ != "OperationalSpaceController" or len(arm[0].output_max) != 6:
        kinds = {k: type(c).__name__ for k, c in controllers.items()}
        raise AdapterError(f"robosuite env: expected one OSC_POSE arm controller (6 outputs), received {kinds}; "
                           "make the env with load_composite_controller_config(controller='BASIC') or pass adapter=")
    out_max = np.asarray(arm[0].output_max, float) / np.asarray(arm[0].input_max, float)
    if env.action_space.shape != (7,):
        raise AdapterError(f"robosuite env: expected a 7-D action (6 OSC_POSE + 1 gripper), received "
                           f"{env.action_space.shape}")
    return ActionAdapter.linear("robosuite-osc-pose", ActionLayout(rotation="rotvec"), units=list(out_max) + [1.0],
                                low=env.action_space.low, high=env.action_space.high)


def metaworld_adapter(env) -> ActionAdapter:
    """Meta-World v3: 4-D ``xyz * action_scale`` (1/100 m by default) + gripper (+1 closes)."""
    scale = float(getattr(env.unwrapped, "action_scale", 1.0 / 100))
    return ActionAdapter.linear("metaworld-v3", ActionLayout(rotation="none"), units=[scale] * 3 + [1.0],
                                low=env.action_space.low, high=env.action_space.high)


def fetch_adapter(env) -> ActionAdapter:
    """Gymnasium-Robotics Fetch v4: 4-D ``xyz * 0.05 m`` + gripper (positive opens, so the sign flips)."""
    return ActionAdapter.linear("fetch-v4", ActionLayout(rotation="none"), units=[0.05] * 3 + [1.0],
                                gripper_sign=-1.0, low=env.action_space.low, high=env.action_space.high)


def dsd_bench_adapter(env) -> ActionAdapter:
    """This package's envs: the native action *is* the raw physical action (7-D RPY per arm + gripper)."""
    space = env.action_space
    dim = space.shape[0] if len(space.shape) == 1 else -1
    if dim % 7:
        raise AdapterError(f"{type(env.unwrapped).__name__}: expected a (7k,)-D raw action space, received {space}")
    return ActionAdapter.identity(ActionLayout(arms=dim // 7), space.low, space.high, name=env.unwrapped.spec.id
                                  if env.unwrapped.spec is not None else type(env.unwrapped).__name__)


_KNOWN = (
    ("dsd_bench.envs", dsd_bench_adapter),
    ("robosuite", robosuite_adapter),
    ("metaworld", metaworld_adapter),
    ("gymnasium_robotics.envs.fetch", fetch_adapter),
)


def adapter_for(env) -> ActionAdapter:
    """The adapter of a known env, or an :class:`~dsd_bench.errors.AdapterError` saying how to pass one.

    This package's envs provide their own through an ``action_adapter`` attribute.
    """
    base = env.unwrapped
    own = getattr(base, "action_adapter", None)
    if isinstance(own, ActionAdapter):
        return own
    module = type(base).__module__
    for prefix, make in _KNOWN:
        if module == prefix or module.startswith(prefix + "."):
            return make(env)
    raise AdapterError(
        f"no known action adapter for {type(base).__name__} (module {module!r}, action space {env.action_space}); "
        "known: this package's envs, robosuite (OSC_POSE), Meta-World v3, Gymnasium-Robotics Fetch. Describe your "
        "env with adapter=ActionAdapter.linear(name, ActionLayout(...), units=[...]) and pass it to the wrapper"
    )


def bridge_v2_adapter() -> ActionAdapter:
    """Bridge V2 / SimplerEnv-WidowX convention: ``(dx, dy, dz)`` m, ``(roll, pitch, yaw)`` rad, gripper in
    ``[0, 1]`` with **1 = open** (dsd-bench's -1 open / +1 close maps as ``native = 0.5 - 0.5 g``).

    The native box is +-0.05 m and +-0.5 rad per step (``DSD/Bridge-v0``'s bounds), gripper ``[0, 1]``.

    >>> import numpy as np
    >>> a = bridge_v2_adapter()
    >>> a.to_native(np.array([0.01, 0.0, -0.02, 0.0, 0.0, 0.1, -1.0])).tolist()   # open
    [0.01, 0.0, -0.02, 0.0, 0.0, 0.1, 1.0]
    >>> float(a.to_native(np.array([0, 0, 0, 0, 0, 0, 1.0]))[6])                    # closed
    0.0
    """
    low = np.array([-0.05] * 3 + [-0.5] * 3 + [0.0])
    high = np.array([0.05] * 3 + [0.5] * 3 + [1.0])
    return ActionAdapter.linear("bridge-v2", ActionLayout(rotation="rpy"), units=[1.0] * 7, gripper_sign=-0.5,
                                gripper_offset=0.5, low=low, high=high)


__all__.append("bridge_v2_adapter")
