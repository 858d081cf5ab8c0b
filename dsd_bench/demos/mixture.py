"""A heterogeneous five-dataset mixture modelled on the paper's OXE co-training mixture (``oxe5``).

The paper co-trains on bridgeV2, Berkeley-autolab-UR5, stanford-hydra, taco-play and
viola: three embodiments (WidowX, UR5, Franka), different control rates, operators
and stored-action conventions. :data:`OXE5` copies those differences on the
Bridge-like scene (:mod:`dsd_bench.envs.bridge_like`, whose ``_Scene`` takes any arm
of :data:`~dsd_bench.envs.bridge_like.ARMS` at any control rate):

============================  ========  =====  ===============  ===============  ===============  ==========================
dataset                       arm       Hz     operator (m/s)   translation      rotation         gripper (stored)
============================  ========  =====  ===============  ===============  ===============  ==========================
``bridge``                    WidowX    5      0.10 - 0.20      m                rad              [0, 1], 1 = open
``berkeley_autolab_ur5``      UR5       5      0.05 - 0.10      m                rad              [0, 1], 1 = closed
``stanford_hydra``            Franka    10     0.08 - 0.16      m                rad              [0, 1], 1 = closed
``taco_play``                 Franka    15     0.04 - 0.14      cm (x 100)       rad              [-1, 1], 1 = open
``viola``                     Franka    20     0.05 - 0.09      x 1/0.05         x 1/0.5          [-1, 1], 1 = closed
============================  ========  =====  ===============  ===============  ===============  ==========================

Tasks overlap partly: pick-and-place (carrot on plate, eggplant in basket, spoon on
towel), stacking (green on yellow block) and pushing (yellow block to the plate,
:data:`~dsd_bench.envs.bridge_tasks.PUSH_TASKS`). Each episode draws its operator
speed uniformly from the dataset's range (tcp m/s; per step ``speed / Hz``) and its
layout from ``numpy.random.default_rng([seed, dataset index, episode])``; the
scripted plan is :func:`dsd_bench.experts.bridge.pick_place`; only
successful episodes are kept.

Each dataset is a Minari dataset ``OUT/<name>-v0/`` (``_`` written ``-``) whose ``actions`` are in the
dataset's stored units, with ``dataset_statistics.json``
(:class:`~dsd_bench.actions.DatasetStatistics` of the stored actions; its DSD
``scale_factor`` converts the stored translation / rotation scales to m / rad) and
``generation.json`` (the convention). ``OUT/mixture.json`` lists the datasets.
:func:`load_mixture_actions` converts every dataset back to physical raw actions
(m, rad, gripper -1 open / +1 closed) and :func:`mixture_chunks` cuts them into
equal-length chunks for ``dsd-bench analyze --mixture OUT``.

>>> d = get_dataset("taco_play")
>>> d.scale_factor, d.to_stored([[0.01, 0, 0, 0, 0, 0.1, -1.0]]).tolist()
((0.01, 1.0), [[1.0, 0.0, 0.0, 0.0, 0.0, 0.1, 1.0]])
>>> d.to_physical(d.to_stored([[0.01, 0, 0, 0, 0, 0.1, -1.0]])).tolist()
[[0.01, 0.0, 0.0, 0.0, 0.0, 0.1, -1.0]]
"""

from __future__ import annotations

import json
import shutil
import tempfile
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from dsd_bench._threads import one_blas_thread
from dsd_bench.demos.content import ACTION_GRID, quantize_action, record_content
from dsd_bench.errors import UnknownNameError

__all__ = ["MixtureDataset", "OXE5", "MIXTURES", "get_dataset", "generate_mixture", "load_mixture_actions",
           "mixture_chunks", "rollout_mixture", "dataset_id"]

STATISTICS_FILE = "dataset_statistics.json"


@dataclass(frozen=True)
class MixtureDataset:
    """One dataset of a mixture: embodiment, control rate, tasks, operator speeds and stored-action convention.

    ``stored = (translation_unit * dxyz, rotation_unit * drpy, gripper_sign * g + gripper_offset)`` for a raw
    physical action (m, rad, ``g`` -1 open / +1 closed).
    """

    name: str
    arm: str
    control_hz: float
    tasks: tuple
    speed_range: tuple
    translation_unit: float = 1.0
    rotation_unit: float = 1.0
    gripper_sign: float = -0.5
    gripper_offset: float = 0.5
    episode_seconds: float = 14.0

    @property
    def scale_factor(self) -> tuple:
        """Stored DSD scales (translation, rotation) -> m, rad."""
        return (1.0 / self.translation_unit, 1.0 / self.rotation_unit)

    def to_stored(self, raw) -> np.ndarray:
        raw = np.asarray(raw, float)
        out = raw.copy()
        out[..., :3] *= self.translation_unit
        out[..., 3:6] *= self.rotation_unit
        out[..., 6] = self.gripper_sign * raw[..., 6] + self.gripper_offset
        return out

    def to_physical(self, stored) -> np.ndarray:
        stored = np.asarray(stored, float)
        out = stored.copy()
        out[..., :3] /= self.translation_unit
        out[..., 3:6] /= self.rotation_unit
        out[..., 6] = (stored[..., 6] - self.gripper_offset) / self.gripper_sign
        return out


OXE5: tuple[MixtureDataset, ...] = (
    MixtureDataset("bridge", "widowx", 5, ("carrot", "spoon", "stack", "eggplant"), (0.10, 0.20)),
    MixtureDataset("berkeley_autolab_ur5", "ur5", 5, ("stack", "carrot", "eggplant"), (0.05, 0.10),
                   gripper_sign=0.5, gripper_offset=0.5),
    MixtureDataset("stanford_hydra", "franka", 10, ("carrot", "push_block", "stack"), (0.08, 0.16),
                   gripper_sign=0.5, gripper_offset=0.5),
    MixtureDataset("taco_play", "franka", 15, ("push_block", "stack", "eggplant"), (0.04, 0.14),
                   translation_unit=100.0, gripper_sign=-1.0, gripper_offset=0.0),
    MixtureDataset("viola", "franka", 20, ("carrot", "eggplant"), (0.05, 0.09),
                   translation_unit=1 / 0.05, rotation_unit=1 / 0.5, gripper_sign=1.0, gripper_offset=0.0),
)
MIXTURES = {"oxe5": OXE5}


def dataset_id(spec: MixtureDataset) -> str:
    """The Minari id (and directory name) of a mixture dataset: ``<name>-v0`` with ``_`` as ``-``."""
    return spec.name.replace("_", "-") + "-v0"


def get_dataset(name: str, mixture: str = "oxe5") -> MixtureDataset:
    if mixture not in MIXTURES:
        raise UnknownNameError(f"mixture: expected one of {sorted(MIXTURES)}, received {mixture!r}")
    for d in MIXTURES[mixture]:
        if d.name == name:
            return d
    raise UnknownNameError(f"dataset: expected one of {[d.name for d in MIXTURES[mixture]]}, received {name!r}")


def _task(name: str):
    from dsd_bench.envs.bridge_tasks import BRIDGE_TASKS, PUSH_TASKS

    for t in BRIDGE_TASKS + PUSH_TASKS:
        if t.name == name:
            return t
    raise UnknownNameError(f"task: expected one of {[t.name for t in BRIDGE_TASKS + PUSH_TASKS]}, received {name!r}")


def rollout_mixture(spec: MixtureDataset, task_name: str, rng: np.random.Generator, scenes: dict | None = None,
                    action_grid: float | None = None):
    """One scripted episode of ``spec``: ``(observations dict, raw physical actions (T, 7), success, speed m/s)``.

    ``action_grid``: each action is snapped to it (:func:`~dsd_bench.demos.content.quantize_action`) before it is
    executed."""
    from dsd_bench.experts.bridge import pick_place
    from dsd_bench.envs.bridge_like import _Scene
    from dsd_bench.envs.core.controller import delta_eef_action_space, proprio_state

    scenes = {} if scenes is None else scenes
    if task_name not in scenes:
        scenes[task_name] = _Scene(_task(task_name), arm=spec.arm, control_hz=spec.control_hz)
    scene = scenes[task_name]
    space = delta_eef_action_space()
    qpos = scene.sample_state(rng)
    speed = float(rng.uniform(*spec.speed_range))
    scene.set_state(qpos)
    progress: dict = {}
    plan = pick_place(scene.task, speed / spec.control_hz, spec.control_hz, progress)
    next(plan)

    def observe():
        return {"state": proprio_state(scene.controller), "objects": scene.objects_vector()}

    obs = observe()
    frames, actions = [obs], []
    tail = max(2, round(0.4 * spec.control_hz))
    for _ in range(round(spec.episode_seconds * spec.control_hz)):
        a = quantize_action(np.clip(plan.send({**obs}), space.low, space.high), action_grid)
        scene.step(a)
        obs = observe()
        frames.append(obs)
        actions.append(a)
        if progress.get("done"):
            tail -= 1
            if tail <= 0:
                break
    success = bool(progress.get("done")) and scene.status()["success"]
    observations = {k: np.asarray([f[k] for f in frames], np.float32) for k in ("state", "objects")}
    return observations, np.asarray(actions), success, speed


def _spaces(spec: MixtureDataset):
    from gymnasium import spaces

    from dsd_bench.envs.core.controller import MAX_DPOS, MAX_DROT, proprio_space
    from dsd_bench.envs.libero_tasks import INSTRUCTION_CHARSET

    low = spec.to_stored(np.array([-MAX_DPOS] * 3 + [-MAX_DROT] * 3 + [-1.0]))
    high = spec.to_stored(np.array([MAX_DPOS] * 3 + [MAX_DROT] * 3 + [1.0]))
    act = spaces.Box(np.minimum(low, high), np.maximum(low, high), dtype=np.float64)
    obs = spaces.Dict({"state": proprio_space(), "objects": spaces.Box(-10.0, 10.0, (14,), np.float32),
                       "instruction": spaces.Text(max_length=160, charset=INSTRUCTION_CHARSET)})
    return obs, act


def _write_dataset(root: Path, spec: MixtureDataset, episodes: list, tried: int, action_grid) -> Path:
    import minari
    from minari.data_collector import EpisodeBuffer

    from dsd_bench.actions import DatasetStatistics
    from dsd_bench.demos.lighttrack import _minari_root

    buffers = []
    for i, (task, obs, raw, speed) in enumerate(episodes):
        n = len(raw) + 1
        stored = spec.to_stored(raw)
        terms = np.zeros(n - 1, bool)
        terms[-1] = True
        buffers.append(EpisodeBuffer(
            id=i, seed=i, observations={**obs, "instruction": [_task(task).instruction] * n}, actions=stored,
            rewards=terms.astype(float).tolist(), terminations=terms.tolist(), truncations=[False] * (n - 1),
            infos={"speed": np.full(n, speed), "control_hz": np.full(n, float(spec.control_hz))}))
    obs_space, act_space = _spaces(spec)
    did = dataset_id(spec)
    tmp = Path(tempfile.mkdtemp(prefix=f".{did}.", dir=root))
    final = root / did
    try:
        with _minari_root(tmp), warnings.catch_warnings():
            for msg in ("`author_email` is set to None", "`eval_env` is set to None", "env_spec is None"):
                warnings.filterwarnings("ignore", message=msg, category=UserWarning)
            minari.create_dataset_from_buffers(
                dataset_id=did, buffer=buffers, observation_space=obs_space, action_space=act_space,
                algorithm_name="dsd_bench.experts.bridge (scripted pick-place / push)", author="dsd-bench",
                code_permalink="https://github.com/dsd-bench/dsd-bench", data_format="hdf5",
                description=f"oxe5 mixture: {spec.name}-like ({spec.arm}, {spec.control_hz} Hz); actions in stored "
                            "units (see generation.json)")
        stored = np.concatenate([spec.to_stored(e[2]) for e in episodes])
        stats = DatasetStatistics.from_actions(stored, name=spec.name, num_trajectories=len(episodes),
                                               scale_factor=spec.scale_factor,
                                               proprio=np.concatenate([e[1]["state"] for e in episodes]))
        stats.to_json(tmp / did / STATISTICS_FILE)
        (tmp / did / "generation.json").write_text(json.dumps(
            {**asdict(spec), "kept": len(episodes), "tried": tried,
             "tasks_kept": sorted({e[0] for e in episodes}), "action_grid": action_grid}, indent=1))
        record_content(tmp / did, spec.name)
        if final.exists():
            shutil.rmtree(final)
        (tmp / did).replace(final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


@one_blas_thread
def generate_mixture(out, mixture: str = "oxe5", episodes: int = 8, seed: int = 0, *, datasets=None,
                     overwrite: bool = False, progress: bool = False, action_grid: float | None = ACTION_GRID) -> dict:
    """Write every dataset of ``mixture`` (``episodes`` tries each, tasks round-robin) under ``out``.

    ``action_grid``: the scripted actions (physical units) are snapped to it before they are executed and
    stored (:mod:`dsd_bench.demos.content`); each dataset's statistics hold its content hash.

    Returns ``{dataset name: (path, kept, tried)}``; ``out/mixture.json`` lists them.
    """
    from dsd_bench.demos.lighttrack import DatasetExistsError
    from dsd_bench.envs.core.options import check_int

    if mixture not in MIXTURES:
        raise UnknownNameError(f"mixture: expected one of {sorted(MIXTURES)}, received {mixture!r}")
    check_int(episodes, "episodes", minimum=1)
    specs = [d for d in MIXTURES[mixture] if datasets is None or d.name in datasets]
    if datasets is not None and len(specs) != len(set(datasets)):
        raise UnknownNameError(f"datasets: expected names among {[d.name for d in MIXTURES[mixture]]}, "
                               f"received {list(datasets)}")
    root = Path(out)
    for spec in specs:
        if (root / dataset_id(spec)).exists() and not overwrite:
            raise DatasetExistsError(f"{root / dataset_id(spec)}: exists; pass overwrite=True (--overwrite) to replace it")
    root.mkdir(parents=True, exist_ok=True)
    result = {}
    for k, spec in enumerate(MIXTURES[mixture]):
        if spec not in specs:
            continue
        scenes: dict = {}
        kept = []
        for i in range(episodes):
            task = spec.tasks[i % len(spec.tasks)]
            obs, raw, ok, speed = rollout_mixture(spec, task, np.random.default_rng([seed, k, i]), scenes, action_grid)
            if ok:
                kept.append((task, obs, raw, speed))
        if progress:
            print(f"{spec.name}: {len(kept)}/{episodes} successful", flush=True)
        if not kept:
            raise DatasetExistsError(f"{spec.name}: no successful scripted episode out of {episodes}")
        result[spec.name] = (_write_dataset(root, spec, kept, episodes, action_grid), len(kept), episodes)
    manifest = root / "mixture.json"
    listed = json.loads(manifest.read_text())["datasets"] if manifest.exists() else []
    names = [d.name for d in MIXTURES[mixture] if d.name in result or d.name in listed]
    manifest.write_text(json.dumps({"mixture": mixture, "seed": seed, "datasets": names}, indent=1))
    return result


def load_mixture_actions(path) -> dict:
    """``{dataset: [raw physical actions (T, 7) per episode]}`` of a mixture directory (``mixture.json`` order)."""
    import minari

    from dsd_bench.demos.lighttrack import _minari_root

    root = Path(path)
    manifest = root / "mixture.json"
    if not manifest.exists():
        raise UnknownNameError(f"{root}: no mixture.json (expected a directory written by `dsd-bench demos --mixture`)")
    info = json.loads(manifest.read_text())
    out = {}
    for name in info["datasets"]:
        spec = get_dataset(name, info["mixture"])
        with _minari_root(root):
            ds = minari.load_dataset(dataset_id(spec))
            out[name] = [spec.to_physical(ep.actions) for ep in ds.iterate_episodes()]
    return out


def mixture_chunks(actions: dict, chunk_len: int = 10, stride: int | None = None) -> dict:
    """Cut each dataset's episodes into ``(N, chunk_len, 7)`` windows (``stride`` default ``chunk_len // 2``).

    >>> chunks = mixture_chunks({"a": [np.zeros((25, 7))], "b": [np.ones((12, 7))]}, chunk_len=10)
    >>> chunks["a"].shape, chunks["b"].shape
    ((4, 10, 7), (1, 10, 7))
    """
    stride = max(1, chunk_len // 2) if stride is None else stride
    out = {}
    for name, episodes in actions.items():
        windows = [ep[s:s + chunk_len] for ep in episodes for s in range(0, len(ep) - chunk_len + 1, stride)]
        if not windows:
            raise UnknownNameError(f"{name}: no episode has {chunk_len} steps; pass a smaller chunk length")
        out[name] = np.asarray(windows, float)
    return out
