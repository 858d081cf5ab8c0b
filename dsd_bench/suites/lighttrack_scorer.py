"""The LightTrack suite's scorer: DTW and Score of an episode's image-plane path against the scripted demos' mean
path, and the cache its reference lives in.

>>> scorer = LightTrackScorer(n_speeds=2, reps=1)
>>> scorer.shape, sorted(scorer._key)
('triangle', ['code', 'n_speeds', 'reps', 'seed', 'shape', 'version'])
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

__all__ = ["LightTrackScorer", "REFERENCE_SOURCES", "cache_dir"]


def cache_dir() -> Path:
    """Where generated reference data is cached: ``$DSD_BENCH_CACHE`` or ``~/.cache/dsd-bench``."""
    return Path(os.environ.get("DSD_BENCH_CACHE", Path.home() / ".cache" / "dsd-bench"))


#: the package's folders and modules whose code makes the LightTrack reference (its cache key)
REFERENCE_SOURCES = ("actions", "envs", "experts", "demos", "metrics", "_exact.py")


class LightTrackScorer:
    """DTW and Score of an executed image-plane path against the demos' mean path, in full and for the first lap.

    The reference and ``d_demo`` come from 50 scripted demos (5 speeds x 10
    repetitions, seed 0), generated once and cached in :func:`cache_dir` (keyed by the source
    of the code that makes them, :data:`REFERENCE_SOURCES`), with the
    reference's lap length in pixels (:attr:`lap_length_px`: the reference path's
    arc length, which is in units of the demos' bounding-box span, times the demos'
    mean span in pixels) and the demos' :attr:`pixels_per_metre`.

    The *first lap* of an episode (:func:`~dsd_bench.metrics.path.first_lap`) is its
    image-plane path cut at the marker's first return to the start by the paper's
    rule (the env's ``termination="paper"`` test: within ``return_radius`` of the
    start, below it, after having been ``leave_distance`` away; radii converted to
    pixels with the episode's ``pixels_per_metre``), or at one reference lap of arc
    length, whichever comes first; ``first_lap_dtw`` is its
    :func:`~dsd_bench.metrics.path.path_distance` to the same reference.
    """

    _CACHE_KEYS = ("reference", "d_demo", "lap_length_px", "pixels_per_metre")

    def __init__(self, shape: str = "triangle", n_speeds: int = 5, reps: int = 10, seed: int = 0):
        from dsd_bench import __version__
        from dsd_bench.provenance import source_fingerprint

        self.shape = shape
        # the cache is keyed by the code that generates the reference, not only the version: a cache written by
        # an earlier checkout of the same version (another controller, another demo grid) is never read
        self._key = dict(shape=shape, n_speeds=n_speeds, reps=reps, seed=seed, version=__version__,
                         code=source_fingerprint(*REFERENCE_SOURCES))
        self._reference = None
        self._d_demo = self._lap_length_px = self._pixels_per_metre = None

    def _load(self) -> None:
        from dsd_bench._io import write_json_atomic
        from dsd_bench.metrics.path import demo_distance, reference_path

        k = self._key
        path = cache_dir() / (f"lighttrack-reference-{k['shape']}-{k['n_speeds']}x{k['reps']}-s{k['seed']}-v{k['version']}"
                              f"-{k['code']}.json")
        data = json.loads(path.read_text()) if path.exists() else {}
        if not all(key in data for key in self._CACHE_KEYS):  # absent, or written before the lap length was kept
            import gymnasium as gym

            from dsd_bench.demos.lighttrack import generate_demos

            env = gym.make("DSD/LightTrack-v0", shape=k["shape"], obs_mode="state")  # as generate_demos makes it
            try:
                demos = generate_demos(k["shape"], k["n_speeds"], k["reps"], k["seed"], progress=False, env=env)
                ppm = env.unwrapped.pixels_per_metre
            finally:
                env.close()
            pixels = [d.marker_pixel for d in demos]
            reference = reference_path(pixels)
            span = float(np.mean([np.ptp(p, axis=0).max() for p in pixels]))
            lap = float(np.sqrt((np.diff(reference, axis=0) ** 2).sum(axis=1)).sum()) * span
            data = {**k, "reference": reference.tolist(), "d_demo": float(demo_distance(pixels)),
                    "demo_success": float(np.mean([d.success for d in demos])), "lap_length_px": lap,
                    "pixels_per_metre": float(ppm)}
            write_json_atomic(path, data)
        self._reference = np.asarray(data["reference"])
        self._d_demo = float(data["d_demo"])
        self._lap_length_px = float(data["lap_length_px"])
        self._pixels_per_metre = float(data["pixels_per_metre"])

    @property
    def reference(self) -> np.ndarray:
        """The demos' mean path, normalized (``(256, 2)``); generated and cached on first use, as the others."""
        if self._reference is None:
            self._load()
        return self._reference

    @property
    def d_demo(self) -> float:
        """The demos' own spread ``d_demo`` (:func:`~dsd_bench.metrics.path.demo_distance`)."""
        self.reference
        return self._d_demo

    @property
    def lap_length_px(self) -> float:
        """One reference lap of arc length in pixels of the demos' images (128 x 128)."""
        self.reference
        return self._lap_length_px

    @property
    def pixels_per_metre(self) -> float:
        """The demos' image scale (``LightTrackEnv.pixels_per_metre`` at 128 x 128)."""
        self.reference
        return self._pixels_per_metre

    def first_lap(self, info: dict) -> np.ndarray:
        """The first lap of the episode whose final step's ``info`` this is, in its image's pixels."""
        from dsd_bench.metrics.path import first_lap

        ppm = float(info.get("pixels_per_metre", self.pixels_per_metre))
        return first_lap(np.asarray(info["marker_path_pixels"], float),
                         start_radius=float(info.get("return_radius", 0.025)) * ppm,
                         lap_length=self.lap_length_px * ppm / self.pixels_per_metre,
                         leave_radius=float(info.get("leave_distance", 0.10)) * ppm,
                         down=(0.0, 1.0))  # image rows grow downwards: "below the start" is v > v_start

    def _distance(self, pixels) -> float | None:
        from dsd_bench.metrics.path import path_distance

        try:
            d = float(path_distance(pixels, self.reference))
        except ValueError:  # a path with < 2 distinct points (the arm never moved) has no shape
            return None
        return d if np.isfinite(d) else None

    def __call__(self, info: dict) -> dict:
        """``{"dtw", "score", "first_lap_dtw", "first_lap_score", "termination_rule", "path"}`` from the final
        step's ``info`` (``marker_path_pixels``; ``pixels_per_metre``, ``return_radius``, ``leave_distance`` and
        ``termination_rule`` as the env reports them, defaults where absent). A DTW that is undefined (a path
        without two distinct points) is ``None`` and scores 0."""
        from dsd_bench.metrics.path import score

        pixels = np.asarray(info["marker_path_pixels"], float)
        d = self._distance(pixels)
        d_lap = self._distance(self.first_lap(info))
        return {"dtw": d, "score": 0.0 if d is None else float(score(d, self.d_demo)),
                "first_lap_dtw": d_lap, "first_lap_score": 0.0 if d_lap is None else float(score(d_lap, self.d_demo)),
                "termination_rule": info.get("termination_rule"), "path": np.round(pixels, 3).tolist()}
