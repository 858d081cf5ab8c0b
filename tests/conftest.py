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
