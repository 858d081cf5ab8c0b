"""The reference VLA policy: image + instruction + proprioception -> one action chunk of tokens.

A small stand-in for the paper's Florence-2 policy (*Setup*): every input becomes a
sequence of ``d_model`` tokens, and a **bidirectional** transformer encoder runs over
them together with **one learned query per action-token position**; the output at
each query position is one categorical distribution over the codec's vocabulary,
all positions in a single parallel pass (the paper's parallel decoding; no causal
mask, no autoregression). The number of positions (``codec.tokens_per_chunk``) and
the vocabulary (``codec.vocab_size``) come from the codec, so one model class serves
BIN, DSD-BIN, BEAST, DSD-BEAST, FAST and DSD-FAST.

Inputs (``obs``: ``"image"``, ``"state"`` or ``"both"``):

* **image** ``(B, H, W, 3)`` uint8: a small strided CNN (``cnn_channels``, 3x3 kernels
  after a 5x5 stem, stride 2 each) whose final feature map is flattened into
  ``(H/2^k) * (W/2^k)`` tokens plus a learned position embedding;
* **state** ``(B, S)``: standardized with the dataset's proprio mean/std, one token by a
  2-layer MLP; the checkpoint's ``state_keys`` (default ``["state"]``) name the
  observation entries concatenated into it (the Bridge-like study uses
  ``["state", "objects"]``);
* **instruction**: word ids from a :class:`WordVocab` built over the suite's
  instructions (``<pad>`` = 0, ``<unk>`` = 1), learned embeddings + positions, padding
  masked. Another encoder plugs in through :data:`INSTRUCTION_ENCODERS`.

Loss: per-position cross-entropy weighted by ``codec.loss_weights(chunk, tau,
w_min)`` (direction tokens of near-zero-scale steps get ``w_min``; the paper's
stability trick), normalized by the sum of weights.

``torch`` is imported lazily: ``import dsd_bench`` and ``import dsd_bench.baselines``
never import it; using this module without torch raises
:class:`MissingDependencyError` naming the ``torch`` extra.

>>> import numpy as np
>>> from dsd_bench.baselines.vla import ModelConfig, WordVocab, build_model
>>> vocab = WordVocab.build(["trace the triangle"])
>>> vocab.encode(["trace the square"], max_words=4).tolist()
[[3, 2, 1, 0]]
>>> cfg = ModelConfig(obs="state", d_model=16, n_layers=1, n_heads=2)
>>> model = build_model(cfg, n_positions=6, vocab_size=11, state_dim=7, n_words=len(vocab))
>>> batch = {"state": np.zeros((2, 7), np.float32), "words": vocab.encode(["trace the triangle"] * 2, 4)}
>>> tuple(model(model.prepare(batch)).shape)
(2, 6, 11)
"""

from __future__ import annotations

import importlib
import re
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from dsd_bench.errors import DSDBenchError, ShapeError, UnknownNameError

__all__ = ["MissingDependencyError", "ModelConfig", "WordVocab", "INSTRUCTION_ENCODERS", "build_model",
           "require_torch", "OBS_MODES"]

OBS_MODES = ("image", "state", "both")
PAD, UNK = "<pad>", "<unk>"


class MissingDependencyError(DSDBenchError, ImportError):
    """An optional dependency (an extra of the package) is not installed."""


def require_torch():
    """Import and return ``torch``; without it, an error naming the ``torch`` extra."""
    try:
        return importlib.import_module("torch")
    except ImportError as exc:
        raise MissingDependencyError(
            "the reference VLA policy needs torch and safetensors: pip install 'dsd-bench[torch]' "
            f"({exc})") from exc


@dataclass
class ModelConfig:
    """Architecture of :func:`build_model` (all sizes; see the module docstring)."""

    obs: str = "both"
    image_size: int = 64
    cnn_channels: tuple = (16, 32, 64, 64)
    d_model: int = 64
    n_layers: int = 2
    n_heads: int = 4
    ff_mult: int = 2
    dropout: float = 0.0
    instruction_encoder: str = "words"
    max_words: int = 16

    def __post_init__(self):
        self.cnn_channels = tuple(int(c) for c in self.cnn_channels)
        if self.obs not in OBS_MODES:
            raise UnknownNameError(f"obs: expected one of {OBS_MODES}, received {self.obs!r}")
        if self.instruction_encoder not in INSTRUCTION_ENCODERS:
            raise UnknownNameError(f"instruction_encoder: expected one of {sorted(INSTRUCTION_ENCODERS)}, "
                                   f"received {self.instruction_encoder!r}")
        if self.d_model % self.n_heads:
            raise ShapeError(f"d_model: expected a multiple of n_heads={self.n_heads}, received {self.d_model}")
        down = 2 ** len(self.cnn_channels)
        if self.obs != "state" and (not self.cnn_channels or self.image_size % down):
            raise ShapeError(f"image_size: expected a multiple of 2^len(cnn_channels) = {down}, "
                             f"received {self.image_size}")

    @property
    def uses_image(self) -> bool:
        return self.obs in ("image", "both")

    @property
    def uses_state(self) -> bool:
        return self.obs in ("state", "both")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["cnn_channels"] = list(self.cnn_channels)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


@dataclass
class WordVocab:
    """Word-level vocabulary of instructions: lower-cased ``[a-z0-9']+`` words; 0 = ``<pad>``, 1 = ``<unk>``.

    >>> v = WordVocab.build(["Pick up the bowl.", "put the bowl on the plate"])
    >>> v.words[:4], len(v)
    (['<pad>', '<unk>', 'bowl', 'on'], 9)
    """

    words: list = field(default_factory=lambda: [PAD, UNK])

    @staticmethod
    def split(text: str) -> list[str]:
        return re.findall(r"[a-z0-9']+", str(text).lower())

    @classmethod
    def build(cls, instructions) -> "WordVocab":
        seen = sorted({w for t in instructions for w in cls.split(t)})
        return cls([PAD, UNK] + seen)

    def __len__(self) -> int:
        return len(self.words)

    def encode(self, instructions, max_words: int) -> np.ndarray:
        """``(B, max_words)`` int64 word ids (truncated; padded with 0)."""
        index = {w: i for i, w in enumerate(self.words)}
        out = np.zeros((len(instructions), max_words), np.int64)
        for b, text in enumerate(instructions):
            ids = [index.get(w, 1) for w in self.split(text)][:max_words]
            out[b, :len(ids)] = ids
        return out


def _words_encoder(cfg: ModelConfig, n_words: int):
    """Learned word embeddings + learned positions: ``(B, W) ids -> (B, W, d) tokens, (B, W) pad mask``."""
    torch = require_torch()
    nn = torch.nn

    class WordsEncoder(nn.Module):
        def __init__(self):
            super().__init__()
            self.embed = nn.Embedding(n_words, cfg.d_model, padding_idx=0)
            self.pos = nn.Parameter(torch.zeros(1, cfg.max_words, cfg.d_model))
            nn.init.normal_(self.pos, std=0.02)

        def forward(self, ids):
            return self.embed(ids) + self.pos[:, :ids.shape[1]], ids == 0

    return WordsEncoder()


#: Instruction encoders by name: ``factory(cfg, n_words) -> module``, ``module(ids) -> (tokens, pad_mask)``.
INSTRUCTION_ENCODERS = {"words": _words_encoder}


def build_model(cfg: ModelConfig, n_positions: int, vocab_size: int, state_dim: int = 7, n_words: int = 2,
                state_mean=None, state_std=None):
    """The policy network (a ``torch.nn.Module``); ``model(inputs) -> logits (B, n_positions, vocab_size)``.

    ``model.prepare(batch)`` turns a numpy batch ``{"image": (B, H, W, 3) uint8,
    "state": (B, S), "words": (B, W) int64}`` into tensors.
    """
    torch = require_torch()
    nn = torch.nn
    if n_positions < 1 or vocab_size < 2:
        raise ShapeError(f"n_positions, vocab_size: expected >= 1 and >= 2, received {n_positions}, {vocab_size}")

    class VLAModel(nn.Module):
        def __init__(self):
            super().__init__()
            d = cfg.d_model
            self.cfg = cfg
            self.n_positions, self.vocab_size = int(n_positions), int(vocab_size)
            if cfg.uses_image:
                layers, c_in = [], 3
                for i, c in enumerate(cfg.cnn_channels):
                    k = 5 if i == 0 else 3
                    layers += [nn.Conv2d(c_in, c, k, stride=2, padding=k // 2), nn.GroupNorm(1, c), nn.GELU()]
                    c_in = c
                self.cnn = nn.Sequential(*layers)
                side = cfg.image_size // 2 ** len(cfg.cnn_channels)
                self.img_proj = nn.Linear(c_in, d)
                self.img_pos = nn.Parameter(torch.zeros(1, side * side, d))
                nn.init.normal_(self.img_pos, std=0.02)
            if cfg.uses_state:
                mean = np.zeros(state_dim) if state_mean is None else np.asarray(state_mean, float)
                std = np.ones(state_dim) if state_std is None else np.maximum(np.asarray(state_std, float), 1e-6)
                self.register_buffer("state_mean", torch.tensor(mean, dtype=torch.float32))
                self.register_buffer("state_std", torch.tensor(std, dtype=torch.float32))
                self.state_mlp = nn.Sequential(nn.Linear(state_dim, d), nn.GELU(), nn.Linear(d, d))
            self.words = INSTRUCTION_ENCODERS[cfg.instruction_encoder](cfg, n_words)
            self.type_emb = nn.Parameter(torch.zeros(4, d))  # image, state, words, query
            self.queries = nn.Parameter(torch.zeros(1, n_positions, d))
            nn.init.normal_(self.queries, std=0.02)
            nn.init.normal_(self.type_emb, std=0.02)
            layer = nn.TransformerEncoderLayer(d, cfg.n_heads, cfg.ff_mult * d, cfg.dropout, activation="gelu",
                                               batch_first=True, norm_first=True)
            self.encoder = nn.TransformerEncoder(layer, cfg.n_layers, enable_nested_tensor=False)
            self.norm = nn.LayerNorm(d)
            self.head = nn.Linear(d, vocab_size)

        def prepare(self, batch: dict, device="cpu") -> dict:
            out = {"words": torch.as_tensor(np.asarray(batch["words"], np.int64), device=device)}
            if cfg.uses_image:
                img = np.asarray(batch["image"])
                if img.ndim != 4 or img.shape[1:] != (cfg.image_size, cfg.image_size, 3):
                    raise ShapeError(f"image: expected (B, {cfg.image_size}, {cfg.image_size}, 3) uint8, "
                                     f"received shape {img.shape}")
                out["image"] = torch.as_tensor(img, device=device)
            if cfg.uses_state:
                out["state"] = torch.as_tensor(np.asarray(batch["state"], np.float32), device=device)
            return out

        def forward(self, inputs: dict):
            parts, masks = [], []
            words = inputs["words"]
            b = words.shape[0]
            if cfg.uses_image:
                x = inputs["image"].permute(0, 3, 1, 2).float() / 127.5 - 1.0
                f = self.cnn(x).flatten(2).transpose(1, 2)
                parts.append(self.img_proj(f) + self.img_pos + self.type_emb[0])
                masks.append(torch.zeros(b, f.shape[1], dtype=torch.bool, device=f.device))
            if cfg.uses_state:
                s = (inputs["state"] - self.state_mean) / self.state_std
                parts.append(self.state_mlp(s)[:, None] + self.type_emb[1])
                masks.append(torch.zeros(b, 1, dtype=torch.bool, device=s.device))
            w, wmask = self.words(words)
            parts.append(w + self.type_emb[2])
            masks.append(wmask)
            parts.append(self.queries.expand(b, -1, -1) + self.type_emb[3])
            masks.append(torch.zeros(b, self.n_positions, dtype=torch.bool, device=w.device))
            h = self.encoder(torch.cat(parts, 1), src_key_padding_mask=torch.cat(masks, 1))
            return self.head(self.norm(h[:, -self.n_positions:]))

    return VLAModel()


def weighted_token_loss(logits, targets, weights):
    """Cross-entropy per position weighted by ``weights`` ``(B, L)``, divided by the weights' sum."""
    torch = require_torch()
    ce = torch.nn.functional.cross_entropy(logits.flatten(0, 1), targets.flatten(), reduction="none")
    w = weights.flatten()
    return (ce * w).sum() / w.sum().clamp_min(1e-8)


# --- checkpoints: reading (writing is in dsd_bench.baselines.train) ----------------------------------------------

CHECKPOINT_FORMAT = "dsd-bench-vla"
MODEL_FILE, CONFIG_FILE, CODEC_FILE, STATS_FILE = ("model.safetensors", "config.json", "codec.json",
                                                   "dataset_statistics.json")
CHECKPOINT_FILES = (MODEL_FILE, CONFIG_FILE, CODEC_FILE, STATS_FILE)


class CheckpointError(DSDBenchError, ValueError):
    """A checkpoint directory is missing a file or holds something else than a dsd-bench VLA checkpoint."""


def read_checkpoint(path):
    """``(model, codec, config)`` from a checkpoint directory; reads only safetensors and JSON (no code runs).

    ``config`` is the parsed ``config.json``; the model is in eval mode on the CPU.
    """
    import json
    from pathlib import Path

    from dsd_bench.codecs import codec_from_json

    require_torch()
    from safetensors.torch import load_file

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
    codec = codec_from_json(path / CODEC_FILE)
    cfg = ModelConfig.from_dict(config["model"])
    model = build_model(cfg, config["n_positions"], config["vocab_size"], config["state_dim"],
                        len(config["instruction_vocab"]))
    weights = load_file(str(path / MODEL_FILE))
    result = model.load_state_dict(weights, strict=False)
    if result.missing_keys or result.unexpected_keys:
        raise CheckpointError(f"checkpoint {str(path)!r}: weights do not match config.json: missing "
                              f"{result.missing_keys[:5]}, unexpected {result.unexpected_keys[:5]}")
    model.eval()
    return model, codec, config


class VLAPolicy:
    """The harness policy of a trained checkpoint (:mod:`dsd_bench.eval.policies` protocol).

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
    """

    outputs = "actions"

    def __init__(self, model, codec, config: dict, horizon: int | None = None, decode: str = "argmax",
                 temperature: float = 1.0):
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
        # a co-trained codec holds every training dataset's statistics: decode with the target's
        self.target = config.get("dataset") if config.get("dataset") in codec.datasets else None
        self.decode_repairs = 0
        self._rng = None

    def reset(self, task) -> None:
        self.task = task
        self._rng = np.random.default_rng(task.seed)

    def predict_logits(self, observations: list[dict]) -> np.ndarray:
        """``(B, L, V)`` float32 logits (one distribution per token position) for a list of observations."""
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
        import warnings

        tokens = self.predict_tokens([observation])
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            chunk = self.codec.decode(tokens, dataset=self.target, strict=False)[0]
        self.decode_repairs += len(caught)
        return np.asarray(chunk, np.float64)[: self.horizon]


def load_checkpoint_policy(path, horizon: int | None = None, decode: str = "argmax",
                           temperature: float = 1.0) -> VLAPolicy:
    """A :class:`VLAPolicy` from a checkpoint directory (see :func:`read_checkpoint`).

    ``decode`` and ``temperature``: how tokens are read from the predicted
    distributions (see :class:`VLAPolicy`); an unknown or inapplicable decoding is
    refused before the weights are read.
    """
    from dsd_bench.tokenizers.decoding import check_decoding

    check_decoding(decode, temperature=temperature)
    model, codec, config = read_checkpoint(path)
    return VLAPolicy(model, codec, config, horizon=horizon, decode=decode, temperature=temperature)
