"""What tokenizer papers report, measured on a codec: reconstruction, token usage, decode failures, latency.

* :func:`reconstruction_error`: chunks encoded and decoded with one dataset's
  statistics; per step and arm the translation error (mm), the angle between the
  intended and decoded translation (degrees; steps without translation left out,
  a decoded zero translation counts as 90), the angle of the rotation between the
  intended and decoded rotation (degrees), and the fraction of gripper values
  flipped: decoded nearer to the intended value's mirror image in the range of the
  intended values (``min + max - g``: the other state of a binary gripper) than to it.
* :func:`token_usage`: mean emitted tokens per chunk (FAST: its ids and the
  ``<eos>``; the others: every position), the fraction of the vocabulary used, and
  the entropy (bits) of the ids pooled over positions.
* :func:`decode_failures`: which token sequences raise
  :class:`~dsd_bench.errors.DecodeError` (each found by bisection of one batched
  decode, so sequences that decode cost nothing extra); :func:`random_sequences`
  (ids uniform in the vocabulary) and :func:`one_token_changed` (one position,
  uniform over the emitted ones, set to another id, uniform) make the probes.
* :func:`latency_us`: median wall time of encoding and of decoding one chunk (one BLAS thread).

>>> import numpy as np
>>> from dsd_bench.codecs import make_codec
>>> from dsd_bench.metrics.representation import synthetic_datasets
>>> data = synthetic_datasets(n_chunks=40, chunk_len=10, seed=0)
>>> codec = make_codec("FAST", chunk_len=10, vocab_size=300).fit(data)
>>> tokens = codec.encode(data["bridge"], dataset="bridge")
>>> decode_failures(codec, tokens, "bridge").mean()                 # its own encodings decode
0.0
>>> bad = tokens.copy(); bad[:5, 0] = 1                              # <eos> first: no coefficients
>>> decode_failures(codec, bad, "bridge").nonzero()[0]
array([0, 1, 2, 3, 4])
>>> round(reconstruction_error(make_codec("BIN", chunk_len=10).fit(data), data["bridge"], "bridge")["position_mm"], 3)
0.045
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from dsd_bench import _libm
from dsd_bench.actions import raw_to_dsd
from dsd_bench.actions.rotations import rotvec_to_quat
from dsd_bench.errors import DecodeError, ShapeError

__all__ = ["reconstruction_error", "translation_angles", "rotation_angles", "token_usage", "decode_failures",
           "random_sequences", "one_token_changed", "latency_us", "emitted_mask"]


def translation_index(layout) -> list[int]:
    """Raw positions of every arm's ``(dx, dy, dz)``."""
    idx, r = [], 0
    for spec in layout.specs:
        idx += [r, r + 1, r + 2]
        r += spec.raw_dim
    return idx


def translation_angles(p: np.ndarray, q: np.ndarray, min_norm: float = 1e-9) -> np.ndarray:
    """Angles (degrees) between intended translations ``p`` and decoded ``q`` ``(n, 3)``, for ``|p| >= min_norm``.

    A decoded zero translation counts as 90 degrees.

    >>> p = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 0]])          # the last one: no translation, left out
    >>> translation_angles(p, np.array([[1.0, 1.0, 0], [0, 0, 0], [1.0, 0, 0]]))
    array([45., 90.])
    """
    pn, qn = np.linalg.norm(p, axis=-1), np.linalg.norm(q, axis=-1)
    keep = pn >= min_norm
    p, q, pn, qn = p[keep], q[keep], pn[keep], qn[keep]
    cos = np.einsum("ij,ij->i", p, q) / (pn * np.where(qn > 0, qn, 1))
    return np.where(qn > 0, np.degrees(_libm.arccos(np.clip(cos, -1, 1))), 90.0)


def _rotvecs(raw: np.ndarray, layout) -> np.ndarray:
    """Every arm's rotation as a rotation vector ``(..., arms, 3)`` (through DSD: angle times axis)."""
    d = np.asarray(raw_to_dsd(raw, layout))
    names = layout.dsd_names
    out = []
    for i, name in enumerate(names):
        if name.endswith("s_ori"):
            stem = name[:-len("s_ori")] + "n_ori"
            axis = d[..., [names.index(f"{stem}.{a}") for a in "xyz"]]
            out.append(d[..., i:i + 1] * axis)
    return np.stack(out, -2)


def rotation_angles(raw_a: np.ndarray, raw_b: np.ndarray, layout) -> np.ndarray:
    """Angle (degrees) from each rotating arm's rotation in ``raw_a`` to that in ``raw_b``, ``(..., arms)``.

    ``2 atan2(|v|, |w|)`` of the quaternion ``conj(q_a) q_b`` (accurate near 0 and pi).

    >>> a = np.array([0.0, 0, 0, 0.0, 0.0, 0.1, 1.0]); b = a.copy(); b[5] = 0.3   # yaw 0.1 rad vs 0.3 rad
    >>> rotation_angles(a, b, __import__("dsd_bench").actions.ActionLayout()).round(4)
    array([11.4592])
    """
    qa, qb = rotvec_to_quat(_rotvecs(raw_a, layout)), rotvec_to_quat(_rotvecs(raw_b, layout))
    wa, va, wb, vb = qa[..., 0], qa[..., 1:], qb[..., 0], qb[..., 1:]
    w = wa * wb + (va * vb).sum(-1)
    v = wa[..., None] * vb - wb[..., None] * va - np.cross(va, vb)
    return np.degrees(2 * _libm.arctan2(np.linalg.norm(v, axis=-1), np.abs(w)))


def reconstruction_error(codec, raw_chunks, dataset=None) -> dict:
    """Encode and decode ``raw_chunks`` ``(N, T, raw_dim)`` with ``dataset``'s statistics; the mean errors.

    Returns ``{"position_mm", "direction_deg", "rotation_deg", "gripper_flips"}`` (``rotation_deg`` None
    without rotations, ``gripper_flips`` None without a gripper). Malformed FAST sequences and null DSD
    directions are repaired (``strict=False``), not dropped.
    """
    x = np.asarray(raw_chunks, dtype=np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        back = codec.decode(codec.encode(x, dataset=dataset), dataset=dataset, strict=False)
    lay = codec.layout
    t = translation_index(lay)
    p, q = x[..., t].reshape(-1, 3), back[..., t].reshape(-1, 3)
    angles = translation_angles(p, q)
    out = {"position_mm": float(1000 * np.linalg.norm(p - q, axis=-1).mean()),
           "direction_deg": float(angles.mean()) if angles.size else None, "rotation_deg": None,
           "gripper_flips": None}
    if any(spec.has_rotation for spec in lay.specs):
        out["rotation_deg"] = float(rotation_angles(x, back, lay).mean())
    g = lay.raw_gripper_index
    if g.size:
        xg, yg = x[..., g].reshape(-1, g.size), back[..., g].reshape(-1, g.size)
        mirror = xg.min(0) + xg.max(0) - xg
        out["gripper_flips"] = float(np.mean(np.abs(yg - mirror) < np.abs(yg - xg)))
    return out


def emitted_mask(codec, tokens) -> np.ndarray:
    """``(..., L)`` True at the positions a policy emits: FAST's ids up to and including its ``<eos>``, else all."""
    tok = np.asarray(tokens)
    if codec.family != "FAST":
        return np.ones(tok.shape, bool)
    return np.arange(tok.shape[-1]) <= codec.tokenizer.sequence_lengths(tok)[..., None]


def token_usage(codec, tokens) -> dict:
    """``{"mean_tokens", "utilization", "entropy_bits"}`` of token sequences ``(N, L)`` (see the module).

    >>> from dsd_bench.codecs import make_codec
    >>> token_usage(make_codec("BIN", chunk_len=1), np.array([[0, 0, 0, 0, 1, 1, 2, 3]]))
    {'mean_tokens': 8.0, 'utilization': 0.015625, 'entropy_bits': 1.75}
    """
    tok = np.asarray(tokens, dtype=np.int64)
    if tok.ndim != 2:
        raise ShapeError(f"tokens: expected (N, L) token sequences, received shape {tok.shape}")
    mask = emitted_mask(codec, tok)
    counts = np.bincount(tok[mask], minlength=codec.vocab_size)
    p = counts[counts > 0] / counts.sum()
    return {"mean_tokens": float(mask.sum(-1).mean()), "utilization": float((counts > 0).mean()),
            "entropy_bits": float(-(p * np.log2(p)).sum() + 0.0)}


def decode_failures(codec, tokens, dataset=None) -> np.ndarray:
    """``(...)`` True where ``codec.decode`` raises :class:`~dsd_bench.errors.DecodeError` for that sequence.

    One batched decode; a batch that fails is split in halves until the failing
    sequences are isolated (a sequence's failure does not depend on its batch).
    """
    tok = np.asarray(tokens)
    flat = tok.reshape(-1, tok.shape[-1]) if tok.ndim else tok
    failed = np.zeros(flat.shape[0], bool)
    todo = [(0, flat.shape[0])] if flat.shape[0] else []
    while todo:
        lo, hi = todo.pop()
        try:
            codec.decode(flat[lo:hi], dataset=dataset)
        except DecodeError:
            if hi - lo == 1:
                failed[lo] = True
            else:
                mid = (lo + hi) // 2
                todo += [(lo, mid), (mid, hi)]
    return failed.reshape(tok.shape[:-1])


def random_sequences(codec, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` sequences ``(n, tokens_per_chunk)`` of ids uniform in ``[0, vocab_size)``."""
    return rng.integers(0, codec.vocab_size, (int(n), codec.tokens_per_chunk))


def one_token_changed(codec, tokens, rng: np.random.Generator) -> np.ndarray:
    """A copy of ``tokens`` ``(N, L)`` with one emitted position per row set to a different id (both uniform)."""
    tok = np.array(tokens, dtype=np.int64)
    if tok.ndim != 2:
        raise ShapeError(f"tokens: expected (N, L) token sequences, received shape {tok.shape}")
    rows = np.arange(tok.shape[0])
    n_emitted = emitted_mask(codec, tok).sum(-1)
    pos = np.minimum((rng.random(tok.shape[0]) * n_emitted).astype(np.int64), n_emitted - 1)
    new = rng.integers(0, codec.vocab_size - 1, tok.shape[0])
    tok[rows, pos] = new + (new >= tok[rows, pos])
    return tok


def latency_us(codec, raw_chunk, dataset=None, repeats: int = 30) -> dict:
    """Median microseconds of ``encode`` and of ``decode`` of one chunk ``(T, raw_dim)`` (after one warm-up).

    Timed on one BLAS thread (``threadpoolctl``): one chunk per control step is the
    deployment case, and a multi-threaded BLAS on such small products mostly measures
    the machine's other load.
    """
    from threadpoolctl import threadpool_limits

    x = np.asarray(raw_chunk, dtype=np.float64)[None]
    tokens = codec.encode(x, dataset=dataset)
    with warnings.catch_warnings(), threadpool_limits(limits=1):
        warnings.simplefilter("ignore", RuntimeWarning)
        codec.decode(tokens, dataset=dataset, strict=False)
        times = {"encode_us": [], "decode_us": []}
        for _ in range(int(repeats)):
            t0 = time.perf_counter()
            codec.encode(x, dataset=dataset)
            t1 = time.perf_counter()
            codec.decode(tokens, dataset=dataset, strict=False)
            t2 = time.perf_counter()
            times["encode_us"].append(t1 - t0)
            times["decode_us"].append(t2 - t1)
    return {k: float(1e6 * np.median(v)) for k, v in times.items()}
