"""Offline diagnosis of the Bridge co-training study's checkpoints (teacher-forced on the bridge demos, no rollouts).

Run from the repository root after the study:
``python leaderboard/bridge_mix_study/diagnose.py > leaderboard/bridge_mix_study/diagnosis.txt``; for the protocol v2
study, with both of its decodings:
``python leaderboard/bridge_mix_study/diagnose.py leaderboard/bridge_mix_study_v2 argmax median
> leaderboard/bridge_mix_study_v2/diagnosis.txt``

1. codec round trip of the bridge demo chunks (encode -> decode with the bridge statistics of a codec fitted
   on bridge alone and of one fitted on the whole mixture);
2. each trained policy on every bridge demo observation: error of the executed 5-step displacement (mm);
   per step, the error of the translation's length (speed, mm per step) and its direction (deg), and the mean
   predicted against the demo speed; gripper agreement; and how often it predicts a *stall* (the executed 5
   steps move < 2 mm in all) where the demo moves > 10 mm (under argmax decoding a stall is absorbing in
   closed loop: same observation -> same chunk).
"""
import sys
import warnings

import numpy as np
import torch

from dsd_bench.baselines import load_checkpoint_policy
from dsd_bench.studies.bridge_mix import STUDY_POLICY
from dsd_bench.baselines.vla.mixture_samples import load_mixture_samples
from dsd_bench.codecs import make_codec

torch.set_num_threads(1)
ROOT = sys.argv[1] if len(sys.argv) > 1 else "leaderboard/bridge_mix_study"
DECODINGS = sys.argv[2:] or ["argmax"]
H, CHUNK = STUDY_POLICY["horizon"], STUDY_POLICY["chunk_len"]
bridge, _ = load_mixture_samples(f"{ROOT}/data", ["bridge"], chunk_len=CHUNK)
mix, factors = load_mixture_samples(f"{ROOT}/data", chunk_len=CHUNK)
truth = bridge.chunks[:, :H]
moving = np.linalg.norm(truth[..., :3].sum(1), axis=-1) > 0.010


def decode(codec, tokens):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return codec.decode(tokens, dataset="bridge", strict=False)


def displacement_mm(pred, true):
    return 1000 * np.linalg.norm(pred[..., :3].sum(1) - true[..., :3].sum(1), axis=-1)


print(f"bridge demo chunks: {len(bridge)} ({moving.mean():.0%} move > 10 mm within the executed {H} steps)\n")
print("1. codec round trip of the bridge chunks (executed steps), displacement error mm: mean / p95")
for name in ("BIN", "DSD-BIN"):
    for fit in ("bridge", "mix"):
        data = bridge if fit == "bridge" else mix
        codec = make_codec(name, chunk_len=CHUNK).fit({d: data.chunks[i] for d, i in data.by_dataset().items()},
                                                       scale_factors=factors if fit == "mix" else None)
        rt = decode(codec, codec.encode(bridge.chunks, dataset="bridge"))[:, :H]
        e = displacement_mm(rt, truth)
        print(f"   {name:8s} fitted on {fit:6s}: {e.mean():.2f} / {np.percentile(e, 95):.2f}")


def report(method, seed, decoding, policy):
    pred = np.concatenate([decode(policy.codec, policy.predict_tokens(obs[i:i + 512]))
                           for i in range(0, len(obs), 512)])[:, :H]
    e = displacement_mm(pred, truth)
    pn, tn = (1000 * np.linalg.norm(x[..., :3], axis=-1) for x in (pred, truth))
    ok = (tn > 1.0) & (pn > 1e-3)
    cos = (pred[..., :3] * truth[..., :3]).sum(-1)[ok] * 1e6 / (pn[ok] * tn[ok])
    ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    grip = (np.sign(pred[..., 6]) == np.sign(truth[..., 6])).mean()
    stall = (np.linalg.norm(pred[..., :3].sum(1), axis=-1) < 0.002) & moving
    print(f"   {method:15s} {seed}     {decoding:6s}  {e.mean():6.2f} / {np.median(e):6.2f}      {np.abs(pn - tn).mean():5.2f}    "
          f"{pn.mean():5.1f} / {tn.mean():4.1f}      {np.median(ang):5.2f} / {ang.mean():5.2f}           "
          f"{grip:.3f}    {stall.sum() / moving.sum():.1%}")


print("\n2. policies on the bridge demo observations (teacher-forced)")
print("   method          seed  decode  disp err mm mean/median  speed err  speed pred/demo  dir err deg median/mean"
      "  gripper  stall")
obs = [{"state": s[:7], "objects": s[7:], "instruction": w} for s, w in zip(bridge.states, bridge.instructions)]
for method in ("BIN-bridge", "BIN-mix", "DSD-BIN-bridge", "DSD-BIN-mix"):
    for seed in range(3):
        path = f"{ROOT}/checkpoints/{method}/seed{seed}"
        try:
            policies = {d: load_checkpoint_policy(path, decode=d) for d in DECODINGS}
        except Exception as exc:  # a seed the study has not reached yet
            print(f"   {method:15s} {seed}     (no checkpoint: {type(exc).__name__})")
            continue
        for decoding, policy in policies.items():
            report(method, seed, decoding, policy)
