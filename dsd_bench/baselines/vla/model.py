"""The reference VLA network: image + instruction + proprioception -> one action chunk of token logits.

A small stand-in for the paper's Florence-2 policy (*Setup*): every input becomes a
sequence of ``d_model`` tokens, and a **bidirectional** transformer encoder runs over
them together with **one learned query per action-token position**; the output at
each query position is one categorical distribution over the codec's vocabulary,
all positions in a single parallel pass (the paper's parallel decoding; no causal
mask, no autoregression). ``trunk="mlp"`` is the light CPU variant: each input
modality is mean-pooled into one vector, the concatenation goes through a
two-layer MLP of width ``ff_mult * 4 * d_model``, and one linear map turns that
context into a ``d_model`` feature per action-token position (plus the position's
learned query), refined by ``n_layers`` residual MLP blocks (positions are still
decoded in parallel, from the same context, but they do not attend to each other);
it trains several times faster on a CPU. The number of positions (``codec.tokens_per_chunk``) and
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
>>> from dsd_bench.baselines.vla.model import ModelConfig, WordVocab, build_model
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

from dsd_bench.errors import MissingDependencyError, ShapeError, UnknownNameError

__all__ = ["MissingDependencyError", "ModelConfig", "WordVocab", "INSTRUCTION_ENCODERS", "build_model",
           "require_torch", "weighted_token_loss", "fused_linear_token_loss", "OBS_MODES", "TRUNKS"]

OBS_MODES = ("image", "state", "both")
TRUNKS = ("transformer", "mlp")
PAD, UNK = "<pad>", "<unk>"


def require_torch():
    """Import and return ``torch``; without it, an error naming the ``torch`` extra."""
    try:
        return importlib.import_module("torch")
    except ImportError as exc:
        raise MissingDependencyError.needs("the reference VLA policy", "torch and safetensors", "torch",
                                           detail=str(exc)) from exc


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
    trunk: str = "transformer"

    def __post_init__(self):
        self.cnn_channels = tuple(int(c) for c in self.cnn_channels)
        if self.obs not in OBS_MODES:
            raise UnknownNameError(f"obs: expected one of {OBS_MODES}, received {self.obs!r}")
        if self.trunk not in TRUNKS:
            raise UnknownNameError(f"trunk: expected one of {TRUNKS}, received {self.trunk!r}")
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
            if cfg.trunk == "transformer":
                layer = nn.TransformerEncoderLayer(d, cfg.n_heads, cfg.ff_mult * d, cfg.dropout, activation="gelu",
                                                   batch_first=True, norm_first=True)
                self.encoder = nn.TransformerEncoder(layer, cfg.n_layers, enable_nested_tensor=False)
            else:
                n_mod = int(cfg.uses_image) + int(cfg.uses_state) + 1
                wide = cfg.ff_mult * 4 * d
                self.context = nn.Sequential(nn.Linear(n_mod * d, wide), nn.GELU(), nn.Linear(wide, wide), nn.GELU(),
                                             nn.Linear(wide, n_positions * d))
                self.blocks = nn.ModuleList(nn.Sequential(nn.LayerNorm(d), nn.Linear(d, cfg.ff_mult * d), nn.GELU(),
                                                          nn.Dropout(cfg.dropout), nn.Linear(cfg.ff_mult * d, d))
                                            for _ in range(cfg.n_layers))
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

        def features(self, inputs: dict):
            """``(B, n_positions, d_model)``: the normalized feature of each action-token position (the head's
            input; ``forward`` = ``head(features)``)."""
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
            if cfg.trunk == "mlp":
                pooled = [(p * (~m).unsqueeze(-1)).sum(1) / (~m).sum(1, keepdim=True).clamp_min(1)
                          for p, m in zip(parts, masks)]
                h = self.context(torch.cat(pooled, -1)).view(b, self.n_positions, -1) + self.queries
                for block in self.blocks:
                    h = h + block(h)
                return self.norm(h)
            parts.append(self.queries.expand(b, -1, -1) + self.type_emb[3])
            masks.append(torch.zeros(b, self.n_positions, dtype=torch.bool, device=w.device))
            h = self.encoder(torch.cat(parts, 1), src_key_padding_mask=torch.cat(masks, 1))
            return self.norm(h[:, -self.n_positions:])

        def forward(self, inputs: dict):
            return self.head(self.features(inputs))

    return VLAModel()


def weighted_token_loss(logits, targets, weights):
    """Cross-entropy per position weighted by ``weights`` ``(B, L)``, divided by the weights' sum."""
    torch = require_torch()
    ce = torch.nn.functional.cross_entropy(logits.flatten(0, 1), targets.flatten(), reduction="none")
    w = weights.flatten()
    return (ce * w).sum() / w.sum().clamp_min(1e-8)


_FUSED_LOSS = []


def fused_linear_token_loss(features, weight, bias, targets, weights, block_bytes: int = 1 << 19):
    """``weighted_token_loss(features @ weight.T + bias, targets, weights)``, computed block by block.

    The same loss and gradients as the reference ops (to float rounding), without ever holding the
    ``(B * L, V)`` logits or their gradient: positions of zero weight are dropped (they add nothing to
    the loss or its gradient: padded steps under ``pad="mask"``), the rest are taken in blocks of
    about ``block_bytes`` of logits, and each block's softmax gradient is folded into the gradients of
    ``features``, ``weight`` and ``bias`` in the forward pass while it is still in cache (the
    "fused linear cross-entropy" of memory-efficient LLM training). The backward pass only scales the
    stored gradients. ``weights`` get no gradient.

    >>> import torch
    >>> from dsd_bench.baselines.vla.model import fused_linear_token_loss, weighted_token_loss
    >>> g = torch.Generator().manual_seed(0)
    >>> h, head = torch.randn(2, 3, 4, generator=g), torch.nn.Linear(4, 5)
    >>> t, w = torch.randint(0, 5, (2, 3), generator=g), torch.tensor([[1.0, 0.5, 0.0], [1.0, 1.0, 1.0]])
    >>> a = fused_linear_token_loss(h, head.weight, head.bias, t, w)
    >>> bool(torch.isclose(a, weighted_token_loss(head(h), t, w)))
    True
    """
    torch = require_torch()
    if not _FUSED_LOSS:
        class FusedLinearTokenLoss(torch.autograd.Function):
            @staticmethod
            def forward(ctx, x, weight, bias, targets, coef, rows):
                n_all = x.shape[0]
                keep = torch.nonzero(coef > 0).squeeze(1)
                x, targets, coef = x[keep], targets[keep], coef[keep]
                dx, d_weight, d_bias = torch.zeros_like(x), torch.zeros_like(weight), torch.zeros_like(bias)
                loss = x.new_zeros(())
                for i in range(0, x.shape[0], rows):
                    xb, tb, cb = x[i:i + rows], targets[i:i + rows, None], coef[i:i + rows, None]
                    z = torch.addmm(bias, xb, weight.t())
                    picked = z.gather(1, tb)
                    top = z.amax(1, keepdim=True)
                    z.sub_(top).exp_()
                    total = z.sum(1, keepdim=True)
                    loss += ((top + total.log() - picked) * cb).sum()
                    z.mul_(cb / total).scatter_add_(1, tb, -cb)  # d loss / d logits = coef * (softmax - onehot)
                    torch.mm(z, weight, out=dx[i:i + rows])
                    d_weight.addmm_(z.t(), xb)
                    d_bias += z.sum(0)
                full_dx = x.new_zeros((n_all, x.shape[1])).index_copy_(0, keep, dx)
                ctx.save_for_backward(full_dx, d_weight, d_bias)
                return loss

            @staticmethod
            def backward(ctx, grad):
                dx, d_weight, d_bias = ctx.saved_tensors
                return dx * grad, d_weight * grad, d_bias * grad, None, None, None

        _FUSED_LOSS.append(FusedLinearTokenLoss)
    x = features.reshape(-1, features.shape[-1])
    w = weights.reshape(-1).to(x.dtype)
    coef = w / w.sum().clamp_min(1e-8)
    rows = max(64, int(block_bytes) // (4 * weight.shape[0]))
    return _FUSED_LOSS[0].apply(x, weight, bias, targets.reshape(-1), coef, rows)
