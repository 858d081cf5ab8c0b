"""dsd-bench's own suites, the objects its ``dsd_bench.suites`` entry points name (see :mod:`dsd_bench.suites.suite`).

* ``lighttrack``: DSD/LightTrack-v0, one task (trace the triangle), scored by DTW against the demos' mean path;
* ``libero-{spatial,object,goal,long}``: 10 tasks each (DSD/LIBERO-{Spatial,Object,Goal}-v0, DSD/LIBERO-Long-v1:
  LIBERO-10); episode ``e`` of a task starts from its fixed initial state ``e % 50``, as LIBERO's evaluation walks
  its 50 initial states in order; demos from the training initial states;
* ``bridge``: DSD/Bridge-v0's 4 SimplerEnv-like tasks, episode ``e`` in configuration ``e % 25``; trained on the
  ``bridge`` dataset of the oxe5 mixture;
* ``oxe5``: Bridge's tasks and env, its policies co-trained on the five datasets of the ``oxe5`` mixture
  (:mod:`dsd_bench.demos.mixture`), decoding with the ``bridge`` statistics;
* ``libero-real-{spatial,object,goal,10,90}``: the real LIBERO benchmark (``dsd-bench[libero]``, in its own
  environment) through DSD/LIBERO-Real-v0 from its official initial states ``e % 50``; no scripted expert
  (``--policy scripted`` is refused), no demos, no RL.

Each declares its action conventions (:data:`RAW_DELTA_EEF`, :data:`LIBERO_NATIVE`): the simulated suites
consume dsd-bench's raw delta end-effector action (world frame, metres, RPY radians, gripper -1 open / +1 close)
at 20 Hz (LightTrack, LIBERO-style) or 5 Hz (Bridge); the real LIBERO consumes LIBERO's own normalized OSC_POSE
input (rotation vector, 0.05 m and 0.5 rad per unit) at 20 Hz. ``dsd-bench run --video`` films the simulated
suites from their env's own camera (``render_camera``: LightTrack ``front``, LIBERO-style ``agentview``, Bridge
``3rd_view``); the real LIBERO is not filmed.

Only plain task data is imported here (no mujoco, no expert, no LIBERO).

>>> LIBERO_LONG.env_id, LIBERO_LONG.n_tasks, LIBERO_LONG.init_states, OXE5.env_id, OXE5.demos.target
('DSD/LIBERO-Long-v1', 10, 50, 'DSD/Bridge-v0', 'bridge')
>>> BRIDGE.action_spec.control_hz, LIBERO_REAL_10.action_spec.rotation, LIGHTTRACK.action_spec.gripper
(5.0, 'rotvec', (-1.0, 1.0))
"""

from __future__ import annotations

import dataclasses

from dsd_bench.actions.spec import ActionSpec
from dsd_bench.envs.bridge_tasks import BRIDGE_TASKS, CONTROL_HZ as BRIDGE_HZ, N_INIT_STATES as BRIDGE_STATES
from dsd_bench.envs.libero_real_tasks import N_INIT_STATES as REAL_STATES, real_instructions
from dsd_bench.envs.libero_tasks import N_INIT_STATES as LIBERO_STATES, SUITE_ENV_IDS, suites as libero_suites
from dsd_bench.suites.suite import DemoSource, Suite

__all__ = ["LIGHTTRACK", "LIBERO_SPATIAL", "LIBERO_OBJECT", "LIBERO_GOAL", "LIBERO_LONG", "BRIDGE", "OXE5",
           "LIBERO_REAL_SPATIAL", "LIBERO_REAL_OBJECT", "LIBERO_REAL_GOAL", "LIBERO_REAL_10", "LIBERO_REAL_90",
           "RAW_DELTA_EEF", "LIBERO_NATIVE"]

_DEMOS = "dsd_bench.demos.suite_demos"

#: dsd-bench's raw delta end-effector action at 20 Hz (the simulated envs' ``Box((7,))``); any chunk length
RAW_DELTA_EEF = ActionSpec(frame="world", mode="delta", rotation="rpy", gripper=(-1.0, 1.0), position_unit="m",
                           rotation_unit="rad", control_hz=20, arms=1)
#: LIBERO's own action (robosuite OSC_POSE input in [-1, 1]: 0.05 m, 0.5 rad per unit, axis-angle), 20 Hz
LIBERO_NATIVE = dataclasses.replace(RAW_DELTA_EEF, rotation="rotvec", position_unit=0.05, rotation_unit=0.5)


def _task_ids(n: int) -> tuple[dict, ...]:
    return tuple({"task_id": i} for i in range(n))


LIGHTTRACK = Suite(
    name="lighttrack", env_id="DSD/LightTrack-v0",
    tasks=("trace the triangle with the light and return to the start",),
    task_kwargs=({"shape": "triangle"},), default_episodes=10,
    scripted="dsd_bench.experts.lighttrack:LightTrackScriptedPolicy",
    scorer="dsd_bench.suites.suite:LightTrackScorer",
    env_kwargs={"obs_mode": "state"},  # image policies ask for images through their env_overrides
    demos=DemoSource(f"{_DEMOS}:lighttrack_demos", "lighttrack", episodes=50, images=True),
    action_spec=RAW_DELTA_EEF, render_camera="front")


def _libero(name: str, tasks) -> Suite:
    return Suite(
        name=f"libero-{name}", env_id=SUITE_ENV_IDS[name], tasks=tasks, task_kwargs=_task_ids(len(tasks)),
        default_episodes=50, scripted=f"dsd_bench.experts.libero:Libero{name.capitalize()}ScriptedPolicy",
        env_kwargs={"obs_mode": "state"}, init_states=LIBERO_STATES, train_split=True,
        demos=DemoSource(f"{_DEMOS}:libero_demos", "libero-style", episodes=50, options={"suite": name}),
        action_spec=RAW_DELTA_EEF, render_camera="agentview")


_LIBERO = {name: _libero(name, tasks) for name, tasks in libero_suites().items()}
LIBERO_SPATIAL, LIBERO_OBJECT, LIBERO_GOAL, LIBERO_LONG = (_LIBERO[k] for k in ("spatial", "object", "goal", "long"))

BRIDGE = Suite(
    name="bridge", env_id="DSD/Bridge-v0", tasks=tuple(t.instruction for t in BRIDGE_TASKS),
    task_kwargs=_task_ids(len(BRIDGE_TASKS)), default_episodes=BRIDGE_STATES, init_states=BRIDGE_STATES,
    scripted="dsd_bench.experts.bridge:BridgeScriptedPolicy", env_kwargs={"obs_mode": "state"},
    demos=DemoSource(f"{_DEMOS}:mixture_demos", "mixture", episodes=100, options={"datasets": ("bridge",)},
                     datasets=("bridge",), target="bridge"),
    action_spec=dataclasses.replace(RAW_DELTA_EEF, control_hz=BRIDGE_HZ), render_camera="3rd_view")

OXE5 = dataclasses.replace(
    BRIDGE, name="oxe5",
    demos=DemoSource(f"{_DEMOS}:mixture_demos", "mixture", episodes=100, target="bridge"))


def _real(name: str) -> Suite:
    tasks = real_instructions(name)
    return Suite(
        name=f"libero-real-{name}", env_id="DSD/LIBERO-Real-v0", tasks=tasks, task_kwargs=_task_ids(len(tasks)),
        default_episodes=REAL_STATES, scripted="dsd_bench.wrappers.libero_real:no_scripted_expert",
        scorer="dsd_bench.wrappers.libero_real:LiberoRealScorer", env_kwargs={"suite": name, "obs_mode": "state"},
        init_states=REAL_STATES, rl=False, action_spec=LIBERO_NATIVE)


LIBERO_REAL_SPATIAL, LIBERO_REAL_OBJECT, LIBERO_REAL_GOAL, LIBERO_REAL_10, LIBERO_REAL_90 = (
    _real(name) for name in ("spatial", "object", "goal", "10", "90"))
