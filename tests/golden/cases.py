"""The golden runs: seeded runs whose records are committed, so that a refactor of the harness, the suites or the
codecs is checked bit for bit against what the code played before it (``tests/test_golden.py``).

Regenerate (only when a change is *meant* to move records; say so in the commit and re-derive what depends on
them): ``MUJOCO_GL=egl python tests/golden/cases.py``. The two tiny reference-VLA checkpoints under
``tests/golden/checkpoints/`` are trained once by ``python tests/golden/cases.py --train`` and committed (a few
KB each), so that the golden records never depend on torch's training arithmetic on another CPU.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CHECKPOINTS = HERE / "checkpoints"
RECORDS = HERE / "records"
#: fields left out of the comparison: the wall time, and for checkpoint policies the policy's path and the
#: settings hash that covers it (both name the checkout's location, which differs between clones)
VOLATILE = ("wall_time_s",)
PATH_BOUND = ("policy", "settings_hash")


def _checkpoint_cases():
    for codec in ("BIN", "DSD-BIN"):
        for decode in ("argmax", "median"):
            yield f"vla-{codec.lower()}-{decode}", dict(
                suite="lighttrack", policy=str(CHECKPOINTS / codec.lower()), episodes=2, decode=decode,
                env_options={"max_steps": 60})


#: name -> the fields of its :class:`~dsd_bench.harness.config.RunConfig`
CASES = {
    "lighttrack-scripted": dict(suite="lighttrack", policy="scripted", episodes=2, seed=3),
    "libero-spatial-scripted": dict(suite="libero-spatial", policy="scripted", episodes=1, tasks=(0, 5)),
    "bridge-random": dict(suite="bridge", policy="random", episodes=1, tasks=(1,), env_options={"max_steps": 20}),
    **dict(_checkpoint_cases()),
}


def play(name: str, out: Path) -> list[dict]:
    """Run case ``name`` into ``out`` and return its records in episode order, volatile fields left out."""
    from dsd_bench.harness.config import RunConfig
    from dsd_bench.harness.runner import run

    run(RunConfig(**CASES[name]), out, execution=quiet())
    return comparable(out / "episodes.jsonl", name)


def quiet():
    """The :class:`~dsd_bench.harness.config.Execution` of the golden runs: one worker, no progress, no notices."""
    from dsd_bench.harness.config import Execution

    return Execution(progress=False, log=lambda *a: None)


def comparable(path: Path, name: str) -> list[dict]:
    from dsd_bench.harness.records import episode_key, read_records

    drop = VOLATILE + (PATH_BOUND if name.startswith("vla-") else ())
    return [{k: v for k, v in r.items() if k not in drop} for r in sorted(read_records(path), key=episode_key)]


def train_checkpoints() -> None:
    """Train the two tiny state-only LightTrack checkpoints (chunks of 4, 2 executed per call) on 3 synthetic demos."""
    import numpy as np

    from dsd_bench.baselines.vla import config as C
    from dsd_bench.baselines.vla import samples as S
    from dsd_bench.baselines.vla import train as T

    instruction = "trace the triangle with the light and return to the start"
    rng = np.random.default_rng(0)
    eps = []
    for e in range(3):
        a = np.zeros((10, 7))
        a[:, :3] = 0.005 * (1 + e) * np.array([0.0, np.cos(e), -np.sin(e)])
        a[:, 6] = -1.0
        st = np.zeros((11, 7), np.float32)
        st[:, :3] = np.concatenate([np.zeros((1, 3)), np.cumsum(a[:, :3], 0)]) + [0.45, 0.0, 0.45]
        eps.append((a + rng.normal(0, 1e-4, a.shape), st, instruction, None))
    for codec in ("BIN", "DSD-BIN"):
        cfg = C.TrainConfig(codec=codec, chunk_len=4, horizon=2, obs="state", d_model=16, n_layers=1, n_heads=2,
                            ff_mult=2, batch_size=8, steps=6, warmup_steps=2, val_every=3, save_every=6,
                            val_samples=16, threads=1)
        T.train(cfg, CHECKPOINTS / codec.lower(), demos=(S.samples_from_episodes(eps, 4, need_images=False), None),
                progress=False, log=lambda *a: None)


def regenerate() -> None:
    import tempfile

    RECORDS.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name in CASES:
            records = play(name, Path(tmp) / name)
            (RECORDS / f"{name}.jsonl").write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in records))
            print(f"{name}: {len(records)} records")


if __name__ == "__main__":
    if "--train" in sys.argv[1:]:
        train_checkpoints()
    regenerate()
