"""dsd-bench's Gymnasium environments, registered under the ``DSD/`` namespace.

Registration is cheap (string entry points; nothing imports :mod:`mujoco` until an
env is made) and runs when :mod:`dsd_bench` is imported:

>>> import gymnasium as gym
>>> import dsd_bench
>>> "DSD/LightTrack-v0" in gym.registry
True
"""

from __future__ import annotations

__all__ = ["register_envs", "ENV_IDS"]

#: Every env id this package registers, with its entry point.
ENV_IDS: dict[str, str] = {
    "DSD/LightTrack-v0": "dsd_bench.envs.light_track:LightTrackEnv",
}


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS` with Gymnasium (idempotent)."""
    import gymnasium

    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)
