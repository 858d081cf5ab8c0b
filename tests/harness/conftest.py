"""Fixtures shared by the harness tests."""

import pytest


@pytest.fixture
def backends(monkeypatch):
    """The :class:`~dsd_bench.harness.ray_backend.RayBackend` objects the runs made, kept for inspection after the
    run."""
    from dsd_bench.harness import ray_backend

    made, close = [], ray_backend.RayBackend.close

    def keep(self, terminate=False):
        made.append(self)
        close(self, terminate)

    monkeypatch.setattr(ray_backend.RayBackend, "close", keep)
    return made
