"""Reference VLA policy throughput on the CPU, ``small`` config, per codec: training samples/s, inference chunks/s.

Run: ``python benchmarks/bench_policy.py [--steps 60] [--chunks 200] [--codecs BIN DSD-BIN BEAST DSD-BEAST]``

Data: synthetic LightTrack-sized samples (64x64 uint8 images, 7-D state, the
instruction, speed-varied 20-step chunks); the throughput does not depend on the
pixel values. Training runs :func:`dsd_bench.baselines.vla.train.train` (its own loop:
batching, forward, weighted loss, backward, AdamW, one final validation and save)
and divides ``steps * batch_size`` by its ``train_seconds``. Inference loads the
checkpoint with ``load_checkpoint_policy`` and times ``act`` (one observation ->
tokens -> decoded raw chunk) against the bare network forward measured in the same
run (``decode share`` = the part of ``act`` spent outside the network). Ratios are
against BIN, measured in the same run.

``--study`` instead times the training of the LightTrack study's configuration
(:data:`dsd_bench.studies.lighttrack.STUDY_PRESET`: state observations, MLP trunk,
the fused loss kernel) against the configuration before protocol v2 (the ``small``
preset: 64x64 images + state, transformer, ``loss_kernel="reference"``) in the same
run, on DSD-BIN (the codec with the most token positions), with the two mixed
configurations between them to show what each change gives.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

INSTR = "trace the triangle with the light and return to the start"


def synthetic_samples(n_eps: int = 50, seed: int = 0):
    from dsd_bench.baselines.vla.samples import samples_from_episodes

    rng = np.random.default_rng(seed)
    eps = []
    for e in range(n_eps):
        steps = int(rng.integers(50, 160))
        speed = 0.005 + 0.01 * (e % 5) / 4
        a = np.zeros((steps, 7))
        ang = np.cumsum(rng.normal(0, 0.05, steps))
        a[:, 1], a[:, 2] = speed * np.cos(ang), speed * np.sin(ang)
        a[:, 3:6] = rng.normal(0, 2e-3, (steps, 3))
        a[:, 6] = -1.0
        st = np.zeros((steps + 1, 7), np.float32)
        st[:, :3] = np.concatenate([np.zeros((1, 3)), np.cumsum(a[:, :3], 0)])
        img = rng.integers(0, 255, (steps + 1, 64, 64, 3), dtype=np.uint8)
        eps.append((a, st, INSTR, img))
    return samples_from_episodes(eps, 20, need_images=True)


def main(argv=None) -> None:
    import torch

    from dsd_bench.baselines import load_checkpoint_policy
    from dsd_bench.baselines.vla.config import TrainConfig
    from dsd_bench.baselines.vla.train import train

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=60, help="training steps timed per codec (default 60)")
    parser.add_argument("--chunks", type=int, default=200, help="inference calls timed per codec (default 200)")
    parser.add_argument("--codecs", nargs="+", default=["BIN", "DSD-BIN", "BEAST", "DSD-BEAST"])
    parser.add_argument("--study", action="store_true", help="time the study preset against the small preset")
    args = parser.parse_args(argv)
    samples = synthetic_samples()
    if args.study:
        return study_ratio(samples, args.steps)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for codec in args.codecs:
            cfg = TrainConfig.preset("small", codec=codec, steps=args.steps, warmup_steps=5, val_every=10 ** 6,
                                     save_every=10 ** 6, val_samples=32)
            out = Path(tmp) / codec
            state = train(cfg, out, demos=(samples, None), progress=False, log=lambda *a: None)
            train_sps = args.steps * cfg.batch_size / state["train_seconds"]
            policy = load_checkpoint_policy(out)
            obs = {"image": samples.images[0], "state": samples.states[0], "instruction": INSTR}
            for _ in range(5):
                policy.act(obs)
            t0 = time.perf_counter()
            for _ in range(args.chunks):
                policy.act(obs)
            act_s = (time.perf_counter() - t0) / args.chunks
            inp = policy.model.prepare({"image": obs["image"][None], "state": obs["state"][None],
                                        "words": policy.vocab.encode([INSTR], policy.model.cfg.max_words)})
            with torch.inference_mode():
                t0 = time.perf_counter()
                for _ in range(args.chunks):
                    policy.model(inp)
                net_s = (time.perf_counter() - t0) / args.chunks
            rows.append((codec, policy.codec.tokens_per_chunk, train_sps, 1 / act_s, 1 - net_s / act_s,
                         state["train_seconds"] / args.steps * 1200))
    base_train, base_inf = rows[0][2], rows[0][3]
    print(f"small config ({TrainConfig.preset('small').threads} torch thread, batch "
          f"{TrainConfig.preset('small').batch_size}), {len(samples)} synthetic samples, torch {torch.__version__}")
    print(f"{'codec':10s} {'tokens':>6s} {'train samples/s':>16s} {'vs ' + rows[0][0]:>8s} {'chunks/s':>9s} "
          f"{'vs ' + rows[0][0]:>8s} {'decode share':>12s} {'1200 steps':>10s}")
    for codec, L, tr, inf, dec, full in rows:
        print(f"{codec:10s} {L:6d} {tr:16.0f} {tr / base_train:7.2f}x {inf:9.1f} {inf / base_inf:7.2f}x "
              f"{100 * dec:11.0f}% {full:9.0f}s")


def study_ratio(samples, steps: int) -> None:
    """Training samples/s of the study preset against the small preset (same run, same samples, DSD-BIN)."""
    from dsd_bench.baselines.vla.config import TrainConfig
    from dsd_bench.baselines.vla.samples import Samples
    from dsd_bench.baselines.vla.train import train
    from dsd_bench.studies.lighttrack import STUDY_PRESET

    state_only = Samples(samples.chunks, samples.states, samples.instructions, samples.episode, None, None,
                         samples.valid)
    timing = dict(codec="DSD-BIN", steps=steps, warmup_steps=5, val_every=10 ** 6, save_every=10 ** 6,
                  val_samples=32, patience=0, val_fraction=0.0)
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        runs = (("small, reference loss (before v2)", TrainConfig.preset("small", loss_kernel="reference", **timing),
                 samples),
                ("small, fused loss", TrainConfig.preset("small", **timing), samples),
                ("study preset, reference loss", TrainConfig(**{**STUDY_PRESET, **timing, "loss_kernel": "reference"}),
                 state_only),
                ("study preset (fused loss)", TrainConfig(**{**STUDY_PRESET, **timing}), state_only))
        for i, (name, cfg, data) in enumerate(runs):
            state = train(cfg, Path(tmp) / str(i), demos=(data, None), progress=False, log=lambda *a: None)
            rates[name] = steps * cfg.batch_size / state["train_seconds"]
    base = next(iter(rates.values()))
    for name, r in rates.items():
        print(f"{name:34s} {r:8.0f} samples/s  {r / base:6.2f}x")


if __name__ == "__main__":
    main()
