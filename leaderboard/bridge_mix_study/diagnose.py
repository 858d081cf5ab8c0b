"""Offline diagnosis of the Bridge co-training study's checkpoints (teacher-forced on the bridge demos, no rollouts).

Run from the repository root after the study:
``python leaderboard/bridge_mix_study/diagnose.py > leaderboard/bridge_mix_study/diagnosis.txt``; for the protocol v2
study, with both of its decodings:
``python leaderboard/bridge_mix_study/diagnose.py leaderboard/bridge_mix_study_v2 argmax median
> leaderboard/bridge_mix_study_v2/diagnosis.txt``

1. codec round trip of the bridge demo chunks, for each codec of the study's methods (encode -> decode with the
   bridge statistics of a codec fitted on bridge alone and of one fitted on the whole mixture; demo set 0);
2. each trained policy (every method of study.json x every seed with a checkpoint) on every bridge demo
   observation of its own seed's demo set: error of the executed 5-step displacement (mm); per step, the error
   of the translation's length (speed, mm per step) and its direction (deg), and the mean predicted against the
   demo speed; gripper agreement; and how often it predicts a *stall* (the executed 5 steps move < 2 mm in all)
   where the demo moves > 10 mm (under argmax decoding a stall is absorbing in closed loop: same observation ->
   same chunk);
3. the mean of section 2 over the seeds that have a checkpoint, per method and decoding.
"""
import json
import sys
import warnings
from pathlib import Path

import numpy as np
import torch

from dsd_bench.baselines import load_checkpoint_policy
from dsd_bench.studies.bridge_mix import STUDY_POLICY
from dsd_bench.baselines.vla.checkpoints import TRAINER_FILE
from dsd_bench.baselines.vla.mixture_samples import load_mixture_samples
from dsd_bench.codecs import make_codec

torch.set_num_threads(1)
ROOT = sys.argv[1] if len(sys.argv) > 1 else "leaderboard/bridge_mix_study"
DECODINGS = sys.argv[2:] or ["argmax"]
H, CHUNK = STUDY_POLICY["horizon"], STUDY_POLICY["chunk_len"]
STUDY = json.loads(Path(f"{ROOT}/study.json").read_text())
METHODS = STUDY.get("methods") or ["BIN-bridge", "BIN-mix", "DSD-BIN-bridge", "DSD-BIN-mix"]
SEEDS = STUDY.get("seeds") or [0, 1, 2]
if isinstance(SEEDS, int):
    SEEDS = list(range(SEEDS))


def data_root(seed):
    """Seed s's mixture: ``data/seed<s>`` where the study drew one per seed (protocol v2), else the one ``data/``
    every seed trained on (seed 0, and protocol v1)."""
    own = Path(f"{ROOT}/data/seed{seed}")
    return str(own) if seed and own.is_dir() else f"{ROOT}/data"


def demos(seed):
    bridge, _ = load_mixture_samples(data_root(seed), ["bridge"], chunk_len=CHUNK)
    truth = bridge.chunks[:, :H]
    moving = np.linalg.norm(truth[..., :3].sum(1), axis=-1) > 0.010
    obs = [{"state": s[:7], "objects": s[7:], "instruction": w} for s, w in zip(bridge.states, bridge.instructions)]
    return bridge, truth, moving, obs


bridge, truth, moving, obs = demos(0)
mix, factors = load_mixture_samples(data_root(0), chunk_len=CHUNK)


def decode(codec, tokens):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return codec.decode(tokens, dataset="bridge", strict=False)


def displacement_mm(pred, true):
    return 1000 * np.linalg.norm(pred[..., :3].sum(1) - true[..., :3].sum(1), axis=-1)


print(f"bridge demo chunks: {len(bridge)} ({moving.mean():.0%} move > 10 mm within the executed {H} steps)\n")
print("1. codec round trip of the bridge chunks (executed steps), displacement error mm: mean / p95")
for name in dict.fromkeys(m.rsplit("-", 1)[0] for m in METHODS):
    for fit in ("bridge", "mix"):
        data = bridge if fit == "bridge" else mix
        codec = make_codec(name, chunk_len=CHUNK).fit({d: data.chunks[i] for d, i in data.by_dataset().items()},
                                                       scale_factors=factors if fit == "mix" else None)
        rt = decode(codec, codec.encode(bridge.chunks, dataset="bridge"))[:, :H]
        e = displacement_mm(rt, truth)
        print(f"   {name:8s} fitted on {fit:6s}: {e.mean():.2f} / {np.percentile(e, 95):.2f}")


def report(method, seed, decoding, policy, truth, moving, obs):
    pred = np.concatenate([decode(policy.codec, policy.predict_tokens(obs[i:i + 512]))
                           for i in range(0, len(obs), 512)])[:, :H]
    e = displacement_mm(pred, truth)
    pn, tn = (1000 * np.linalg.norm(x[..., :3], axis=-1) for x in (pred, truth))
    ok = (tn > 1.0) & (pn > 1e-3)
    cos = (pred[..., :3] * truth[..., :3]).sum(-1)[ok] * 1e6 / (pn[ok] * tn[ok])
    ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    grip = (np.sign(pred[..., 6]) == np.sign(truth[..., 6])).mean()
    stall = (np.linalg.norm(pred[..., :3].sum(1), axis=-1) < 0.002) & moving
    row = {"disp_mean": e.mean(), "disp_median": np.median(e), "speed_err": np.abs(pn - tn).mean(),
           "speed_pred": pn.mean(), "speed_demo": tn.mean(), "dir_median": np.median(ang), "dir_mean": ang.mean(),
           "gripper": grip, "stall": stall.sum() / moving.sum()}
    print(f"   {method:19s} {seed}     {decoding:6s}  {row['disp_mean']:6.2f} / {row['disp_median']:6.2f}      "
          f"{row['speed_err']:5.2f}    {row['speed_pred']:5.1f} / {row['speed_demo']:4.1f}      "
          f"{row['dir_median']:5.2f} / {row['dir_mean']:5.2f}           {row['gripper']:.3f}    {row['stall']:.1%}")
    return row


print("\n2. policies on the bridge demo observations of their own seed's demo set (teacher-forced)")
print("   method              seed  decode  disp err mm mean/median  speed err  speed pred/demo  dir err deg "
      "median/mean  gripper  stall")
rows = {}
for seed in SEEDS:
    seed_demos = None
    for method in METHODS:
        path = f"{ROOT}/checkpoints/{method}/seed{seed}"
        state = Path(path) / TRAINER_FILE
        if state.exists() and not json.loads(state.read_text()).get("finished"):
            print(f"   {method:19s} {seed}     (training not finished)")
            continue
        try:
            policies = {d: load_checkpoint_policy(path, decode=d) for d in DECODINGS}
        except Exception as exc:  # a seed the study has not reached yet, or a checkpoint not kept
            print(f"   {method:19s} {seed}     (no checkpoint: {type(exc).__name__})")
            continue
        if seed_demos is None:
            seed_demos = (truth, moving, obs) if data_root(seed) == data_root(0) else demos(seed)[1:]
        for decoding, policy in policies.items():
            rows[method, decoding, seed] = report(method, seed, decoding, policy, *seed_demos)

print("\n3. the seeds' mean of section 2 (the seeds that have a checkpoint)")
print("   method              decode  seeds  disp err mm mean/median  speed pred/demo  dir err deg median/mean")
for method in METHODS:
    for decoding in DECODINGS:
        got = [rows[k] for k in sorted(rows) if k[:2] == (method, decoding)]
        if not got:
            continue
        m = {k: float(np.mean([r[k] for r in got])) for k in got[0]}
        seeds = ",".join(str(k[2]) for k in sorted(rows) if k[:2] == (method, decoding))
        print(f"   {method:19s} {decoding:6s}  {seeds:5s}  {m['disp_mean']:6.2f} / {m['disp_median']:6.2f}      "
              f"{m['speed_pred']:5.1f} / {m['speed_demo']:4.1f}      {m['dir_median']:5.2f} / {m['dir_mean']:5.2f}")
