"""Quick LightTrack evaluation outside the harness: roll a policy out and score its image-plane paths.

``dsd-bench run --suite lighttrack`` is the full harness (records, resume, workers);
:func:`evaluate_lighttrack` is the few-line version for a notebook or a test.

>>> from dsd_bench.experts.lighttrack import LightTrackScriptedPolicy
>>> r = evaluate_lighttrack(LightTrackScriptedPolicy(speed=0.01), episodes=1)   # doctest: +SKIP
"""

from __future__ import annotations

import numpy as np

__all__ = ["evaluate_lighttrack"]


def evaluate_lighttrack(policy, episodes: int = 10, seed: int = 1000, *, demos=None, shape: str = "triangle",
                        max_steps: int = 400) -> dict:
    """Roll ``policy`` out ``episodes`` times (env seeds ``seed + i``) and score the image-plane paths.

    ``demos`` (default: :func:`~dsd_bench.demos.lighttrack.generate_demos` with its
    defaults, 5 speeds x 10 repetitions) give the reference path and ``d_demo``.
    Returns ``{"dtw": [...], "score": [...], "success": [...], "mean_dtw", "mean_score",
    "d_demo"}``.
    """
    import gymnasium as gym

    import dsd_bench  # noqa: F401
    from dsd_bench.experts.protocol import TaskInfo
    from dsd_bench.harness.runner import play_episode
    from dsd_bench.metrics.path import demo_distance, path_distance, reference_path, score

    if demos is None:
        from dsd_bench.demos.lighttrack import generate_demos

        demos = generate_demos(shape, progress=False)
    pixels = [d.marker_pixel for d in demos]
    reference, d_demo = reference_path(pixels), demo_distance(pixels)
    env = gym.make("DSD/LightTrack-v0", obs_mode="state", shape=shape, max_steps=max_steps)
    low, high = tuple(env.action_space.low), tuple(env.action_space.high)
    dtws, successes = [], []
    try:
        for i in range(episodes):
            task = TaskInfo("lighttrack", 0, env.unwrapped.instruction, seed=seed + i, action_low=low, action_high=high)
            info = play_episode(env, policy, task)["info"]
            dtws.append(path_distance(info["marker_path_pixels"], reference))
            successes.append(bool(info["is_success"]))
    finally:
        env.close()
    scores = [float(score(d, d_demo)) for d in dtws]
    return {"dtw": dtws, "score": scores, "success": successes, "mean_dtw": float(np.mean(dtws)),
            "mean_score": float(np.mean(scores)), "d_demo": float(d_demo)}
