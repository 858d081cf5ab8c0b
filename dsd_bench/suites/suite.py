"""Benchmark suites as objects, and the registry that names them (entry-point group ``dsd_bench.suites``).

A :class:`Suite` names everything the harness, ``dsd-bench demos``, ``train`` and ``rl`` need of a suite: its env
id and tasks, its scripted expert, its demo generator (:class:`DemoSource`), its scorer, its fixed initial
states, its action layout and its action conventions (:class:`~dsd_bench.actions.spec.ActionSpec`). Its callables
are import strings (``"module:attr"``), or the objects themselves, loaded on first use: describing a suite imports
no env, no expert and nothing of ``dsd_bench.baselines``.

Suites are registered by name (:func:`register_suite` in process; a package declares
``[project.entry-points."dsd_bench.suites"] NAME = "module:SUITE"``); the built-ins are declared the same way in
dsd-bench's own ``pyproject.toml`` (and registered in process when dsd-bench runs from a source checkout
without installed metadata). :func:`get_suite` finds one; :data:`SUITES` is a read-only mapping over all.

>>> from dsd_bench.suites.suite import get_suite, SUITES
>>> suite = get_suite("lighttrack")
>>> suite.env_id, suite.tasks
('DSD/LightTrack-v0', ('trace the triangle with the light and return to the start',))
>>> suite.n_tasks, get_suite("libero-goal").n_tasks, "bridge" in SUITES, suite.layout.raw_dim
(1, 10, True, 7)
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field

from dsd_bench.actions.layout import ActionLayout
from dsd_bench.actions.spec import ActionSpec
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, UnknownNameError, UsageError
from dsd_bench.suites.lighttrack_scorer import REFERENCE_SOURCES, LightTrackScorer, cache_dir
from dsd_bench.registry import Registry

__all__ = ["Suite", "DemoSource", "SUITES", "SUITE_GROUP", "BUILTIN_SUITES", "get_suite", "register_suite",
           "suite_names", "suite_origins", "suite_name_arg", "cache_dir", "LightTrackScorer", "REFERENCE_SOURCES"]

SUITE_GROUP = "dsd_bench.suites"


def load_ref(ref):
    """``ref`` itself if it is not a string, else the object a ``"module:attr"`` import string names."""
    if not isinstance(ref, str):
        return ref
    module, sep, attr = ref.partition(":")
    if not sep or not module or not attr:
        raise ArgumentTypeError(f"import string: expected 'module:attr', received {ref!r}")
    return getattr(importlib.import_module(module), attr)


def _check_ref(value, name: str, optional: bool = False) -> None:
    if (value is None and optional) or callable(value) or (isinstance(value, str) and ":" in value):
        return
    raise ArgumentTypeError(f"{name}: expected a 'module:attr' import string or a callable"
                            f"{' or None' if optional else ''}, received {value!r}")


@dataclass(frozen=True)
class DemoSource:
    """How a suite's demos are made and read.

    ``generate(out, *, episodes, seed, image_size, overwrite, progress, **options)`` writes a dataset under ``out``
    and returns its directory (the same request again returns it as it is; a dataset of another request there is
    replaced only with ``overwrite``; see :mod:`dsd_bench.demos.suite_demos`);
    ``episodes`` (demos per task) defaults to :attr:`episodes`. ``format`` says how a trainer reads the directory:
    ``"lighttrack"`` (a LightTrack Minari dataset), ``"libero-style"`` (Minari observations ``state``, ``objects``,
    ``instruction``) or ``"mixture"`` (a ``mixture.json`` directory of several datasets: :attr:`datasets` are
    trained on, :attr:`target`'s statistics decode at evaluation). ``images``: whether it can store camera images.
    """

    generate: object
    format: str
    episodes: int = 50
    options: dict = field(default_factory=dict)
    images: bool = False
    datasets: tuple | None = None
    target: str | None = None

    def __post_init__(self):
        _check_ref(self.generate, "generate")
        if self.format not in FORMATS:
            raise UnknownNameError(f"format: expected one of {list(FORMATS)}, received {self.format!r}")
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) or self.episodes < 1:
            raise OutOfRangeError(f"episodes: expected a positive integer, received {self.episodes!r}")


#: How a trainer reads a :class:`DemoSource`'s directory.
FORMATS = ("lighttrack", "libero-style", "mixture")


@dataclass(frozen=True)
class Suite:
    """One suite: ``tasks[task_id]`` is a task's instruction; ``task_kwargs[task_id]`` its env kwargs.

    ``env_kwargs`` apply to every task; policies that need other observations (images) override them through
    their ``env_overrides`` attribute. ``scripted`` is the scripted expert (a class or factory taking no
    argument, :class:`~dsd_bench.experts.protocol.ScriptedPolicy`-like), ``scorer`` (optional) is called with a
    task's kwargs and scores an episode from its final ``info``. ``env_entry_point`` (``"module:Class"``, for an
    env that ``import dsd_bench`` does not register) is registered with Gymnasium by :meth:`make_env` when its
    id is unknown, in this process or a worker's. ``layout`` is the env's raw action convention;
    ``train_split``: the env's reset accepts ``options={"init_state": i, "split": "train"}`` (training states
    apart from the evaluation ones: ``dsd-bench rl`` trains from them); ``rl``: whether ``dsd-bench rl`` can
    train on it (an env with a ``reward_type`` option). ``action_spec`` declares the conventions of the actions the
    env consumes (frame, delta or absolute, rotation format, gripper, units, control rate, chunk limit): the
    harness compares a policy's declared :class:`~dsd_bench.actions.spec.ActionSpec` with it before the first
    episode (default: nothing declared, nothing compared).
    """

    name: str
    env_id: str
    tasks: tuple[str, ...]
    task_kwargs: tuple[dict, ...]
    default_episodes: int
    scripted: object
    scorer: object = None
    env_kwargs: dict = field(default_factory=dict)
    init_states: int = 0
    """> 0: episode ``e`` resets with ``options={"init_state": e % init_states}`` (fixed configurations, as in
    SimplerEnv); 0: the env draws its initial state from the episode seed"""
    demos: DemoSource | None = None
    layout: ActionLayout = ActionLayout()
    env_entry_point: str | None = None
    train_split: bool = False
    rl: bool = True
    action_spec: ActionSpec = ActionSpec()
    render_camera: str | None = None
    """the camera of the env's MuJoCo model that ``dsd-bench run --video`` films (:mod:`dsd_bench.harness.video`),
    whatever the policy observes; ``None``: the suite is not filmed"""

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or self.name != self.name.strip():
            raise ArgumentTypeError(f"name: expected a non-empty string without surrounding spaces, received "
                                    f"{self.name!r}")
        if not isinstance(self.env_id, str) or not self.env_id:
            raise ArgumentTypeError(f"suite {self.name!r}: env_id: expected a Gymnasium env id, received "
                                    f"{self.env_id!r}")
        tasks, kwargs = tuple(self.tasks), tuple(self.task_kwargs)
        if not tasks or not all(isinstance(t, str) for t in tasks):
            raise ArgumentTypeError(f"suite {self.name!r}: tasks: expected a non-empty sequence of instructions, "
                                    f"received {self.tasks!r}")
        if len(kwargs) != len(tasks) or not all(isinstance(k, dict) for k in kwargs):
            raise ArgumentTypeError(f"suite {self.name!r}: task_kwargs: expected one dict per task ({len(tasks)}), "
                                    f"received {self.task_kwargs!r}")
        for attr, low in (("default_episodes", 1), ("init_states", 0)):
            v = getattr(self, attr)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise OutOfRangeError(f"suite {self.name!r}: {attr}: expected an integer >= {low}, received {v!r}")
        _check_ref(self.scripted, f"suite {self.name!r}: scripted")
        _check_ref(self.scorer, f"suite {self.name!r}: scorer", optional=True)
        if self.render_camera is not None and (not isinstance(self.render_camera, str) or not self.render_camera):
            raise ArgumentTypeError(f"suite {self.name!r}: render_camera: expected a camera name or None, received "
                                    f"{self.render_camera!r}")
        for attr, kind in (("demos", DemoSource), ("layout", ActionLayout), ("action_spec", ActionSpec)):
            v = getattr(self, attr)
            if not isinstance(v, kind) and not (attr == "demos" and v is None):
                raise ArgumentTypeError(f"suite {self.name!r}: {attr}: expected a {kind.__name__}, received "
                                        f"{type(v).__name__}")
        object.__setattr__(self, "tasks", tasks)
        object.__setattr__(self, "task_kwargs", kwargs)

    @property
    def n_tasks(self) -> int:
        return len(self.tasks)

    @property
    def env_ids(self) -> tuple[str, ...]:
        """The Gymnasium ids this suite's tasks run in (one today: :attr:`env_id`)."""
        return (self.env_id,)

    def reset_options(self, episode: int) -> dict | None:
        return {"init_state": episode % self.init_states} if self.init_states else None

    def make_env(self, task_id: int, **overrides):
        import gymnasium as gym

        import dsd_bench  # noqa: F401  (registers the env ids)

        self.check_task(task_id)
        if self.env_entry_point is not None and self.env_id not in gym.registry:
            gym.register(id=self.env_id, entry_point=self.env_entry_point)
        return gym.make(self.env_id, **{**self.env_kwargs, **self.task_kwargs[task_id], **overrides})

    def check_task(self, task_id: int) -> None:
        if not 0 <= task_id < len(self.tasks):
            raise UnknownNameError(f"task_id: expected 0..{len(self.tasks) - 1} for suite {self.name!r}, "
                                   f"received {task_id}")

    def make_scripted_policy(self):
        return load_ref(self.scripted)()

    def make_scorer(self, task_id: int):
        return None if self.scorer is None else load_ref(self.scorer)(**self.task_kwargs[task_id])

    def demo_source(self) -> DemoSource:
        """:attr:`demos`, or an error naming the suites that have a demo generator."""
        if self.demos is None:
            raise UsageError(f"suite {self.name!r} has no demo generator; expected one of the suites with demos: "
                             f"{[n for n in suite_names() if get_suite(n).demos is not None]}")
        return self.demos

    def make_demos(self, out, *, episodes: int | None = None, seed: int = 0, image_size: int | None = None,
                   overwrite: bool = False, progress: bool = True):
        """Generate (or find generated) this suite's demos under ``out``; returns the dataset directory."""
        src = self.demo_source()
        if image_size is not None and not src.images:
            raise UsageError(f"image_size {image_size}: the demos of suite {self.name!r} store no images; expected "
                             "None (state observations)")
        return load_ref(src.generate)(out, episodes=src.episodes if episodes is None else episodes, seed=seed,
                                      image_size=image_size, overwrite=overwrite, progress=progress, **src.options)

    def cached_demos(self, *, episodes: int | None = None, seed: int = 0, image_size: int | None = None,
                     progress: bool = True):
        """:meth:`make_demos` into :func:`cache_dir` ``/demos/<name>-<state|image size>[-n<episodes>-s<seed>]-<code>``,
        keyed by the fingerprint of the code that makes them (:data:`REFERENCE_SOURCES`)."""
        from dsd_bench.provenance import source_fingerprint

        src = self.demo_source()
        tag = "state" if image_size is None else str(image_size)
        if (episodes is not None and episodes != src.episodes) or seed:
            tag += f"-n{src.episodes if episodes is None else episodes}-s{seed}"
        folder = cache_dir() / "demos" / f"{self.name}-{tag}-{source_fingerprint(*REFERENCE_SOURCES)}"
        return self.make_demos(folder, episodes=episodes, seed=seed, image_size=image_size, overwrite=True,
                               progress=progress)


def _check_suite(name: str, obj) -> None:
    if not isinstance(obj, Suite):
        raise ArgumentTypeError(f"suite {name!r}: expected a dsd_bench.suites.suite.Suite, received "
                                f"{type(obj).__name__}")
    if obj.name != name:
        raise ArgumentTypeError(f"suite {name!r}: expected a Suite named {name!r}, received one named {obj.name!r}")


#: The built-in suites and the objects their entry points name (dsd-bench's pyproject.toml declares the same).
BUILTIN_SUITES: dict[str, str] = {
    name: f"dsd_bench.suites.builtin:{attr}" for name, attr in (
        ("lighttrack", "LIGHTTRACK"), ("libero-spatial", "LIBERO_SPATIAL"), ("libero-object", "LIBERO_OBJECT"),
        ("libero-goal", "LIBERO_GOAL"), ("libero-long", "LIBERO_LONG"), ("bridge", "BRIDGE"), ("oxe5", "OXE5"),
        ("libero-real-spatial", "LIBERO_REAL_SPATIAL"), ("libero-real-object", "LIBERO_REAL_OBJECT"),
        ("libero-real-goal", "LIBERO_REAL_GOAL"), ("libero-real-10", "LIBERO_REAL_10"),
        ("libero-real-90", "LIBERO_REAL_90"))}
#: built-ins stand in for their entry points where no metadata declares them (a bare source checkout)
_REGISTRY = Registry(SUITE_GROUP, "suite", check=_check_suite, builtins=BUILTIN_SUITES)


def _registry() -> Registry:
    return _REGISTRY


def register_suite(name: str, suite: Suite, *, replace: bool = False) -> None:
    """Register ``suite`` as ``name`` (its :attr:`Suite.name`) in this process."""
    _registry().register(name, suite, replace=replace)


def suite_names() -> list[str]:
    """Every registered suite name, sorted (entry points are not loaded)."""
    return _registry().names()


def suite_origins() -> dict[str, str]:
    """``{name: where it came from}`` (a distribution and version, or ``registered in process``)."""
    return _registry().origins()


def get_suite(name: str) -> Suite:
    """The suite called ``name`` (case-insensitive), or an error listing the known ones."""
    reg = _registry()
    if not isinstance(name, str):
        raise ArgumentTypeError(f"suite: expected a suite name (str), received {type(name).__name__} {name!r}")
    key = name if name in reg else name.lower()
    if key not in reg:
        raise UnknownNameError(f"suite: expected one of {reg.names()}, received {name!r}")
    return reg.get(key)


def suite_name_arg(text: str) -> str:
    """argparse ``type=`` for a suite name: the registered name, or a usage error naming the known suites.

    >>> suite_name_arg("LightTrack")
    'lighttrack'
    >>> suite_name_arg("nope")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: unknown suite 'nope': expected one of [...'lighttrack'...]
    """
    try:
        return get_suite(text).name
    except UnknownNameError:
        raise argparse.ArgumentTypeError(f"unknown suite {text!r}: expected one of {suite_names()}") from None


class _Suites(Mapping):
    """Read-only ``{name: Suite}`` over the registry (entry points load on first access of their name)."""

    def __getitem__(self, name: str) -> Suite:
        if name not in _registry():
            raise KeyError(name)
        return _registry().get(name)

    def __contains__(self, name) -> bool:
        return name in _registry()

    def __iter__(self):
        return iter(suite_names())

    def __len__(self) -> int:
        return len(suite_names())


#: Every registered suite by name (read-only; :func:`register_suite` adds one).
SUITES: Mapping[str, Suite] = _Suites()
