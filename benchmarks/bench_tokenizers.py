"""Speed of the tokenizers against baselines measured in the same run.

Run: ``python benchmarks/bench_tokenizers.py [--n 200000] [--chunks 20000] [--repeats 5] [--fit-chunks 10000]``

1. BIN encode + decode of ``n`` 7-D actions: :class:`UniformBinTokenizer` against an
   OpenVLA-style tokenizer written below (``np.clip`` + ``np.digitize`` against
   ``linspace(-1, 1, 256)``, ``vocab_size - ids``; decode through ``bin_centers``).
2. BEAST fit of ``chunks`` 20-step 7-D chunks: :meth:`BSplineTokenizer.control_points`
   (one batched matmul with the precomputed pseudo-inverse) against one
   ``np.linalg.lstsq`` per chunk (timed on ``min(chunks, 2000)`` chunks and scaled).
3. Learned tokenizers: the fit of the FSQ, DSD-FSQ, VQ and DSD-VQ codecs (default
   options: 1500 Adam steps of 256 chunks, one torch thread) on ``fit-chunks``
   synthetic 20-step chunks (half per dataset), against fitting BEAST and FAST
   (its BPE) on the same chunks; target: under 60 s each on a 2-core CPU. Then the
   encode and decode time per chunk of a batch of ``fit-chunks`` chunks (numpy).
4. Tokens per chunk and vocabulary of every codec at ``T = 20`` (7-D actions).

Each figure is the best of ``repeats`` (learned fits: one run each); ratios are baseline / ours in the same run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dsd_bench.tokenizers import BSplineTokenizer, UniformBinTokenizer

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import best_of  # noqa: E402


class OpenVLAActionTokenizer:
    """The upstream scheme: 256 edges on [-1, 1], ``np.digitize``, ids counted from the vocabulary's end."""

    def __init__(self, vocab_size: int = 32000, n_bins: int = 256):
        self.vocab_size = vocab_size
        self.bins = np.linspace(-1, 1, n_bins)
        self.bin_centers = (self.bins[:-1] + self.bins[1:]) / 2.0

    def encode(self, action: np.ndarray) -> np.ndarray:
        action = np.clip(action, -1.0, 1.0)
        return self.vocab_size - np.digitize(action, self.bins)

    def decode(self, ids: np.ndarray) -> np.ndarray:
        discretized = self.vocab_size - ids
        discretized = np.clip(discretized - 1, a_min=0, a_max=self.bin_centers.shape[0] - 1)
        return self.bin_centers[discretized]


def bench_bin(n: int, repeats: int) -> None:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (n, 7))
    chunks = actions.reshape(n, 1, 7)
    ours = UniformBinTokenizer(256, chunk_len=1, dim=7)
    base = OpenVLAActionTokenizer()
    t_ours = best_of(lambda: ours.decode(ours.encode(chunks)), repeats)
    t_base = best_of(lambda: base.decode(base.encode(actions)), repeats)
    err = np.abs(ours.decode(ours.encode(chunks)) - chunks).max()
    print(f"BIN encode+decode, {n:,} 7-D actions (best of {repeats})")
    print(f"  dsd-bench UniformBinTokenizer : {1e9 * t_ours / n:8.1f} ns/action  (max error {err:.5f}, "
          f"half a bin = {1 / 256:.5f})")
    print(f"  OpenVLA-style np.digitize     : {1e9 * t_base / n:8.1f} ns/action")
    print(f"  speed-up                      : {t_base / t_ours:8.1f}x")


def bench_beast(n_chunks: int, repeats: int) -> None:
    rng = np.random.default_rng(1)
    t = np.linspace(0, 1, 20)[None, :, None]
    chunks = np.sin(3 * t * rng.uniform(0.5, 2, (n_chunks, 1, 7)) + rng.uniform(0, 6, (n_chunks, 1, 7)))
    tok = BSplineTokenizer(n_ctrl=10, degree=4, chunk_len=20)
    basis = tok.basis
    n_base = min(n_chunks, 2000)

    def per_chunk():
        for c in chunks[:n_base]:
            np.linalg.lstsq(basis, c, rcond=None)

    t_ours = best_of(lambda: tok.control_points(chunks), repeats)
    t_base = best_of(per_chunk, max(1, repeats // 2)) * n_chunks / n_base
    ref = np.stack([np.linalg.lstsq(basis, c, rcond=None)[0] for c in chunks[:50]])
    diff = np.abs(tok.control_points(chunks[:50]) - ref).max()
    print(f"BEAST fit, {n_chunks:,} chunks of 20 x 7 (best of {repeats})")
    print(f"  dsd-bench batched pseudo-inverse : {1e6 * t_ours / n_chunks:8.3f} us/chunk  "
          f"(max |difference| to lstsq {diff:.1e})")
    print(f"  per-chunk np.linalg.lstsq        : {1e6 * t_base / n_chunks:8.3f} us/chunk")
    print(f"  speed-up                         : {t_base / t_ours:8.1f}x")


def bench_learned(n_chunks: int) -> dict:
    """Fit times of the learned codecs and of BEAST / FAST on the same chunks; returns the fitted learned codecs."""
    import os
    import time

    import torch

    from dsd_bench.codecs import make_codec
    from dsd_bench.metrics.representation import synthetic_datasets

    data = synthetic_datasets(n_chunks=n_chunks // 2, chunk_len=20, seed=0)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"Learned tokenizer fit, {n_chunks:,} chunks of 20 x 7 ({cores} CPU cores, torch {torch.__version__}, "
          "one torch thread during the fit)")
    times, fitted = {}, {}
    for name in ("BEAST", "FAST", "FSQ", "DSD-FSQ", "VQ", "DSD-VQ"):
        t0 = time.perf_counter()
        codec = make_codec(name, chunk_len=20).fit(data)
        times[name] = time.perf_counter() - t0
        if name not in ("BEAST", "FAST"):
            fitted[name] = codec
    for name in ("BEAST", "FAST"):
        print(f"  baseline {name:<9}          : {times[name]:8.2f} s")
    for name, codec in fitted.items():
        x = data["bridge"]
        t_enc = best_of(lambda: codec.encode(x, dataset="bridge"), 3)
        tokens = codec.encode(x, dataset="bridge")
        t_dec = best_of(lambda: codec.decode(tokens, dataset="bridge", strict=False), 3)
        verdict = "under" if times[name] < 60 else "OVER"
        print(f"  {name:<7} fit {times[name]:6.1f} s ({verdict} the 60 s target; {times[name] / times['FAST']:5.1f}x "
              f"FAST's BPE fit, final training loss {codec.tokenizer.fit_loss:.4f}); encode "
              f"{1e6 * t_enc / len(x):5.1f} us/chunk, decode {1e6 * t_dec / len(x):5.1f} us/chunk in a batch of "
              f"{len(x):,}")
    return fitted


def token_table(learned: dict) -> None:
    from dsd_bench.codecs import CODEC_NAMES, make_codec
    from dsd_bench.metrics.representation import synthetic_datasets

    data = synthetic_datasets(n_chunks=300, chunk_len=20, seed=0)
    print("Tokens per chunk at T = 20, 7-D actions (FAST: padded maximum; mean used on synthetic data)")
    print("| codec | tokens per chunk | vocab size | mean FAST length |")
    print("|---|---|---|---|")
    for name in CODEC_NAMES:
        codec = learned.get(name) or make_codec(name, chunk_len=20).fit(data)
        mean = "-"
        if "FAST" in name:
            tokens = codec.encode(data["bridge"], dataset="bridge")
            mean = f"{codec.tokenizer.sequence_lengths(tokens).mean() + 1:.1f}"
        print(f"| {name} | {codec.tokens_per_chunk} | {codec.vocab_size} | {mean} |")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200_000, help="actions for the BIN benchmark")
    parser.add_argument("--chunks", type=int, default=20_000, help="chunks for the BEAST benchmark")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--fit-chunks", type=int, default=10_000, help="chunks for the learned tokenizer fits")
    args = parser.parse_args(argv)
    bench_bin(args.n, args.repeats)
    bench_beast(args.chunks, args.repeats)
    learned = bench_learned(args.fit_chunks)
    token_table(learned)


if __name__ == "__main__":
    main()
