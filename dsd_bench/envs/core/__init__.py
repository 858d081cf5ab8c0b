"""Shared building blocks of the dsd-bench MuJoCo suites: the arm, its controller, rendering.

* :mod:`~dsd_bench.envs.core.arm`: the 7-DoF Franka-like primitive arm and scene MJCF;
* :mod:`~dsd_bench.envs.core.widowx`: 6-DoF arm descriptions (WidowX-like, UR5-like) and their MJCF;
* :mod:`~dsd_bench.envs.core.controller`: delta-EEF control (goal pose, DLS IK, servos);
* :mod:`~dsd_bench.envs.core.render`: headless camera rendering and pinhole projection;
* :mod:`~dsd_bench.envs.core.options`: argument checks shared by the env constructors;
* :mod:`~dsd_bench.envs.core.shaping`: the potentials of the envs' ``reward_type="dense"`` (numpy only);
* :mod:`~dsd_bench.envs.core.cabinet`, :mod:`~dsd_bench.envs.core.microwave`,
  :mod:`~dsd_bench.envs.core.caddy`: articulated and compartmented fixtures of the
  LIBERO-style scenes (MJCF builders and their geometry; no :mod:`mujoco` import).

Importing this package imports nothing heavy; the submodules import :mod:`mujoco`.
It sets ``MUJOCO_GL=egl`` unless the variable is already set, because MuJoCo picks
its OpenGL backend once, when it is first imported, and every env here renders
headless.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
