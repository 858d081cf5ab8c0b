"""The environments a Stable-Baselines3 agent trains on: a suite's task with a chosen action representation.

:func:`make_rl_env` builds one task of a harness suite without the instruction (SB3
takes no ``Text`` space), with the suite's dense reward by default, its observation
flattened to one ``Box`` and one of three action representations:

* ``"raw"``: the env's delta-EEF action, rescaled per dimension to ``[-1, 1]``;
* ``"dsd"``: :class:`~dsd_bench.wrappers.DSDActionWrapper`'s ``(s_pos, s_ori, g,
  n_pos, n_ori)``, rescaled the same way (SB3's advice for continuous actions, so that
  neither space is favoured by its units);
* a codec name (``"BIN"``, ``"DSD-BIN"``, ...): a ``MultiDiscrete`` space of one
  single-step chunk of that codec's tokens
  (:class:`~dsd_bench.wrappers.TokenizedActionWrapper`), the codec fitted on the
  task's scripted demonstrations (:func:`fit_task_codec`).

Suites whose env has training initial states (``Suite.train_split``: the LIBERO-style ones) train from them
(:class:`TrainInitStates`), never from the 50 evaluation states the harness plays. Any registered suite with
``Suite.rl`` (an env with a ``reward_type`` option) can be trained on.

>>> env = make_rl_env(RLTask("lighttrack"), "dsd")
>>> env.action_space.shape, env.observation_space.shape
((9,), (7,))
>>> obs, info = env.reset(seed=0)
>>> to_raw = native_action_fn(env)
>>> to_raw(-np.ones(9))[:3]          # the smallest translation scale: no motion
array([0., 0., 0.])
>>> env.close()
"""

from __future__ import annotations

import dataclasses
import numbers

import gymnasium as gym
import numpy as np

from dsd_bench.errors import ArgumentTypeError, UnknownNameError

__all__ = ["RLTask", "CONTINUOUS_ACTIONS", "check_action", "make_rl_env", "native_action_fn", "fit_task_codec",
           "TrainInitStates", "N_TRAIN_STATES", "REWARD_TYPES"]

CONTINUOUS_ACTIONS = ("raw", "dsd")
REWARD_TYPES = ("sparse", "dense")
N_TRAIN_STATES = 50
"""LIBERO-style training episodes start from training initial state ``0..49`` (drawn per reset)."""


@dataclasses.dataclass(frozen=True)
class RLTask:
    """One task of a harness suite, as an RL agent sees it: ``suite`` (a registered suite with ``rl``: lighttrack,
    libero-*, bridge, oxe5, a plugin's), ``task`` (its id), the ``reward_type`` and an optional episode step limit
    ``max_steps``."""

    suite: str
    task: int = 0
    reward_type: str = "dense"
    max_steps: int | None = None

    def __post_init__(self):
        from dsd_bench.suites.suite import get_suite, suite_names

        suite = get_suite(self.suite)
        if not suite.rl:
            raise UnknownNameError(f"suite: {suite.name!r} is not an RL suite (its Suite.rl is False: no env with a "
                                   f"dense reward_type here); expected one of "
                                   f"{[n for n in suite_names() if get_suite(n).rl]}")
        if isinstance(self.task, bool) or not isinstance(self.task, numbers.Integral):
            raise ArgumentTypeError(f"task: expected an integer task id, received {self.task!r}")
        suite.check_task(int(self.task))
        if self.reward_type not in REWARD_TYPES:
            raise UnknownNameError(f"reward_type: expected one of {list(REWARD_TYPES)}, received {self.reward_type!r}")
        if self.max_steps is not None and (isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int)
                                           or self.max_steps < 1):
            raise ArgumentTypeError(f"max_steps: expected a positive integer or None, received {self.max_steps!r}")
        object.__setattr__(self, "suite", suite.name)
        object.__setattr__(self, "task", int(self.task))

    @property
    def env_overrides(self) -> dict:
        """What the harness passes to ``gym.make`` to play this task as the agent trained on it."""
        return {"reward_type": self.reward_type, **({"max_steps": self.max_steps} if self.max_steps else {})}

    def make_base_env(self) -> gym.Env:
        from dsd_bench.suites.suite import get_suite

        return get_suite(self.suite).make_env(self.task, instruction=False, **self.env_overrides)


def check_action(action: str) -> str:
    """``action`` if it is ``raw``, ``dsd`` or a codec name, else an error listing them."""
    from dsd_bench.codecs import CODEC_NAMES, is_codec_name

    if action in CONTINUOUS_ACTIONS or (isinstance(action, str) and is_codec_name(action)):
        return action
    raise UnknownNameError(f"action: expected 'raw', 'dsd' or a codec name ({', '.join(CODEC_NAMES)}), "
                           f"received {action!r}")


class TrainInitStates(gym.Wrapper):
    """Resets a LIBERO-style env from training initial state ``rng.integers(n)`` (split ``"train"``), ``rng``
    seeded by ``reset(seed=...)``."""

    def __init__(self, env: gym.Env, n: int = N_TRAIN_STATES):
        super().__init__(env)
        self.n = int(n)
        self._rng = None

    def reset(self, *, seed=None, options=None):
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        index = int(self._rng.integers(self.n))
        return self.env.reset(seed=seed, options={"init_state": index, "split": "train", **(options or {})})


def _task_chunks(task: RLTask, episodes: int, seed: int) -> np.ndarray:
    """``(N, 1, 7)`` raw actions of ``episodes`` scripted demonstrations of ``task`` (training starts only)."""
    if task.suite == "lighttrack":
        from dsd_bench.demos.lighttrack import generate_demos

        demos = generate_demos(n_speeds=5, reps=max(1, -(-episodes // 5)), seed=seed, progress=False)
        return np.concatenate([d.actions for d in demos])[:, None]
    from dsd_bench.suites.suite import get_suite
    from dsd_bench.harness.workers import check_chunk, task_info

    suite = get_suite(task.suite)
    env = suite.make_env(task.task)
    policy, actions = suite.make_scripted_policy(), []
    try:
        for e in range(episodes):
            info = task_info(suite, (task.task, e, seed + e), env.action_space)
            options = {"init_state": e, "split": "train"} if suite.train_split else info.options
            policy.reset(dataclasses.replace(info, options=options))
            obs, _ = env.reset(seed=seed + e, options=options)
            done = False
            while not done:
                for a in check_chunk(policy.act(obs), env.action_space.shape[0], "scripted"):
                    obs, _, terminated, truncated, _ = env.step(a)
                    actions.append(a)
                    done = terminated or truncated
                    if done:
                        break
    finally:
        env.close()
    return np.asarray(actions, float)[:, None]


def fit_task_codec(name: str, task: RLTask, episodes: int = 20, seed: int = 0):
    """Codec ``name`` with one-step chunks, fitted on ``episodes`` scripted demonstrations of ``task``."""
    from dsd_bench.codecs import make_codec

    codec = make_codec(name, chunk_len=1)
    codec.fit({task.suite: _task_chunks(task, episodes, seed)})
    return codec


def make_rl_env(task: RLTask, action: str, codec=None) -> gym.Env:
    """``task``'s env for an SB3 agent with the ``action`` representation (see the module docstring).

    ``codec``: the fitted one-step codec for a codec ``action`` (default: :func:`fit_task_codec`).
    """
    from gymnasium.wrappers import FlattenObservation, RescaleAction

    from dsd_bench.wrappers import DSDActionWrapper, TokenizedActionWrapper

    from dsd_bench.suites.suite import get_suite

    action = check_action(action)
    env = task.make_base_env()
    if get_suite(task.suite).train_split:
        env = TrainInitStates(env)
    if action in CONTINUOUS_ACTIONS:
        env = DSDActionWrapper(env) if action == "dsd" else env
        space = env.action_space
        env = RescaleAction(env, np.full(space.shape, -1, space.dtype), np.ones(space.shape, space.dtype))
    else:
        if codec is None:
            codec = fit_task_codec(action, task)
        if codec.chunk_len != 1:
            raise ArgumentTypeError(f"codec: expected a one-step {action} codec (chunk_len=1), received "
                                    f"chunk_len={codec.chunk_len}")
        env = TokenizedActionWrapper(env, codec, horizon=1, dataset=task.suite)
    return FlattenObservation(env)


def native_action_fn(env: gym.Env):
    """``agent action -> (7,)`` raw physical action, through ``env``'s action wrappers (outermost first).

    The harness plays the agent through this function on the suite's own env, so that
    training and evaluation map actions identically.
    """
    from dsd_bench.wrappers import TokenizedActionWrapper

    chain, e = [], env
    while isinstance(e, gym.Wrapper):
        if isinstance(e, TokenizedActionWrapper):
            codec, dataset = e.codec, e.dataset
            chain.append(lambda a: np.asarray(codec.decode(np.asarray(a, np.int64)[None], dataset=dataset))[0, 0])
        elif isinstance(e, gym.ActionWrapper):
            chain.append(e.action)
        e = e.env

    def to_raw(a):
        for f in chain:
            a = f(a)
        return np.asarray(a, np.float64)

    return to_raw
