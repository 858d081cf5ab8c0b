"""``TokenizedActionWrapper``: one step = one chunk of codec tokens, decoded and executed."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from dsd_bench.errors import ArgumentTypeError, NotFittedError, ShapeError
from dsd_bench.wrappers.adapters import ActionAdapter, adapter_for

__all__ = ["TokenizedActionWrapper"]


class TokenizedActionWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The action space is ``MultiDiscrete([codec.vocab_size] * codec.tokens_per_chunk)``.

    ``step(tokens)`` decodes the chunk with ``codec.decode(tokens, dataset=dataset)``
    into ``T`` raw physical actions, maps each to the env's native action through its
    :class:`~dsd_bench.wrappers.adapters.ActionAdapter`, and executes the first
    ``horizon`` of them (default: all ``T``), stopping early at termination or
    truncation. It returns the last observation, the summed reward, the last
    ``terminated`` / ``truncated``, and the last step's ``info`` with these keys added:

    * ``"chunk_infos"``: the list of per-step info dicts;
    * ``"chunk_raw_actions"``: ``(k, D)`` raw physical actions executed (``k <= horizon``);
    * ``"chunk_native_actions"``: ``(k, D)`` the native actions sent to the env;
    * ``"chunk_steps"``: ``k``.

    The codec must be fitted. Invalid tokens raise the codec's typed error
    (:class:`~dsd_bench.errors.TokenError`).
    """

    def __init__(self, env: gym.Env, codec, horizon: int | None = None, dataset: str | None = None,
                 adapter: ActionAdapter | None = None):
        gym.utils.RecordConstructorArgs.__init__(self, codec=codec, horizon=horizon, dataset=dataset,
                                                 adapter=adapter)
        gym.Wrapper.__init__(self, env)
        for attr in ("decode", "vocab_size", "tokens_per_chunk", "chunk_len", "layout"):
            if not hasattr(codec, attr):
                raise ArgumentTypeError(f"codec: expected a dsd_bench codec (make_codec(...)), "
                                        f"received {type(codec).__name__} without {attr!r}")
        if not getattr(codec, "fitted", True):
            raise NotFittedError(f"codec {getattr(codec, 'name', codec)!r}: is not fitted; call codec.fit(...) "
                                 "with demonstration chunks (or load a fitted codec) before wrapping an env")
        self.codec = codec
        self.adapter = adapter if adapter is not None else adapter_for(env)
        if self.adapter.layout != codec.layout:
            raise ShapeError(f"codec: is for actions of {codec.layout}, but the env's adapter "
                             f"{self.adapter.name!r} describes {self.adapter.layout}")
        T = int(codec.chunk_len)
        if horizon is None:
            horizon = T
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or not 1 <= horizon <= T:
            raise ShapeError(f"horizon: expected an integer in [1, {T}] (the codec's chunk length), received {horizon!r}")
        self.horizon = int(horizon)
        self.dataset = dataset
        self.action_space = gym.spaces.MultiDiscrete(np.full(int(codec.tokens_per_chunk), int(codec.vocab_size)))

    def step(self, tokens):
        tokens = np.asarray(tokens)
        if tokens.shape != self.action_space.shape:
            raise ShapeError(f"tokens: expected shape {self.action_space.shape} (one chunk), received {tokens.shape}")
        chunk = np.asarray(self.codec.decode(tokens[None], dataset=self.dataset))[0]
        natives = self.adapter.to_native(chunk[: self.horizon])
        total, infos = 0.0, []
        obs, terminated, truncated, info = None, False, False, {}
        for k in range(self.horizon):
            obs, reward, terminated, truncated, info = self.env.step(natives[k].astype(self.env.action_space.dtype))
            total += float(reward)
            infos.append(info)
            if terminated or truncated:
                break
        n = len(infos)
        info = dict(info)
        info.update(chunk_infos=infos, chunk_raw_actions=chunk[:n], chunk_native_actions=natives[:n], chunk_steps=n)
        return obs, total, terminated, truncated, info
