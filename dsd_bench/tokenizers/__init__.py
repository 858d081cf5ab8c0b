"""Chunk tokenizers: normalized action chunks ``(..., T, D)`` <-> integer tokens ``(..., L)``.

* :class:`UniformBinTokenizer` - BIN: ``B`` equal-width bins per value, ``T * D`` tokens.
* :class:`BSplineTokenizer` - BEAST: quantized B-spline control points, ``n_ctrl * D`` tokens.
* :class:`FASTTokenizer` - FAST: DCT + rounding + byte-level BPE, variable length, padded.
* :class:`FSQTokenizer` - FSQ: finite scalar quantization of a learned latent (MLP encoder/decoder).
* :class:`ResidualVQTokenizer` - VQ: residual vector quantization of a learned latent.

The learned two (:mod:`~dsd_bench.tokenizers.learned`) train with torch in ``fit``
only; they encode and decode in numpy.

All share the protocol of :class:`~dsd_bench.tokenizers.base.ChunkTokenizer`
(``encode``, ``decode``, ``vocab_size``, ``tokens_per_chunk``, ``fit``,
``to_dict``/``from_dict``). They see *normalized* chunks; the named pipelines that
add a representation and a normalizer are in :mod:`dsd_bench.codecs`.

How a policy's per-position distributions become tokens (``argmax``, ``median``,
``expectation``, ``sample``) is :mod:`dsd_bench.tokenizers.decoding`
(:func:`decode_tokens`, :func:`check_decoding`); ``median`` and ``expectation``
need ordinal ids (``tokenizer.ordinal``: True for BIN and BEAST, False for FAST, FSQ and VQ).

Tokenizers are registered by name (:mod:`~dsd_bench.tokenizers.registry`: :func:`register_tokenizer`, the
``dsd_bench.tokenizers`` entry-point group); a tokenizer ``NAME`` gives the codecs ``NAME`` and ``DSD-NAME``.

>>> import numpy as np
>>> from dsd_bench.tokenizers import UniformBinTokenizer, tokenizer_from_dict
>>> tok = UniformBinTokenizer(chunk_len=2, dim=1)
>>> tokenizer_from_dict(tok.to_dict()).encode(np.array([[[-1.0], [1.0]]]))
array([[  0, 255]])
"""

from dsd_bench.tokenizers.base import ChunkTokenizer, tokenizer_from_dict
from dsd_bench.tokenizers.bspline import BSplineTokenizer
from dsd_bench.tokenizers.decoding import DECODINGS, DecodingError, check_decoding, decode_tokens, is_ordinal
from dsd_bench.tokenizers.fast import FASTTokenizer
from dsd_bench.tokenizers.fsq import FSQTokenizer
from dsd_bench.tokenizers.registry import get_tokenizer, register_tokenizer, tokenizer_names, tokenizer_origins
from dsd_bench.tokenizers.rvq import ResidualVQTokenizer
from dsd_bench.tokenizers.uniform import UniformBinTokenizer

__all__ = ["ChunkTokenizer", "UniformBinTokenizer", "BSplineTokenizer", "FASTTokenizer", "FSQTokenizer",
           "ResidualVQTokenizer", "tokenizer_from_dict",
           "DECODINGS", "DecodingError", "check_decoding", "decode_tokens", "is_ordinal",
           "register_tokenizer", "get_tokenizer", "tokenizer_names", "tokenizer_origins"]
