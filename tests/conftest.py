import os

import pytest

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
