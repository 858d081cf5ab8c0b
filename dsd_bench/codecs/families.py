"""Codec families: how a :class:`~dsd_bench.codecs.Codec` drives one tokenizer family.

A :class:`~dsd_bench.codecs.Codec` holds one family object (``codec.codec_family``) and delegates to it what
depends on the tokenizer: building it from the codec's options, fitting it on the normalized chunks, decoding,
which channel (and step) each token position carries, and how per-step loss weights map onto tokens. The built-in
tokenizers have their own families (:class:`BinFamily`, :class:`BeastFamily`, :class:`FastFamily`,
:class:`LearnedFamily` for FSQ and VQ); any other registered tokenizer gets a :class:`GenericFamily`, built from
the :class:`~dsd_bench.tokenizers.base.ChunkTokenizer` interface alone, so a plugin needs no edit of ``Codec``.

>>> from dsd_bench.codecs import make_codec
>>> type(make_codec("DSD-BEAST").codec_family).__name__, type(make_codec("FSQ").codec_family).__name__
('BeastFamily', 'LearnedFamily')
"""

from __future__ import annotations

import inspect

import numpy as np

from dsd_bench.errors import ArgumentTypeError
from dsd_bench.tokenizers import (BSplineTokenizer, ChunkTokenizer, FASTTokenizer, FSQTokenizer, ResidualVQTokenizer,
                                  UniformBinTokenizer, get_tokenizer)
from dsd_bench.tokenizers.base import registered_type

__all__ = ["CodecFamily", "BinFamily", "BeastFamily", "FastFamily", "LearnedFamily", "GenericFamily",
           "family_for", "LEARNED_DEFAULTS", "LEARNED_FAMILIES"]

_COMMON = {"n_latent": 8, "hidden": 256, "steps": 1500, "batch_size": 256, "lr": 3e-3, "seed": 0, "split": None}
#: The options of the learned codecs and their defaults (``split``: None means True for DSD, False for raw).
LEARNED_DEFAULTS = {"FSQ": {**_COMMON, "levels": [8, 5, 5, 5]},
                    "VQ": {**_COMMON, "n_latent": 2, "codebook_size": 256, "n_codebooks": 4, "code_dim": 16}}
LEARNED_FAMILIES = tuple(LEARNED_DEFAULTS)


class CodecFamily:
    """The tokenizer-specific part of a codec; every method receives the :class:`~dsd_bench.codecs.Codec`.

    The defaults fit a tokenizer whose tokens mix channels and steps (FAST, the learned ones): the tokenizer's own
    ``fit`` and ``decode``, no token channels, every position a direction token, loss weights of 1.
    """

    #: Whether ``decode`` takes ``strict`` (FAST repairs malformed sequences with ``strict=False``).
    decode_strict = False

    def build(self, codec, params: dict, extra: dict) -> tuple[ChunkTokenizer, dict]:
        """``(unfitted tokenizer, codec.options)`` from the codec's keyword ``params`` (``n_ctrl``, ``degree``,
        ``scale``, ``vocab_size``) and the ``extra`` keyword options (refused unless the family takes them)."""
        raise NotImplementedError  # pragma: no cover

    def refuse_extra(self, codec, extra: dict) -> None:
        if extra:
            raise ArgumentTypeError(f"{codec.base_name}: options {sorted(extra)} apply only to the learned codecs "
                                    f"{', '.join(LEARNED_FAMILIES)} and their DSD variants, and to plugin "
                                    "tokenizers (which receive them as keyword arguments)")

    def fit(self, codec, normalized: np.ndarray) -> ChunkTokenizer:
        """The tokenizer fitted on every dataset's normalized chunks ``(N, T, D)``."""
        codec.tokenizer.fit(normalized)
        return codec.tokenizer

    def decode(self, codec, tokens, strict: bool) -> np.ndarray:
        """Tokens -> normalized chunks."""
        if self.decode_strict:
            return codec.tokenizer.decode(tokens, strict=strict)
        return codec.tokenizer.decode(tokens)

    def token_channels(self, codec) -> np.ndarray | None:
        return None

    def direction_token_mask(self, codec) -> np.ndarray:
        channels = codec.token_channels
        if channels is None:
            return np.ones(codec.tokens_per_chunk, bool)
        return np.isin(channels, codec.direction_index)

    def loss_weights(self, codec, x: np.ndarray, tau: float, w_min: float, dataset) -> np.ndarray:
        """DSD codecs' per-token loss weights ``(..., L)`` of the checked raw chunks ``x``."""
        codec._need_fit()
        return np.ones(x.shape[:-2] + (codec.tokens_per_chunk,))

    def steps_to_tokens(self, codec, v: np.ndarray) -> np.ndarray:
        """Per-step values ``(..., T)`` (e.g. which steps of a chunk are real) -> per-token ``(..., L)``."""
        return np.ones(v.shape[:-1] + (codec.tokens_per_chunk,))


class BinFamily(CodecFamily):
    """BIN: time-major uniform bins; the gripper's range is fitted (first and last bin centres on its extremes)."""

    def build(self, codec, params, extra):
        self.refuse_extra(codec, extra)
        n = len(codec.gripper_index)
        return self._tokenizer(codec, np.full(n, -1.0), np.full(n, 1.0)), {}

    @staticmethod
    def _tokenizer(codec, g_min: np.ndarray, g_max: np.ndarray) -> UniformBinTokenizer:
        low, high = np.full(codec.dim, -1.0), np.full(codec.dim, 1.0)
        same = g_max - g_min <= 0
        g_min, g_max = np.where(same, g_min - 1, g_min), np.where(same, g_max + 1, g_max)
        nb = codec.n_bins
        half = (g_max - g_min) / (nb - 1) / 2 if nb > 1 else (g_max - g_min) / 2
        low[codec.gripper_index], high[codec.gripper_index] = g_min - half, g_max + half
        return UniformBinTokenizer(nb, low, high, codec.chunk_len, codec.dim)

    def fit(self, codec, normalized):
        grip = normalized[..., codec.gripper_index]
        return self._tokenizer(codec, grip.min(axis=(0, 1)), grip.max(axis=(0, 1)))

    def token_channels(self, codec):
        return np.tile(np.arange(codec.dim), codec.chunk_len)

    def loss_weights(self, codec, x, tau, w_min, dataset):
        steps = codec._step_weights(x, tau, w_min, dataset)
        return steps.reshape(x.shape[:-2] + (-1,))

    def steps_to_tokens(self, codec, v):
        return np.repeat(v, codec.dim, axis=-1)


class BeastFamily(CodecFamily):
    """BEAST: B-spline control points, control-point-major; DSD directions get the fixed bounds ``[-1, 1]``
    (``direction_bounds="fitted"``: fitted like the other channels)."""

    def build(self, codec, params, extra):
        self.refuse_extra(codec, extra)
        n_ctrl = min(10, codec.chunk_len) if params["n_ctrl"] is None else int(params["n_ctrl"])
        degree = min(4, n_ctrl - 1) if params["degree"] is None else int(params["degree"])
        pinned = codec.representation == "dsd" and codec.dsd_options.get("direction_bounds", "fixed") == "fixed"
        fixed = {int(i): (-1.0, 1.0) for i in codec.direction_index} if pinned else {}
        tok = BSplineTokenizer(n_ctrl, degree, codec.chunk_len, codec.n_bins,
                               gripper_dims=codec.gripper_index.tolist(), fixed_bounds=fixed)
        return tok, {"n_ctrl": n_ctrl, "degree": degree}

    def token_channels(self, codec):
        return np.tile(np.arange(codec.dim), codec.options["n_ctrl"])

    def loss_weights(self, codec, x, tau, w_min, dataset):
        steps = codec._step_weights(x, tau, w_min, dataset)
        dirs = codec.direction_index
        ctrl = np.ones(x.shape[:-2] + (codec.options["n_ctrl"], codec.dim))
        ctrl[..., dirs] = np.matmul(codec.tokenizer.control_point_weights(), steps[..., dirs])
        return ctrl.reshape(x.shape[:-2] + (-1,))

    def steps_to_tokens(self, codec, v):
        """Each control point gets the basis-weighted mean of the steps it shapes."""
        return np.repeat(np.matmul(v, codec.tokenizer.control_point_weights().T), codec.dim, axis=-1)


class FastFamily(CodecFamily):
    """FAST: DCT + BPE, variable length padded to ``T * D + 1``; ``decode(strict=False)`` repairs sequences."""

    decode_strict = True

    def build(self, codec, params, extra):
        self.refuse_extra(codec, extra)
        scale, vocab = float(params["scale"]), int(params["vocab_size"])
        return FASTTokenizer(scale, vocab, codec.chunk_len, codec.dim), {"scale": scale, "vocab_size": vocab}


class LearnedFamily(CodecFamily):
    """FSQ / VQ: one channel group, or (``split``, DSD only) the scales and gripper apart from the directions,
    each with half of the ``n_latent`` latent vectors (the directions get the odd one)."""

    def __init__(self, cls: type, defaults: dict):
        self.cls, self.defaults = cls, defaults

    def build(self, codec, params, extra):
        unknown = sorted(set(extra) - set(self.defaults))
        if unknown:
            raise ArgumentTypeError(f"{codec.base_name}: unknown options {unknown}; expected some of "
                                    f"{sorted(self.defaults)}")
        opts = {**self.defaults, **extra}
        dsd = codec.representation == "dsd"
        split = dsd if opts["split"] is None else opts["split"]
        if not isinstance(split, bool) or (split and not dsd):
            raise ArgumentTypeError(f"split: expected True or False (True only for DSD codecs, whose scales and "
                                    f"directions it separates), received {opts['split']!r} for {codec.base_name}")
        opts["split"] = split
        if "levels" in opts:
            opts["levels"] = list(opts["levels"]) if isinstance(opts["levels"], (list, tuple)) else opts["levels"]
        kw = {k: v for k, v in opts.items() if k != "split"}
        if split:
            n = kw["n_latent"]
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
                raise ArgumentTypeError(f"n_latent: a split {codec.base_name} gives half of its latent vectors to "
                                        f"the scales and half to the directions; expected an integer >= 2, "
                                        f"received {n!r}")
            lay = codec.layout
            magnitude = sorted(np.concatenate([lay.dsd_scale_index, lay.dsd_gripper_index]).tolist())
            kw["groups"] = [magnitude, codec.direction_index.tolist()]
            kw["n_latent"] = [int(n) // 2, int(n) - int(n) // 2]
        return self.cls(codec.chunk_len, codec.dim, **kw), opts

    def direction_token_mask(self, codec):
        if not codec.options["split"]:
            return super().direction_token_mask(codec)
        mask = np.zeros(codec.tokens_per_chunk, bool)
        mask[codec.tokenizer.group_token_slices()[1]] = True
        return mask


class GenericFamily(CodecFamily):
    """Any other registered tokenizer, through the ``ChunkTokenizer`` interface alone.

    ``factory(chunk_len=T, dim=D, **options)`` builds it (``options``: the codec's extra keyword options, saved
    in the codec JSON); ``fit`` sees every dataset's normalized chunks; ``decode`` gets ``strict`` if it takes
    it. ``token_channels(T, D)`` (optional) gives ``token_channels`` and the direction mask (else every position
    counts as a direction token); with ``token_steps(T, D)`` too, a DSD codec's loss weights follow the steps
    (else all 1).
    """

    def __init__(self, name: str, factory):
        self.name, self.factory = name, factory
        self.decode_strict = None   # decided on the first decode, from the tokenizer's signature

    def build(self, codec, params, extra):
        try:
            tok = self.factory(chunk_len=codec.chunk_len, dim=codec.dim, **extra)
        except TypeError as exc:
            raise ArgumentTypeError(f"{codec.base_name}: the tokenizer {self.name!r} ({_label(self.factory)}) "
                                    f"does not take chunk_len={codec.chunk_len}, dim={codec.dim} and options "
                                    f"{sorted(extra)}: {exc}") from exc
        if not isinstance(tok, ChunkTokenizer):
            raise ArgumentTypeError(f"{codec.base_name}: the tokenizer {self.name!r} ({_label(self.factory)}) "
                                    f"returned {type(tok).__name__}; expected a ChunkTokenizer")
        registered_type(type(tok), f"{codec.base_name}: the tokenizer {self.name!r}")
        return tok, dict(extra)

    def fit(self, codec, normalized):
        fitted = codec.tokenizer.fit(normalized)
        return fitted if isinstance(fitted, ChunkTokenizer) else codec.tokenizer

    def decode(self, codec, tokens, strict):
        if self.decode_strict is None:
            self.decode_strict = "strict" in inspect.signature(codec.tokenizer.decode).parameters
        return super().decode(codec, tokens, strict)

    def token_channels(self, codec):
        return _positions(codec, codec.tokenizer.token_channels(codec.chunk_len, codec.dim), "token_channels")

    def loss_weights(self, codec, x, tau, w_min, dataset):
        channels = codec.token_channels
        steps_of = _positions(codec, codec.tokenizer.token_steps(codec.chunk_len, codec.dim), "token_steps")
        if channels is None or steps_of is None:
            return super().loss_weights(codec, x, tau, w_min, dataset)
        return codec._step_weights(x, tau, w_min, dataset)[..., steps_of, channels]

    def steps_to_tokens(self, codec, v):
        steps_of = _positions(codec, codec.tokenizer.token_steps(codec.chunk_len, codec.dim), "token_steps")
        return super().steps_to_tokens(codec, v) if steps_of is None else v[..., steps_of]


def _positions(codec, index, what: str) -> np.ndarray | None:
    if index is None:
        return None
    arr = np.asarray(index)
    bound = codec.dim if what == "token_channels" else codec.chunk_len
    if arr.shape != (codec.tokens_per_chunk,) or arr.dtype.kind not in "iu" or arr.min() < 0 or arr.max() >= bound:
        raise ArgumentTypeError(f"{codec.base_name}: {type(codec.tokenizer).__name__}.{what}() returned "
                                f"{arr.dtype} shape {arr.shape}; expected integers in [0, {bound}) shaped "
                                f"({codec.tokens_per_chunk},)")
    return arr.astype(np.int64)


def _label(obj) -> str:
    return f"{getattr(obj, '__module__', '?')}.{getattr(obj, '__qualname__', type(obj).__name__)}"


_BUILTIN = {UniformBinTokenizer: BinFamily(), BSplineTokenizer: BeastFamily(), FASTTokenizer: FastFamily(),
            FSQTokenizer: LearnedFamily(FSQTokenizer, LEARNED_DEFAULTS["FSQ"]),
            ResidualVQTokenizer: LearnedFamily(ResidualVQTokenizer, LEARNED_DEFAULTS["VQ"])}


def family_for(name: str) -> CodecFamily:
    """The family of the tokenizer registered as ``name`` (a built-in class's own, else a :class:`GenericFamily`).

    >>> type(family_for("BIN")).__name__
    'BinFamily'
    """
    factory = get_tokenizer(name)
    family = _BUILTIN.get(factory) if isinstance(factory, type) else None
    return family if family is not None else GenericFamily(name, factory)
