"""Diagnostics of action representations: the paper's Problems 1-3, measured on a codec.

* **Speed invariance** (Problem 1, :func:`speed_invariance`): each chunk and its
  speed-scaled copies (:func:`speed_scaled`, per-step translation and rotation
  angle times ``factor`` for ``factor`` in 0.5, 0.75, 1, 1.5, 2) are encoded; the
  score is the fraction of direction tokens (``codec.direction_token_mask``: DSD
  ``n_pos``/``n_ori`` tokens; raw translation and rotation tokens; FAST every
  position up to the later ``<eos>``) identical to those of the unscaled chunk.
* **Cross-dataset agreement** (Problem 2, :func:`cross_dataset_agreement`): the
  fraction of identical tokens when the same physical chunks are encoded with two
  datasets' statistics.
* **Direction distortion** (Problem 3, :func:`direction_distortion`): chunks
  encoded with a source dataset's statistics and decoded with a target's; the
  angle in degrees between each intended translation and the decoded one (mean and
  95th percentile; steps without translation are left out, a decoded zero
  translation counts as 90 degrees).

:func:`analyze` runs all three for several codecs on two datasets (by default the
synthetic ones of :func:`synthetic_datasets`) and returns one row per codec;
``dsd-bench analyze`` prints and writes it.

>>> from dsd_bench.codecs import make_codec
>>> data = synthetic_datasets(n_chunks=40, chunk_len=10, seed=0)
>>> codec = make_codec("DSD-BIN", chunk_len=10).fit(data)
>>> speed_invariance(codec, data["bridge"], dataset="bridge")["mean"] > 0.99
True
>>> cross_dataset_agreement(codec, data["bridge"], "bridge", "viola")
1.0
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from dsd_bench import _libm
from dsd_bench.actions import ActionLayout, dsd_to_raw, raw_to_dsd
from dsd_bench.errors import OutOfRangeError, StatisticsError
from dsd_bench.metrics.tokenizer_metrics import (decode_failures, latency_us, one_token_changed, random_sequences,
                                                 reconstruction_error, token_usage, translation_angles,
                                                 translation_index)

__all__ = ["SPEED_FACTORS", "speed_scaled", "synthetic_datasets", "speed_invariance", "cross_dataset_agreement",
           "direction_distortion", "split_holdout", "analyze", "format_markdown", "format_tokenizer_markdown"]

SPEED_FACTORS = (0.5, 0.75, 1.0, 1.5, 2.0)


def speed_scaled(raw_chunks, factor: float, layout: ActionLayout | None = None) -> np.ndarray:
    """The same path at ``factor`` times the speed: every step's translation and rotation angle scaled.

    Done in DSD (scales times ``factor``, directions, axes and gripper kept), so
    a rotation keeps its axis; angles above pi wrap (keep ``factor * angle <= pi``).

    >>> speed_scaled(np.array([[0.01, 0.0, 0.0, 0.0, 0.0, 0.1, 1.0]]), 2.0).round(6) + 0.0
    array([[0.02, 0.  , 0.  , 0.  , 0.  , 0.2 , 1.  ]])
    """
    layout = layout if layout is not None else ActionLayout()
    d = np.array(raw_to_dsd(raw_chunks, layout))
    d[..., layout.dsd_scale_index] *= factor
    return np.ascontiguousarray(dsd_to_raw(d, layout))


def synthetic_datasets(n_chunks: int = 200, chunk_len: int = 20, seed: int = 0) -> dict[str, np.ndarray]:
    """Two synthetic 7-D datasets of speed-varied, smooth chunks ``(n_chunks, T, 7)`` with different statistics.

    Each chunk follows a smooth curve (a direction turning at a constant rate with
    a random elevation) at one speed, rotates about a slowly turning axis, and
    closes or opens the gripper (``-1``/``+1``) once at most. ``"bridge"``: 2-10 mm
    and 0.005-0.03 rad per step, lifting more than lowering; ``"viola"``: 5-30 mm
    and 0.01-0.08 rad per step, lowering more than lifting - so their percentile
    statistics differ in offset and scale, as real datasets do.
    """
    rng = np.random.default_rng(seed)
    specs = {"bridge": ((0.002, 0.010), (0.005, 0.03), 0.4), "viola": ((0.005, 0.030), (0.01, 0.08), -0.4)}
    t = np.arange(chunk_len)[None, :]
    out = {}
    for name, ((v_lo, v_hi), (w_lo, w_hi), lift) in specs.items():
        speed = rng.uniform(v_lo, v_hi, (n_chunks, 1))
        heading = rng.uniform(0, 2 * np.pi, (n_chunks, 1)) + rng.uniform(-0.15, 0.15, (n_chunks, 1)) * t
        elev = np.clip(rng.normal(lift, 0.5, (n_chunks, 1)), -1.4, 1.4) + 0.02 * rng.normal(size=(n_chunks, 1)) * t
        p = np.stack([_libm.cos(heading) * _libm.cos(elev), _libm.sin(heading) * _libm.cos(elev),
                      _libm.sin(elev) * np.ones_like(heading)], -1) * speed[..., None]
        axis0 = rng.normal(size=(n_chunks, 1, 3))
        axis = axis0 + 0.05 * t[..., None] * rng.normal(size=(n_chunks, 1, 3))
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        angle = rng.uniform(w_lo, w_hi, (n_chunks, 1, 1))
        switch = rng.integers(0, 2 * chunk_len, (n_chunks, 1))
        start = rng.choice([-1.0, 1.0], (n_chunks, 1))
        g = np.where(t < switch, start, -start)
        dsd = np.concatenate([np.linalg.norm(p, axis=-1, keepdims=True), np.broadcast_to(angle, p.shape[:2] + (1,)),
                              g[..., None], p / np.linalg.norm(p, axis=-1, keepdims=True), axis], -1)
        out[name] = np.ascontiguousarray(dsd_to_raw(dsd))
    return out


def _agreement(codec, a: np.ndarray, b: np.ndarray, directions: bool) -> float:
    """Fraction of equal tokens of ``a`` and ``b`` ``(..., L)``.

    ``directions`` keeps only ``codec.direction_token_mask``. FAST sequences are
    compared position by position up to the later ``<eos>`` of each pair (the
    padding both share is not counted as agreement).
    """
    if codec.family == "FAST":
        longest = np.maximum(codec.tokenizer.sequence_lengths(a), codec.tokenizer.sequence_lengths(b))
        valid = np.arange(a.shape[-1]) <= longest[..., None]
        return float((a == b)[valid].mean())
    if directions:
        mask = codec.direction_token_mask
        a, b = a[..., mask], b[..., mask]
    return float(np.mean(a == b))


def speed_invariance(codec, raw_chunks, factors=SPEED_FACTORS, dataset=None) -> dict:
    """Fraction of direction tokens of speed-scaled copies identical to those of the chunks themselves.

    Returns ``{"per_factor": {factor: fraction}, "mean": mean over factors != 1}``.
    """
    x = np.asarray(raw_chunks, dtype=np.float64)
    ref = codec.encode(speed_scaled(x, 1.0, codec.layout), dataset=dataset)
    per = {}
    for f in factors:
        tok = codec.encode(speed_scaled(x, f, codec.layout), dataset=dataset)
        per[float(f)] = _agreement(codec, tok, ref, directions=True)
    others = [v for f, v in per.items() if f != 1.0]
    return {"per_factor": per, "mean": float(np.mean(others)) if others else 1.0}


def cross_dataset_agreement(codec, raw_chunks, dataset_a, dataset_b) -> float:
    """Fraction of identical tokens when the same raw chunks are encoded with two datasets' statistics."""
    a = codec.encode(raw_chunks, dataset=dataset_a)
    b = codec.encode(raw_chunks, dataset=dataset_b)
    return _agreement(codec, a, b, directions=False)


def direction_distortion(codec, raw_chunks, source, target, min_norm: float = 1e-9) -> dict:
    """Angle (degrees) between intended translations and those decoded with ``target``'s statistics.

    Chunks are encoded with ``source``'s statistics. Returns ``{"mean_deg",
    "p95_deg", "n"}`` over every arm's steps whose intended translation is at
    least ``min_norm`` long; a decoded zero translation counts as 90 degrees.
    Malformed FAST sequences are repaired (``strict=False``), not dropped.
    """
    x = np.asarray(raw_chunks, dtype=np.float64)
    tokens = codec.encode(x, dataset=source)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        back = codec.decode(tokens, dataset=target, strict=False)
    idx = translation_index(codec.layout)
    angle = translation_angles(x[..., idx].reshape(-1, 3), back[..., idx].reshape(-1, 3), min_norm)
    if not angle.size:
        raise StatisticsError(f"raw_chunks: no step has a translation of norm >= {min_norm:g}; nothing to measure")
    return {"mean_deg": float(angle.mean()), "p95_deg": float(np.percentile(angle, 95)), "n": int(angle.size)}


def split_holdout(data: dict, holdout: float) -> tuple[dict, dict]:
    """``(fit, held_out)``: the last ``holdout`` fraction (rounded) of each dataset's chunks held out.

    ``holdout = 0`` fits and evaluates on every chunk.

    >>> fit, held = split_holdout({"a": np.zeros((10, 2, 7))}, 0.2)
    >>> fit["a"].shape[0], held["a"].shape[0]
    (8, 2)
    """
    if isinstance(holdout, bool) or not isinstance(holdout, (int, float)) or not 0 <= holdout < 1:
        raise OutOfRangeError(f"holdout: expected a fraction in [0, 1), received {holdout!r}")
    fit, held = {}, {}
    for name, x in data.items():
        x = np.asarray(x)
        k = int(round(holdout * x.shape[0]))
        if holdout and not 1 <= k < x.shape[0]:
            raise StatisticsError(f"data[{name!r}]: holdout={holdout} of {x.shape[0]} chunks leaves {k} to evaluate "
                                  f"and {x.shape[0] - k} to fit; expected at least one of each")
        fit[name], held[name] = (x[:x.shape[0] - k], x[x.shape[0] - k:]) if k else (x, x)
    return fit, held


def analyze(codecs=("BIN", "DSD-BIN", "BEAST", "DSD-BEAST"), data: dict | None = None, chunk_len: int = 20,
            n_chunks: int = 200, seed: int = 0, factors=SPEED_FACTORS, holdout: float = 0.2, n_random: int = 1000,
            codec_options: dict | None = None, latency: bool = True) -> list[dict]:
    """One row per codec: the Problems 1-3 diagnostics and the tokenizer metrics, on the same held-out chunks.

    ``data`` maps dataset names to raw chunks ``(N, T, 7)``; the first two are the
    pair (A, B). The last ``holdout`` of each dataset's chunks are held out
    (:func:`split_holdout`); each codec is fitted on the rest of all of ``data``
    (``codec_options[name]``: options for :func:`~dsd_bench.codecs.make_codec`).
    On A's held-out chunks: speed invariance (A's statistics), agreement (A's and
    B's statistics), distortion (encoded with A's, decoded with B's), the
    reconstruction error (:func:`~dsd_bench.metrics.tokenizer_metrics.reconstruction_error`,
    A's statistics), decode failures of each chunk's tokens with one token changed
    and of ``n_random`` uniformly random sequences (decoded with A's statistics;
    drawn from ``numpy.random.default_rng(seed)``), and the latency of one chunk.
    Token usage pools the tokens of A's and B's held-out chunks. Compression is
    ``T * raw_dim`` over the mean emitted tokens.
    """
    from dsd_bench.codecs import make_codec

    if data is None:
        data = synthetic_datasets(n_chunks, chunk_len, seed)
    if len(data) < 2:
        raise StatisticsError(f"data: expected at least two datasets, received {sorted(data)}")
    a, b = list(data)[:2]
    chunk_len = int(np.asarray(data[a]).shape[-2])
    fit, held = split_holdout(data, holdout)
    x = held[a]
    rows = []
    for name in codecs:
        t0 = time.perf_counter()
        codec = make_codec(name, chunk_len=chunk_len, **(codec_options or {}).get(name, {})).fit(fit)
        fit_seconds = time.perf_counter() - t0
        rng = np.random.default_rng(seed)
        speed = speed_invariance(codec, x, factors, dataset=a)
        dist = direction_distortion(codec, x, a, b)
        tokens = {k: codec.encode(held[k], dataset=k) for k in (a, b)}
        usage = token_usage(codec, np.concatenate([tokens[a], tokens[b]]))
        lat = latency_us(codec, x[0], a) if latency else {"encode_us": None, "decode_us": None}
        rows.append({"codec": name, "tokens_per_chunk": codec.tokens_per_chunk, "vocab_size": codec.vocab_size,
                     "speed_invariance": speed["mean"], "speed_invariance_by_factor": speed["per_factor"],
                     "cross_dataset_agreement": cross_dataset_agreement(codec, x, a, b),
                     "distortion_mean_deg": dist["mean_deg"], "distortion_p95_deg": dist["p95_deg"],
                     **reconstruction_error(codec, x, a), **usage,
                     "compression": chunk_len * codec.layout.raw_dim / usage["mean_tokens"],
                     "decode_failure_random": float(decode_failures(codec, random_sequences(codec, n_random, rng),
                                                                    a).mean()),
                     "decode_failure_one_token": float(decode_failures(codec, one_token_changed(codec, tokens[a], rng),
                                                                       a).mean()),
                     **lat, "fit_seconds": fit_seconds, "datasets": [a, b], "holdout": holdout,
                     "n_fit": {k: int(v.shape[0]) for k, v in fit.items()}, "n_eval": int(x.shape[0])})
    return rows


def format_markdown(rows: list[dict]) -> str:
    """The rows of :func:`analyze` as one markdown table.

    >>> print(format_markdown([{"codec": "BIN", "tokens_per_chunk": 140, "vocab_size": 256,
    ...     "speed_invariance": 0.1, "cross_dataset_agreement": 0.2, "distortion_mean_deg": 30.0,
    ...     "distortion_p95_deg": 80.0}]))
    | codec | tokens/chunk | vocab | speed invariance (dir. tokens) | cross-dataset agreement | direction distortion mean (deg) | p95 (deg) |
    |---|---|---|---|---|---|---|
    | BIN | 140 | 256 | 0.100 | 0.200 | 30.00 | 80.00 |
    """
    head = ("| codec | tokens/chunk | vocab | speed invariance (dir. tokens) | cross-dataset agreement | "
            "direction distortion mean (deg) | p95 (deg) |")
    lines = [head, "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['codec']} | {r['tokens_per_chunk']} | {r['vocab_size']} | {r['speed_invariance']:.3f} | "
                     f"{r['cross_dataset_agreement']:.3f} | {r['distortion_mean_deg']:.2f} | "
                     f"{r['distortion_p95_deg']:.2f} |")
    return "\n".join(lines)


def _num(v, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def format_tokenizer_markdown(rows: list[dict]) -> str:
    """The tokenizer metrics of :func:`analyze`'s rows as one markdown table (FAST: mean tokens, padded width).

    >>> print(format_tokenizer_markdown([{"codec": "BIN", "tokens_per_chunk": 140, "mean_tokens": 140.0,
    ...     "compression": 1.0, "vocab_size": 256, "utilization": 0.5, "entropy_bits": 6.5, "position_mm": 0.07,
    ...     "direction_deg": 0.4, "rotation_deg": 0.1, "gripper_flips": 0.0, "decode_failure_random": 0.0,
    ...     "decode_failure_one_token": 0.0, "encode_us": 20.0, "decode_us": 30.0}]))  # doctest: +ELLIPSIS
    | codec | tokens/chunk | compression | vocab | ids used | entropy (bits) | position (mm) | ...
    |---|---|---|---|---|---|---|---|---|---|---|---|---|---|
    | BIN | 140 | 1.0 | 256 | 50.0 % | 6.50 | 0.070 | 0.40 | 0.10 | 0.00 | 0.0 | 0.0 | 20 | 30 |
    """
    head = ("| codec | tokens/chunk | compression | vocab | ids used | entropy (bits) | position (mm) | "
            "direction (deg) | rotation (deg) | gripper flips (%) | random tokens fail (%) | one token changed fails (%) | encode (us) "
            "| decode (us) |")
    lines = [head, "|" + "---|" * 14]
    for r in rows:
        tokens = (f"{r['mean_tokens']:.1f} (<= {r['tokens_per_chunk']})" if r["mean_tokens"] != r["tokens_per_chunk"]
                  else str(r["tokens_per_chunk"]))
        flips = None if r["gripper_flips"] is None else 100 * r["gripper_flips"]
        lines.append(f"| {r['codec']} | {tokens} | {r['compression']:.1f} | {r['vocab_size']} | "
                     f"{100 * r['utilization']:.1f} % | {r['entropy_bits']:.2f} | {r['position_mm']:.3f} | "
                     f"{_num(r['direction_deg'], '.2f')} | {_num(r['rotation_deg'], '.2f')} | {_num(flips, '.2f')} | "
                     f"{100 * r['decode_failure_random']:.1f} | {100 * r['decode_failure_one_token']:.1f} | "
                     f"{_num(r['encode_us'], '.0f')} | {_num(r['decode_us'], '.0f')} |")
    return "\n".join(lines)
