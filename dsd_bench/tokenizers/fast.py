"""``FASTTokenizer``: DCT over time, scale and round, then byte-level BPE (HF ``tokenizers``).

Encoding a normalized chunk ``(T, D)``:

1. DCT-II with orthonormal scaling (``scipy.fft.dct(..., norm="ortho")``) over time,
   per channel, as one matmul with a precomputed ``(T, T)`` matrix;
2. multiply by ``scale`` (default 10) and round to integers;
3. flatten frequency-major (coefficient ``f * D + d`` is frequency ``f`` of channel ``d``);
4. shift by the smallest coefficient seen in :meth:`~FASTTokenizer.fit` so that each
   coefficient is one byte ``0 .. n_values - 1`` (values outside the fitted range
   are clipped into it); ``fit`` refuses a range wider than 256 values;
5. byte-level BPE trained by :meth:`~FASTTokenizer.fit` with HF ``tokenizers``
   (``BpeTrainer``, vocabulary ``vocab_size`` = 1024 by default, bytes written with
   GPT-2's byte-to-character table, no pre-tokenizer: one chunk is one word).

Padding and end of sequence: id ``0`` is ``<pad>``, id ``1`` is ``<eos>``. ``encode``
returns ``(..., tokens_per_chunk)`` with ``tokens_per_chunk = T * D + 1`` (BPE never
emits more tokens than bytes, plus one ``<eos>``): the BPE ids, one ``<eos>``, then
``<pad>`` up to the width. ``encode(..., pad_to="longest")`` trims to the longest
sequence of the batch. A sequence ends at its first ``<eos>`` or ``<pad>`` (or at
the end of the row).

Decoding never returns silent zeros: a sequence whose bytes do not make exactly
``T * D`` coefficients raises :class:`~dsd_bench.errors.DecodeError` stating the
expected and decoded counts; ``decode(..., strict=False)`` pads with zero
coefficients or truncates instead, warns how many sequences it repaired, and with
``return_repaired=True`` also returns which.

>>> import numpy as np
>>> from dsd_bench.tokenizers import FASTTokenizer
>>> rng = np.random.default_rng(0)
>>> t = np.linspace(0, 1, 8)[None, :, None]
>>> chunks = np.sin(2 * t + rng.uniform(0, 3, (200, 1, 2)))          # (200, T=8, D=2)
>>> tok = FASTTokenizer(vocab_size=64).fit(chunks)
>>> tokens = tok.encode(chunks[:2]); tokens.shape                    # padded to T * D + 1
(2, 17)
>>> bool(np.abs(tok.decode(tokens) - chunks[:2]).max() <= 0.5 / 10 * 4)   # rounding error of 16 coefficients
True
>>> tok.decode(tokens[:, :3])  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
dsd_bench.errors.DecodeError: FAST decode: 2 of 2 sequences do not hold T * D = 16 DCT coefficients (T=8, D=2): sequence 0: decoded ... coefficients, expected 16; ...
"""

from __future__ import annotations

import warnings

import numpy as np

from dsd_bench import _libm
from dsd_bench.errors import DecodeError, NotFittedError, ShapeError, TokenError
from dsd_bench.tokenizers.base import TOKEN_DTYPE, ChunkTokenizer, check_chunk, check_tokens

__all__ = ["FASTTokenizer", "dct_matrix", "PAD_ID", "EOS_ID"]

PAD_ID = 0
EOS_ID = 1
_SPECIALS = ["<pad>", "<eos>"]
_MAX_VALUES = 256


def dct_matrix(n: int) -> np.ndarray:
    """Orthonormal DCT-II matrix ``C`` ``(n, n)``: ``C @ x`` = ``scipy.fft.dct(x, axis=0, norm="ortho")``; ``C.T`` inverts it.

    >>> c = dct_matrix(4); bool(np.allclose(c @ c.T, np.eye(4)))
    True
    """
    k = np.arange(n)[:, None]
    t = np.arange(n)[None, :]
    c = np.sqrt(2.0 / n) * _libm.cos(np.pi * (2 * t + 1) * k / (2 * n))
    c[0] /= np.sqrt(2.0)
    return c


def _byte_chars() -> list[str]:
    """GPT-2's byte -> printable character table (the one HF's ``ByteLevel`` uses)."""
    keep = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), 256))
    chars, extra = {}, 0
    for b in range(256):
        if b in keep:
            chars[b] = chr(b)
        else:
            chars[b] = chr(256 + extra)
            extra += 1
    return [chars[b] for b in range(256)]


_BYTE_CHARS = _byte_chars()
_BYTE_CODEPOINTS = np.array([ord(c) for c in _BYTE_CHARS], dtype=np.uint32)
_CHAR_TO_BYTE = {c: b for b, c in enumerate(_BYTE_CHARS)}


def _import_tokenizers():
    try:
        import tokenizers
    except ImportError as exc:  # pragma: no cover - a core dependency
        raise ImportError("FASTTokenizer needs the HF 'tokenizers' package: pip install tokenizers") from exc
    return tokenizers


class FASTTokenizer(ChunkTokenizer):
    """FAST: DCT + rounding + byte-level BPE; variable length, padded to ``T * D + 1`` (see the module docstring)."""

    type_name = "fast"
    ordinal = False  # BPE merges of coefficient bytes: no order among the ids

    def __init__(self, scale: float = 10.0, vocab_size: int = 1024, chunk_len: int | None = None,
                 dim: int | None = None, min_frequency: int = 2):
        if not np.isfinite(scale) or scale <= 0:
            raise TokenError(f"scale: expected a positive finite number, received {scale!r}")
        if isinstance(vocab_size, bool) or not isinstance(vocab_size, (int, np.integer)) or vocab_size < 3:
            raise TokenError(f"vocab_size: expected an integer >= 3, received {vocab_size!r}")
        self.scale, self.requested_vocab_size = float(scale), int(vocab_size)
        self.chunk_len = None if chunk_len is None else int(chunk_len)
        self.dim = None if dim is None else int(dim)
        self.min_frequency = int(min_frequency)
        self.min_coeff: int | None = None
        self.n_values: int | None = None
        self._bpe = None

    # --- fitted state -------------------------------------------------------------------------
    @property
    def fitted(self) -> bool:
        return self._bpe is not None

    def _need_fit(self):
        if self._bpe is None:
            raise NotFittedError("FASTTokenizer: the BPE vocabulary is not trained; call fit(chunks) first")

    @property
    def vocab_size(self) -> int:
        """Size of the trained vocabulary (``<pad>``, ``<eos>``, the byte alphabet and the merges)."""
        self._need_fit()
        return self._bpe.get_vocab_size()

    def tokens_per_chunk(self, chunk_len: int | None = None, dim: int | None = None) -> int:
        """Padded width ``T * D + 1`` (an upper bound on BPE ids plus one ``<eos>``)."""
        t, d = self._shape(chunk_len, dim)
        return t * d + 1

    def _set_bpe(self, bpe) -> None:
        self._bpe = bpe
        vocab = bpe.get_vocab()
        size = bpe.get_vocab_size()
        lengths = np.zeros(size, dtype=np.int64)
        pieces = [[] for _ in range(size)]
        for piece, i in vocab.items():
            if piece in _SPECIALS:
                continue
            pieces[i] = [_CHAR_TO_BYTE[c] for c in piece]
            lengths[i] = len(pieces[i])
        self._piece_len = lengths
        self._piece_start = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        self._piece_bytes = np.array([b for p in pieces for b in p], dtype=np.int64)

    # --- coefficients ---------------------------------------------------------------------------
    def coefficients(self, chunk) -> np.ndarray:
        """Rounded, scaled DCT coefficients ``(..., T * D)`` (frequency-major), before the byte shift."""
        x = check_chunk(chunk, self.chunk_len, self.dim)
        c = np.matmul(dct_matrix(x.shape[-2]), x) * self.scale
        return np.rint(c).astype(np.int64).reshape(x.shape[:-2] + (x.shape[-2] * x.shape[-1],))

    def fit(self, chunks) -> "FASTTokenizer":
        """Fix ``T``, ``D`` and the coefficient range, and train the BPE on ``chunks`` ``(N, T, D)``."""
        tk = _import_tokenizers()
        x = check_chunk(chunks, self.chunk_len, self.dim, "chunks")
        coeff = self.coefficients(x).reshape(-1, x.shape[-2] * x.shape[-1])
        if coeff.shape[0] == 0:
            raise ShapeError(f"chunks: expected at least one chunk to train on, received shape {x.shape}")
        lo, hi = int(coeff.min()), int(coeff.max())
        n_values = hi - lo + 1
        if n_values > _MAX_VALUES:
            raise TokenError(f"FAST fit: the rounded coefficients span {n_values} values ({lo} .. {hi}), more "
                             f"than the {_MAX_VALUES} bytes of the byte-level alphabet; lower scale={self.scale}")
        if self.requested_vocab_size < n_values + len(_SPECIALS):
            raise TokenError(f"vocab_size: expected at least {n_values + len(_SPECIALS)} (2 special ids + "
                             f"{n_values} byte values), received {self.requested_vocab_size}")
        self.chunk_len, self.dim, self.min_coeff, self.n_values = x.shape[-2], x.shape[-1], lo, n_values
        bpe = tk.Tokenizer(tk.models.BPE())
        trainer = tk.trainers.BpeTrainer(
            vocab_size=self.requested_vocab_size, min_frequency=self.min_frequency, special_tokens=_SPECIALS,
            initial_alphabet=_BYTE_CHARS[:n_values], show_progress=False)
        bpe.train_from_iterator(self._strings(coeff - lo), trainer=trainer)
        self._set_bpe(bpe)
        return self

    @staticmethod
    def _strings(byte_rows: np.ndarray) -> list[str]:
        """Rows of byte values ``(N, L)`` -> ``N`` strings of GPT-2 byte characters (vectorized)."""
        cps = np.ascontiguousarray(_BYTE_CODEPOINTS[byte_rows])
        return cps.view(f"<U{byte_rows.shape[1]}").ravel().tolist()

    # --- encode / decode -----------------------------------------------------------------------------
    def encode(self, chunk, pad_to: int | str | None = None) -> np.ndarray:
        """Chunks ``(..., T, D)`` -> ids ``(..., W)``: BPE ids, ``<eos>``, then ``<pad>``.

        ``W`` is ``tokens_per_chunk`` by default, the longest sequence of the batch
        for ``pad_to="longest"``, or a given integer (a :class:`TokenError` if a
        sequence does not fit).
        """
        self._need_fit()
        coeff = self.coefficients(chunk)
        lead = coeff.shape[:-1]
        rows = np.clip(coeff.reshape(-1, coeff.shape[-1]) - self.min_coeff, 0, self.n_values - 1)
        encode = getattr(self._bpe, "encode_batch_fast", self._bpe.encode_batch)
        ids = [e.ids for e in encode(self._strings(rows))] if rows.shape[0] else []
        lengths = np.array([len(i) for i in ids], dtype=np.int64)
        longest = int(lengths.max()) + 1 if len(ids) else 1
        width = self.tokens_per_chunk() if pad_to is None else longest if pad_to == "longest" else int(pad_to)
        if longest > width:
            raise TokenError(f"pad_to: a sequence needs {longest} ids (with <eos>), more than pad_to={width}")
        out = np.full((rows.shape[0], width), PAD_ID, dtype=TOKEN_DTYPE)
        if ids:
            flat = np.fromiter((i for seq in ids for i in seq), dtype=TOKEN_DTYPE, count=int(lengths.sum()))
            row = np.repeat(np.arange(len(ids)), lengths)
            col = np.arange(flat.shape[0]) - np.repeat(np.cumsum(lengths) - lengths, lengths)
            out[row, col] = flat
            out[np.arange(len(ids)), lengths] = EOS_ID
        return out.reshape(lead + (width,))

    def sequence_lengths(self, tokens) -> np.ndarray:
        """Number of BPE ids before the first ``<eos>``/``<pad>`` of each sequence ``(...)``."""
        tok = check_tokens(tokens, self.vocab_size)
        special = (tok == PAD_ID) | (tok == EOS_ID)
        return np.where(special.any(-1), special.argmax(-1), tok.shape[-1])

    def decode(self, tokens, strict: bool = True, return_repaired: bool = False):
        """Ids ``(..., W)`` -> chunks ``(..., T, D)``; raises :class:`DecodeError` on a malformed sequence.

        ``strict=False`` pads missing coefficients with 0 (the DCT coefficient, not
        the byte) or drops extra ones, and warns with the number of repaired
        sequences; ``return_repaired=True`` returns ``(chunks, repaired)`` with a
        boolean mask ``(...)`` of the repaired sequences.
        """
        self._need_fit()
        tok = check_tokens(tokens, self.vocab_size)
        lead, width = tok.shape[:-1], tok.shape[-1]
        tok = tok.reshape(-1, width)
        n_seq, n_coeff = tok.shape[0], self.chunk_len * self.dim
        lengths = self.sequence_lengths(tok)
        content = np.arange(width)[None, :] < lengths[:, None]
        piece_len = np.where(content, self._piece_len[tok], 0)
        counts = piece_len.sum(1)
        bad = np.flatnonzero(counts != n_coeff)
        if bad.size and strict:
            shown = "; ".join(f"sequence {int(i)}: decoded {int(counts[i])} coefficients, expected {n_coeff}"
                              for i in bad[:5])
            more = f"; and {bad.size - 5} more" if bad.size > 5 else ""
            raise DecodeError(
                f"FAST decode: {bad.size} of {n_seq} sequences do not hold T * D = {n_coeff} DCT coefficients "
                f"(T={self.chunk_len}, D={self.dim}): {shown}{more} (decode(..., strict=False) pads or "
                f"truncates them)")
        # Gather every sequence's bytes in one pass: piece k of row r contributes piece_len bytes.
        flat_len = piece_len.ravel()
        starts = np.repeat(self._piece_start[tok.ravel()], flat_len)
        within = np.arange(flat_len.sum()) - np.repeat(np.cumsum(flat_len) - flat_len, flat_len)
        stream = self._piece_bytes[starts + within]
        byte_rows = np.full((n_seq, n_coeff), -self.min_coeff, dtype=np.int64)  # zero coefficient
        seq_start = np.cumsum(counts) - counts
        pos = np.arange(stream.shape[0]) - np.repeat(seq_start, counts)
        keep = pos < n_coeff
        byte_rows[np.repeat(np.arange(n_seq), counts)[keep], pos[keep]] = stream[keep]
        if bad.size:
            warnings.warn(f"FAST decode repaired {bad.size} of {n_seq} sequences (padded with zero coefficients "
                          f"or truncated to {n_coeff})", RuntimeWarning, stacklevel=2)
        coeff = (byte_rows + self.min_coeff).astype(np.float64) / self.scale
        coeff = coeff.reshape(n_seq, self.chunk_len, self.dim)
        chunks = np.matmul(dct_matrix(self.chunk_len).T, coeff).reshape(lead + (self.chunk_len, self.dim))
        if return_repaired:
            repaired = np.zeros(n_seq, bool)
            repaired[bad] = True
            return chunks, repaired.reshape(lead)
        return chunks

    def to_dict(self) -> dict:
        return {"type": self.type_name, "scale": self.scale, "vocab_size": self.requested_vocab_size,
                "chunk_len": self.chunk_len, "dim": self.dim, "min_frequency": self.min_frequency,
                "min_coeff": self.min_coeff, "n_values": self.n_values,
                "bpe": None if self._bpe is None else self._bpe.to_str()}

    @classmethod
    def from_dict(cls, d: dict) -> "FASTTokenizer":
        cls._check_type(d)
        tok = cls(d["scale"], d["vocab_size"], d.get("chunk_len"), d.get("dim"), d.get("min_frequency", 2))
        if d.get("bpe") is not None:
            tok.min_coeff, tok.n_values = int(d["min_coeff"]), int(d["n_values"])
            tok._set_bpe(_import_tokenizers().Tokenizer.from_str(d["bpe"]))
        return tok
