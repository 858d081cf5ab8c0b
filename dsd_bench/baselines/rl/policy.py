"""An SB3 agent's checkpoint directory and the harness policy that plays it (format ``dsd-bench-sb3``).

**Checkpoint directory** (written by :func:`write_agent_checkpoint`)::

    config.json        {"format": "dsd-bench-sb3", "run": RLConfig as JSON, "seed", "num_timesteps",
                        "environment", "sha256"}, written last
    model.zip          the agent, SB3's own format (``PPO.load`` / ``SAC.load``)
    vecnormalize.pkl   SB3's running observation normalizer
    codec.json         the fitted one-step codec (codec actions only)
    replay_buffer.pkl  SAC's replay buffer (to resume training; the harness does not read it)

``dsd-bench run --suite S --policy DIR`` plays it (the ``dsd_bench.checkpoint_formats``
entry point ``dsd-bench-sb3`` is :func:`load_sb3_policy`): observations lose the
instruction and are flattened and normalized as in training, the agent acts
deterministically (the Gaussian's mean; each token's most likely value, recorded as
decoding ``argmax``), and its action goes through the same wrappers as in training
(:func:`~dsd_bench.baselines.rl.env.native_action_fn`) to a raw physical action.

``config.json`` records the SHA-256 of every other file and of its own content under
``"sha256"``, as the reference VLA's checkpoints do
(:func:`~dsd_bench.baselines.vla.checkpoints.record_checksums`), and the environment that wrote
it (:func:`~dsd_bench.provenance.environment`). :func:`verify_agent_checkpoint` checks the
hashes before anything is unpickled (by the harness and by a resumed training): a damaged,
truncated or replaced file raises :class:`AgentCheckpointError` (a
:class:`~dsd_bench.baselines.vla.policy.CheckpointError`) naming it. A checkpoint written before
SB3 checkpoints were hashed (no ``"sha256"``) still loads, with a warning that it is
unverified: resuming its training, or training it again, writes a hashed one.
"""

from __future__ import annotations

import functools
import json
import pickle
import warnings
from pathlib import Path

import numpy as np

from dsd_bench._io import write_atomic
from dsd_bench.baselines.vla.checkpoints import record_checksums, write_json
from dsd_bench.baselines.vla.policy import CHECKSUMS_KEY, CheckpointError, verify_checksums
from dsd_bench.errors import MissingDependencyError

__all__ = ["SB3_FORMAT", "SB3Policy", "load_sb3_policy", "write_agent_checkpoint", "read_agent_config",
           "AgentCheckpointError", "verify_agent_checkpoint", "UnverifiedCheckpointWarning"]

SB3_FORMAT = "dsd-bench-sb3"
CONFIG, MODEL, NORMALIZER, CODEC, BUFFER = "config.json", "model.zip", "vecnormalize.pkl", "codec.json", \
    "replay_buffer.pkl"


class AgentCheckpointError(CheckpointError):
    """A directory that is not a complete ``dsd-bench-sb3`` checkpoint, or holds a damaged file."""


class UnverifiedCheckpointWarning(UserWarning):
    """A checkpoint from before SB3 checkpoints recorded their SHA-256 is loaded without a check."""


def require_sb3():
    try:
        import stable_baselines3
    except ImportError as exc:  # pragma: no cover - the [rl] extra is installed in CI
        raise MissingDependencyError.needs("dsd_bench.baselines.rl.train", "Stable-Baselines3", "rl") from exc
    return stable_baselines3


def _to_file(path: Path, save) -> None:
    with open(path, "wb") as f:   # SB3 writes to a file object under the name given (a path gains a suffix)
        save(f)


def write_agent_checkpoint(out, model, normalizer, config: dict, codec=None) -> Path:
    """Write ``model`` (an SB3 agent), its ``VecNormalize`` and ``config`` into the directory ``out``.

    Every file is written under a temporary name and moved into place, ``config.json``
    last: a directory with a ``config.json`` is complete.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / CONFIG).unlink(missing_ok=True)
    write_atomic(out / MODEL, lambda p: _to_file(p, model.save))
    venv = normalizer.venv
    normalizer.venv = None   # VecNormalize pickles without its env
    try:
        write_atomic(out / NORMALIZER, lambda p: p.write_bytes(pickle.dumps(normalizer)))
    finally:
        normalizer.venv = venv
    names = [MODEL, NORMALIZER]
    if codec is not None:
        write_atomic(out / CODEC, codec.to_json)
        names.append(CODEC)
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        write_atomic(out / BUFFER, lambda p: _to_file(p, model.save_replay_buffer))
        names.append(BUFFER)
    from dsd_bench.provenance import environment

    write_json(out / CONFIG, record_checksums(out, {"format": SB3_FORMAT, **config, "environment": environment()},
                                              names))
    return out


def read_agent_config(path) -> dict:
    """``config.json`` of a complete checkpoint directory, else :class:`AgentCheckpointError`."""
    path = Path(path)
    try:
        config = json.loads((path / CONFIG).read_text())
    except (FileNotFoundError, json.JSONDecodeError) as exc:
        raise AgentCheckpointError(f"checkpoint {str(path)!r}: expected a complete dsd-bench-sb3 checkpoint "
                                   f"(config.json, written last), found none readable ({exc})") from None
    if config.get("format") != SB3_FORMAT or not (path / MODEL).is_file() or not (path / NORMALIZER).is_file():
        raise AgentCheckpointError(f"checkpoint {str(path)!r}: expected format {SB3_FORMAT!r} with {MODEL} and "
                                   f"{NORMALIZER}, received format {config.get('format')!r}")
    return config


def verify_agent_checkpoint(path) -> dict:
    """``config.json`` of a complete checkpoint whose files have the SHA-256 it records (checked before anything
    is unpickled), else :class:`AgentCheckpointError` naming the file; one without hashes (older) gets an
    :class:`UnverifiedCheckpointWarning`."""
    path = Path(path)
    config = read_agent_config(path)
    if CHECKSUMS_KEY not in config:
        warnings.warn(f"checkpoint {str(path)!r}: {CONFIG} records no SHA-256 of its files (written before dsd-bench "
                      "hashed SB3 checkpoints), so a damaged file cannot be detected; loading it unverified (resume "
                      "or rerun its training to write a hashed checkpoint)", UnverifiedCheckpointWarning, stacklevel=2)
        return config
    try:
        verify_checksums(path, config)
    except CheckpointError as exc:
        raise AgentCheckpointError(str(exc)) from None
    return config


def load_normalizer(path):
    with open(Path(path) / NORMALIZER, "rb") as f:
        norm = pickle.load(f)
    norm.training = False
    return norm


class SB3Policy:
    """The harness protocol (``reset(task)``, ``act(observation)``) over an SB3 agent's checkpoint."""

    outputs = "actions"

    def __init__(self, path):
        import gymnasium as gym

        from dsd_bench.baselines.rl.train import RLConfig, algo_class
        from dsd_bench.baselines.rl.env import CONTINUOUS_ACTIONS, make_rl_env, native_action_fn

        require_sb3()
        self.path = Path(path)
        meta = verify_agent_checkpoint(self.path)
        self.config = RLConfig.from_json(meta["run"])
        self.num_timesteps = int(meta.get("num_timesteps", 0))
        self.name = f"sb3-{self.config.algo}-{self.config.action}"
        codec = None
        if self.config.action not in CONTINUOUS_ACTIONS:
            from dsd_bench.codecs import codec_from_json

            codec = codec_from_json(self.path / CODEC)
            self.codec, self.decode, self.temperature = codec, "argmax", 1.0
        env = make_rl_env(self.config.task, self.config.action, codec=codec)
        self._flatten = functools.partial(gym.spaces.flatten, env.env.observation_space)  # the Dict, unflattened
        self._keys = tuple(env.env.observation_space.spaces)
        self._to_raw = native_action_fn(env)
        env.close()
        self.model = algo_class(self.config.algo).load(str(self.path / MODEL), device="cpu")
        self.normalizer = load_normalizer(self.path)
        self.env_overrides = self.config.task.env_overrides

    def reset(self, task) -> None:
        pass  # deterministic: nothing to seed

    def act(self, observation) -> np.ndarray:
        flat = self._flatten({k: observation[k] for k in self._keys})
        x = self.normalizer.normalize_obs(np.asarray(flat, np.float32)[None])
        action, _ = self.model.predict(x, deterministic=True)
        return self._to_raw(action[0])[None]


def load_sb3_policy(path, decode: str | None = None, temperature: float | None = None, **kwargs) -> SB3Policy:
    """The ``dsd-bench-sb3`` checkpoint format's loader (an entry point of ``dsd_bench.checkpoint_formats``).

    The agent acts deterministically, so only the default decoding applies.
    """
    from dsd_bench.tokenizers.decoding import DecodingError

    if decode not in (None, "argmax") or temperature not in (None, 1.0):
        raise DecodingError(f"decode: an SB3 agent acts deterministically (the mode of its action "
                            f"distribution); expected decode='argmax', temperature=1.0, received decode={decode!r}, "
                            f"temperature={temperature!r}")
    return SB3Policy(path)
