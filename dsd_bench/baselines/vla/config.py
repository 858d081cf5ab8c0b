"""The training configuration of the reference VLA policy (``dsd-bench train``), and its presets.

Each field's docstring is its ``--help`` (CleanRL style, read by :func:`field_docs`).

>>> TrainConfig.preset("small").steps
1200
>>> field_docs(TrainConfig)["horizon"]
'actions of each predicted chunk executed before re-planning at evaluation (1..chunk_len)'
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from dsd_bench._config_docs import field_docs  # re-exported: it lives in a base module now
from dsd_bench.baselines.vla.model import OBS_MODES, ModelConfig
from dsd_bench.errors import OutOfRangeError, UnknownNameError

__all__ = ["TrainConfig", "PRESETS", "LOSS_KERNELS", "field_docs"]


@dataclass
class TrainConfig:
    """Training and model settings of ``dsd-bench train`` (each field's docstring is its ``--help``)."""

    codec: str = "DSD-BIN"
    """action codec: BIN, DSD-BIN, BEAST, DSD-BEAST, FAST, DSD-FAST, FSQ, DSD-FSQ, VQ or DSD-VQ"""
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
    loss_kernel: str = "fused"
    """how the head and the weighted cross-entropy are computed: fused (block by block, the gradient folded in
    the forward pass, zero-weight positions skipped: several times faster on a CPU) or reference (torch's own
    ops, as before protocol v2); the same loss to float rounding"""
    pad: str = "mask"
    """chunk padding past a demo's end: mask (no loss on padded steps), last (repeat the last action) or zero
    (zero motion, the behaviour before protocol v2)"""
    n_ctrl: int = 0
    """BEAST codecs (BEAST, DSD-BEAST): B-spline control points per chunk (0: the codec's default, min(10,
    chunk_len)); recorded in the codec JSON"""
    degree: int = -1
    """BEAST codecs: B-spline degree (-1: the codec's default, min(4, n_ctrl - 1)); a lower degree makes each
    control point shape fewer steps and overshoot less, so one token moves the executed steps less"""
    tau: float = 0.005
    """scale threshold (fraction of the full scale range) below which direction tokens get w_min"""
    w_min: float = 0.1
    """loss weight of direction tokens at scales below tau"""
    val_fraction: float = 0.1
    """fraction of demos held out for validation, split by demo with seed (0: validate on training samples)"""
    patience: int = 0
    """early stopping: validations without a better held-out loss before training stops (0: off); the
    checkpoint's weights are those of the best validation"""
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
    """instruction encoder (dsd_bench.baselines.vla.model.INSTRUCTION_ENCODERS)"""
    trunk: str = "transformer"
    """network trunk: transformer (bidirectional self-attention over inputs and action positions) or mlp
    (pooled context + per-position residual MLP: the fast CPU variant)"""
    threads: int = 0
    """torch CPU threads (0: torch's default)"""
    device: str = "cpu"
    """torch device (cpu, cuda, or auto: cuda when available, else cpu)"""

    def __post_init__(self):
        from dsd_bench.baselines.vla.samples import PAD_MODES
        from dsd_bench.codecs import CODEC_NAMES, is_codec_name

        self.cnn_channels = tuple(int(c) for c in self.cnn_channels)
        if not is_codec_name(self.codec):
            raise UnknownNameError(f"codec: expected one of {CODEC_NAMES}, optionally with raw bounds "
                                   f"(e.g. BIN[minmax]), received {self.codec!r}")
        if self.pad not in PAD_MODES:
            raise UnknownNameError(f"pad: expected one of {list(PAD_MODES)}, received {self.pad!r}")
        if self.loss_kernel not in LOSS_KERNELS:
            raise UnknownNameError(f"loss_kernel: expected one of {list(LOSS_KERNELS)}, received "
                                   f"{self.loss_kernel!r}")
        if int(self.n_ctrl) < 0 or int(self.degree) < -1:
            raise OutOfRangeError(f"n_ctrl, degree: expected n_ctrl >= 0 (0: the codec's default) and degree >= -1 "
                                  f"(-1: the codec's default), received {self.n_ctrl!r} and {self.degree!r}")
        if int(self.patience) < 0:
            raise OutOfRangeError(f"patience: expected an integer >= 0, received {self.patience!r}")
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

    def codec_options(self) -> dict:
        """The :func:`~dsd_bench.codecs.make_codec` options of :attr:`n_ctrl` and :attr:`degree` that are set
        (none by default).

        >>> TrainConfig(codec="BEAST", degree=2).codec_options(), TrainConfig().codec_options()
        ({'degree': 2}, {})
        """
        return {k: int(v) for k, v in (("n_ctrl", self.n_ctrl), ("degree", self.degree))
                if v != {"n_ctrl": 0, "degree": -1}[k]}

    def model_config(self) -> ModelConfig:
        return ModelConfig(obs=self.obs, image_size=self.image_size, cnn_channels=self.cnn_channels,
                           d_model=self.d_model, n_layers=self.n_layers, n_heads=self.n_heads, ff_mult=self.ff_mult,
                           dropout=self.dropout, instruction_encoder=self.instruction_encoder,
                           max_words=self.max_words, trunk=self.trunk)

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


LOSS_KERNELS = ("fused", "reference")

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

