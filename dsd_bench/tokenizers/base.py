"""The chunk-tokenizer protocol, argument checks, and the uniform quantizer the tokenizers share.

A chunk tokenizer maps a normalized action chunk ``(..., T, D)`` to integer
tokens ``(..., L)`` and back:

* ``encode(chunk) -> tokens`` (``int64``, every id in ``[0, vocab_size)``),
* ``decode(tokens) -> chunk`` (``(..., T, D)``, float64),
* ``vocab_size``: the number of distinct ids a policy head must predict,
* ``tokens_per_chunk(T, D)``: ``L`` (for FAST, the padded maximum length),
* ``fit(chunks)``: fits what the tokenizer learns from data (a no-op apart from
  recording ``T`` and ``D`` where nothing is learned), returns ``self``,
* ``to_dict()`` / ``from_dict(d)``: JSON-ready round trip; :func:`tokenizer_from_dict`
  dispatches on ``d["type"]``.

The quantizer (:func:`quantize`, :func:`bin_centers`) uses ``B`` equal-width bins
with ``B`` centres on ``[low, high]``: bin ``i`` covers
``[low + i w, low + (i + 1) w)``, ``w = (high - low) / B``, and decodes to its centre
``low + (i + 1/2) w``, so every value inside the range comes back within ``w / 2``.
Values outside are clipped into the first or last bin.

>>> import numpy as np
>>> from dsd_bench.tokenizers.base import quantize, bin_centers
>>> quantize(np.array([-1.0, -0.99, 0.0, 0.999, 1.0, 7.0]), -1.0, 1.0, 4)
array([0, 0, 2, 3, 3, 3])
>>> bin_centers(np.arange(4), -1.0, 1.0, 4)
array([-0.75, -0.25,  0.25,  0.75])
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from dsd_bench.actions._checks import as_float_array, check_finite
from dsd_bench.errors import ArgumentTypeError, NotFittedError, ShapeError, TokenError, UnknownNameError
from dsd_bench.registry import RegistryError

__all__ = ["ChunkTokenizer", "quantize", "bin_centers", "check_chunk", "check_tokens", "tokenizer_from_dict",
           "registered_type"]

TOKEN_DTYPE = np.int64
_REGISTRY: dict[str, type] = {}


def quantize(x: np.ndarray, low, high, n_bins: int) -> np.ndarray:
    """Bin index of each value of ``x`` in ``n_bins`` equal-width bins on ``[low, high]`` (clipped).

    ``low`` and ``high`` broadcast against ``x`` (one range per channel works).
    """
    low = np.asarray(low, dtype=x.dtype)
    y = x - low
    y *= n_bins / (np.asarray(high, dtype=x.dtype) - low)
    # Clip before the cast: truncation of a non-negative number is its floor.
    np.clip(y, 0, n_bins - 1, out=y)
    return y.astype(TOKEN_DTYPE)


def bin_centers(tokens: np.ndarray, low, high, n_bins: int) -> np.ndarray:
    """Centre of bin ``tokens`` (``low + (i + 1/2) (high - low) / n_bins``), float64."""
    low = np.asarray(low, dtype=np.float64)
    width = (np.asarray(high, dtype=np.float64) - low) / n_bins
    return tokens * width + (low + 0.5 * width)


def check_chunk(chunk, chunk_len: int | None, dim: int | None, name: str = "chunk") -> np.ndarray:
    """``chunk`` as a float array shaped ``(..., T, D)``; raises on wrong ``T``, ``D`` or non-finite values."""
    arr = as_float_array(chunk, name)
    want_t = "T" if chunk_len is None else str(chunk_len)
    want_d = "D" if dim is None else str(dim)
    if arr.ndim < 2 or (chunk_len is not None and arr.shape[-2] != chunk_len) or (
            dim is not None and arr.shape[-1] != dim):
        raise ShapeError(f"{name}: expected an array shaped (..., {want_t}, {want_d}) (chunk length, action "
                         f"dimension), received shape {arr.shape}")
    check_finite(arr, name)
    return arr


def check_tokens(tokens, vocab_size: int, length: int | None = None, name: str = "tokens") -> np.ndarray:
    """``tokens`` as an ``int64`` array ``(..., L)``; raises :class:`TokenError` naming bad positions."""
    arr = np.asarray(tokens)
    if arr.dtype.kind not in "iu":
        raise TokenError(f"{name}: expected an integer array, received dtype {arr.dtype}")
    if arr.ndim == 0 or (length is not None and arr.shape[-1] != length):
        want = "L" if length is None else str(length)
        raise TokenError(f"{name}: expected an array shaped (..., {want}) (tokens per chunk), "
                         f"received shape {arr.shape}")
    if arr.size == 0:
        return arr.astype(TOKEN_DTYPE, copy=False)
    # One reduction: viewed as unsigned, negative ids wrap to huge values.
    unsigned = arr.view(np.uint64) if arr.dtype == np.int64 else arr.astype(np.int64).view(np.uint64)
    if unsigned.max() >= vocab_size:
        bad = (arr < 0) | (arr >= vocab_size)
        where = np.argwhere(bad)
        shown = ", ".join(f"{tuple(int(i) for i in w)}={int(arr[tuple(w)])}" for w in where[:5])
        more = f" and {len(where) - 5} more" if len(where) > 5 else ""
        raise TokenError(f"{name}: expected ids in [0, {vocab_size}), received {len(where)} outside it at "
                         f"{shown}{more}")
    return arr.astype(TOKEN_DTYPE, copy=False)


class ChunkTokenizer:
    """Base class of the chunk tokenizers (see the module docstring for the protocol).

    Subclasses set ``type_name`` (the ``"type"`` key of :meth:`to_dict`) and are
    registered for :func:`tokenizer_from_dict`.
    """

    type_name: ClassVar[str] = ""
    #: Whether ids are quantization bins in increasing order (so a median or an expectation over them
    #: means something; see :mod:`dsd_bench.tokenizers.decoding`). False unless a subclass says so.
    ordinal: ClassVar[bool] = False
    chunk_len: int | None = None
    dim: int | None = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if cls.type_name:
            other = _REGISTRY.get(cls.type_name)
            if other is not None and _qualname(other) != _qualname(cls):   # a re-import of the same class is fine
                raise RegistryError(f"{_qualname(cls)}: type_name {cls.type_name!r} is taken by {_qualname(other)}; "
                                    f"expected a type_name other than {sorted(_REGISTRY)}")
            _REGISTRY[cls.type_name] = cls

    @property
    def vocab_size(self) -> int:  # pragma: no cover - every subclass overrides
        raise NotImplementedError

    def tokens_per_chunk(self, chunk_len: int | None = None, dim: int | None = None) -> int:
        raise NotImplementedError  # pragma: no cover

    def encode(self, chunk) -> np.ndarray:
        raise NotImplementedError  # pragma: no cover

    def decode(self, tokens) -> np.ndarray:
        raise NotImplementedError  # pragma: no cover

    def fit(self, chunks) -> "ChunkTokenizer":
        raise NotImplementedError  # pragma: no cover

    def token_channels(self, chunk_len: int | None = None, dim: int | None = None) -> np.ndarray | None:
        """Optional: the channel of each token position ``(L,)``, or None where tokens mix channels (default).

        A codec over a plugin tokenizer reads it for ``token_channels`` and ``direction_token_mask``.
        """
        return None

    def token_steps(self, chunk_len: int | None = None, dim: int | None = None) -> np.ndarray | None:
        """Optional: the chunk step of each token position ``(L,)``, or None where tokens mix steps (default).

        With :meth:`token_channels`, a DSD codec over a plugin tokenizer down-weights the direction tokens of
        small motions in ``loss_weights``; without, every token weighs 1.
        """
        return None

    def to_dict(self) -> dict:
        raise NotImplementedError  # pragma: no cover

    @classmethod
    def from_dict(cls, d: dict) -> "ChunkTokenizer":
        raise NotImplementedError  # pragma: no cover

    def _shape(self, chunk_len, dim) -> tuple[int, int]:
        """``(T, D)`` from the arguments or the fitted/declared ones; raises if neither is known."""
        t = self.chunk_len if chunk_len is None else int(chunk_len)
        d = self.dim if dim is None else int(dim)
        if t is None or d is None:
            raise NotFittedError(f"{type(self).__name__}: chunk length and dimension are unknown "
                                 f"(chunk_len={t}, dim={d}); pass them, or call fit() first")
        return t, d

    @classmethod
    def _check_type(cls, d: dict) -> None:
        if not isinstance(d, dict) or d.get("type") != cls.type_name:
            got = d.get("type") if isinstance(d, dict) else type(d).__name__
            raise UnknownNameError(f"{cls.__name__}.from_dict: expected type {cls.type_name!r}, "
                                   f"received {got!r}")


def _qualname(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def registered_type(cls: type, what: str) -> type:
    """``cls`` if :func:`tokenizer_from_dict` rebuilds it (its ``type_name`` is set and names it); raises otherwise.

    >>> from dsd_bench.tokenizers import UniformBinTokenizer
    >>> registered_type(UniformBinTokenizer, "BIN").type_name
    'uniform_bins'
    """
    if not cls.type_name or _REGISTRY.get(cls.type_name) is not cls:
        raise ArgumentTypeError(f"{what}: expected a ChunkTokenizer subclass with its own type_name (the \"type\" "
                                f"of its to_dict, which codec JSON rebuilds it from), received {_qualname(cls)} "
                                f"with type_name {cls.type_name!r}")
    return cls


def tokenizer_from_dict(d: dict) -> ChunkTokenizer:
    """Rebuild any tokenizer from its :meth:`~ChunkTokenizer.to_dict` output.

    >>> from dsd_bench.tokenizers import UniformBinTokenizer
    >>> tokenizer_from_dict(UniformBinTokenizer(n_bins=8).to_dict()).n_bins
    8
    """
    kind = d.get("type") if isinstance(d, dict) else None
    if kind not in _REGISTRY:
        raise UnknownNameError(f"tokenizer type: expected one of {sorted(_REGISTRY)}, received {kind!r}")
    return _REGISTRY[kind].from_dict(d)
