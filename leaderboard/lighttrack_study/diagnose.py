"""Offline diagnosis of the LightTrack study's checkpoints (teacher-forced on the demos, no rollouts).

Run from the repository root after the study: ``python leaderboard/lighttrack_study/diagnose.py > leaderboard/lighttrack_study/diagnosis.txt``

1. codec round trip of the demo chunks (encode -> decode of the ground truth), split into
   straight chunks, chunks with a corner (the direction turns > 60 deg within the executed
   10 steps) and end-padded chunks;
2. each trained policy on 1000 demo observations: direction error of the executed 10 steps,
   10-step displacement error, predicted vs demo speed;
3. how often a policy predicts a 'stop' chunk (>= 5 of 10 steps below 0.5 mm) at demo states
   at least 20 steps before the demo's end, where no demo stops. Under argmax decoding a stop
   is absorbing in closed loop (same observation -> same chunk).
"""
import sys
import warnings

import numpy as np
import torch

from dsd_bench.baselines import load_checkpoint_policy
from dsd_bench.baselines.vla.config import TrainConfig
from dsd_bench.baselines.vla.samples import default_demos, load_samples
from dsd_bench.codecs import make_codec

torch.set_num_threads(1)
ROOT = sys.argv[1] if len(sys.argv) > 1 else "leaderboard/lighttrack_study"
CODECS = ("BIN", "DSD-BIN", "BEAST", "DSD-BEAST")
samples, _ = load_samples(default_demos(64, progress=False), TrainConfig.preset("small"))


def decode(codec, tokens):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return codec.decode(tokens, strict=False)


def dir_err(pred, true):
    p, t = pred[..., :3], true[..., :3]
    pn, tn = np.linalg.norm(p, axis=-1), np.linalg.norm(t, axis=-1)
    ok = (tn > 1e-3) & (pn > 1e-6)
    cos = (p * t).sum(-1)[ok] / (pn[ok] * tn[ok])
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean())


def predict(name, seed, sub):
    pol = load_checkpoint_policy(f"{ROOT}/checkpoints/{name}/seed{seed}")
    obs = [{"image": sub.images[i], "state": sub.states[i], "instruction": sub.instructions[i]} for i in range(len(sub))]
    toks = np.concatenate([pol.predict_tokens(obs[i:i + 250]) for i in range(0, len(obs), 250)])
    return decode(pol.codec, toks)[:, :10]


print("1. codec round trip of all demo chunks: max position error over the executed 10 steps (mm)")
d = samples.chunks[..., :3]
u = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
turn = np.degrees(np.arccos(np.clip((u[:, :1] * u[:, :10]).sum(-1), -1, 1))).max(1)
moving = np.linalg.norm(d[:, :10], axis=-1).min(1) > 1e-3
corner, straight = moving & (turn > 60), moving & (turn < 10)
end = np.linalg.norm(d[:, -1], axis=-1) < 1e-4
print(f"   chunks {len(d)}: straight {straight.sum()}, corner {corner.sum()}, end-padded {end.sum()}")
for name in CODECS:
    c = make_codec(name).fit({"lighttrack": samples.chunks})
    rt = decode(c, c.encode(samples.chunks))
    err = np.linalg.norm(rt[:, :10, :3].cumsum(1) - d[:, :10].cumsum(1), axis=-1).max(1) * 1000
    print(f"   {name:10s} straight {err[straight].mean():5.2f}  corner {err[corner].mean():5.2f}  "
          f"end-padded {err[end & ~corner].mean():5.2f}  (direction error {dir_err(rt[:, :10], samples.chunks[:, :10]):.2f} deg)")

rng = np.random.default_rng(0)
sub = samples.take(rng.choice(len(samples), 1000, replace=False))
gt = sub.chunks[:, :10]
print("2. policies teacher-forced on 1000 demo observations (executed 10 steps vs the demo's)")
for name in CODECS:
    for seed in range(3):
        pred = predict(name, seed, sub)
        sp_p = np.linalg.norm(pred[..., :3], axis=-1).mean(1) * 1000
        sp_t = np.linalg.norm(gt[..., :3], axis=-1).mean(1) * 1000
        disp = np.linalg.norm(pred[..., :3].sum(1) - gt[..., :3].sum(1), axis=-1).mean() * 1000
        print(f"   {name:10s} seed {seed}: direction err {dir_err(pred, gt):5.2f} deg, displacement err {disp:5.2f} mm, "
              f"speed {sp_p.mean():4.2f} vs demo {sp_t.mean():4.2f} mm/step (corr {np.corrcoef(sp_p, sp_t)[0, 1]:.2f})")

to_end = np.empty(len(samples), int)
for e in np.unique(samples.episode):
    m = np.flatnonzero(samples.episode == e)
    to_end[m] = m[-1] - m
mid = samples.take(rng.choice(np.flatnonzero(to_end >= 20), 600, replace=False))
demo_stop = ((np.linalg.norm(mid.chunks[:, :10, :3], axis=-1) < 5e-4).sum(1) >= 5).mean()
print(f"3. 'stop' chunks predicted at 600 mid-path demo states (demos themselves: {demo_stop:.3f})")
for name in CODECS:
    rates = [((np.linalg.norm(predict(name, s, mid)[..., :3], axis=-1) < 5e-4).sum(1) >= 5).mean() for s in range(3)]
    print(f"   {name:10s} per seed: " + ", ".join(f"{r:.3f}" for r in rates))
