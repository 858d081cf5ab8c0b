"""Per-step overhead of DSDActionWrapper (and TokenizedActionWrapper per action) over the bare env, in one run.

Run: ``python benchmarks/bench_wrappers.py [--steps 20000]``

The bare env is a physics-free 7-D delta-EEF env, so the difference is the
wrapper's own cost (target: under 20 us per step for DSDActionWrapper).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

from dsd_bench.actions import ActionLayout, ScaleNormalizer, raw_to_dsd
from dsd_bench.wrappers import DSDActionWrapper
from dsd_bench.wrappers.adapters import ActionAdapter


class BareEnv(gym.Env):
    def __init__(self):
        low = np.array([-0.05] * 3 + [-np.pi] * 3 + [-1], np.float32)
        self.action_space = gym.spaces.Box(low, -low, dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (3,))
        self.action_adapter = ActionAdapter.identity(ActionLayout(), low, -low, name="bare")
        self._obs = np.zeros(3, np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs, {}

    def step(self, action):
        return self._obs, 0.0, False, False, {}


def per_step_us(env, actions) -> float:
    env.reset(seed=0)
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / len(actions)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    raw = np.concatenate([rng.normal(0, 0.01, (args.steps, 3)), rng.normal(0, 0.1, (args.steps, 3)),
                          rng.choice([-1.0, 1.0], (args.steps, 1))], axis=1)
    dsd = [np.ascontiguousarray(d, dtype=np.float32) for d in raw_to_dsd(raw)]
    normalizer = ScaleNormalizer(high=[0.05, 0.5])
    dsd_norm = [np.ascontiguousarray(d, dtype=np.float32) for d in normalizer.normalize(raw_to_dsd(raw))]
    bare = per_step_us(BareEnv(), [a.astype(np.float32) for a in raw])
    wrapped = per_step_us(DSDActionWrapper(BareEnv()), dsd)
    wrapped_norm = per_step_us(DSDActionWrapper(BareEnv(), scale_normalizer=normalizer), dsd_norm)
    print(f"steps: {args.steps:,} (best of 3)")
    print(f"bare env step                         : {bare:7.2f} us")
    print(f"DSDActionWrapper step                 : {wrapped:7.2f} us  (overhead {wrapped - bare:6.2f} us, "
          f"{wrapped / bare:5.1f}x the bare step)")
    print(f"DSDActionWrapper + ScaleNormalizer    : {wrapped_norm:7.2f} us  (overhead {wrapped_norm - bare:6.2f} us)")


if __name__ == "__main__":
    main()
