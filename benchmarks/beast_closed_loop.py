"""Why BEAST loses closed-loop while its held-out token accuracy rises (issue 31, item 3): a small-scale diagnosis.

    MUJOCO_GL=egl python benchmarks/beast_closed_loop.py [--suite spatial] [--tasks 0 1 2 3 4]
        [--train-demos 20] [--held-demos 5] [--codecs BEAST BIN] [--steps 300 900]
        [--runs CODEC:STEPS[:KEY=VALUE,...] ...] [--train KEY=VALUE ...] [--codec-table]
        [--decodings argmax median] [--no-closed-loop] [--extra-states N] [--snap-gripper] [--json OUT]
    python benchmarks/beast_closed_loop.py --render OUT.json ... [--reference CHECKPOINT]   # the report again
    MUJOCO_GL=egl python benchmarks/beast_closed_loop.py --curve 900 --stops 100 300 900 --codecs BEAST

Everything is measured on HELD-OUT demos and states, never on the evaluation trials: per task the scripted expert
plays the training initial states 0, 1, 2, ... until ``train + held`` episodes succeed (as ``dsd-bench demos`` writes
them); the first ``train`` of each task train the policies (the LIBERO study's STUDY_PRESET with ``--steps`` and the
run's TrainConfig overrides, e.g. ``BEAST:900:degree=2``), the other ``held`` are the held-out demos. Then:

0. ``--codec-table``, **the codec alone**: per BEAST ``(n_ctrl, degree)`` (and BIN) the held-out ceiling's
   reconstruction and how far a one-bin change of one control point moves the executed steps' accumulated travel.
1. **Tokens** (teacher-forced on every held-out step): accuracy, per control point ``k`` (per step for BIN) and
   channel the accuracy and mean bin error; for BEAST each control point's weight ``sum_{t < h} B[t, k]`` on the
   executed steps, a one-bin change's move of the step-``h`` position, and its RMS share of the prediction's
   step-``h`` translation error (the decoded chunk is linear in the control points); the misses of the translation
   tokens that move the executed steps by size.
2. **Chunks**: the decoded predicted chunk against the demo's own (the executed ``h = 10`` steps), beside the codec's
   own reconstruction (the ceiling), and the same on training samples (the generalization gap).
3. **Sensitivity**: how far the executed travel moves when the observed state moves by ``sigma`` x the training
   states' SD (a closed loop leaves the demo states by such amounts).
4. **Closed loop** from the held-out demos' initial states and, with ``--extra-states N``, from ``N`` further
   training-split states per task (after every demo's state; never trained on): success, gripper switches and
   half-open gripper commands per decoding, and every run paired with ``--reference`` (exact McNemar).
   ``--snap-gripper`` (a diagnostic) snaps every executed gripper command to -1 or +1.

``--curve STEPS`` instead stops one run at each of ``--stops`` and measures sections 1-2 there. The demos and
checkpoints are cached under ``--work`` (default ``/tmp/dsd-beast-closed-loop``); argmax and median closed loops are
deterministic. Output of 2026-12-23: ``benchmarks/profiles/2026-12-23-beast-closed-loop.txt``.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

import dsd_bench  # noqa: F401  (registers the env ids)

SUITES = ("spatial", "object", "goal", "long")
#: The ``(n_ctrl, degree)`` of the codec-alone table; the first is BEAST's default.
CODEC_CONFIGS = ((10, 4), (10, 3), (10, 2), (10, 1), (14, 3), (20, 3), (20, 1), (6, 3))


# -- demos ---------------------------------------------------------------------------------------------------------

def make_demos(suite: str, tasks, n: int, work: Path, log=print) -> dict:
    """``{task: [demo dict]}``: the first ``n`` successful scripted demos of each task from training states 0, 1, ...
    (cached in ``work``); a demo dict holds ``state`` (init state), ``actions`` (T, 7), ``obs`` (T + 1, S: the policy
    state, proprioception then objects) and ``instruction``."""
    from dsd_bench.baselines.vla.libero_samples import STATE_KEYS
    from dsd_bench.demos.content import ACTION_GRID
    from dsd_bench.demos.libero_style import rollout_libero
    from dsd_bench.suites.suite import get_suite

    out = {}
    for task in tasks:
        path = work / "demos" / f"{suite}-task{task}-n{n}.npz"
        if path.exists():
            with np.load(path, allow_pickle=False) as f:
                k = int(f["n"])
                out[task] = [{"state": int(f[f"state{i}"]), "actions": f[f"actions{i}"], "obs": f[f"obs{i}"],
                              "instruction": str(f["instruction"])} for i in range(k)]
            continue
        t0 = time.perf_counter()
        env = get_suite(f"libero-{suite}").make_env(task)
        kept = []
        try:
            for state in range(2 * n + 10):
                if len(kept) == n:
                    break
                d = rollout_libero(env, suite, task, state, "train", action_grid=ACTION_GRID)
                if d.success:
                    kept.append({"state": state, "actions": d.actions, "instruction": d.instruction,
                                 "obs": np.concatenate([d.observations[k] for k in STATE_KEYS], axis=1)})
        finally:
            env.close()
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, n=len(kept), instruction=kept[0]["instruction"],
                 **{f"{k}{i}": d[k] for i, d in enumerate(kept) for k in ("state", "actions", "obs")})
        log(f"demos: {suite} task {task}: {len(kept)} in {time.perf_counter() - t0:.0f} s")
        out[task] = kept
    return out


def samples_of(demos: list, chunk_len: int = 20):
    from dsd_bench.baselines.vla.samples import samples_from_episodes

    return samples_from_episodes([(d["actions"], d["obs"], d["instruction"], None) for d in demos], chunk_len,
                                 need_images=False, pad="mask")


# -- training ------------------------------------------------------------------------------------------------------

def train_config(codec: str, steps: int, extra: dict):
    from dsd_bench.baselines.vla.config import TrainConfig
    from dsd_bench.studies.libero import STUDY_PRESET

    return TrainConfig(**{**STUDY_PRESET, "codec": codec, "steps": int(steps), **extra})


def checkpoint(codec: str, steps: int, train_samples, work: Path, extra: dict, log=print) -> Path:
    """Train (or find trained) ``codec`` for ``steps`` on ``train_samples`` under ``work`` (a folder per data set:
    ``work`` is ``--work`` / ``<suite>-t<tasks>-n<demos>``)."""
    from dsd_bench.baselines.vla.libero_samples import STATE_KEYS
    from dsd_bench.baselines.vla.train import train

    tag = "".join(f"-{k}={v}" for k, v in sorted(extra.items()))
    out = work / "checkpoints" / f"{codec}-{steps}{tag}"
    t0 = time.perf_counter()
    state = train(train_config(codec, steps, extra), out, demos=(train_samples, None), progress=False,
                  log=lambda s: None, state_keys=STATE_KEYS)
    m = state["metrics"]
    log(f"train {out.name}: val token acc {m['val_token_acc']:.3f}, val loss {m['val_loss']:.3f} "
        f"({time.perf_counter() - t0:.0f} s)")
    return out


# -- open-loop analysis on the held-out demos ----------------------------------------------------------------------

CHANNELS = ("dx", "dy", "dz", "roll", "pitch", "yaw", "grip")


def predict(ck: Path, samples, decodings=("argmax", "median")) -> dict:
    """Teacher-forced predictions of checkpoint ``ck`` on every held-out sample: the codec, the target tokens, the
    tokens of each decoding and the token validity (a position counts where its loss weight would be > 0)."""
    import torch

    from dsd_bench.baselines.vla.policy import WordVocab, read_checkpoint
    from dsd_bench.baselines.vla.samples import token_validity
    from dsd_bench.tokenizers.decoding import decode_tokens

    model, codec, config = read_checkpoint(ck)
    vocab = WordVocab(list(config["instruction_vocab"]))
    words = vocab.encode(list(samples.instructions), model.cfg.max_words)
    logits = []
    with torch.inference_mode():
        for i in range(0, len(samples), 512):
            sl = slice(i, i + 512)
            logits.append(model(model.prepare({"words": words[sl], "state": samples.states[sl]})).numpy())
    logits = np.concatenate(logits)
    dataset = config["dataset"]
    return {"codec": codec, "dataset": dataset, "target": codec.encode(samples.chunks, dataset=dataset),
            "valid": token_validity(codec, samples.step_valid()) > 0, "logits": logits,
            **{d: decode_tokens(logits, d, ordinal=True) for d in decodings}}


def _decode(codec, tokens, dataset):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return codec.decode(tokens, dataset=dataset, strict=False)


def token_table(p: dict, decoding: str) -> dict:
    """Per position group (BEAST: control point k; BIN: step t) x channel: accuracy, mean and p95 bin error."""
    codec, tgt, pred, valid = p["codec"], p["target"], p[decoding], p["valid"]
    dim = codec.dim
    groups = tgt.shape[1] // dim
    err = np.abs(pred.astype(int) - tgt.astype(int)).reshape(-1, groups, dim)
    ok = valid.reshape(-1, groups, dim)
    acc = np.zeros((groups, dim))
    mean = np.zeros((groups, dim))
    p95 = np.zeros((groups, dim))
    for k in range(groups):
        for d in range(dim):
            e = err[:, k, d][ok[:, k, d]]
            acc[k, d], mean[k, d], p95[k, d] = (e == 0).mean(), e.mean(), np.percentile(e, 95)
    return {"acc": acc, "mean": mean, "p95": p95, "overall": float((err == 0)[ok].mean())}


def miss_profile(p: dict, decoding: str, horizon: int) -> dict:
    """On the translation tokens that move the executed steps (valid ones): the share hit exactly, missed by 1-3
    bins, 4-10 and more than 10; and the share where argmax and median differ by more than 5 bins (a spread or
    two-peaked distribution)."""
    codec = p["codec"]
    dim = codec.dim
    trans = np.tile(np.arange(dim) < 3, p["target"].shape[1] // dim)
    sel = (executed_positions(codec, horizon) & trans)[None] & p["valid"]
    err = np.abs(p[decoding].astype(int) - p["target"].astype(int))[sel]
    gap = np.abs(p["argmax"].astype(int) - p["median"].astype(int))[sel]
    return {"exact": float((err == 0).mean()), "1-3": float(((err >= 1) & (err <= 3)).mean()),
            "4-10": float(((err >= 4) & (err <= 10)).mean()), ">10": float((err > 10).mean()),
            "argmax-median >5": float((gap > 5).mean())}


def chunk_errors(chunks, decoded, horizon: int) -> dict:
    """Executed-step errors of ``decoded`` against the demo ``chunks`` (both raw ``(N, T, 7)``)."""
    x, y = chunks[:, :horizon], decoded[:, :horizon]
    acc = np.linalg.norm((x[..., :3] - y[..., :3]).sum(1), axis=-1) * 1e3
    moving = np.linalg.norm(x[..., :3], axis=-1) > 1e-3
    c = (x[..., :3] * y[..., :3]).sum(-1) / np.maximum(np.linalg.norm(x[..., :3], axis=-1)
                                                      * np.linalg.norm(y[..., :3], axis=-1), 1e-300)
    ang = np.degrees(np.arccos(np.clip(c, -1, 1)))[moving]
    grip = np.mean(np.sign(x[..., 6]) != np.sign(y[..., 6]))
    return {"trans_mm": float(acc.mean()), "trans_p90_mm": float(np.percentile(acc, 90)),
            "dir_p95_deg": float(np.percentile(ang, 95)),
            "yaw_mrad": float(np.abs((x[..., 5] - y[..., 5]).sum(1)).mean() * 1e3), "grip_flip": float(grip)}


def control_point_attribution(p: dict, decoding: str, horizon: int) -> dict:
    """BEAST: each control point's weight on the executed steps' accumulated translation (``sum_{t<h} B[t, k]``),
    how far a one-bin change of it in x, y and z moves the executed steps' accumulated translation (mm, median
    over chunks of the largest axis), and its RMS share of the step-``h`` translation error of the prediction (the decoded chunk is linear in the control points: the
    error of the prediction is the sum of each control point's own)."""
    codec, dataset = p["codec"], p["dataset"]
    tok = codec.tokenizer
    n, dim = tok.n_ctrl, codec.dim
    tgt, pred = p["target"], p[decoding]
    base = _decode(codec, tgt, dataset)
    weight = tok.basis[:horizon].sum(0)
    contrib = np.zeros((n, len(tgt)))
    for k in range(n):
        mixed = tgt.copy()
        cols = slice(k * dim, (k + 1) * dim)
        mixed[:, cols] = pred[:, cols]
        dx = (_decode(codec, mixed, dataset) - base)[:, :horizon, :3].sum(1)
        contrib[k] = np.linalg.norm(dx, axis=-1) * 1e3
    total = np.linalg.norm((_decode(codec, pred, dataset) - base)[:, :horizon, :3].sum(1), axis=-1) * 1e3
    one_bin = np.zeros(n)
    for k in range(n):   # a one-bin change of control point k in every translation channel, de-normalized (mm)
        up = tgt.copy()
        for d in range(3):
            up[:, k * dim + d] = np.minimum(up[:, k * dim + d] + 1, tok.n_bins - 1)
        dx = (_decode(codec, up, dataset) - base)[:, :horizon, :3].sum(1)
        one_bin[k] = np.median(np.abs(dx).max(-1)) * 1e3
    return {"weight": weight, "rms_mm": np.sqrt((contrib ** 2).mean(1)), "total_rms_mm": float(np.sqrt((total ** 2).mean())),
            "one_bin_mm": one_bin}


def sensitivity(ck: Path, held_samples, state_std, sigmas=(0.01, 0.03), decodings=("argmax", "median", "expectation"),
                horizon: int = 10, seed: int = 0) -> dict:
    """How much the executed steps move when the observed state moves a little: the held-out states plus
    ``sigma * state_std * N(0, 1)`` noise (``state_std``: the training states' per-entry SD); per sigma and
    decoding, the mean change of the accumulated step-``horizon`` translation (mm) and the share of valid tokens
    that change. A closed loop leaves the demos' states by such amounts; a policy whose chunks jump under them
    re-plans jerkily."""
    p0 = predict(ck, held_samples, decodings)
    base = {d: _decode(p0["codec"], p0[d], p0["dataset"])[:, :horizon, :3].sum(1) for d in decodings}
    noise = np.random.default_rng(seed).normal(size=held_samples.states.shape)
    out = {}
    for sigma in sigmas:
        moved = held_samples.take(np.arange(len(held_samples)))
        moved.states = (held_samples.states + sigma * state_std * noise).astype(np.float32)
        p = predict(ck, moved, decodings)
        for d in decodings:
            y = _decode(p["codec"], p[d], p["dataset"])[:, :horizon, :3].sum(1)
            out[f"{sigma}/{d}"] = {"move_mm": float(np.linalg.norm(y - base[d], axis=-1).mean() * 1e3),
                                   "tokens_changed": float((p[d] != p0[d])[p0["valid"]].mean())}
    return out


def codec_sensitivity(train_chunks, held_chunks, configs, horizon: int = 10) -> list:
    """Per BEAST ``(n_ctrl, degree)``: tokens per chunk, the ceiling (the held-out chunks encoded and decoded:
    :func:`chunk_errors`) and how far a one-bin change of each control point in x, y and z moves the accumulated
    step-``horizon`` translation (mm, median over chunks of the largest axis): its largest value and the root sum
    of squares over the control points; BIN's per-step tokens beside them."""
    from dsd_bench.codecs import make_codec

    rows = []
    for n_ctrl, degree in configs:
        codec = make_codec("BEAST", chunk_len=train_chunks.shape[1], n_ctrl=n_ctrl, degree=degree)
        codec.fit({"lighttrack": train_chunks})
        tgt = codec.encode(held_chunks, dataset="lighttrack")
        base = _decode(codec, tgt, "lighttrack")
        one = []
        for k in range(n_ctrl):
            up = tgt.copy()
            cols = [k * codec.dim + d for d in range(3)]
            up[:, cols] = np.minimum(up[:, cols] + 1, codec.n_bins - 1)
            one.append(np.median(np.abs((_decode(codec, up, "lighttrack") - base)[:, :horizon, :3].sum(1)).max(-1)) * 1e3)
        one = np.array(one)
        rows.append({"codec": f"BEAST n_ctrl={n_ctrl} degree={degree}", "tokens": codec.tokens_per_chunk,
                     **chunk_errors(held_chunks, base, horizon), "one_bin_max_mm": float(one.max()),
                     "one_bin_rss_mm": float(np.sqrt((one ** 2).sum()))})
    codec = make_codec("BIN", chunk_len=train_chunks.shape[1]).fit({"lighttrack": train_chunks})
    norm, _ = codec._resolve(None)
    width = float(((norm.high - norm.low)[:3] / codec.n_bins).max() * 1e3)
    rows.append({"codec": "BIN", "tokens": codec.tokens_per_chunk,
                 **chunk_errors(held_chunks, _decode(codec, codec.encode(held_chunks, dataset="lighttrack"),
                                                     "lighttrack"), horizon),
                 "one_bin_max_mm": width, "one_bin_rss_mm": width * np.sqrt(horizon)})
    return rows


def learning_curve(codec: str, steps: int, stops, train_samples, held_samples, work: Path, extra: dict,
                   horizon: int = 10, log=print) -> list:
    """One ``steps``-step run of ``codec`` stopped (and resumed) at each of ``stops``: at each, the held-out
    token accuracy (all positions, and the translation tokens that move the executed steps), their far misses,
    and the decoded chunks' step-``horizon`` translation error (argmax and median)."""
    from dsd_bench.baselines.vla.libero_samples import STATE_KEYS
    from dsd_bench.baselines.vla.train import train

    tag = "".join(f"-{k}={v}" for k, v in sorted(extra.items()))
    out = work / "curves" / f"{codec}-{steps}{tag}"
    rows = []
    for stop in sorted(stops):
        done = out / "trainer_state.json"
        if done.exists() and json.loads(done.read_text())["step"] > stop:   # a rerun cannot go back
            log(f"curve {out.name}: step {stop} skipped (the run in {out} is further on; remove it to measure it)")
            continue
        state = train(train_config(codec, steps, extra), out, demos=(train_samples, None), progress=False,
                      log=lambda s: None, state_keys=STATE_KEYS, stop_after=stop)
        p = predict(out, held_samples)
        hit = (p["argmax"] == p["target"])[p["valid"]].mean()
        miss = miss_profile(p, "argmax", horizon)
        errs = {d: chunk_errors(held_samples.chunks, _decode(p["codec"], p[d], p["dataset"]), horizon)
                for d in ("argmax", "median")}
        rows.append({"step": state["step"], "held_acc": float(hit),   # the last validation's, when one ran by then
                     "val_acc": state["metrics"].get("val_token_acc", float("nan")),
                     "exec_trans_exact": miss["exact"], "exec_trans_far": miss[">10"],
                     **{f"{d}_trans_mm": e["trans_mm"] for d, e in errs.items()},
                     **{f"{d}_trans_p90_mm": e["trans_p90_mm"] for d, e in errs.items()}})
        log(f"curve {out.name} step {state['step']}: held-out acc {hit:.3f}, argmax {errs['argmax']['trans_mm']:.1f} mm")
    return rows


def format_curve(name: str, rows: list) -> str:
    lines = [f"### {name}", "", _row(["step", "val acc", "held-out acc", "executed translation tokens exact",
                                      "... missed by > 10 bins", "trans mean argmax (mm)", "trans p90 argmax (mm)",
                                      "trans mean median (mm)"]), "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(_row([r["step"], f"{r['val_acc']:.3f}", f"{r['held_acc']:.3f}", f"{100 * r['exec_trans_exact']:.1f} %",
                           f"{100 * r['exec_trans_far']:.1f} %", f"{r['argmax_trans_mm']:.2f}",
                           f"{r['argmax_trans_p90_mm']:.2f}", f"{r['median_trans_mm']:.2f}"]))
    return "\n".join(lines)


# -- closed loop from the held-out demos' initial states -------------------------------------------------------------

class _Recorder:
    """A policy that records the chunks the policy it wraps returns (all of them are executed: the VLA policy
    returns its ``horizon`` steps)."""

    def __init__(self, policy, snap_gripper: bool = False):
        self.policy, self.outputs, self.name = policy, policy.outputs, policy.name
        self.snap_gripper = snap_gripper
        self.chunks = []

    def reset(self, task) -> None:
        self.chunks = []
        self.policy.reset(task)

    def act(self, observation):
        chunk = np.array(self.policy.act(observation), np.float64)
        if self.snap_gripper:   # a diagnostic: fully open or closed, never in between
            chunk[:, 6] = np.where(chunk[:, 6] >= 0, 1.0, -1.0)
        self.chunks.append(chunk)
        return chunk


def closed_loop(ck: Path, suite: str, held: dict, decoding: str, snap_gripper: bool = False) -> dict:
    """Success of checkpoint ``ck`` played from each held-out demo's training-split initial state (``snap_gripper``:
    each executed gripper command snapped to -1 or +1, a diagnostic)."""
    from dsd_bench.baselines.vla.policy import load_checkpoint_policy
    from dsd_bench.harness.policies import TaskInfo
    from dsd_bench.harness.workers import _termination, play_episode
    from dsd_bench.suites.suite import get_suite

    suite_obj = get_suite(f"libero-{suite}")
    policy = _Recorder(load_checkpoint_policy(ck, decode=decoding), snap_gripper)
    out = {"success": [], "steps": [], "termination": [], "grip_switches": [], "grip_partial": []}
    for task, demos in held.items():
        env = suite_obj.make_env(task)
        try:
            for d in demos:
                info = TaskInfo(suite_obj.name, task, suite_obj.tasks[task], seed=d["state"], action_dim=7,
                                options={"init_state": d["state"], "split": "train"})
                res = play_episode(env, policy, info)
                ok, why = _termination(res["terminated"], res["info"])
                g = np.concatenate(policy.chunks)[: res["steps"], 6]
                for k, v in (("success", ok), ("steps", res["steps"]), ("termination", why),
                             ("grip_switches", int((np.diff(np.sign(g)) != 0).sum())),
                             ("grip_partial", float((np.abs(g) < 0.9).mean()))):
                    out[k].append(v)
        finally:
            env.close()
    out["rate"] = float(np.mean(out["success"]))
    return out


# -- report --------------------------------------------------------------------------------------------------------

def _row(cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def executed_positions(codec, horizon: int) -> np.ndarray:
    """``(L,)`` bool: the token positions that move the first ``horizon`` decoded steps (BEAST: control points with a
    basis weight on them; BIN: those steps' tokens)."""
    dim = codec.dim
    if codec.tokenizer.__class__.__name__ == "BSplineTokenizer":
        k_used = codec.tokenizer.basis[:horizon].sum(0) > 1e-6
        return np.repeat(k_used, dim)
    return np.repeat(np.arange(codec.chunk_len) < horizon, dim)


def report(results: dict, horizon: int, reference: str | None = None) -> str:
    lines = ["## 1. Token accuracy (teacher-forced, held-out demos)", "",
             "`val acc`: the training's own validation split (10 % of the training demos); `held-out`: every position "
             "of the held-out demos' samples; `executed` / `not executed`: the positions that move / do not move the "
             f"first {horizon} decoded steps (BEAST: control points 0-5 of 10; BIN: steps 0-{horizon - 1}).", "",
             _row(["checkpoint", "val loss", "val acc", "held-out acc (argmax)", "executed", "not executed",
                   "held-out acc (median)"]), "|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        lines.append(_row([name, f"{r['val_loss']:.3f}", f"{r['val_acc']:.3f}", f"{r['tokens']['argmax']['overall']:.3f}",
                           f"{r['acc_executed']:.3f}", f"{r['acc_not_executed']:.3f}",
                           f"{r['tokens']['median']['overall']:.3f}"]))
    for name, r in results.items():
        t = {k: np.asarray(v) for k, v in r["tokens"]["argmax"].items()}
        pos = "k" if "cp" in r else "t"
        lines += ["", f"### {name}: argmax per {'control point' if pos == 'k' else 'step'}: accuracy / mean |bin error| "
                      "(translation dx, dy, dz; rotation roll, pitch, yaw; gripper)"
                  + ("; the control point's weight on the executed steps, a one-bin change's move of the accumulated "
                     f"step-{horizon} translation (mm), and its RMS share of the prediction's step-{horizon} "
                     "translation error (mm)" if pos == "k" else ""), ""]
        head = [pos] + [f"{c} acc / err" for c in CHANNELS] + (["weight", "1 bin (mm)", "RMS share (mm)"] if pos == "k"
                                                               else [])
        lines += [_row(head), "|" + "---|" * len(head)]
        for k in range(t["acc"].shape[0]):
            cells = [k] + [f"{t['acc'][k, d]:.2f} / {t['mean'][k, d]:.1f}" for d in range(len(CHANNELS))]
            if pos == "k":
                cp = {k: np.asarray(v) for k, v in r["cp"].items()}
                cells += [f"{cp['weight'][k]:.2f}", f"{cp['one_bin_mm'][k]:.2f}", f"{cp['rms_mm'][k]:.2f}"]
            lines.append(_row(cells))
        if pos == "k":
            lines.append(f"\nall control points together: RMS {r['cp']['total_rms_mm']:.2f} mm")
    lines += ["", f"### Misses of the translation tokens that move the first {horizon} steps (held-out)", "",
              _row(["checkpoint", "decoding", "exact", "1-3 bins", "4-10 bins", "> 10 bins", "argmax-median > 5 bins"]),
              "|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        for d, m in r.get("misses", {}).items():
            lines.append(_row([name, d] + [f"{100 * m[k]:.1f} %" for k in ("exact", "1-3", "4-10", ">10",
                                                                           "argmax-median >5")]))
    lines += ["", f"## 2. Decoded chunks against the demo's (first {horizon} steps, held-out samples)", "",
              f"`codec`: the demo's chunk encoded and decoded (the ceiling); `argmax` / `median`: the policy's "
              f"prediction. trans: accumulated translation error at step {horizon}; dir p95: moving steps' direction "
              f"error; yaw: accumulated at step {horizon}; grip flips: steps whose gripper sign differs.", "",
              _row(["checkpoint", "decoding", "trans mean (mm)", "trans p90 (mm)", "dir p95 (deg)", "yaw (mrad)",
                    "grip flips"]), "|---|---|---|---|---|---|---|"]
    for name, r in results.items():
        for d, e in r["chunks"].items():
            lines.append(_row([name, d, f"{e['trans_mm']:.2f}", f"{e['trans_p90_mm']:.2f}", f"{e['dir_p95_deg']:.1f}",
                               f"{e['yaw_mrad']:.2f}", f"{100 * e['grip_flip']:.1f} %"]))
    if any("train_chunks" in r for r in results.values()):
        lines += ["", "The same on training samples (argmax): the generalization gap", "",
                  _row(["checkpoint", "token acc (train / held-out)", "trans mean (mm, train / held-out)",
                        "dir p95 (deg, train / held-out)"]), "|---|---|---|---|"]
        for name, r in results.items():
            if "train_chunks" in r:
                tc, hc = r["train_chunks"], r["chunks"]["argmax"]
                lines.append(_row([name, f"{r['train_acc']:.3f} / {r['tokens']['argmax']['overall']:.3f}",
                                   f"{tc['trans_mm']:.2f} / {hc['trans_mm']:.2f}",
                                   f"{tc['dir_p95_deg']:.1f} / {hc['dir_p95_deg']:.1f}"]))
    if any("sensitivity" in r for r in results.values()):
        keys = list(next(r for r in results.values() if "sensitivity" in r)["sensitivity"])
        lines += ["", "## 3. Sensitivity to the observed state (held-out states + sigma x the training states' SD "
                      "x N(0, 1))", "", f"Mean move of the accumulated step-{horizon} translation (mm) / share of tokens "
                  "that change.", "", _row(["checkpoint"] + [f"sigma {k.replace('/', ', ')}" for k in keys]),
                  "|---|" + "---|" * len(keys)]
        for name, r in results.items():
            if "sensitivity" in r:
                lines.append(_row([name] + [f"{r['sensitivity'][k]['move_mm']:.2f} / {100 * r['sensitivity'][k]['tokens_changed']:.1f} %"
                                            for k in keys]))
    if any("closed" in r for r in results.values()):
        lines += ["", "## 4. Closed loop from the held-out demos' initial states (training split, not evaluation trials)",
                  "", "Gripper switches: sign changes of the executed gripper commands per episode (a scripted "
                      "pick-and-place has 2: grasp and release); partial: executed steps with |g| < 0.9 (fingers "
                      "half open; the demos have none).", ""] + _closed_rows(results, "closed")
    if any("closed_extra" in r for r in results.values()):
        r0 = next(r for r in results.values() if "closed_extra" in r)
        n = len(next(iter(r0["closed_extra"].values()))["success"])
        lines += ["", f"### The closed loop from {n} further held-out states (training split, after every demo's state; "
                      "the same states for every checkpoint)", ""] + _closed_rows(results, "closed_extra")
    return "\n".join(lines + paired_rows(results, reference))


def paired_rows(results: dict, reference: str | None = None) -> list:
    """Every checkpoint against ``reference`` (default the first), per decoding, over all its closed-loop states (held-out demo states and
    further ones, matched by state): successes, the difference and the exact McNemar p."""
    from dsd_bench.metrics.stats import mcnemar_exact

    def outcomes(r, d, keys):
        return [s for key in keys for s in r.get(key, {}).get(d, {}).get("success", [])]

    names = [n for n, r in results.items() if "closed" in r or "closed_extra" in r]
    if len(names) < 2:
        return []
    ref = reference if reference in names else names[0]
    lines = ["", f"### Paired against {ref} (the closed-loop states both played, matched; exact McNemar)", "",
             _row(["checkpoint", "decoding", "states", "success", f"{ref}", "difference (points)", "McNemar p"]),
             "|---|---|---|---|---|---|---|"]
    for name in (n for n in names if n != ref):
        keys = [k for k in ("closed", "closed_extra") if k in results[ref] and k in results[name]]
        for d in results[ref].get("closed", results[ref].get("closed_extra", {})):
            a, b = outcomes(results[ref], d, keys), outcomes(results[name], d, keys)
            if len(a) != len(b) or not a:
                continue
            lines.append(_row([name, d, len(a), f"{100 * np.mean(b):.0f} % ({sum(b)}/{len(b)})",
                               f"{100 * np.mean(a):.0f} %", f"{100 * (np.mean(b) - np.mean(a)):+.0f}",
                               f"{mcnemar_exact(a, b):.3f}"]))
    return lines


def _closed_rows(results: dict, key: str) -> list:
    lines = [_row(["checkpoint", "decoding", "success", "gripper switches", "partial gripper"]), "|---|---|---|---|---|"]
    for name, r in results.items():
        for d, c in r.get(key, {}).items():
            grip = ([f"{np.mean(c['grip_switches']):.1f}", f"{100 * np.mean(c['grip_partial']):.1f} %"]
                    if "grip_switches" in c else ["n/a", "n/a"])   # a run from before they were recorded
            lines.append(_row([name, d, f"{100 * c['rate']:.0f} % ({sum(c['success'])}/{len(c['success'])})"] + grip))
    return lines


def format_codecs(rows: list, horizon: int = 10) -> str:
    lines = ["## 0. The codec alone: how far one token moves the executed steps", "",
             f"Fitted on the training chunks, measured on the held-out ones: the ceiling (encoded and decoded: "
             f"accumulated step-{horizon} translation error, moving steps' direction error p95) and how far a one-bin "
             f"change of one control point (BIN: of one step's token) in x, y and z moves the accumulated step-{horizon} "
             "translation (mm, median over chunks): the largest over the control points, and the root sum of squares "
             f"over them (BIN: {horizon} steps).", "",
             _row(["codec", "tokens", "ceiling trans (mm)", "ceiling dir p95 (deg)", "1 bin, largest (mm)",
                   "1 bin, root sum of squares (mm)"]), "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(_row([r["codec"], r["tokens"], f"{r['trans_mm']:.2f}", f"{r['dir_p95_deg']:.1f}",
                           f"{r['one_bin_max_mm']:.2f}", f"{r['one_bin_rss_mm']:.2f}"]))
    return "\n".join(lines)


def analyse(ck: Path, held_samples, horizon: int, train_samples=None, state_std=None) -> dict:
    state = json.loads((ck / "trainer_state.json").read_text())
    p = predict(ck, held_samples)
    codec = p["codec"]
    used = executed_positions(codec, horizon)[None] & p["valid"]
    rest = ~executed_positions(codec, horizon)[None] & p["valid"]
    hit = p["argmax"] == p["target"]
    out = {"val_loss": state["metrics"]["val_loss"], "val_acc": state["metrics"]["val_token_acc"],
           "tokens": {d: token_table(p, d) for d in ("argmax", "median")},
           "acc_executed": float(hit[used].mean()), "acc_not_executed": float(hit[rest].mean()) if rest.any() else float("nan"),
           "chunks": {"codec": chunk_errors(held_samples.chunks, _decode(codec, p["target"], p["dataset"]), horizon),
                      **{d: chunk_errors(held_samples.chunks, _decode(codec, p[d], p["dataset"]), horizon)
                         for d in ("argmax", "median")}}}
    out["misses"] = {d: miss_profile(p, d, horizon) for d in ("argmax", "median")}
    if train_samples is not None:   # the same measures on training samples: how much of the error is generalization
        q = predict(ck, train_samples, ("argmax",))
        out["train_chunks"] = chunk_errors(train_samples.chunks, _decode(codec, q["argmax"], q["dataset"]), horizon)
        out["train_acc"] = float((q["argmax"] == q["target"])[q["valid"]].mean())
    if codec.tokenizer.__class__.__name__ == "BSplineTokenizer":
        out["cp"] = control_point_attribution(p, "argmax", horizon)
    if state_std is not None:
        out["sensitivity"] = sensitivity(ck, held_samples, state_std, horizon=horizon)
    return out


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="spatial", choices=SUITES)
    ap.add_argument("--tasks", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--train-demos", type=int, default=20)
    ap.add_argument("--held-demos", type=int, default=5)
    ap.add_argument("--codecs", nargs="+", default=["BEAST", "BIN"])
    ap.add_argument("--steps", nargs="+", type=int, default=[300, 900])
    ap.add_argument("--runs", nargs="+", default=None, metavar="CODEC:STEPS[:KEY=VALUE,...]",
                    help="instead of --codecs x --steps: these runs, each with its own TrainConfig overrides "
                         "(BEAST:900:degree=2)")
    ap.add_argument("--codec-table", action="store_true", help="also print the codec-alone table (section 0)")
    ap.add_argument("--extra-states", type=int, default=0, metavar="N",
                    help="the closed loop also from N further training-split states per task, after the last one "
                         "the demos used (no demo needed: never trained on, never an evaluation trial)")
    ap.add_argument("--train", nargs="*", default=[], metavar="KEY=VALUE",
                    help="TrainConfig overrides on top of STUDY_PRESET (e.g. lr=1e-3); recorded in the checkpoint name")
    ap.add_argument("--work", default="/tmp/dsd-beast-closed-loop")
    ap.add_argument("--no-closed-loop", action="store_true")
    ap.add_argument("--decodings", nargs="+", default=["argmax", "median"], choices=["argmax", "median", "expectation"],
                    help="the closed loop's decodings (default argmax median)")
    ap.add_argument("--curve", type=int, default=None, metavar="STEPS",
                    help="instead: one STEPS-step run per codec, measured open-loop at each of --stops")
    ap.add_argument("--stops", nargs="+", type=int, default=[100, 200, 300, 450, 600, 900])
    ap.add_argument("--json", default=None)
    ap.add_argument("--snap-gripper", action="store_true",
                    help="a diagnostic: the closed loop snaps every executed gripper command to -1 or +1 (the "
                         "results are named CHECKPOINT+snap)")
    ap.add_argument("--reference", default=None, metavar="CHECKPOINT",
                    help="the checkpoint the closed loops are paired against (default the first run)")
    ap.add_argument("--render", nargs="+", default=None, metavar="JSON",
                    help="print the report of earlier runs' --json files (merged, in order) and exit")
    args = ap.parse_args(argv)
    if args.render:
        saved = [json.loads(Path(f).read_text()) for f in args.render]
        rows = next((d["codecs"] for d in saved if d.get("codecs")), None)
        results = {}
        for d in saved:
            for name, r in d["results"].items():
                have = results.setdefault(name, {})
                for k, v in r.items():   # closed loops of other decodings add to a checkpoint's
                    have[k] = {**have[k], **v} if k in ("closed", "closed_extra") and k in have else v
        print((format_codecs(rows) + "\n\n" if rows else "") + report(results, 10, args.reference))
        return results
    from dsd_bench.baselines.vla.config import TrainConfig

    kinds = {f.name: f.type for f in TrainConfig.__dataclass_fields__.values()}

    def overrides(items) -> dict:
        out = {}
        for item in items:
            k, v = item.split("=", 1)
            out[k] = {"int": int, "float": float, "str": str, "bool": lambda s: s == "True"}.get(kinds[k], str)(v)
        return out

    extra = overrides(args.train)
    if args.runs:
        runs = [(r.split(":")[0], int(r.split(":")[1]),
                 {**extra, **overrides(r.split(":")[2].split(",") if r.count(":") > 1 else [])}) for r in args.runs]
    else:
        runs = [(codec, steps, extra) for codec in args.codecs for steps in args.steps]
    t0 = time.perf_counter()
    demos = make_demos(args.suite, args.tasks, args.train_demos + args.held_demos, Path(args.work))
    work = Path(args.work) / f"{args.suite}-t{'-'.join(map(str, args.tasks))}-n{args.train_demos}"
    train_set = samples_of([d for t in args.tasks for d in demos[t][:args.train_demos]])
    held = {t: demos[t][args.train_demos:] for t in args.tasks}
    held_samples = samples_of([d for t in args.tasks for d in held[t]])
    extra_states = {t: [{"state": s} for s in range(max(d["state"] for d in demos[t]) + 1,
                                                    max(d["state"] for d in demos[t]) + 1 + args.extra_states)]
                    for t in args.tasks}
    print(f"{args.suite} tasks {args.tasks}: {len(train_set)} training samples "
          f"({args.train_demos} demos per task), {len(held_samples)} held-out samples "
          f"({sum(map(len, held.values()))} demos)")
    if args.curve:
        curves = {}
        for codec in args.codecs:
            rows = learning_curve(codec, args.curve, [s for s in args.stops if s <= args.curve], train_set,
                                  held_samples, work, extra)
            curves[f"{codec}-{args.curve}" + "".join(f"-{k}={v}" for k, v in sorted(extra.items()))] = rows
        print("\n## Learning curves (one run each, measured on the held-out demos at each stop)\n")
        print("\n\n".join(format_curve(n, rows) for n, rows in curves.items()))
        if args.json:
            Path(args.json).write_text(json.dumps(_jsonable({"args": vars(args), "curves": curves}), indent=1))
        return curves
    codec_rows = (codec_sensitivity(train_set.chunks, held_samples.chunks, CODEC_CONFIGS) if args.codec_table
                  else None)
    state_std = train_set.states.std(0) + 1e-6
    results = {}
    for codec, steps, run_extra in runs:
        ck = checkpoint(codec, steps, train_set, work, run_extra)
        r = analyse(ck, held_samples, 10, train_set.take(np.arange(0, len(train_set), 4)), state_std)
        if not args.no_closed_loop:
            r["closed"] = {d: closed_loop(ck, args.suite, held, d, args.snap_gripper) for d in args.decodings}
        if args.extra_states:
            r["closed_extra"] = {d: closed_loop(ck, args.suite, extra_states, d, args.snap_gripper)
                                 for d in args.decodings}
        results[ck.name + ("+snap" if args.snap_gripper else "")] = r
        print(f"{ck.name}: analysed ({time.perf_counter() - t0:.0f} s)", flush=True)
    print()
    if codec_rows:
        print(format_codecs(codec_rows, 10) + "\n")
    print(report(results, 10, args.reference))
    if args.json:
        Path(args.json).write_text(json.dumps(_jsonable({"args": vars(args), "codecs": codec_rows, "results": results}),
                                              indent=1))
    return results


if __name__ == "__main__":
    main()
