"""Scripted speed-varied demonstrations for ``DSD/LightTrack-v0``, written as a Minari dataset.

For each of ``n_speeds`` speeds (``numpy.linspace`` over :data:`SPEED_RANGE`, 5 to 15
mm per 20-Hz step: a 3x span) and each of ``reps`` repetitions, a closed-loop
:class:`~dsd_bench.experts.tracker.PathTracer` with an
:class:`~dsd_bench.experts.tracker.OperatorStyle` traces the shape until the env ends
the episode (the marker returns to its start from below). Repetition ``k`` of speed
``i`` draws its env seed and its style from ``SeedSequence(seed).spawn`` - the same
``seed`` gives the same dataset.

**Speed profile** (``profile``, ``dsd-bench demos --profile``; a recorded option):
``"constant"`` (the default) traces at the level's speed throughout (up to the
operator's jitter and wobble); ``"corners"`` slows into every vertex and speeds up
after it, like a human operator (:data:`~dsd_bench.experts.tracker.PROFILES`, see
:mod:`dsd_bench.experts.tracker`: 0.3 of the speed at a vertex, full speed 4 cm
away, both varied +-20 % per demo). A ``"corners"`` demo shares every other draw
with the ``"constant"`` demo of the same seed. The profile is recorded in
``generation.json``, in the statistics block (``"generation"``), in the Minari
description and in each :class:`Demo` (``profile``); the default dataset id of a
non-constant profile names it (``lighttrack-triangle-corners-v0``).

**What a dataset stores** (Minari HDF5, ``<out>/<dataset_id>/``):

* ``observations``: ``state`` (float32 ``(T + 1, 7)``: tcp position, RPY, finger
  opening) and ``instruction`` (text), exactly; with ``image_size`` also ``image``
  (uint8 ``(T + 1, s, s, 3)``, ``s >= 32``: Minari 0.5 decodes no smaller images) -
  Minari's HDF5 storage **JPEG-encodes** uint8 images, so stored images are lossy (a
  few grey levels); the state is lossless;
* ``actions``: the raw 7-D delta-EEF actions (float64 ``(T, 7)``) as commanded, on the
  1e-9 grid of :mod:`dsd_bench.demos.content` (``action_grid`` in ``generation.json``);
* ``rewards``, ``terminations``, ``truncations``;
* ``infos``: ``marker_pos`` ``(T + 1, 3)`` (world, m), ``marker_pixel``
  ``(T + 1, 2)`` (``front`` camera ``(u, v)`` at the env's 128 x 128 default, or at
  ``image_size``), ``speed`` (m/step) and ``repetition`` per step;
* ``dataset_statistics.json`` beside Minari's files: the actions' statistics
  (:class:`~dsd_bench.actions.DatasetStatistics`, OpenVLA schema plus DSD scales),
  with the state as ``proprio``, and the generation settings (profile included) under
  ``"generation"`` (a key :class:`~dsd_bench.actions.DatasetStatistics` ignores; it
  travels into a trained checkpoint's copy of the file), and the dataset's content hash
  under ``"content"`` (:func:`~dsd_bench.demos.content.record_content`).

Writing is atomic: everything goes to a temporary directory under ``out`` that is
renamed into place at the end, so an interrupted run leaves no half-written dataset
(and a rerun that finds the finished dataset returns it without regenerating).

>>> import tempfile, minari
>>> with tempfile.TemporaryDirectory() as out:
...     path = generate_lighttrack_dataset(out, n_speeds=2, reps=1, max_steps=6, progress=False)
...     ds = load_lighttrack_dataset(path)
...     demos = load_demos(path)
...     (ds.total_episodes, ds.total_steps, path.name)
(2, 12, 'lighttrack-triangle-v0')
>>> [(d.profile, len(d.actions), d.seed > 0) for d in demos]
[('constant', 6, True), ('constant', 6, True)]
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsd_bench._threads import one_blas_thread
from dsd_bench.demos.content import ACTION_GRID, quantize_action, record_content
from dsd_bench.experts.tracker import PROFILES, OperatorStyle, PathTracer
from dsd_bench.envs.core.options import check_choice, check_int
from dsd_bench.errors import ArgumentTypeError, DSDBenchError, ShapeError

__all__ = ["SPEED_RANGE", "PROFILES", "Demo", "demo_speeds", "rollout", "generate_demos", "write_minari_dataset",
           "generate_lighttrack_dataset", "load_lighttrack_dataset", "load_demos", "dataset_settings", "dataset_paths",
           "DatasetExistsError"]

#: Slowest and fastest demonstration speed (m per control step, 20 Hz): 0.1 .. 0.3 m/s.
SPEED_RANGE = (0.005, 0.015)
STATISTICS_FILE = "dataset_statistics.json"
_SETTINGS_FILE = "generation.json"


class DatasetExistsError(DSDBenchError, FileExistsError):
    """The dataset directory exists and ``overwrite`` was not asked for."""


@dataclass
class Demo:
    """One scripted episode (arrays over steps; ``T`` actions, ``T + 1`` observations)."""

    actions: np.ndarray
    states: np.ndarray
    marker_pos: np.ndarray
    marker_pixel: np.ndarray
    rewards: np.ndarray
    terminated: bool
    truncated: bool
    speed: float
    repetition: int
    seed: int
    instruction: str
    images: np.ndarray | None = field(default=None, repr=False)
    profile: str = "constant"
    """The speed profile the demo was traced with (:data:`PROFILES`)."""

    @property
    def success(self) -> bool:
        return bool(self.rewards[-1] > 0) if len(self.rewards) else False


def demo_speeds(n_speeds: int, speed_range=SPEED_RANGE) -> np.ndarray:
    """``n_speeds`` speeds evenly spaced over ``speed_range`` (m/step), slowest first.

    >>> demo_speeds(5)
    array([0.005 , 0.0075, 0.01  , 0.0125, 0.015 ])
    """
    check_int(n_speeds, "n_speeds", minimum=1)
    lo, hi = speed_range
    return np.linspace(lo, hi, n_speeds) if n_speeds > 1 else np.array([0.5 * (lo + hi)])


def rollout(env, policy, seed: int | None = None, *, speed: float = float("nan"), repetition: int = 0,
            action_grid: float | None = None) -> Demo:
    """Run ``policy`` (a :class:`PathTracer`-like callable on the state) for one episode of ``env``.

    The demo's ``profile`` is the policy's ``profile`` attribute (``"constant"`` without one).
    ``action_grid``: each action is snapped to it (:func:`~dsd_bench.demos.content.quantize_action`)
    before the env executes it; ``None`` executes it as the policy returns it.
    """
    obs, info = env.reset(seed=seed)
    policy.reset(info["start"])
    states, images, actions, rewards = [obs["state"]], [], [], []
    if "image" in obs:
        images.append(obs["image"])
    terminated = truncated = False
    while not (terminated or truncated):
        a = quantize_action(policy(obs["state"]), action_grid)
        obs, r, terminated, truncated, info = env.step(a)
        actions.append(a)
        rewards.append(r)
        states.append(obs["state"])
        if "image" in obs:
            images.append(obs["image"])
    return Demo(actions=np.asarray(actions), states=np.asarray(states), marker_pos=info["marker_path"],
                marker_pixel=info["marker_path_pixels"], rewards=np.asarray(rewards, float),
                terminated=bool(terminated), truncated=bool(truncated), speed=float(speed),
                repetition=int(repetition), seed=-1 if seed is None else int(seed),
                instruction=obs["instruction"], images=np.asarray(images) if images else None,
                profile=str(getattr(policy, "profile", "constant")))


def _make_env(shape: str, max_steps: int, image_size: int | None):
    import gymnasium as gym

    import dsd_bench  # noqa: F401  (registers the env ids)

    kwargs = dict(shape=shape, max_steps=max_steps)
    if image_size is None:
        kwargs["obs_mode"] = "state"
    else:
        kwargs.update(obs_mode="image", width=image_size, height=image_size)
    return gym.make("DSD/LightTrack-v0", **kwargs)


@one_blas_thread
def generate_demos(shape: str = "triangle", n_speeds: int = 5, reps: int = 10, seed: int = 0, *,
                   max_steps: int = 400, image_size: int | None = None,
                   style: OperatorStyle | None = OperatorStyle(), speed_range=SPEED_RANGE,
                   progress: bool = True, env=None, profile: str | None = None,
                   action_grid: float | None = ACTION_GRID) -> list[Demo]:
    """``n_speeds * reps`` scripted demos, speed-major (all repetitions of the slowest first).

    ``action_grid``: the tracer's actions are snapped to it before they are executed
    (:data:`~dsd_bench.demos.content.ACTION_GRID`, see :mod:`dsd_bench.demos.content`).

    ``profile`` (:data:`PROFILES`) replaces ``style``'s speed profile; ``None`` keeps
    the style's own (``"constant"`` for the default style). A profile other than
    ``"constant"`` needs a style (it is part of the operator's variation).
    """
    import dataclasses

    from tqdm.auto import tqdm

    from dsd_bench.envs.light_track import shape_path

    check_int(reps, "reps", minimum=1)
    check_int(seed, "seed", minimum=0)
    if profile is not None:
        check_choice(profile, "profile", PROFILES)
        if style is None and profile != "constant":
            raise ArgumentTypeError(f"style: profile={profile!r} is part of the operator's variation and needs an "
                                    "OperatorStyle; expected a style, received None")
        style = dataclasses.replace(style, profile=profile) if style is not None else None
    speeds = demo_speeds(n_speeds, speed_range)
    own_env = env is None
    env = _make_env(shape, max_steps, image_size) if own_env else env
    children = np.random.SeedSequence(seed).spawn(len(speeds) * reps)
    offsets = shape_path(shape, np.zeros(3))
    demos = []
    try:
        with tqdm(total=len(children), desc=f"lighttrack {shape} demos", unit="demo", disable=not progress) as bar:
            for i, speed in enumerate(speeds):
                for k in range(reps):
                    ss = children[i * reps + k]
                    env_seed = int(ss.generate_state(1)[0])
                    rng = np.random.default_rng(ss.spawn(1)[0])
                    tracer = PathTracer(offsets, float(speed), style=style, rng=rng if style else None)
                    demos.append(rollout(env, tracer, env_seed, speed=float(speed), repetition=k, action_grid=action_grid))
                    bar.update(1)
    finally:
        if own_env:
            env.close()
    return demos


@contextlib.contextmanager
def _minari_root(path: Path):
    """Point Minari's ``MINARI_DATASETS_PATH`` at ``path`` (made absolute: Minari joins a relative one to
    itself) for the duration, then restore it."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(path).resolve())
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _episode_buffer(i: int, demo: Demo):
    from minari.data_collector import EpisodeBuffer

    n_obs = len(demo.states)
    obs = {"state": demo.states, "instruction": [demo.instruction] * n_obs}
    if demo.images is not None:
        obs["image"] = demo.images
    infos = {"marker_pos": demo.marker_pos, "marker_pixel": demo.marker_pixel,
             "speed": np.full(n_obs, demo.speed), "repetition": np.full(n_obs, demo.repetition, np.int64)}
    terms = np.zeros(len(demo.actions), bool)
    truncs = np.zeros(len(demo.actions), bool)
    terms[-1], truncs[-1] = demo.terminated, demo.truncated
    return EpisodeBuffer(id=i, seed=demo.seed, observations=obs, actions=demo.actions,
                         rewards=demo.rewards.tolist(), terminations=terms.tolist(),
                         truncations=truncs.tolist(), infos=infos)


def write_minari_dataset(demos: list[Demo], out, dataset_id: str, env, *, overwrite: bool = False,
                         description: str | None = None, extra_files: dict[str, str] | None = None,
                         statistics_extra: dict | None = None) -> Path:
    """Write ``demos`` as Minari dataset ``dataset_id`` under ``out`` (atomically) plus its statistics.

    ``extra_files`` maps file names to text written beside the statistics;
    ``statistics_extra`` adds keys to the dataset's statistics block (e.g.
    ``{"generation": {...}}``). Returns the dataset directory ``out/dataset_id``.
    """
    import minari

    from dsd_bench.actions import DatasetStatistics

    if not demos:
        raise ShapeError("demos: expected at least one demo, received an empty list")
    out = Path(out)
    final = out / dataset_id
    if final.exists() and not overwrite:
        raise DatasetExistsError(f"{final}: exists; pass overwrite=True (--overwrite) to replace it")
    if statistics_extra is not None and not isinstance(statistics_extra, dict):
        raise ArgumentTypeError("statistics_extra: expected a dict or None, received "
                                f"{type(statistics_extra).__name__}")
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dataset_id.replace('/', '_')}.", dir=out))
    try:
        with _minari_root(tmp), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="`author_email` is set to None", category=UserWarning)
            minari.create_dataset_from_buffers(
                dataset_id=dataset_id, buffer=[_episode_buffer(i, d) for i, d in enumerate(demos)], env=env,
                eval_env=env,
                algorithm_name="dsd_bench.experts.tracker.PathTracer (scripted, speed-varied)",
                author="dsd-bench", code_permalink="https://github.com/dsd-bench/dsd-bench",
                description=description, data_format="hdf5")
        stats = DatasetStatistics.from_actions(np.concatenate([d.actions for d in demos]), name=dataset_id,
                                               num_trajectories=len(demos),
                                               proprio=np.concatenate([d.states for d in demos]))
        from dsd_bench._io import write_json_atomic

        write_json_atomic(tmp / dataset_id / STATISTICS_FILE, {dataset_id: {**stats.to_block(),
                                                                            **(statistics_extra or {})}})
        for name, text in (extra_files or {}).items():
            (tmp / dataset_id / name).write_text(text)
        record_content(tmp / dataset_id, dataset_id)
        if final.exists():
            shutil.rmtree(final)
        final.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp / dataset_id, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def generate_lighttrack_dataset(out, n_speeds: int = 5, reps: int = 10, seed: int = 0, *,
                                shape: str = "triangle", max_steps: int = 400,
                                image_size: int | None = None, dataset_id: str | None = None,
                                overwrite: bool = False, progress: bool = True, profile: str = "constant") -> Path:
    """Generate the scripted demos and write them under ``out``; returns the dataset directory.

    ``profile``: the operator's speed profile (:data:`PROFILES`); the default dataset
    id names a non-constant one (``lighttrack-<shape>-<profile>-v0``). A finished
    dataset with the same id and settings is returned as it is (resuming a run that
    stopped after writing; one written before the profile was a setting counts as
    ``"constant"``); with other settings it needs ``overwrite=True``.
    """
    check_choice(profile, "profile", PROFILES)
    dataset_id = dataset_id or (f"lighttrack-{shape}-v0" if profile == "constant"
                                else f"lighttrack-{shape}-{profile}-v0")
    settings = dict(n_speeds=n_speeds, reps=reps, seed=seed, shape=shape, max_steps=max_steps,
                    image_size=image_size, profile=profile, action_grid=ACTION_GRID)
    final = Path(out) / dataset_id
    settings_file = final / _SETTINGS_FILE
    if final.exists() and not overwrite:
        if settings_file.exists() and {"profile": "constant", **json.loads(settings_file.read_text())} == settings:
            return final
        raise DatasetExistsError(f"{final}: exists with other settings; pass overwrite=True (--overwrite) "
                                 f"to replace it (asked for {settings})")
    if image_size is not None:
        # Minari 0.5 JPEG-encodes every uint8 image but decodes only spaces of at least 32 x 32
        check_int(image_size, "image_size", minimum=32)
    env = _make_env(shape, max_steps, image_size)
    try:
        demos = generate_demos(shape, n_speeds, reps, seed, max_steps=max_steps,
                               image_size=image_size, progress=progress, env=env, profile=profile)
        speeds = demo_speeds(n_speeds)
        desc = (f"Scripted {shape} tracing for DSD/LightTrack-v0: {n_speeds} speeds "
                f"({speeds[0] * 1000:.1f}-{speeds[-1] * 1000:.1f} mm/step at 20 Hz) x {reps} repetitions, seed {seed}, "
                f"speed profile {profile!r}. "
                "Stores state and instruction observations" + (" and JPEG-encoded (lossy) images" if image_size else "")
                + "; infos carry the marker path in 3-D and in the front camera's pixels.")
        return write_minari_dataset(demos, out, dataset_id, env, overwrite=True, description=desc,
                                    extra_files={_SETTINGS_FILE: json.dumps(settings, indent=1)},
                                    statistics_extra={"generation": {"generator": __name__, **settings}})
    finally:
        env.close()


def load_lighttrack_dataset(path):
    """Load a dataset written by :func:`generate_lighttrack_dataset` from its directory."""
    import minari

    path = Path(path)
    with _minari_root(path.parent):
        return minari.load_dataset(path.name)


def dataset_settings(path) -> dict:
    """The generation settings of a dataset directory (``generation.json``; ``profile`` ``"constant"`` if absent)."""
    file = Path(path) / _SETTINGS_FILE
    return {"profile": "constant", **(json.loads(file.read_text()) if file.exists() else {})}


def load_demos(path, *, images: bool = False) -> list[Demo]:
    """The :class:`Demo` list of a dataset directory written by :func:`generate_lighttrack_dataset`.

    Each demo gets its episode's env seed (so ``env.reset(seed=demo.seed)`` restarts
    it), speed, repetition and the dataset's profile; ``images=True`` also loads
    stored images.
    """
    ds = load_lighttrack_dataset(path)
    profile = dataset_settings(path)["profile"]
    meta = list(ds.storage.get_episode_metadata(ds.episode_indices))
    demos = []
    for ep, m in zip(ds.iterate_episodes(), meta):
        obs, infos = ep.observations, ep.infos
        seed = m.get("seed")
        demos.append(Demo(
            actions=np.asarray(ep.actions, np.float64), states=np.asarray(obs["state"]),
            marker_pos=np.asarray(infos["marker_pos"]), marker_pixel=np.asarray(infos["marker_pixel"]),
            rewards=np.asarray(ep.rewards, float), terminated=bool(ep.terminations[-1]),
            truncated=bool(ep.truncations[-1]), speed=float(infos["speed"][0]),
            repetition=int(infos["repetition"][0]), seed=-1 if seed is None else int(seed),
            instruction=str(obs["instruction"][0]), images=np.asarray(obs["image"]) if images and "image" in obs
            else None, profile=profile))
    return demos


def dataset_paths(dataset, space: str = "pixels") -> list[np.ndarray]:
    """Every episode's marker path: ``"pixels"`` ``(T + 1, 2)`` or ``"world"`` ``(T + 1, 3)``."""
    key = {"pixels": "marker_pixel", "world": "marker_pos"}
    if space not in key:
        from dsd_bench.errors import UnknownNameError

        raise UnknownNameError(f"space: expected one of {list(key)}, received {space!r}")
    return [np.asarray(ep.infos[key[space]]) for ep in dataset.iterate_episodes()]
