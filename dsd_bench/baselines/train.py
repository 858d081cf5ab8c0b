"""Train the reference VLA policy (:mod:`dsd_bench.baselines.vla`) on LightTrack demos: ``dsd-bench train``.

**Samples.** Every timestep ``t`` of every demo gives one sample: the observation at
``t`` (image, state, instruction) and the next ``chunk_len`` (20) actions
``a[t : t + 20]``. Past a demo's end the chunk is **padded by repeating a zero-motion
action carrying the last gripper value** (``(0, 0, 0, 0, 0, 0, g_last)``: "stay put"),
so the last steps of a demo teach the policy to stop. The codec is fitted on all
training chunks (padding included) under the dataset name ``"lighttrack"``.

**Optimization.** AdamW, linear warm-up then a cosine decay to ``min_lr_ratio * lr``;
batches drawn with replacement by a :class:`numpy.random.Generator` seeded by
``seed``; weights initialized after ``torch.manual_seed(seed)``. Same seed, same
data, same thread count: same weights.

**Checkpoint directory** (``out``)::

    model.safetensors          weights (read by load_checkpoint_policy)
    config.json                format, training + model config, instruction vocabulary, shapes
    codec.json                 the fitted codec (statistics + tokenizer)
    dataset_statistics.json    the demos' action / proprio statistics
    training_state.safetensors optimizer moments + torch RNG state (resume only)
    trainer_state.json         step, numpy RNG state, finished flag (resume only)
    metrics.jsonl              one line per validation

Everything is rewritten atomically every ``save_every`` steps and at the end; a
rerun with the same config resumes from the last save (``trainer_state.json``) and
ends bit-identical to an uninterrupted run; a finished run is returned as it is.

>>> from dsd_bench.baselines.train import TrainConfig, chunk_targets
>>> import numpy as np
>>> a = np.arange(3 * 7, dtype=float).reshape(3, 7)
>>> chunk_targets(a, 4)[2].tolist()      # last step: a[2], then zero motion with the last gripper value
[[14.0, 15.0, 16.0, 17.0, 18.0, 19.0, 20.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 20.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 20.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 20.0]]
>>> TrainConfig.preset("small").steps
1200
"""

from __future__ import annotations

import ast
import inspect
import json
import math
import os
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from dsd_bench.baselines.vla import (CHECKPOINT_FORMAT, CODEC_FILE, CONFIG_FILE, MODEL_FILE, OBS_MODES, STATS_FILE,
                                     CheckpointError, ModelConfig, WordVocab, require_torch)
from dsd_bench.errors import DSDBenchError, OutOfRangeError, ShapeError, UnknownNameError

__all__ = ["TrainConfig", "PRESETS", "field_docs", "chunk_targets", "Samples", "load_samples", "default_demos",
           "train", "write_checkpoint", "DemosError"]

DATASET_NAME = "lighttrack"
STATE_FILE, TRAINER_FILE, METRICS_FILE = "training_state.safetensors", "trainer_state.json", "metrics.jsonl"


class DemosError(DSDBenchError, ValueError):
    """The demonstrations lack what the training config needs (e.g. images)."""


@dataclass
class TrainConfig:
    """Training and model settings of ``dsd-bench train`` (each field's docstring is its ``--help``)."""

    codec: str = "DSD-BIN"
    """action codec: BIN, DSD-BIN, BEAST, DSD-BEAST, FAST or DSD-FAST"""
    obs: str = "both"
    """observations the policy sees: image, state or both (image + proprioception)"""
    image_size: int = 64
    """square camera image side (px); the demos must store images of this size"""
    chunk_len: int = 20
    """actions per predicted chunk"""
    horizon: int = 10
    """actions of each predicted chunk executed before re-planning at evaluation (1..chunk_len)"""
    seed: int = 0
    """seed of the weight init (torch.manual_seed), batch order and validation split (numpy Generator)"""
    steps: int = 1200
    """optimizer steps"""
    batch_size: int = 64
    """samples per step"""
    lr: float = 1e-3
    """peak learning rate (AdamW)"""
    weight_decay: float = 0.01
    """AdamW weight decay"""
    warmup_steps: int = 50
    """linear learning-rate warm-up steps before the cosine decay"""
    min_lr_ratio: float = 0.05
    """final learning rate as a fraction of lr"""
    grad_clip: float = 1.0
    """gradient-norm clip (0 = off)"""
    tau: float = 0.005
    """scale threshold (fraction of the full scale range) below which direction tokens get w_min"""
    w_min: float = 0.1
    """loss weight of direction tokens at scales below tau"""
    val_fraction: float = 0.0
    """fraction of demos held out for validation (0: validate on a fixed subset of training samples)"""
    val_every: int = 200
    """steps between validations"""
    val_samples: int = 512
    """samples per validation"""
    save_every: int = 200
    """steps between checkpoints (a rerun resumes from the last one)"""
    d_model: int = 64
    """transformer width"""
    n_layers: int = 2
    """transformer layers (bidirectional self-attention)"""
    n_heads: int = 4
    """attention heads"""
    ff_mult: int = 2
    """feed-forward width as a multiple of d_model"""
    dropout: float = 0.0
    """dropout in the transformer"""
    cnn_channels: tuple = (16, 32, 64, 64)
    """channels of the stride-2 CNN layers (comma-separated on the command line)"""
    max_words: int = 16
    """instruction words kept"""
    instruction_encoder: str = "words"
    """instruction encoder (dsd_bench.baselines.vla.INSTRUCTION_ENCODERS)"""
    threads: int = 0
    """torch CPU threads (0: torch's default)"""
    device: str = "cpu"
    """torch device (cpu, cuda, or auto: cuda when available, else cpu)"""

    def __post_init__(self):
        from dsd_bench.codecs import CODEC_NAMES

        self.cnn_channels = tuple(int(c) for c in self.cnn_channels)
        if self.codec not in CODEC_NAMES:
            raise UnknownNameError(f"codec: expected one of {CODEC_NAMES}, received {self.codec!r}")
        if self.obs not in OBS_MODES:
            raise UnknownNameError(f"obs: expected one of {OBS_MODES}, received {self.obs!r}")
        for name in ("steps", "batch_size", "chunk_len", "val_every", "save_every", "val_samples"):
            if int(getattr(self, name)) < 1:
                raise OutOfRangeError(f"{name}: expected an integer >= 1, received {getattr(self, name)!r}")
        if not 1 <= self.horizon <= self.chunk_len:
            raise OutOfRangeError(f"horizon: expected 1..chunk_len={self.chunk_len}, received {self.horizon}")
        if not 0 <= self.val_fraction < 1:
            raise OutOfRangeError(f"val_fraction: expected a fraction in [0, 1), received {self.val_fraction}")
        if self.lr <= 0:
            raise OutOfRangeError(f"lr: expected > 0, received {self.lr}")
        self.model_config()  # checks the architecture

    def model_config(self) -> ModelConfig:
        return ModelConfig(obs=self.obs, image_size=self.image_size, cnn_channels=self.cnn_channels,
                           d_model=self.d_model, n_layers=self.n_layers, n_heads=self.n_heads, ff_mult=self.ff_mult,
                           dropout=self.dropout, instruction_encoder=self.instruction_encoder,
                           max_words=self.max_words)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["cnn_channels"] = list(self.cnn_channels)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise UnknownNameError(f"train config: unknown fields {unknown}")
        return cls(**d)

    @classmethod
    def preset(cls, name: str, **overrides) -> "TrainConfig":
        """``small`` (CPU, 64x64 + proprioception, ~2-3 min on 2 cores) or ``base`` (one GPU)."""
        if name not in PRESETS:
            raise UnknownNameError(f"config: expected one of {sorted(PRESETS)}, received {name!r}")
        return cls(**{**PRESETS[name], **overrides})


#: Named configurations (overrides of the :class:`TrainConfig` defaults).
PRESETS: dict[str, dict] = {
    # 64x64 images + proprioception; 0.17 M parameters; 1200 x 32 samples (~8 epochs of the 50 demos'
    # 4,566 steps); one torch thread: on a shared 2-core machine two threads oversubscribe (4x slower)
    "small": dict(batch_size=32, steps=1200, threads=1, val_every=300, save_every=300),
    # sized for one GPU: 12 M parameters, 128x128 images (not run on a GPU yet: no GPU was available)
    "base": dict(image_size=128, cnn_channels=(32, 64, 128, 256, 256), d_model=384, n_layers=6, n_heads=8,
                 ff_mult=4, dropout=0.1, steps=20000, batch_size=128, lr=3e-4, warmup_steps=500,
                 val_every=1000, save_every=1000, threads=0, device="auto"),
}


def field_docs(cls) -> dict[str, str]:
    """``{field: docstring}`` of a dataclass whose fields are each followed by a string literal (CleanRL style)."""
    tree = ast.parse(inspect.getsource(cls).lstrip())
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def chunk_targets(actions, chunk_len: int) -> np.ndarray:
    """``(T, chunk_len, D)``: for every step ``t`` the actions ``t .. t + chunk_len - 1``, padded at the end
    with zero motion and the last gripper value (the last column)."""
    a = np.asarray(actions, np.float64)
    if a.ndim != 2 or len(a) == 0:
        raise ShapeError(f"actions: expected a non-empty (T, D) array, received shape {a.shape}")
    pad = np.zeros((chunk_len - 1, a.shape[1]))
    pad[:, -1] = a[-1, -1]
    padded = np.concatenate([a, pad])
    idx = np.arange(len(a))[:, None] + np.arange(chunk_len)[None]
    return padded[idx]


@dataclass
class Samples:
    """Training samples: per step the observation and its target chunk; ``episode`` names the demo."""

    chunks: np.ndarray        # (N, T, 7) raw
    states: np.ndarray        # (N, 7) float32
    instructions: list        # N strings
    episode: np.ndarray       # (N,) int
    images: np.ndarray | None = None  # (N, H, W, 3) uint8
    dataset: np.ndarray | None = None  # (N,) str: the dataset of each sample (None: all DATASET_NAME)

    def __len__(self) -> int:
        return len(self.chunks)

    def take(self, idx) -> "Samples":
        idx = np.asarray(idx)
        return Samples(self.chunks[idx], self.states[idx], [self.instructions[i] for i in idx], self.episode[idx],
                       None if self.images is None else self.images[idx],
                       None if self.dataset is None else self.dataset[idx])

    def dataset_names(self) -> np.ndarray:
        """``(N,)`` dataset name of every sample."""
        return np.full(len(self), DATASET_NAME, dtype=object) if self.dataset is None else self.dataset

    def by_dataset(self) -> dict[str, np.ndarray]:
        """``{dataset: sample indices}`` in first-appearance order."""
        names = self.dataset_names()
        order = list(dict.fromkeys(names.tolist()))
        return {n: np.flatnonzero(names == n) for n in order}


def samples_from_episodes(episodes, chunk_len: int, need_images: bool) -> Samples:
    """Samples from ``(actions (T, 7), states (>= T, 7), instructions, images or None)`` tuples."""
    chunks, states, words, eps, images = [], [], [], [], []
    for i, (actions, st, instr, img) in enumerate(episodes):
        n = len(actions)
        chunks.append(chunk_targets(actions, chunk_len))
        states.append(np.asarray(st, np.float32)[:n])
        words += list(instr[:n]) if not isinstance(instr, str) else [instr] * n
        eps.append(np.full(n, i))
        if need_images:
            images.append(np.asarray(img)[:n])
    return Samples(np.concatenate(chunks), np.concatenate(states), words, np.concatenate(eps),
                   np.concatenate(images) if need_images else None)


def default_demos(image_size: int | None = 64, progress: bool = True) -> Path:
    """The 50 speed-varied LightTrack demos (5 x 10, seed 0) cached under :func:`~dsd_bench.eval.suites.cache_dir`,
    with ``image_size`` images (None: state only); generated on first use."""
    from dsd_bench.demos.lighttrack import generate_lighttrack_dataset
    from dsd_bench.eval.suites import cache_dir

    tag = "state" if image_size is None else str(image_size)
    return generate_lighttrack_dataset(cache_dir() / "demos" / f"lighttrack-{tag}", image_size=image_size,
                                       progress=progress)


def load_samples(path, cfg: TrainConfig) -> tuple[Samples, dict]:
    """Samples and the statistics JSON dict from a dataset written by ``dsd-bench demos``."""
    from dsd_bench.demos.lighttrack import load_lighttrack_dataset

    path = Path(path)
    if not path.is_dir():
        raise DemosError(f"--demos: expected a dataset directory written by `dsd-bench demos --suite lighttrack "
                         f"--image-size {cfg.image_size} --out DIR` (DIR/lighttrack-triangle-v0), received {str(path)!r}")
    ds = load_lighttrack_dataset(path)
    need_images = cfg.obs != "state"
    episodes = []
    for ep in ds.iterate_episodes():
        obs = ep.observations
        img = obs.get("image")
        if need_images:
            if img is None:
                raise DemosError(
                    f"{path}: the demos store no images, but obs={cfg.obs!r} needs {cfg.image_size}x{cfg.image_size} "
                    f"images; generate them with `dsd-bench demos --suite lighttrack --image-size {cfg.image_size} "
                    "--out DIR` (or omit --demos to use the cached ones), or train with --obs state")
            if tuple(img.shape[1:]) != (cfg.image_size, cfg.image_size, 3):
                raise DemosError(f"{path}: the demos store images of shape {tuple(img.shape[1:])}, but the config "
                                 f"asks for image_size={cfg.image_size}; pass --image-size {img.shape[1]} or "
                                 f"regenerate the demos with --image-size {cfg.image_size}")
        episodes.append((np.asarray(ep.actions), obs["state"], obs["instruction"], img))
    stats_file = path / STATS_FILE
    stats = json.loads(stats_file.read_text()) if stats_file.exists() else None
    return samples_from_episodes(episodes, cfg.chunk_len, need_images), stats


# --- atomic file writing --------------------------------------------------------------------------------------

def _atomic(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    write(tmp)
    os.replace(tmp, path)


def _write_json(path: Path, obj) -> None:
    _atomic(path, lambda p: p.write_text(json.dumps(obj, indent=1)))


def _save_tensors(path: Path, tensors: dict, metadata: dict | None = None) -> None:
    from safetensors.torch import save_file

    _atomic(path, lambda p: save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(p),
                                      metadata=metadata))


def write_checkpoint(out, model, codec, config_doc: dict, stats: dict, step: int = 0) -> Path:
    """Write the four files :func:`~dsd_bench.baselines.vla.read_checkpoint` reads (each atomically)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _save_tensors(out / MODEL_FILE, model.state_dict(), {"format": CHECKPOINT_FORMAT, "step": str(step)})
    _atomic(out / CODEC_FILE, lambda p: codec.to_json(p))
    _write_json(out / STATS_FILE, stats)
    _write_json(out / CONFIG_FILE, config_doc)
    return out


# --- training --------------------------------------------------------------------------------------------------

def _lr_at(cfg: TrainConfig, step: int) -> float:
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    t = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
    return cfg.lr * (cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * min(t, 1.0))))


def _optimizer_tensors(opt, params) -> dict:
    out = {}
    for i, p in enumerate(params):
        for k, v in opt.state.get(p, {}).items():
            out[f"optim.{i}.{k}"] = v if hasattr(v, "detach") else require_torch().tensor(v)
    return out


def _load_optimizer(opt, params, tensors: dict) -> None:
    sd = opt.state_dict()
    state = {}
    for i, _ in enumerate(params):
        entry = {k.split(".", 2)[2]: v for k, v in tensors.items() if k.startswith(f"optim.{i}.")}
        if entry:
            state[i] = entry
    sd["state"] = state
    opt.load_state_dict(sd)


def _batch(samples: Samples, idx, vocab: WordVocab, cfg: TrainConfig) -> dict:
    b = {"words": vocab.encode([samples.instructions[i] for i in idx], cfg.max_words),
         "state": samples.states[idx]}
    if samples.images is not None:
        b["image"] = samples.images[idx]
    return b


def _encode_by_dataset(codec, samples: Samples, cfg: TrainConfig):
    """Tokens and loss weights of every sample, each encoded with its own dataset's statistics."""
    tokens = np.zeros((len(samples), codec.tokens_per_chunk), np.int64)
    weights = np.zeros((len(samples), codec.tokens_per_chunk), np.float32)
    for name, idx in samples.by_dataset().items():
        tokens[idx] = codec.encode(samples.chunks[idx], dataset=name)
        weights[idx] = codec.loss_weights(samples.chunks[idx], cfg.tau, cfg.w_min, dataset=name)
    return tokens, weights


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
    from dsd_bench.baselines.vla import build_model, weighted_token_loss
    from dsd_bench.codecs import codec_from_json, make_codec

    out = Path(out)
    trainer_path = out / TRAINER_FILE
    resume = None
    if trainer_path.exists():
        resume = json.loads(trainer_path.read_text())
        if resume.get("config") != cfg.to_dict():
            diff = sorted(k for k, v in cfg.to_dict().items() if resume.get("config", {}).get(k) != v)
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
        codec = make_codec(cfg.codec, chunk_len=cfg.chunk_len).fit(
            {name: train_set.chunks[idx] for name, idx in groups.items()},
            scale_factors={k: v for k, v in (scale_factors or {}).items() if k in groups})
    draw_p = _draw_probabilities(groups, len(train_set), dataset_weights)
    tokens, weights = (torch.as_tensor(x) for x in _encode_by_dataset(codec, train_set, cfg))
    val_tokens, val_weights = (torch.as_tensor(x) for x in _encode_by_dataset(codec, val_set, cfg))
    vocab = WordVocab.build(sorted(set(samples.instructions)))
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
    step = 0
    if resume:
        from safetensors.torch import load_file

        model.load_state_dict(load_file(str(out / MODEL_FILE)))
        tstate = load_file(str(out / STATE_FILE))
        _load_optimizer(opt, params, {k: v for k, v in tstate.items() if k.startswith("optim.")})
        torch.set_rng_state(tstate["torch_rng"])
        rng.bit_generator.state = resume["numpy_rng"]
        step = int(resume["step"])
        log(f"{out}: resuming at step {step}/{cfg.steps}")

    config_doc = {"format": CHECKPOINT_FORMAT, "version": 1, "train": cfg.to_dict(), "model": mcfg.to_dict(),
                  "codec": codec.name, "n_positions": codec.tokens_per_chunk, "vocab_size": codec.vocab_size,
                  "state_dim": int(train_set.states.shape[1]), "instruction_vocab": vocab.words,
                  "horizon": cfg.horizon, "dataset": target, "datasets": list(groups),
                  "state_keys": list(state_keys), "n_train_samples": len(train_set),
                  "n_val_samples": len(val_set), "val_episodes": sorted(int(e) for e in val_eps)}

    def evaluate() -> dict:
        model.eval()
        losses, correct, total = [], 0, 0
        with torch.no_grad():
            for i in range(0, len(val_set), 256):
                idx = np.arange(i, min(i + 256, len(val_set)))
                logits = model(model.prepare(_batch(val_set, idx, vocab, cfg), device))
                t, w = val_tokens[idx].to(device), val_weights[idx].to(device)
                losses.append(float(weighted_token_loss(logits, t, w)) * len(idx))
                correct += int((logits.argmax(-1) == t).sum())
                total += t.numel()
        model.train()
        return {"val_loss": sum(losses) / len(val_set), "val_token_acc": correct / total}

    def save(finished: bool, metrics: dict) -> dict:
        write_checkpoint(out, model, codec, config_doc, stats_dict, step)
        _save_tensors(out / STATE_FILE, {**_optimizer_tensors(opt, params), "torch_rng": torch.get_rng_state()},
                      {"step": str(step)})
        state = {"step": step, "finished": finished, "config": cfg.to_dict(), "numpy_rng": rng.bit_generator.state,
                 "metrics": metrics, "train_seconds": elapsed}
        _write_json(trainer_path, state)  # last: a save is complete once this names its step
        return state

    model.train()
    elapsed = float(resume.get("train_seconds", 0.0)) if resume else 0.0
    t0 = time.perf_counter()
    metrics: dict = dict(resume.get("metrics", {})) if resume else {}
    state = None
    bar = tqdm(total=cfg.steps, initial=step, desc=f"train {cfg.codec}", unit="step", disable=not progress)
    try:
        while step < cfg.steps:
            for g in opt.param_groups:
                g["lr"] = _lr_at(cfg, step)
            idx = (rng.integers(0, len(train_set), cfg.batch_size) if draw_p is None
                   else rng.choice(len(train_set), cfg.batch_size, p=draw_p))
            logits = model(model.prepare(_batch(train_set, idx, vocab, cfg), device))
            loss = weighted_token_loss(logits, tokens[idx].to(device), weights[idx].to(device))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            opt.step()
            step += 1
            loss_value = float(loss.detach())
            metrics["train_loss"] = loss_value
            bar.update(1)
            bar.set_postfix(loss=f"{loss_value:.3f}")
            last = step == cfg.steps
            if step % cfg.val_every == 0 or last:
                metrics.update(evaluate())
                metrics["step"] = step
                out.mkdir(parents=True, exist_ok=True)
                with open(out / METRICS_FILE, "a") as f:
                    f.write(json.dumps({**metrics, "lr": _lr_at(cfg, step - 1)}) + "\n")
                bar.set_postfix(loss=f"{loss_value:.3f}", val=f"{metrics['val_loss']:.3f}")
            if step % cfg.save_every == 0 or last or step == stop_after:
                elapsed_now = elapsed + time.perf_counter() - t0
                elapsed, t0 = elapsed_now, time.perf_counter()
                state = save(last, metrics)
            if step == stop_after:
                break
    finally:
        bar.close()
    return state
