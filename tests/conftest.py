import os
import shutil
from pathlib import Path

import pytest

REPO_BOARD = Path(__file__).resolve().parents[1] / "leaderboard"

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache(tmp_path_factory):
    """Generated reference data (LightTrack demo means) goes to a per-session directory, not ~/.cache."""
    old = os.environ.get("DSD_BENCH_CACHE")
    os.environ["DSD_BENCH_CACHE"] = str(tmp_path_factory.mktemp("dsd-bench-cache"))
    yield
    if old is None:
        os.environ.pop("DSD_BENCH_CACHE", None)
    else:
        os.environ["DSD_BENCH_CACHE"] = old


@pytest.fixture
def board(tmp_path):
    """An empty leaderboard directory with the repository's schema (for submission tests)."""
    d = tmp_path / "leaderboard"
    (d / "submissions").mkdir(parents=True)
    shutil.copy(REPO_BOARD / "schema.json", d / "schema.json")
    return d


@pytest.fixture(scope="session")
def robustness_smoke(tmp_path_factory):
    """A toy robustness study, end to end: ``(study document, root, its config)``; the study folder is
    ``root / "out"``, its toy LIBERO-style checkpoints ``root / "libero"`` (tests/studies, tests/leaderboard)."""
    pytest.importorskip("torch")
    from dsd_bench.studies.libero import LiberoStudyConfig, run_libero_study
    from dsd_bench.studies.robustness import RobustnessStudyConfig, run_robustness_study

    root = tmp_path_factory.mktemp("robust")
    libero = LiberoStudyConfig(suites=["goal"], codecs=["BIN", "DSD-BIN"], decodings=["argmax"], demos_per_task=2,
                               states=1, tasks=[7], jobs=1, env_overrides={"max_steps": 4},
                               train_overrides=dict(steps=4, batch_size=16, val_every=2, save_every=2, d_model=16,
                                                    chunk_len=8, horizon=4))
    run_libero_study(libero, root / "libero", progress=False, log=lambda *a: None)
    config = RobustnessStudyConfig(suites=["goal"], codecs=["BIN", "DSD-BIN"], decodings=["argmax"],
                                   axes=["layout", "action-noise"], levels=[1], states=2, tasks=[7], jobs=1,
                                   state_clips=["none", "range"],
                                   checkpoints=str(root / "libero"), env_overrides={"max_steps": 12})
    doc = run_robustness_study(config, root / "out", progress=False, log=lambda *a: None, n_boot=100)
    return doc, root, config
