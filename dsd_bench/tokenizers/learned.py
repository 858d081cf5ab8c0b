"""Learned chunk tokenizers: a small MLP encoder/decoder per channel group around a quantized latent.

The base of :class:`~dsd_bench.tokenizers.FSQTokenizer` (finite scalar quantization)
and :class:`~dsd_bench.tokenizers.ResidualVQTokenizer` (residual vector quantization):

* **Channel groups.** ``groups`` partitions the ``D`` channels (default: one group
  of all of them). Group ``g`` has its own encoder and decoder: its channels of a
  normalized chunk, ``T * |g|`` values flattened time-major, are encoded to
  ``n_latent[g]`` latent vectors of ``latent_dim`` values, which the quantizer turns
  into tokens; the decoder maps the quantized vectors back to ``T * |g|`` values.
  The DSD codecs put the scales and the gripper in one group and the directions
  in another, so direction tokens never see the speed.
* **Networks.** ``in -> hidden -> hidden -> out`` MLPs with SiLU between layers
  and none on the output (weights ``(in, out)``, ``y = x @ W + b``).
* **Token order.** Group-major; within a group latent-major, then the quantizer's
  tokens of one latent (one for FSQ, one per residual level for RVQ).
* **Fit** (torch, imported inside :meth:`~LearnedTokenizer.fit` only): Adam with a
  cosine decay from ``lr`` to ``lr / 10`` over ``steps`` minibatches of
  ``batch_size`` chunks, drawn - like the initial weights - from
  ``numpy.random.default_rng(seed)``; the loss is the mean squared error over every
  value of the chunk (plus the quantizer's own terms). The fit runs on one torch
  thread; same seed and chunks, same weights (on one machine and torch build).
* **Encode / decode** run in numpy (float64): evaluation needs neither torch nor
  the ``safetensors`` package. Every sequence of ids in the vocabulary decodes
  (the code spaces are dense, and finite float32 weights keep a three-layer MLP's
  output finite in float64); the DSD codecs still refuse a decoded null direction
  of a moving step (:class:`~dsd_bench.errors.DecodeError`, see :mod:`dsd_bench.codecs`).
* **Serialization.** :meth:`~LearnedTokenizer.to_dict` holds the configuration as
  JSON and the weights as one safetensors buffer (float32, base64 in the JSON,
  with its SHA-256), so a codec's JSON - and a training checkpoint's
  ``codec.json`` - carries everything; :meth:`~LearnedTokenizer.weights_bytes` gives
  the buffer for a ``.safetensors`` file.

>>> import numpy as np
>>> from dsd_bench.tokenizers import FSQTokenizer, tokenizer_from_dict
>>> tok = FSQTokenizer(chunk_len=4, dim=2, n_latent=2, levels=(5, 3), hidden=8)
>>> rng = np.random.default_rng(0)                       # fit(chunks) would train these weights
>>> tok = tok.set_weights({k: rng.normal(0, 0.5, s) for k, s in tok.weight_shapes().items()})
>>> tokens = tok.encode(np.zeros((3, 4, 2))); tokens.shape
(3, 2)
>>> again = tokenizer_from_dict(tok.to_dict())           # JSON config + base64 safetensors weights
>>> bool(np.array_equal(again.decode(tokens), tok.decode(tokens)))
True
"""

from __future__ import annotations

import base64
import binascii
import hashlib

import numpy as np

from dsd_bench.errors import MissingDependencyError, NotFittedError, OutOfRangeError, ShapeError, WeightsError
from dsd_bench.tokenizers._safetensors import from_bytes, to_bytes
from dsd_bench.tokenizers.base import ChunkTokenizer, check_chunk, check_tokens

__all__ = ["LearnedTokenizer"]

_CONFIG = ("chunk_len", "dim", "groups", "n_latent", "hidden", "steps", "batch_size", "lr", "seed")
_N_LAYERS = 3


def _int(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ShapeError(f"{name}: expected an integer >= {low}, received {value!r}")
    return int(value)


def silu(x: np.ndarray) -> np.ndarray:
    """``x * sigmoid(x)``, written with ``tanh`` so that no ``exp`` overflows."""
    return x * (0.5 + 0.5 * np.tanh(0.5 * x))


class LearnedTokenizer(ChunkTokenizer):
    """Shared machinery of the learned tokenizers (see the module docstring); use a subclass.

    ``n_latent``: latent vectors per group, an int (every group) or one per group.
    Subclasses define ``latent_dim``, ``tokens_per_latent``, ``vocab_size``,
    ``_quantize``, ``_dequantize``, ``_quantizer_config`` and ``_extra_shapes``.
    """

    ordinal = False  # quantizer codes: no order among the ids
    _QUANTIZER: tuple[str, ...] = ()  # the subclass's constructor options, saved by to_dict

    def __init__(self, chunk_len: int = 20, dim: int | None = None, groups=None, n_latent=8, hidden: int = 256,
                 steps: int = 1500, batch_size: int = 256, lr: float = 3e-3, seed: int = 0):
        self.chunk_len = _int("chunk_len", chunk_len, 1)
        self.dim = None if dim is None else _int("dim", dim, 1)
        self.hidden, self.steps = _int("hidden", hidden, 1), _int("steps", steps, 1)
        self.batch_size, self.seed = _int("batch_size", batch_size, 1), _int("seed", seed, 0)
        if isinstance(lr, bool) or not (isinstance(lr, (int, float, np.floating)) and np.isfinite(lr) and lr > 0):
            raise OutOfRangeError(f"lr: expected a positive finite learning rate, received {lr!r}")
        self.lr = float(lr)
        self.groups = None if groups is None else tuple(tuple(int(c) for c in g) for g in groups)
        if self.groups is not None and (not self.groups or not all(self.groups)):
            raise ShapeError(f"groups: expected non-empty channel groups, received {groups!r}")
        if isinstance(n_latent, (int, np.integer)) and not isinstance(n_latent, bool):
            self.n_latent = _int("n_latent", n_latent, 1)
        else:
            self.n_latent = tuple(_int("n_latent", k, 1) for k in n_latent)
            n_groups = 1 if self.groups is None else len(self.groups)
            if len(self.n_latent) != n_groups:
                raise ShapeError(f"n_latent: expected one count per group ({n_groups} groups), received "
                                 f"{list(self.n_latent)}")
        if self.dim is not None:
            self._group_layout(self.dim)
        self.weights: dict[str, np.ndarray] | None = None
        self.fit_loss: float | None = None
        self._w64: dict[str, np.ndarray] = {}

    # --- configuration ---------------------------------------------------------------------------
    @property
    def latent_dim(self) -> int:  # pragma: no cover - every subclass overrides
        raise NotImplementedError

    @property
    def tokens_per_latent(self) -> int:  # pragma: no cover
        raise NotImplementedError

    def _quantizer_config(self) -> dict:  # pragma: no cover
        raise NotImplementedError

    def _extra_shapes(self, group: int) -> dict:
        return {}

    def _group_layout(self, dim: int) -> tuple[tuple[tuple[int, ...], ...], tuple[int, ...]]:
        """``(groups, n_latent per group)`` for ``dim`` channels; raises unless the groups partition them."""
        groups = self.groups if self.groups is not None else (tuple(range(dim)),)
        flat = sorted(c for g in groups for c in g)
        if flat != list(range(dim)):
            raise ShapeError(f"groups: expected a partition of the {dim} channels 0..{dim - 1} (each exactly once), "
                             f"received {[list(g) for g in groups]}")
        n = self.n_latent if isinstance(self.n_latent, tuple) else (self.n_latent,) * len(groups)
        return groups, n

    @property
    def fitted(self) -> bool:
        return self.weights is not None

    def _need_fit(self):
        if self.weights is None:
            raise NotFittedError(f"{type(self).__name__}: the encoder and decoder are not trained; call "
                                 "fit(chunks) first")

    def tokens_per_chunk(self, chunk_len: int | None = None, dim: int | None = None) -> int:
        """``sum(n_latent) * tokens_per_latent`` (``chunk_len`` must be this tokenizer's)."""
        t, d = self._shape(chunk_len, dim)
        if t != self.chunk_len:
            raise ShapeError(f"chunk_len: this tokenizer's networks are for {self.chunk_len} steps, received {t}")
        return sum(self._group_layout(d)[1]) * self.tokens_per_latent

    def group_token_slices(self) -> list[slice]:
        """The token positions of each channel group, in group order."""
        _, n = self._group_layout(self._shape(None, None)[1])
        ends = np.cumsum([0, *n]) * self.tokens_per_latent
        return [slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:])]

    def weight_shapes(self) -> dict[str, tuple[int, ...]]:
        """``{name: shape}`` of every tensor, from the configuration (``dim`` must be known)."""
        groups, n_latent = self._group_layout(self._shape(None, None)[1])
        shapes = {}
        for g, (channels, k) in enumerate(zip(groups, n_latent)):
            io = self.chunk_len * len(channels)
            for part, sizes in (("encoder", (io, self.hidden, self.hidden, k * self.latent_dim)),
                                ("decoder", (k * self.latent_dim, self.hidden, self.hidden, io))):
                for i in range(_N_LAYERS):
                    shapes[f"group{g}.{part}.{i}.weight"] = (sizes[i], sizes[i + 1])
                    shapes[f"group{g}.{part}.{i}.bias"] = (sizes[i + 1],)
            shapes.update(self._extra_shapes(g))
        return shapes

    # --- weights ---------------------------------------------------------------------------------
    def set_weights(self, weights: dict) -> "LearnedTokenizer":
        """Install ``{name: array}`` (checked against :meth:`weight_shapes`, stored as float32)."""
        want = self.weight_shapes()
        got = set(weights)
        if got != set(want):
            raise WeightsError(f"{type(self).__name__} weights: expected tensors {sorted(want)}, missing "
                               f"{sorted(set(want) - got)}, unexpected {sorted(got - set(want))}")
        out = {}
        for name, shape in want.items():
            arr = np.asarray(weights[name])
            if arr.shape != shape or arr.dtype.kind != "f" or not np.isfinite(arr).all():
                raise WeightsError(f"{type(self).__name__} weights: tensor {name!r} expected finite floats of shape "
                                   f"{shape}, received dtype {arr.dtype} and shape {arr.shape}")
            out[name] = arr.astype(np.float32)
        self.weights = out
        self._w64 = {k: v.astype(np.float64) for k, v in out.items()}
        return self

    def weights_bytes(self) -> bytes:
        """The weights as a safetensors buffer (``open(path, "wb").write(...)`` makes a ``.safetensors`` file)."""
        self._need_fit()
        return to_bytes(self.weights, {"format": "dsd-bench-tokenizer", "type": self.type_name})

    # --- numpy forward ---------------------------------------------------------------------------
    def _mlp(self, x: np.ndarray, prefix: str) -> np.ndarray:
        for i in range(_N_LAYERS):
            x = x @ self._w64[f"{prefix}.{i}.weight"] + self._w64[f"{prefix}.{i}.bias"]
            if i < _N_LAYERS - 1:
                x = silu(x)
        return x

    def latents(self, chunk) -> list[np.ndarray]:
        """The encoders' outputs before quantization: per group ``(..., n_latent[g], latent_dim)``."""
        self._need_fit()
        x = check_chunk(chunk, self.chunk_len, self.dim)
        groups, n_latent = self._group_layout(self.dim)
        flat = x.reshape((-1,) + x.shape[-2:])
        return [self._mlp(flat[:, :, list(ch)].reshape(flat.shape[0], -1), f"group{g}.encoder").reshape(
            x.shape[:-2] + (k, self.latent_dim)) for g, (ch, k) in enumerate(zip(groups, n_latent))]

    def encode(self, chunk) -> np.ndarray:
        """Normalized chunks ``(..., T, D)`` -> ids ``(..., tokens_per_chunk)`` (group-major, see the module)."""
        parts = []
        for g, z in enumerate(self.latents(chunk)):
            flat = z.reshape((-1,) + z.shape[-2:])
            parts.append(self._quantize(flat, g).reshape(z.shape[:-2] + (-1,)))
        return np.concatenate(parts, -1)

    def decode(self, tokens) -> np.ndarray:
        """Ids ``(..., tokens_per_chunk)`` -> normalized chunks ``(..., T, D)`` (float64)."""
        self._need_fit()
        tok = check_tokens(tokens, self.vocab_size, self.tokens_per_chunk())
        flat = tok.reshape(-1, tok.shape[-1])
        groups, _ = self._group_layout(self.dim)
        out = np.empty((flat.shape[0], self.chunk_len, self.dim))
        for g, (ch, sl) in enumerate(zip(groups, self.group_token_slices())):
            q = self._dequantize(flat[:, sl], g)
            out[:, :, list(ch)] = self._mlp(q.reshape(flat.shape[0], -1), f"group{g}.decoder").reshape(
                flat.shape[0], self.chunk_len, len(ch))
        return out.reshape(tok.shape[:-1] + (self.chunk_len, self.dim))

    # --- fit -------------------------------------------------------------------------------------
    def fit(self, chunks) -> "LearnedTokenizer":
        """Train the encoders, quantizers and decoders on normalized chunks ``(N, T, D)`` with torch."""
        x = check_chunk(chunks, self.chunk_len, self.dim, "chunks")
        x = x.reshape((-1,) + x.shape[-2:])
        if x.shape[0] == 0:
            raise ShapeError(f"chunks: expected at least one chunk to train on, received shape {x.shape}")
        self._group_layout(x.shape[-1])
        self.dim = x.shape[-1]
        try:
            import torch  # noqa: F401
        except ImportError as exc:
            raise MissingDependencyError.needs(f"{type(self).__name__}.fit", "torch", "torch",
                                               detail="encode and decode need only numpy") from exc
        from dsd_bench.tokenizers._torch_fit import train

        weights, self.fit_loss = train(self, x)
        return self.set_weights(weights)

    # --- serialization ---------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {"type": self.type_name, "chunk_len": self.chunk_len, "dim": self.dim,
             "groups": None if self.groups is None else [list(g) for g in self.groups],
             "n_latent": list(self.n_latent) if isinstance(self.n_latent, tuple) else self.n_latent,
             "hidden": self.hidden, "steps": self.steps, "batch_size": self.batch_size, "lr": self.lr,
             "seed": self.seed, **self._quantizer_config(), "fit_loss": self.fit_loss, "weights": None}
        if self.weights is not None:
            blob = self.weights_bytes()
            d["weights"] = {"format": "safetensors", "encoding": "base64", "sha256": hashlib.sha256(blob).hexdigest(),
                            "data": base64.b64encode(blob).decode("ascii")}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "LearnedTokenizer":
        cls._check_type(d)
        tok = cls(**{k: d[k] for k in (*_CONFIG, *cls._QUANTIZER) if k in d})
        tok.fit_loss = d.get("fit_loss")
        w = d.get("weights")
        if w is not None:
            try:
                blob = base64.b64decode(w["data"], validate=True)
            except (KeyError, TypeError, binascii.Error) as exc:
                raise WeightsError(f"{cls.__name__}.from_dict: weights: expected base64 safetensors data ({exc})") \
                    from None
            digest = hashlib.sha256(blob).hexdigest()
            if digest != w.get("sha256"):
                raise WeightsError(f"{cls.__name__}.from_dict: weights: SHA-256 {digest} does not match the recorded "
                                   f"{w.get('sha256')!r}; the data were changed")
            tok.set_weights(from_bytes(blob))
        return tok
