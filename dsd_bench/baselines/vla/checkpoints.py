"""Writing the reference VLA's checkpoint directory and its resumable trainer state (reading: :mod:`~dsd_bench.baselines.vla.policy`).

**Checkpoint directory** (``out``)::

    model.safetensors          weights (read by load_checkpoint_policy)
    config.json                format, training + model config, instruction vocabulary, shapes
    codec.json                 the fitted codec (statistics + tokenizer)
    dataset_statistics.json    the demos' action / proprio statistics
    training_state.safetensors optimizer moments + torch RNG state (resume only)
    trainer_state.json         step, numpy RNG state, finished flag (resume only)
    metrics.jsonl              one line per validation (held-out loss, token accuracy per channel group)
    loss_curve.csv, .png       the validations as a table and a plot (written when training finishes)

Every file is written atomically (a temporary file, then ``os.replace``), so an
interrupted save never leaves a half-written file under its real name.
``config.json`` records the SHA-256 of the other checkpoint files under ``"sha256"``
(``{"model.safetensors": hex, "codec.json": hex, "dataset_statistics.json": hex}``),
written last, and of its own content (``"config.json"``:
:func:`~dsd_bench.baselines.vla.policy.config_sha256`, the canonical JSON without that
entry, since a file cannot hold the hash of its own bytes); loading verifies them
(:func:`~dsd_bench.baselines.vla.policy.verify_checksums`). :func:`record_checksums` computes that
entry; SB3 checkpoints (:mod:`~dsd_bench.baselines.rl.policy`) use it too. ``config.json``
also records ``"environment"`` (:func:`~dsd_bench.provenance.environment`: the versions,
platform, CPU and BLAS that wrote the checkpoint).

>>> import tempfile, json
>>> from pathlib import Path
>>> d = Path(tempfile.mkdtemp())
>>> write_json(d / "x.json", {"a": 1}); json.loads((d / "x.json").read_text())
{'a': 1}
"""

from __future__ import annotations

import json
from pathlib import Path

from dsd_bench._io import write_atomic, write_json_atomic
from dsd_bench.baselines.vla.policy import (CHECKPOINT_FORMAT, CHECKSUMS_KEY, CODEC_FILE, CONFIG_FILE, MODEL_FILE,
                                     STATS_FILE, config_sha256, require_torch, sha256_file)
from dsd_bench.provenance import environment

__all__ = ["STATE_FILE", "TRAINER_FILE", "METRICS_FILE", "write_checkpoint", "write_json", "record_checksums",
           "save_tensors", "optimizer_tensors", "load_optimizer", "read_metrics", "truncate_metrics",
           "write_loss_curves"]

STATE_FILE, TRAINER_FILE, METRICS_FILE = "training_state.safetensors", "trainer_state.json", "metrics.jsonl"


def write_json(path: Path, obj) -> None:
    write_json_atomic(path, obj, indent=1)


def record_checksums(out, doc: dict, names) -> dict:
    """``doc`` (a checkpoint's ``config.json`` content, as it will read back) with ``"sha256"``: the SHA-256 of
    each file ``names`` in ``out`` and of its own content (:func:`~dsd_bench.baselines.vla.policy.config_sha256`).

    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp()); _ = (d / "w.bin").write_bytes(b"w")
    >>> sorted(record_checksums(d, {"format": "f"}, ["w.bin"])["sha256"])
    ['config.json', 'w.bin']
    """
    out = Path(out)
    doc = json.loads(json.dumps({k: v for k, v in doc.items() if k != CHECKSUMS_KEY}))
    doc[CHECKSUMS_KEY] = {name: sha256_file(out / name) for name in names}
    doc[CHECKSUMS_KEY][CONFIG_FILE] = config_sha256(doc)
    return doc


def save_tensors(path: Path, tensors: dict, metadata: dict | None = None) -> None:
    from safetensors.torch import save_file

    write_atomic(path, lambda p: save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(p),
                                      metadata=metadata))


def write_checkpoint(out, model, codec, config_doc: dict, stats: dict, step: int = 0, weights: dict | None = None
                     ) -> Path:
    """Write the four files :func:`~dsd_bench.baselines.vla.policy.read_checkpoint` reads (each atomically), with
    ``config.json`` (last) recording their SHA-256; ``weights`` (default: the model's current state dict) are
    the ones saved."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    save_tensors(out / MODEL_FILE, model.state_dict() if weights is None else weights,
                 {"format": CHECKPOINT_FORMAT, "step": str(step)})
    write_atomic(out / CODEC_FILE, lambda p: codec.to_json(p))
    write_json(out / STATS_FILE, stats)
    doc = record_checksums(out, {**config_doc, "environment": environment()}, (MODEL_FILE, CODEC_FILE, STATS_FILE))
    write_json(out / CONFIG_FILE, doc)
    return out


def optimizer_tensors(opt, params) -> dict:
    out = {}
    for i, p in enumerate(params):
        for k, v in opt.state.get(p, {}).items():
            out[f"optim.{i}.{k}"] = v if hasattr(v, "detach") else require_torch().tensor(v)
    return out


def load_optimizer(opt, params, tensors: dict) -> None:
    sd = opt.state_dict()
    state = {}
    for i, _ in enumerate(params):
        entry = {k.split(".", 2)[2]: v for k, v in tensors.items() if k.startswith(f"optim.{i}.")}
        if entry:
            state[i] = entry
    sd["state"] = state
    opt.load_state_dict(sd)


def read_metrics(path) -> list[dict]:
    """The validation rows of ``metrics.jsonl`` (empty when there is none)."""
    path = Path(path)
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def truncate_metrics(path, step: int) -> None:
    """Drop the rows after ``step`` (a resume replays the validations after its last save)."""
    rows = [r for r in read_metrics(path) if r.get("step", 0) <= step]
    if Path(path).exists():
        write_atomic(Path(path), lambda p: p.write_text("".join(json.dumps(r) + "\n" for r in rows)))


CURVE_COLUMNS = ("step", "lr", "train_loss", "val_loss", "val_token_acc")


def write_loss_curves(out) -> tuple[Path, Path] | None:
    """``loss_curve.csv`` (one row per validation; per-group accuracies as ``acc_<group>``) and
    ``loss_curve.png`` (train and held-out loss against step) from ``out/metrics.jsonl``."""
    out = Path(out)
    rows = read_metrics(out / METRICS_FILE)
    if not rows:
        return None
    groups = list(dict.fromkeys(g for r in rows for g in r.get("val_token_acc_by_group", {})))
    header = list(CURVE_COLUMNS) + [f"acc_{g}" for g in groups]
    lines = [",".join(header)]
    for r in rows:
        acc = r.get("val_token_acc_by_group", {})
        lines.append(",".join(str(r.get(c, "")) for c in CURVE_COLUMNS) + "".join(f",{acc.get(g, '')}"
                                                                                 for g in groups))
    csv_path, png_path = out / "loss_curve.csv", out / "loss_curve.png"
    write_atomic(csv_path, lambda p: p.write_text("\n".join(lines) + "\n"))
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 3.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    steps = [r["step"] for r in rows]
    for key, label in (("train_loss", "train (interval mean)"), ("val_loss", "held-out")):
        ax.plot(steps, [r.get(key, float("nan")) for r in rows], marker=".", label=label)
    ax.set(xlabel="step", ylabel="weighted token loss", title=out.name)
    ax.legend()
    fig.tight_layout()
    write_atomic(png_path, lambda p: fig.savefig(p, dpi=100, format="png"))
    return csv_path, png_path
