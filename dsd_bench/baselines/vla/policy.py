"""The reference VLA policy: the harness policy of a trained checkpoint, and reading checkpoints.

The network is :mod:`dsd_bench.baselines.vla.model` (its names stay importable from
here); :class:`VLAPolicy` predicts one chunk of token distributions per
observation, decodes it (:mod:`dsd_bench.tokenizers.decoding`) and returns raw actions.
"""

from __future__ import annotations

import numpy as np

from dsd_bench._io import sha256_file
from dsd_bench.baselines.vla.model import (INSTRUCTION_ENCODERS, OBS_MODES, TRUNKS, MissingDependencyError,  # noqa: F401
                                       ModelConfig, WordVocab, build_model, require_torch, weighted_token_loss)
from dsd_bench.errors import DSDBenchError, ShapeError
from dsd_bench.harness.policies import STATE_CLIPS, check_state_clip  # noqa: F401  (re-exported)

__all__ = ["INFERENCE_ROWS", "STATE_CLIPS", "check_state_clip", "training_state_range", "VLAPolicy", "load_checkpoint_policy", "read_checkpoint", "CheckpointError", "CHECKPOINT_FORMAT",
           "CHECKPOINT_FILES", "CHECKSUMS_KEY", "sha256_file", "config_sha256", "verify_checksums", "load_tensors", "ModelConfig", "WordVocab", "build_model", "require_torch", "OBS_MODES"]
# --- checkpoints: reading (writing is in dsd_bench.baselines.vla.train) ----------------------------------------------

CHECKPOINT_FORMAT = "dsd-bench-vla"
INFERENCE_ROWS = 16
"""every forward pass and every decode runs on blocks of exactly this many rows (the last padded with copies of its
last row): torch's matrix-vector and matrix-matrix kernels round differently, so without it a row's logits would
depend on how many observations share the call (1 or 2 rows differ in the last bits from 4, 8 or 16, measured
here), and a batched harness, a served policy and a single ``act`` would not give the same tokens. 16 rows cost
11 ms on one thread here against 7 ms for one row, so a worker playing 16 episodes side by side pays 0.7 ms per
chunk"""
MODEL_FILE, CONFIG_FILE, CODEC_FILE, STATS_FILE = ("model.safetensors", "config.json", "codec.json",
                                                   "dataset_statistics.json")
CHECKPOINT_FILES = (MODEL_FILE, CONFIG_FILE, CODEC_FILE, STATS_FILE)


CHECKSUMS_KEY = "sha256"


def training_state_range(path, state_dim: int) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)``: each state channel's [min, max] over the training demos of the checkpoint at ``path`` (every
    dataset's ``proprio`` block of ``dataset_statistics.json`` together), as float32 ``(state_dim,)``."""
    import json
    from pathlib import Path

    blocks = json.loads((Path(path) / STATS_FILE).read_text())
    found = [b["proprio"] for b in blocks.values() if isinstance(b, dict) and isinstance(b.get("proprio"), dict)]
    if not found or any(len(p.get("min", ())) != state_dim or len(p.get("max", ())) != state_dim for p in found):
        raise CheckpointError(f"state_clip='range': checkpoint {str(path)!r}: {STATS_FILE} holds no proprio min/max "
                              f"of {state_dim} channels (found {[len(p.get('min', ())) for p in found]}); expected the "
                              "training demos' state range that `dsd-bench train` records")
    low = np.min([np.asarray(p["min"], np.float32) for p in found], axis=0)
    high = np.max([np.asarray(p["max"], np.float32) for p in found], axis=0)
    return low, high


class CheckpointError(DSDBenchError, ValueError):
    """A checkpoint directory is missing a file, holds a damaged one, or is not a dsd-bench VLA checkpoint."""




def config_sha256(config: dict) -> str:
    """Hex SHA-256 of ``config.json``'s content (canonical JSON, sorted keys) without its own entry in ``sha256``.

    ``config.json`` cannot hold the hash of its own bytes; it holds the hash of what it
    says, so an edited value is caught while re-indenting the file is not.
    """
    import hashlib
    import json

    sums = {k: v for k, v in (config.get(CHECKSUMS_KEY) or {}).items() if k != CONFIG_FILE}
    text = json.dumps({**config, CHECKSUMS_KEY: sums}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def verify_checksums(path, config: dict) -> None:
    """Check every file hash in ``config["sha256"]`` (a checkpoint from before the hashes has none: nothing to check).

    A mismatch raises :class:`CheckpointError` naming the file.
    """
    from pathlib import Path

    sums = config.get(CHECKSUMS_KEY)
    if sums is None:
        return
    if not isinstance(sums, dict) or not all(isinstance(v, str) and "/" not in k and k not in ("", ".", "..")
                                             for k, v in sums.items()):
        raise CheckpointError(f"checkpoint {str(path)!r}: {CONFIG_FILE} {CHECKSUMS_KEY}: expected "
                              f"{{file name: hex SHA-256}}, received {sums!r:.80}")
    for name, want in sums.items():
        got = config_sha256(config) if name == CONFIG_FILE else (
            sha256_file(Path(path) / name) if (Path(path) / name).is_file() else None)
        if got != want:
            what = "is missing" if got is None else f"has SHA-256 {got[:16]}..., not {want[:16]}..."
            edited = "edited or damaged" if name == CONFIG_FILE else "damaged, truncated or replaced"
            raise CheckpointError(f"checkpoint {str(path)!r}: {name} {what} as recorded in {CONFIG_FILE}: the file "
                                  f"was {edited}; re-download or retrain the checkpoint")


def load_tensors(path) -> dict:
    """The tensors of a safetensors file; a damaged one raises :class:`CheckpointError` naming it."""
    require_torch()
    from safetensors.torch import load_file

    try:
        return load_file(str(path))
    except Exception as exc:   # safetensors' SafetensorError, OSError, or a torch error on bad data
        raise CheckpointError(f"{path}: not a readable safetensors file ({type(exc).__name__}: {str(exc)[:120]}); "
                              "the file is damaged or truncated: re-download or retrain the checkpoint") from None


def read_checkpoint(path):
    """``(model, codec, config)`` from a checkpoint directory; reads only safetensors and JSON (no code runs).

    ``config`` is the parsed ``config.json``; the model is in eval mode on the CPU.
    The SHA-256 of every file that ``config.json`` records (:func:`verify_checksums`)
    is checked first; a damaged or mismatched file raises :class:`CheckpointError`
    naming it.
    """
    import json
    from pathlib import Path

    from dsd_bench.codecs import codec_from_json

    require_torch()

    path = Path(path)
    if not path.is_dir():
        raise CheckpointError(f"checkpoint: expected a directory with {list(CHECKPOINT_FILES)}, received {str(path)!r}")
    missing = [f for f in CHECKPOINT_FILES if not (path / f).is_file()]
    if missing:
        raise CheckpointError(f"checkpoint {str(path)!r}: missing {missing} (expected {list(CHECKPOINT_FILES)}; "
                              "train one with `dsd-bench train`)")
    try:
        config = json.loads((path / CONFIG_FILE).read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"checkpoint {str(path)!r}: {CONFIG_FILE} is not valid JSON ({exc})") from exc
    if not isinstance(config, dict) or config.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"checkpoint {str(path)!r}: {CONFIG_FILE} format: expected {CHECKPOINT_FORMAT!r}, "
                              f"received {config.get('format') if isinstance(config, dict) else type(config).__name__!r}")
    verify_checksums(path, config)
    try:
        codec = codec_from_json(path / CODEC_FILE)
    except Exception as exc:
        raise CheckpointError(f"checkpoint {str(path)!r}: {CODEC_FILE} is not a readable codec "
                              f"({type(exc).__name__}: {str(exc)[:120]})") from None
    try:
        cfg = ModelConfig.from_dict(config["model"])
        model = build_model(cfg, config["n_positions"], config["vocab_size"], config["state_dim"],
                            len(config["instruction_vocab"]))
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, DSDBenchError):
            raise
        raise CheckpointError(f"checkpoint {str(path)!r}: {CONFIG_FILE} does not describe a model "
                              f"({type(exc).__name__}: {exc})") from None
    weights = load_tensors(path / MODEL_FILE)
    try:
        result = model.load_state_dict(weights, strict=False)
    except RuntimeError as exc:   # a tensor of another shape than config.json's model
        raise CheckpointError(f"checkpoint {str(path)!r}: weights do not match config.json: "
                              f"{str(exc).splitlines()[-1].strip()[:200]}") from None
    if result.missing_keys or result.unexpected_keys:
        raise CheckpointError(f"checkpoint {str(path)!r}: weights do not match config.json: missing "
                              f"{result.missing_keys[:5]}, unexpected {result.unexpected_keys[:5]}")
    model.eval()
    return model, codec, config


class VLAPolicy:
    """The harness policy of a trained checkpoint (:mod:`dsd_bench.harness.policies` protocol).

    ``act(observation)`` predicts one categorical distribution per token position in
    one pass, reads a token from each by ``decode`` (one of
    :data:`~dsd_bench.tokenizers.decoding.DECODINGS`, see
    :func:`~dsd_bench.tokenizers.decoding.decode_tokens`; default ``"argmax"``, the
    most likely token: deterministic, so a rollout depends only on the episode's env
    seed), decodes the chunk with the checkpoint's codec into a raw
    ``(chunk_len, 7)`` chunk and returns its first ``horizon`` actions (default: the
    checkpoint's ``horizon``, 10 of 20 steps, then it re-plans from the new
    observation). Malformed decodes (FAST sequences, zero-norm DSD directions) are
    repaired with a warning (``strict=False``) and counted in ``decode_repairs``.

    ``decode="median"``/``"expectation"`` need an ordinal codec (BIN, DSD-BIN, BEAST,
    DSD-BEAST; FAST's BPE ids are refused with a
    :class:`~dsd_bench.tokenizers.decoding.DecodingError`). ``decode="sample"`` draws
    from ``softmax(logits / temperature)`` with a generator that :meth:`reset` seeds
    from the episode seed (``np.random.default_rng(task.seed)``): same seed, same
    tokens. ``temperature`` also applies to ``median`` and ``expectation`` and must be
    1 for ``argmax``. The choice is recorded in ``decode`` and ``temperature``;
    ``name`` stays ``vla-<codec>``.

    ``env_overrides`` asks the harness for the observations it was trained on
    (``{"obs_mode": "image", "width": s, "height": s}``, or ``{"obs_mode": "state"}``).

    ``state_clip="range"`` (with ``state_range``, :func:`training_state_range`) clips every channel of the state input
    to the training demos' [min, max] before the network sees it. A channel the demos never vary (an empty object
    slot, a fixture's pose) then stays at its one value: the standardization divides it by its std plus 1e-3, so a
    1 cm change would otherwise reach the network ten standard deviations out. ``"none"`` (the default) passes the
    state as it arrives.
    """

    outputs = "actions"

    def __init__(self, model, codec, config: dict, horizon: int | None = None, decode: str = "argmax",
                 temperature: float = 1.0, state_clip: str = "none", state_range=None):
        from dsd_bench.tokenizers.decoding import check_decoding, check_temperature, is_ordinal

        self.model, self.codec, self.config = model, codec, config
        self.name = f"vla-{codec.name}"
        h = int(config.get("horizon", codec.chunk_len) if horizon is None else horizon)
        if not 1 <= h <= codec.chunk_len:
            raise ShapeError(f"horizon: expected 1..{codec.chunk_len} (the chunk length), received {h}")
        self.horizon = h
        self.decode = check_decoding(decode, codec, temperature=temperature)
        self.temperature = check_temperature(temperature)
        self.ordinal = is_ordinal(codec)
        self.vocab = WordVocab(list(config["instruction_vocab"]))
        mc = model.cfg
        self.env_overrides = ({"obs_mode": "image", "width": mc.image_size, "height": mc.image_size}
                              if mc.uses_image else {"obs_mode": "state"})
        self.state_keys = tuple(config.get("state_keys", ("state",)))
        self.state_clip = check_state_clip(state_clip)
        if self.state_clip == "range" and not mc.uses_state:
            raise ShapeError(f"state_clip='range': this policy sees {mc.obs!r} observations, no state input to clip; "
                             "expected state_clip='none'")
        if self.state_clip == "range" and (state_range is None or len(state_range) != 2):
            raise ShapeError("state_clip='range': expected state_range=(low, high), the training demos' per-channel "
                             f"state range (training_state_range), received {type(state_range).__name__}")
        self._state_range = None if self.state_clip == "none" else tuple(np.asarray(v, np.float32) for v in state_range)
        # a co-trained codec holds every training dataset's statistics: decode with the target's
        self.target = config.get("dataset") if config.get("dataset") in codec.datasets else None
        self.decode_repairs = 0
        self._rng = None

    def reset(self, task) -> None:
        self.task = task
        self._rng = np.random.default_rng(task.seed)

    def predict_logits(self, observations: list[dict]) -> np.ndarray:
        """``(B, L, V)`` float32 logits (one distribution per token position) for a list of observations.

        The forward pass runs on blocks of exactly :data:`INFERENCE_ROWS` rows, so each row's logits are the same
        whichever observations share the call."""
        n = len(observations)
        padded = list(observations) + [observations[-1]] * (-n % INFERENCE_ROWS)
        return np.concatenate([self._forward(padded[i:i + INFERENCE_ROWS])
                               for i in range(0, len(padded), INFERENCE_ROWS)])[:n]

    def _forward(self, observations: list[dict]) -> np.ndarray:
        torch = require_torch()
        mc = self.model.cfg
        batch = {"words": self.vocab.encode([o["instruction"] for o in observations], mc.max_words)}
        if mc.uses_image:
            if any("image" not in o for o in observations):
                raise ShapeError("observation: this policy needs 'image' (make the env with obs_mode='image', "
                                 f"width=height={mc.image_size}); received keys {sorted(observations[0])}")
            batch["image"] = np.stack([o["image"] for o in observations])
        if mc.uses_state:
            missing = [k for k in self.state_keys if k not in observations[0]]
            if missing:
                raise ShapeError(f"observation: this policy's state input needs {list(self.state_keys)}; "
                                 f"received keys {sorted(observations[0])}")
            batch["state"] = np.stack([np.concatenate([np.asarray(o[k], np.float32).ravel() for k in self.state_keys])
                                       for o in observations])
            if self._state_range is not None:
                batch["state"] = np.clip(batch["state"], *self._state_range)
        with torch.inference_mode():
            logits = self.model(self.model.prepare(batch))
        return logits.numpy()

    def predict_tokens(self, observations: list[dict]) -> np.ndarray:
        """``(B, L)`` tokens for a list of observations, read from :meth:`predict_logits` by ``decode``.

        ``sample`` draws from the generator seeded by :meth:`reset` (one uniform per
        position per call), so it needs ``reset(task)`` first.
        """
        from dsd_bench.tokenizers.decoding import DecodingError, decode_tokens

        if self.decode == "sample" and self._rng is None:
            raise DecodingError("decode='sample': the sampler is seeded from the episode seed; call reset(task) "
                                "before predict_tokens/act")
        logits = self.predict_logits(observations)
        # the head predicts the codec's ids (vocab_size == n_bins for BIN and BEAST); a larger head's extra ids
        # are excluded rather than decoded
        n_valid = self.codec.vocab_size if logits.shape[-1] > self.codec.vocab_size else None
        return decode_tokens(logits, self.decode, ordinal=self.ordinal, temperature=self.temperature,
                             rng=self._rng, n_valid=n_valid)

    def act(self, observation) -> np.ndarray:
        return self.act_batch([observation])[0]

    def act_batch(self, observations: list, rngs: list | None = None) -> list[np.ndarray]:
        """One chunk of raw actions per observation from one forward pass: what :meth:`act` returns for each.

        ``rngs``: one generator per observation for ``decode="sample"`` (the harness seeds each from its episode's
        seed, as :meth:`reset` does); default the one :meth:`reset` seeded, for all. Each row's tokens are read
        from its own logits, and the forward pass and the decode run on blocks of :data:`INFERENCE_ROWS` rows, so
        a chunk never depends on its batch companions.
        """
        from dsd_bench.tokenizers.decoding import DecodingError, decode_tokens

        if rngs is not None and len(rngs) != len(observations):
            raise ShapeError(f"rngs: expected one generator per observation ({len(observations)}), received "
                             f"{len(rngs)}")
        if self.decode == "sample" and rngs is None:
            tokens = self.predict_tokens(observations)
        else:
            logits = self.predict_logits(observations)
            n_valid = self.codec.vocab_size if logits.shape[-1] > self.codec.vocab_size else None
            if self.decode == "sample" and any(not isinstance(r, np.random.Generator) for r in rngs):
                raise DecodingError("rngs: decode='sample' needs one numpy.random.Generator per observation")
            tokens = np.stack([decode_tokens(logits[i:i + 1], self.decode, ordinal=self.ordinal,
                                             temperature=self.temperature, n_valid=n_valid,
                                             rng=None if rngs is None else rngs[i])[0]
                               for i in range(len(observations))])
        return [np.asarray(a, np.float64)[: self.horizon] for a in self.decode_rows(tokens)]

    def decode_rows(self, tokens: np.ndarray) -> np.ndarray:
        """The codec's ``(B, chunk_len, D)`` decode of ``(B, L)`` tokens in blocks of exactly :data:`INFERENCE_ROWS`
        rows (the last padded with copies of its last row), so that a codec whose decode multiplies matrices (BEAST's
        B-spline basis) gives each row the same bits whatever rows share its call. Malformed rows are repaired
        (``strict=False``) and each one counts once in :attr:`decode_repairs`."""
        import warnings

        n = len(tokens)
        padded = np.concatenate([tokens, np.repeat(tokens[-1:], -n % INFERENCE_ROWS, axis=0)])
        blocks = []
        for start in range(0, len(padded), INFERENCE_ROWS):
            block = padded[start:start + INFERENCE_ROWS]
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                blocks.append(self.codec.decode(block, dataset=self.target, strict=False))
            if caught:   # a warning is per call: count the block's own rows that needed a repair
                self.decode_repairs += sum(self._needs_repair(row) for row in block[:max(0, n - start)])
        return np.concatenate(blocks)[:n]

    def _needs_repair(self, row: np.ndarray) -> bool:
        import warnings

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self.codec.decode(row[None], dataset=self.target, strict=False)
        return bool(caught)


def load_checkpoint_policy(path, horizon: int | None = None, decode: str = "argmax",
                           temperature: float = 1.0, state_clip: str = "none") -> VLAPolicy:
    """A :class:`VLAPolicy` from a checkpoint directory (see :func:`read_checkpoint`).

    ``decode`` and ``temperature``: how tokens are read from the predicted
    distributions (see :class:`VLAPolicy`); an unknown or inapplicable decoding is
    refused before the weights are read. ``state_clip="range"``: the state input clipped
    to the training demos' range (:func:`training_state_range`).
    """
    from dsd_bench.tokenizers.decoding import check_decoding

    check_decoding(decode, temperature=temperature)
    check_state_clip(state_clip)
    model, codec, config = read_checkpoint(path)
    state_range = training_state_range(path, config["state_dim"]) if state_clip == "range" and model.cfg.uses_state \
        else None
    return VLAPolicy(model, codec, config, horizon=horizon, decode=decode, temperature=temperature,
                     state_clip=state_clip, state_range=state_range)
