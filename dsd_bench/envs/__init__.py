"""dsd-bench's Gymnasium environments, registered under the ``DSD/`` namespace.

Registration is cheap (string entry points; nothing imports :mod:`mujoco` until an
env is made) and runs when :mod:`dsd_bench` is imported:

>>> import gymnasium as gym
>>> import dsd_bench
>>> "DSD/LightTrack-v0" in gym.registry
True
"""

from __future__ import annotations

__all__ = ["register_envs", "ENV_IDS", "suites"]

#: Every env id this package registers, with its entry point.
ENV_IDS: dict[str, str] = {
    "DSD/LightTrack-v0": "dsd_bench.envs.light_track:LightTrackEnv",
    "DSD/LIBERO-Spatial-v0": "dsd_bench.envs.libero_style:LiberoSpatialEnv",
    "DSD/LIBERO-Object-v0": "dsd_bench.envs.libero_style:LiberoObjectEnv",
    "DSD/LIBERO-Goal-v0": "dsd_bench.envs.libero_style:LiberoGoalEnv",
    "DSD/LIBERO-Long-v0": "dsd_bench.envs.libero_style:LiberoLongV0Env",  # deprecated: not LIBERO-10's tasks
    "DSD/LIBERO-Long-v1": "dsd_bench.envs.libero_style:LiberoLongEnv",
    "DSD/Bridge-v0": "dsd_bench.envs.bridge_like:BridgeLikeEnv",
    # the real LIBERO benchmark (dsd-bench[libero], its own environment); the simulator is built on first reset
    "DSD/LIBERO-Real-v0": "dsd_bench.wrappers.libero_real:LiberoRealEnv",
}


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS` with Gymnasium (idempotent)."""
    import gymnasium

    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)


def suites() -> dict[str, tuple[str, ...]]:
    """The LIBERO-style suites: name -> task instructions (see :func:`dsd_bench.envs.libero_style.suites`)."""
    from dsd_bench.envs.libero_style import suites as _suites

    return _suites()
