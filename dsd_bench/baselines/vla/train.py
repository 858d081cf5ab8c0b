"""Train the reference VLA policy (:mod:`dsd_bench.baselines.vla.policy`) on demos: ``dsd-bench train``.

The pieces live in modules of their own: the configuration in
:mod:`~dsd_bench.baselines.vla.config`, samples and chunk padding in
:mod:`~dsd_bench.baselines.vla.samples`, the checkpoint files in
:mod:`~dsd_bench.baselines.vla.checkpoints`; this module holds the loop.

**Optimization.** AdamW, linear warm-up then a cosine decay to ``min_lr_ratio * lr``;
batches drawn with replacement by a :class:`numpy.random.Generator` seeded by
``seed``; weights initialized after ``torch.manual_seed(seed)``. Same seed, same
data, same thread count: same weights.

Everything is rewritten atomically every ``save_every`` steps and at the end; a
rerun with the same config resumes from the last save (``trainer_state.json``) and
ends bit-identical to an uninterrupted run; a finished run is returned as it is.

>>> TrainConfig.preset("small").batch_size
32
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from dsd_bench._threads import one_blas_thread
from dsd_bench.baselines.vla.checkpoints import (METRICS_FILE, STATE_FILE, TRAINER_FILE, load_optimizer, optimizer_tensors,
                                             save_tensors, truncate_metrics, write_checkpoint, write_json,
                                             write_loss_curves)
from dsd_bench.baselines.vla.config import PRESETS, TrainConfig, field_docs
from dsd_bench.baselines.vla.samples import DemosError, Samples, default_demos, load_samples, token_validity
from dsd_bench.baselines.vla.policy import (CHECKPOINT_FORMAT, CODEC_FILE, MODEL_FILE, CheckpointError, WordVocab,
                                     load_tensors, require_torch)
from dsd_bench.errors import OutOfRangeError

__all__ = ["train", "token_groups", "TrainConfig", "PRESETS", "field_docs", "DemosError"]


def _lr_at(cfg: TrainConfig, step: int) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    t = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return cfg.lr * (cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * min(t, 1.0))))


def _batch(samples: Samples, idx, words: np.ndarray, cfg: TrainConfig) -> dict:
    b = {"words": words[idx], "state": samples.states[idx]}
    if samples.images is not None:
        b["image"] = samples.images[idx]
    return b


def _encode_words(vocab: WordVocab, instructions, max_words: int) -> np.ndarray:
    """``(N, max_words)`` word ids of every sample, each distinct instruction encoded once."""
    distinct, inverse = np.unique(np.asarray(instructions, dtype=object).astype(str), return_inverse=True)
    return vocab.encode(list(distinct), max_words)[inverse.reshape(-1)]


def _encode_by_dataset(codec, samples: Samples, cfg: TrainConfig):
    """Tokens and loss weights of every sample, each encoded with its own dataset's statistics; with
    ``pad="mask"`` the weights of tokens on padded steps are scaled by :func:`token_validity`."""
    tokens = np.zeros((len(samples), codec.tokens_per_chunk), np.int64)
    weights = np.zeros((len(samples), codec.tokens_per_chunk), np.float32)
    for name, idx in samples.by_dataset().items():
        tokens[idx] = codec.encode(samples.chunks[idx], dataset=name)
        weights[idx] = codec.loss_weights(samples.chunks[idx], cfg.tau, cfg.w_min, dataset=name)
    if cfg.pad == "mask":
        weights *= token_validity(codec, samples.step_valid()).astype(np.float32)
    return tokens, weights


def token_groups(codec) -> dict[str, np.ndarray]:
    """``{group: (L,) bool}`` for teacher-forced accuracy: DSD scale / direction / gripper, raw per axis
    (one arm; other layouts per channel), FAST only ``all`` (its tokens mix channels)."""
    channels = codec.token_channels
    if channels is None:
        return {}
    if codec.representation == "dsd" and codec.dim == 9:
        names = ["scale", "scale", "gripper"] + ["direction"] * 6
    elif codec.representation == "raw" and codec.dim == 7:
        names = ["dx", "dy", "dz", "roll", "pitch", "yaw", "gripper"]
    else:
        names = [f"ch{i}" for i in range(codec.dim)]
    names = np.array(names)[channels]
    return {g: names == g for g in dict.fromkeys(names.tolist())}


def _draw_probabilities(groups: dict, n: int, dataset_weights: dict | None) -> np.ndarray | None:
    """Per-sample draw probabilities giving dataset ``d`` the share ``w_d / sum(w)`` (None: uniform over samples)."""
    if dataset_weights is None:
        return None
    unknown = sorted(set(dataset_weights) - set(groups))
    missing = sorted(set(groups) - set(dataset_weights))
    if unknown or missing:
        raise DemosError(f"dataset_weights: expected one weight per training dataset {list(groups)}, received "
                         f"{dict(dataset_weights)}")
    w = np.array([float(dataset_weights[g]) for g in groups])
    if not (np.isfinite(w).all() and (w >= 0).all() and w.sum() > 0):
        raise OutOfRangeError(f"dataset_weights: expected non-negative weights with a positive sum, received "
                              f"{dict(dataset_weights)}")
    p = np.zeros(n)
    for share, idx in zip(w / w.sum(), groups.values()):
        p[idx] = share / len(idx)
    return p / p.sum()


@one_blas_thread
def train(cfg: TrainConfig, out, demos=None, *, progress: bool = True, log=print, stop_after: int | None = None,
          target: str | None = None, scale_factors: dict | None = None, state_keys=("state",),
          dataset_weights: dict | None = None) -> dict:
    """Train (or resume, or return a finished run in) ``out``; returns the final trainer state.

    ``demos``: a dataset directory written by ``dsd-bench demos``, a :class:`Samples`
    (with ``stats``, as ``(samples, stats_dict)``), or None for :func:`default_demos`.
    ``stop_after`` stops (after saving) at that step, as an interruption would.

    Co-training: a :class:`Samples` whose ``dataset`` names several datasets fits the
    codec per dataset (``scale_factors``: stored -> physical DSD scale factors, see
    :meth:`dsd_bench.codecs.Codec.fit`) and encodes each sample with its own dataset's
    statistics; ``target`` (default: the first dataset) is the dataset whose statistics
    the policy decodes with at evaluation. ``dataset_weights`` (``{dataset: weight}``,
    default: proportional to size) is the probability of drawing a batch sample from
    each dataset. ``state_keys`` name the observation entries concatenated into the
    policy's state input (in the order given).
    """
    torch = require_torch()
    from tqdm.auto import tqdm

    from dsd_bench.actions import DatasetStatistics
    from dsd_bench.baselines.vla.model import build_model, fused_linear_token_loss, weighted_token_loss
    from dsd_bench.codecs import codec_from_json, make_codec

    out = Path(out)
    trainer_path = out / TRAINER_FILE
    resume = None
    if trainer_path.exists():
        resume = json.loads(trainer_path.read_text())
        # a field added to TrainConfig after the run was written matches when the run used its default
        saved = {**TrainConfig().to_dict(), **resume.get("config", {})}
        if saved != cfg.to_dict():
            diff = sorted(k for k, v in cfg.to_dict().items() if saved.get(k) != v)
            raise CheckpointError(f"{out}: holds a run with other settings ({diff}); choose another --out")
        if resume.get("finished"):
            log(f"{out}: already trained ({resume['step']} steps); nothing to do")
            return resume

    if isinstance(demos, tuple):
        samples, stats_dict = demos
    else:
        path = default_demos(None if cfg.obs == "state" else cfg.image_size, progress) if demos is None else demos
        samples, stats_dict = load_samples(path, cfg)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    device = torch.device(("cuda" if torch.cuda.is_available() else "cpu") if cfg.device == "auto" else cfg.device)

    rng = np.random.default_rng(cfg.seed)
    n_eps = int(samples.episode.max()) + 1
    n_val_eps = int(round(cfg.val_fraction * n_eps))
    val_eps = rng.choice(n_eps, n_val_eps, replace=False) if n_val_eps else np.array([], int)
    is_val = np.isin(samples.episode, val_eps)
    train_set = samples.take(np.flatnonzero(~is_val))
    if n_val_eps:
        val_set = samples.take(np.flatnonzero(is_val))
    else:
        val_set = train_set.take(rng.permutation(len(train_set))[:cfg.val_samples])
    val_set = val_set.take(np.arange(min(len(val_set), cfg.val_samples)))

    groups = train_set.by_dataset()
    target = next(iter(groups)) if target is None else target
    if target not in groups:
        raise DemosError(f"target: expected one of the training datasets {list(groups)}, received {target!r}")
    if resume:
        codec = codec_from_json(out / CODEC_FILE)
    else:
        options = cfg.codec_options()
        codec = make_codec(cfg.codec, chunk_len=cfg.chunk_len, **options)
        if options and "n_ctrl" not in codec.options:
            raise OutOfRangeError(f"n_ctrl, degree: only the BEAST codecs have B-spline control points; {cfg.codec} "
                                  f"takes the defaults (n_ctrl 0, degree -1), received {options}")
        codec = codec.fit(
            {name: train_set.chunks[idx] for name, idx in groups.items()},
            scale_factors={k: v for k, v in (scale_factors or {}).items() if k in groups})
    draw_p = _draw_probabilities(groups, len(train_set), dataset_weights)
    tokens, weights = (torch.as_tensor(x) for x in _encode_by_dataset(codec, train_set, cfg))
    val_tokens, val_weights = (torch.as_tensor(x) for x in _encode_by_dataset(codec, val_set, cfg))
    vocab = WordVocab.build(sorted(set(samples.instructions)))
    train_words = _encode_words(vocab, train_set.instructions, cfg.max_words)
    val_words = _encode_words(vocab, val_set.instructions, cfg.max_words)
    if stats_dict is None:
        stats_dict = {}
        for name, idx in groups.items():
            st = DatasetStatistics.from_actions(train_set.chunks[idx, 0], name,
                                                num_trajectories=len(np.unique(train_set.episode[idx])),
                                                scale_factor=(scale_factors or {}).get(name, 1.0),
                                                proprio=train_set.states[idx])
            stats_dict[name] = st.to_block()
    state_mean = train_set.states.mean(0)
    state_std = train_set.states.std(0) + 1e-3

    torch.manual_seed(cfg.seed)
    mcfg = cfg.model_config()
    model = build_model(mcfg, codec.tokens_per_chunk, codec.vocab_size, train_set.states.shape[1], len(vocab),
                        state_mean, state_std).to(device)
    params = list(model.parameters())
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    step, best_weights = 0, None
    if resume:
        tstate = load_tensors(out / STATE_FILE)
        saved = load_tensors(out / MODEL_FILE)
        current = {k[len("model."):]: v for k, v in tstate.items() if k.startswith("model.")}
        model.load_state_dict(current or saved)
        best_weights = saved   # the checkpoint holds the best weights so far
        load_optimizer(opt, params, {k: v for k, v in tstate.items() if k.startswith("optim.")})
        torch.set_rng_state(tstate["torch_rng"])
        rng.bit_generator.state = resume["numpy_rng"]
        step = int(resume["step"])
        truncate_metrics(out / METRICS_FILE, step)   # validations after the last save are replayed
        log(f"{out}: resuming at step {step}/{cfg.steps}")

    config_doc = {"format": CHECKPOINT_FORMAT, "version": 1, "train": cfg.to_dict(), "model": mcfg.to_dict(),
                  "codec": codec.name, "n_positions": codec.tokens_per_chunk, "vocab_size": codec.vocab_size,
                  "state_dim": int(train_set.states.shape[1]), "instruction_vocab": vocab.words,
                  "horizon": cfg.horizon, "dataset": target, "datasets": list(groups),
                  "state_keys": list(state_keys), "n_train_samples": len(train_set),
                  "n_val_samples": len(val_set), "val_episodes": sorted(int(e) for e in val_eps)}

    groups_mask = {g: torch.as_tensor(m) for g, m in token_groups(codec).items()}

    def evaluate() -> dict:
        """Held-out loss and teacher-forced token accuracy (on valid, i.e. weighted, positions), per group."""
        model.eval()
        losses, hits, counts = [], {}, {}
        with torch.no_grad():
            for i in range(0, len(val_set), 256):
                idx = np.arange(i, min(i + 256, len(val_set)))
                logits = model(model.prepare(_batch(val_set, idx, val_words, cfg), device))
                t, w = val_tokens[idx].to(device), val_weights[idx].to(device)
                losses.append(float(weighted_token_loss(logits, t, w)) * len(idx))
                right, used = (logits.argmax(-1) == t).cpu(), (w > 0).cpu()
                for g, m in {"all": None, **groups_mask}.items():
                    sel = used if m is None else used & m
                    hits[g] = hits.get(g, 0) + int((right & sel).sum())
                    counts[g] = counts.get(g, 0) + int(sel.sum())
        model.train()
        acc = {g: hits[g] / max(counts[g], 1) for g in hits}
        return {"val_loss": sum(losses) / len(val_set), "val_token_acc": acc.pop("all"),
                "val_token_acc_by_group": acc}

    def save(finished: bool, metrics: dict) -> dict:
        """The checkpoint (best weights under early stopping, else the current ones) and the resume state."""
        weights = best_weights if cfg.patience and best_weights is not None else None
        write_checkpoint(out, model, codec, {**config_doc, "best": best}, stats_dict, step, weights=weights)
        save_tensors(out / STATE_FILE, {**optimizer_tensors(opt, params), "torch_rng": torch.get_rng_state(),
                                        **{f"model.{k}": v for k, v in model.state_dict().items()}},
                     {"step": str(step)})
        state = {"step": step, "finished": finished, "config": cfg.to_dict(), "numpy_rng": rng.bit_generator.state,
                 "metrics": metrics, "train_seconds": elapsed, "train_cpu_seconds": cpu, "best": best,
                 "stopped_early": stopped_early}
        write_json(trainer_path, state)  # last: a save is complete once this names its step
        if finished:
            write_loss_curves(out)
        return state

    model.train()
    elapsed = float(resume.get("train_seconds", 0.0)) if resume else 0.0
    # CPU seconds over every call that trained it (None: resumed from a checkpoint saved before they were recorded)
    cpu = resume.get("train_cpu_seconds") if resume else 0.0
    t0, c0 = time.perf_counter(), time.process_time()
    metrics: dict = dict(resume.get("metrics", {})) if resume else {}
    best = dict(resume.get("best") or {}) if resume else {}
    stopped_early, interval_losses = False, []
    state = None
    bar = tqdm(total=cfg.steps, initial=step, desc=f"train {cfg.codec}", unit="step", disable=not progress)
    try:
        while step < cfg.steps:
            for g in opt.param_groups:
                g["lr"] = _lr_at(cfg, step)
            idx = (rng.integers(0, len(train_set), cfg.batch_size) if draw_p is None
                   else rng.choice(len(train_set), cfg.batch_size, p=draw_p))
            inputs = model.prepare(_batch(train_set, idx, train_words, cfg), device)
            t, w = tokens[idx].to(device), weights[idx].to(device)
            if cfg.loss_kernel == "fused":
                loss = fused_linear_token_loss(model.features(inputs), model.head.weight, model.head.bias, t, w)
            else:
                loss = weighted_token_loss(model(inputs), t, w)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            opt.step()
            step += 1
            loss_value = float(loss.detach())
            interval_losses.append(loss_value)
            bar.update(1)
            bar.set_postfix(loss=f"{loss_value:.3f}")
            last = step == cfg.steps
            if step % cfg.val_every == 0 or last:
                metrics.update(evaluate())
                metrics.update(step=step, train_loss=float(np.mean(interval_losses)))
                interval_losses = []
                if not best or metrics["val_loss"] < best["val_loss"]:
                    best = {"val_loss": metrics["val_loss"], "step": step, "bad_validations": 0}
                    if cfg.patience:
                        best_weights = {k: v.detach().clone() for k, v in model.state_dict().items()}
                else:
                    best["bad_validations"] = best.get("bad_validations", 0) + 1
                if cfg.patience and best["bad_validations"] >= cfg.patience and not last:
                    stopped_early = last = True
                    log(f"{out}: early stop at step {step}: no better held-out loss in {cfg.patience} "
                        f"validations (best {best['val_loss']:.4f} at step {best['step']})")
                out.mkdir(parents=True, exist_ok=True)
                with open(out / METRICS_FILE, "a") as f:
                    f.write(json.dumps({**metrics, "lr": _lr_at(cfg, step - 1)}) + "\n")
                bar.set_postfix(loss=f"{loss_value:.3f}", val=f"{metrics['val_loss']:.3f}")
            if step % cfg.save_every == 0 or last or step == stop_after:
                elapsed_now = elapsed + time.perf_counter() - t0
                elapsed, t0 = elapsed_now, time.perf_counter()
                cpu, c0 = None if cpu is None else round(cpu + time.process_time() - c0, 3), time.process_time()
                state = save(last, metrics)
            if step == stop_after or stopped_early:
                break
    finally:
        bar.close()
    return state
