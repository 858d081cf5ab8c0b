"""What a run plays (:class:`RunConfig`, the content of ``run.json``) and how it is played (:class:`Execution`).

A :class:`RunConfig` is frozen and canonical: the suite by its registered name, ``episodes`` resolved to the
suite's default, ``tasks`` sorted (``None`` for every task), the decoding checked. Its :meth:`RunConfig.to_dict`
is exactly what ``run.json`` holds (the settings that :func:`~dsd_bench.harness.records.settings_hash` covers and
``dsd-bench leaderboard verify`` replays), and :meth:`RunConfig.to_command` is the ``dsd-bench run`` command line
that plays it again. ``shard`` is not a setting: the shards of one run share its ``run.json`` and its hash.

An :class:`Execution` (workers, backend, Ray address, progress bar, log, command, videos) never changes what a
record measures (a filmed episode's record only adds its ``video`` path), so it is neither in ``run.json`` nor in
the hash. Each field's docstring is its ``--help`` (CleanRL style, as
:class:`~dsd_bench.baselines.vla.config.TrainConfig`).

>>> config = RunConfig("lighttrack", "random", episodes=2, env_options={"max_steps": 5})
>>> config.to_dict()["env_overrides"], config.settings_hash() == RunConfig.from_dict(config.to_dict()).settings_hash()
({'max_steps': 5}, True)
>>> config.to_command()
'dsd-bench run --suite lighttrack --policy random --episodes 2 --max-steps 5'
"""

from __future__ import annotations

import json
import operator
import os
import shlex
from dataclasses import dataclass, field
from typing import Callable

from dsd_bench.errors import ArgumentTypeError, UnknownNameError
from dsd_bench.harness.run_config import RunConfigError, check_tasks
from dsd_bench.envs.perturb import check_perturb, perturb_args
from dsd_bench.harness.measured_latency import check_measurement, check_run_latency, suite_control_hz
from dsd_bench.harness.timing import check_transition

__all__ = ["RunConfig", "Execution", "BACKENDS", "ENV_OPTION_FLAGS", "env_option_text", "parse_env_option"]

BACKENDS = ("process", "ray")
ENV_OPTION_FLAGS = {"max_steps": "--max-steps"}
"""the env options that ``dsd-bench run`` sets from a flag of their own; any other is ``--env-option KEY=VALUE``"""


def env_option_text(name: str, value) -> str:
    """``KEY=VALUE`` of ``--env-option`` for one env option: a string as itself unless it would read as JSON,
    anything else as JSON (:func:`parse_env_option` reads it back to the same value).

    >>> env_option_text("termination", "coverage"), env_option_text("noise", 0.5), env_option_text("tag", "1")
    ('termination=coverage', 'noise=0.5', 'tag="1"')
    """
    plain = isinstance(value, str) and not _reads_as_json(value)
    return f"{name}={value if plain else json.dumps(value, allow_nan=False)}"   # RunConfig checked it is JSON


def _reads_as_json(text: str) -> bool:
    try:
        json.loads(text)
    except ValueError:
        return False
    return True


def parse_env_option(text: str) -> tuple[str, object]:
    """``(key, value)`` of ``--env-option KEY=VALUE``: VALUE as JSON when it parses, else as the string itself.

    >>> parse_env_option("termination=coverage"), parse_env_option("noise=0.5"), parse_env_option('tag="1"')
    (('termination', 'coverage'), ('noise', 0.5), ('tag', '1'))
    >>> parse_env_option("noise")
    Traceback (most recent call last):
    ...
    dsd_bench.errors.ArgumentTypeError: --env-option: expected KEY=VALUE (e.g. termination=coverage), received 'noise'
    """
    key, sep, raw = text.partition("=")
    if not sep or not key.isidentifier():
        raise ArgumentTypeError(f"--env-option: expected KEY=VALUE (e.g. termination=coverage), received {text!r}")
    try:
        return key, json.loads(raw)
    except ValueError:
        return key, raw
_RUN_JSON_KEYS = ("suite", "env_id", "policy", "codec", "seed", "episodes_per_task", "env_overrides", "dataset",
                  "decode", "temperature", "tasks", "convert_actions", "ignore_spec", "latency", "transition",
                  "perturb", "latency_measured", "state_clip")
RUN_JSON_KEYS = _RUN_JSON_KEYS
"""every key ``run.json`` may hold: what :meth:`RunConfig.from_dict` reads and ``leaderboard verify`` re-runs"""
#: settings written to run.json (and so covered by the hash) only when not at their default, so that every run
#: from before they existed keeps its hash and resumes
_OMITTED_AT_DEFAULT = {"latency": 0, "transition": "switch", "perturb": {}, "latency_measured": None,
                       "state_clip": "none"}


def _text(name: str, value, *, optional: bool = False):
    if value is None and optional:
        return None
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str) or not value:
        expected = "a non-empty string" + (" or None" if optional else "")
        raise ArgumentTypeError(f"{name}: expected {expected}, received {value!r}")
    return value


def _count(name: str, value, low: int) -> int:
    try:
        number = None if isinstance(value, bool) else operator.index(value)
    except TypeError:
        number = None
    if number is None:
        raise ArgumentTypeError(f"{name}: expected an integer, received {value!r}")
    if number < low:
        raise RunConfigError(f"{name}: expected >= {low}, received {name}={number}")
    return number


def _env_options(options) -> dict:
    if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
        raise ArgumentTypeError(f"env_options: expected a dict of option name -> JSON value (gym.make keywords such "
                                f"as max_steps), received {options!r}")
    try:
        json.dumps(options, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ArgumentTypeError(f"env_options: expected JSON values (they are recorded in run.json), received "
                                f"{options!r} ({exc})") from None
    return dict(options)


def _codec(codec):
    from dsd_bench.codecs import CODEC_NAMES, is_codec_name

    if codec is not None and not (isinstance(codec, str) and is_codec_name(codec)):
        raise UnknownNameError(f"codec: expected one of {list(CODEC_NAMES)}, raw ones optionally with bounds such as "
                               f"'BIN[minmax]', or None, received {codec!r}")
    return codec


def _flag(name: str, value) -> bool:
    if not isinstance(value, bool):
        raise ArgumentTypeError(f"{name}: expected True or False, received {value!r}")
    return value


def _perturb(perturb, env_id: str, env_options) -> dict:
    """The canonical ``{axis: level}`` (:func:`~dsd_bench.envs.perturb.check_perturb`); never an env option too."""
    if isinstance(env_options, dict) and "perturb" in env_options:
        raise RunConfigError("env_options: 'perturb' is a setting of its own; expected RunConfig(perturb={axis: "
                             "level}) (dsd-bench run --perturb AXIS:LEVEL), received it as an env option")
    return check_perturb(perturb, env_id)


def _shard(shard):
    from dsd_bench.harness.shards import parse_shard

    if shard is None:
        return None
    index, count = parse_shard(shard)
    return f"{index}/{count}"


@dataclass(frozen=True)
class RunConfig:
    """The settings of one ``dsd-bench run``: what it plays (each field's docstring is its ``--help``)."""

    suite: str
    """suite name (dsd-bench suites lists them)"""
    policy: str
    """scripted, random, a checkpoint directory, module:factory, or ws://HOST:PORT (a policy served by
    dsd-bench serve, whose settings become the run's)"""
    codec: str | None = None
    """codec name (BIN, DSD-BIN, ...) for token-emitting policies (default: the policy's own)"""
    dataset: str | None = None
    """dataset whose statistics a token policy's codec decodes with (default: the codec's)"""
    decode: str = "argmax"
    """how a token policy reads each token from its predicted distribution: argmax, median or expectation
    (ordinal codecs), sample (seeded by the episode seed)"""
    temperature: float = 1.0
    """softmax temperature of median, expectation and sample (> 0; 1 for argmax)"""
    seed: int = 0
    """run seed; episode e of task t is seeded with SeedSequence([seed, t]) (its e-th state)"""
    episodes: int | None = None
    """episodes per task (None: the suite's default)"""
    tasks: tuple | None = None
    """the task ids to play (None: every task of the suite)"""
    env_options: dict = field(default_factory=dict)
    """gym.make keywords of the suite's env (max_steps, termination, obs_mode, ...), on top of the policy's own"""
    shard: str | None = None
    """I/N: play shard I of N of the episodes (not a setting: the shards of one run share its run.json)"""
    convert_actions: bool = False
    """convert the actions of a policy whose declared action spec differs from the suite's in rotation format,
    gripper range or sign, or units (dsd_bench.harness.spec_check; refused where nothing needs converting)"""
    ignore_spec: bool = False
    """play a policy whose declared action spec disagrees with the suite's as it is, unconverted (refused where
    nothing disagrees)"""
    latency: int | str = 0
    """inference latency in control steps: the chunk computed from the observation at step t first acts at t + K;
    the previous chunk continues meanwhile (dsd_bench.harness.timing); measured: a served policy's median round
    trip before the first episode, ceil(seconds x the suite's control_hz), recorded as K
    (dsd_bench.harness.measured_latency)"""
    transition: str = "switch"
    """how a late chunk takes over: switch (its first action at t + K), skip (its first K actions dropped) or
    ensemble (ACT's temporal ensembling, the policy asked every step)"""
    perturb: dict = field(default_factory=dict)
    """robustness perturbation {axis: level} of the suite's env (dsd_bench.envs.perturb: layout, robot-init, ...,
    levels 0-3): episode e starts from the same initial state and seed as episode e of the unperturbed run"""
    latency_measured: dict | None = None
    """the round trip that chose latency under latency=measured, as run.json records it (round_trip_s,
    round_trips_s, warmup_calls, calls, control_hz, rule); None: the latency was given"""
    state_clip: str = "none"
    """a checkpoint policy's state input: none (as the env gives it) or range (each channel clipped to the training
    demos' [min, max], so a channel the demos never vary cannot reach the network far outside them)"""

    def __post_init__(self):
        from dsd_bench.harness.policies import check_state_clip
        from dsd_bench.suites.suite import get_suite
        from dsd_bench.tokenizers.decoding import check_decoding, check_temperature

        suite = get_suite(_text("suite", self.suite))
        episodes = suite.default_episodes if self.episodes is None else _count("episodes", self.episodes, 1)
        tasks = None if self.tasks is None else check_tasks(suite, self.tasks)
        temperature = check_temperature(self.temperature)
        values = {"suite": suite.name, "policy": _text("policy", self.policy), "codec": _codec(self.codec),
                  "dataset": _text("dataset", self.dataset, optional=True), "temperature": temperature,
                  "decode": check_decoding(self.decode, temperature=temperature), "seed": _count("seed", self.seed, 0),
                  "episodes": episodes, "env_options": _env_options(self.env_options), "shard": _shard(self.shard),
                  "tasks": None if tasks in (None, list(range(len(suite.tasks)))) else tuple(tasks),
                  "latency": check_run_latency(self.latency), "transition": check_transition(self.transition),
                  "perturb": _perturb(self.perturb, suite.env_id, self.env_options),
                  "state_clip": check_state_clip(self.state_clip)}
        if self.latency_measured is not None:
            values["latency_measured"] = check_measurement(self.latency_measured, values["latency"],
                                                           suite_control_hz(suite))
        for name, value in values.items():
            object.__setattr__(self, name, value)
        for name in ("convert_actions", "ignore_spec"):
            object.__setattr__(self, name, _flag(name, getattr(self, name)))

    @property
    def task_ids(self) -> list[int]:
        """The task ids the run plays, sorted.

        >>> RunConfig("libero-spatial", "random", tasks=[4, 2]).task_ids
        [2, 4]
        """
        from dsd_bench.suites.suite import get_suite

        return list(self.tasks) if self.tasks is not None else list(range(len(get_suite(self.suite).tasks)))

    def to_dict(self) -> dict:
        """``run.json``: the settings as recorded (``tasks`` only when not every task, ``convert_actions`` and
        ``ignore_spec`` only when set, ``shard`` never).

        >>> RunConfig("lighttrack", "scripted", episodes=3).to_dict()  # doctest: +NORMALIZE_WHITESPACE
        {'suite': 'lighttrack', 'env_id': 'DSD/LightTrack-v0', 'policy': 'scripted', 'codec': None, 'seed': 0,
         'episodes_per_task': 3, 'env_overrides': {}, 'dataset': None, 'decode': 'argmax', 'temperature': 1.0}
        """
        from dsd_bench.suites.suite import get_suite

        settings = {"suite": self.suite, "env_id": get_suite(self.suite).env_id, "policy": self.policy,
                    "codec": self.codec, "seed": self.seed, "episodes_per_task": self.episodes,
                    "env_overrides": dict(self.env_options), "dataset": self.dataset, "decode": self.decode,
                    "temperature": self.temperature}
        if self.tasks is not None:
            settings["tasks"] = list(self.tasks)
        settings.update({name: True for name in ("convert_actions", "ignore_spec") if getattr(self, name)})
        settings.update({k: getattr(self, k) for k, default in _OMITTED_AT_DEFAULT.items() if getattr(self, k) != default})
        return settings

    @classmethod
    def from_dict(cls, settings: dict, *, shard=None) -> "RunConfig":
        """The config of a ``run.json`` (or a submission's ``provenance.settings``); ``env_id``, where given, must
        be the one the suite makes now.

        >>> RunConfig.from_dict({"suite": "lighttrack", "policy": "random", "episodes_per_task": 2}).episodes
        2
        """
        if not isinstance(settings, dict):
            raise ArgumentTypeError(f"run settings: expected a dict (run.json), received {type(settings).__name__}")
        unknown = sorted(set(settings) - set(_RUN_JSON_KEYS))
        missing = [k for k in ("suite", "policy") if k not in settings]
        if unknown or missing:
            raise RunConfigError(f"run settings: expected keys among {list(_RUN_JSON_KEYS)} with 'suite' and "
                                 f"'policy', received unknown {unknown}, missing {missing}")
        config = cls(settings["suite"], settings["policy"], codec=settings.get("codec"),
                     dataset=settings.get("dataset"), decode=settings.get("decode", "argmax"),
                     temperature=settings.get("temperature", 1.0), seed=settings.get("seed", 0),
                     episodes=settings.get("episodes_per_task"), tasks=settings.get("tasks"),
                     env_options=settings.get("env_overrides") or {}, shard=shard,
                     convert_actions=settings.get("convert_actions", False),
                     ignore_spec=settings.get("ignore_spec", False),
                     **{k: settings.get(k, default) for k, default in _OMITTED_AT_DEFAULT.items()})
        env_id = config.to_dict()["env_id"]
        if settings.get("env_id", env_id) != env_id:
            raise RunConfigError(f"run settings: played on env {settings['env_id']!r}, but suite {config.suite!r} "
                                 f"now makes {env_id!r}; expected the same env")
        return config

    def load_policy(self):
        """The policy this config names, built by :func:`~dsd_bench.harness.policies.load_policy` with its suite, codec
        and decoding."""
        from dsd_bench.harness.policies import load_policy
        from dsd_bench.suites.suite import get_suite

        return load_policy(self.policy, get_suite(self.suite), self.codec, decode=self.decode,
                           temperature=self.temperature, state_clip=self.state_clip)

    def settings_hash(self) -> str:
        """The hash every record of this run carries (:func:`~dsd_bench.harness.records.settings_hash` of
        :meth:`to_dict`)."""
        from dsd_bench.harness.records import settings_hash

        return settings_hash(self.to_dict())

    def to_command(self, out=None) -> str:
        """The ``dsd-bench run`` command line that plays this config (into ``out`` when given).

        Env options without a flag of their own (:data:`ENV_OPTION_FLAGS`) become ``--env-option KEY=VALUE``;
        ``dsd-bench run`` reads that line back to an equal config.

        >>> RunConfig("libero-spatial", "scripted", episodes=1, tasks=[3], seed=2).to_command(out="runs/a b")
        "dsd-bench run --suite libero-spatial --policy scripted --episodes 1 --tasks 3 --seed 2 --out 'runs/a b'"
        >>> RunConfig("lighttrack", "ckpt", episodes=5, env_options={"termination": "coverage"}).to_command()
        'dsd-bench run --suite lighttrack --policy ckpt --episodes 5 --env-option termination=coverage'
        """
        if self.latency_measured is not None:
            raise RunConfigError(f"latency_measured: no flag sets a recorded measurement; expected --latency "
                                 f"{self.latency} (the same K) or --latency measured (measured again)")
        args = ["--suite", self.suite, "--policy", self.policy]
        args += ["--codec", self.codec] if self.codec is not None else []
        args += ["--dataset", self.dataset] if self.dataset is not None else []
        args += ["--decode", self.decode] if self.decode != "argmax" else []
        args += ["--temperature", repr(self.temperature)] if self.temperature != 1.0 else []
        args += ["--episodes", str(self.episodes)]
        args += ["--tasks", *map(str, self.tasks)] if self.tasks is not None else []
        args += ["--seed", str(self.seed)] if self.seed != 0 else []
        args += ["--shard", self.shard] if self.shard is not None else []
        args += ["--convert-actions"] if self.convert_actions else []
        args += ["--ignore-spec"] if self.ignore_spec else []
        args += ["--latency", str(self.latency)] if self.latency else []
        args += ["--transition", self.transition] if self.transition != "switch" else []
        for text in perturb_args(self.perturb):
            args += ["--perturb", text]
        args += ["--state-clip", self.state_clip] if self.state_clip != "none" else []
        for name, value in sorted(self.env_options.items()):
            args += [ENV_OPTION_FLAGS[name], str(value)] if name in ENV_OPTION_FLAGS else [
                "--env-option", env_option_text(name, value)]
        args += ["--out", os.fspath(out)] if out is not None else []
        return " ".join(["dsd-bench", "run", *map(shlex.quote, args)])


@dataclass(frozen=True)
class Execution:
    """How a run is played; nothing here changes a record but ``video``, which adds the ``video`` path of each
    filmed episode (each field's docstring is its ``--help``)."""

    workers: int = 1
    """parallel workers (process backend: AsyncVectorEnv sub-envs when > 1; ray: actors)"""
    backend: str = "process"
    """where the episodes run: process (this machine's processes) or ray (Ray actors; needs dsd-bench[ray])"""
    ray_address: str | None = None
    """Ray cluster to run on with backend ray: auto or HOST:PORT (None: a local Ray)"""
    progress: bool = True
    """show a progress bar"""
    log: Callable | None = None
    """where one-line notices go (None: stderr)"""
    command: str | None = None
    """the command line kept in the summary (None: the config's own, RunConfig.to_command, where it has one)"""
    video: int = 0
    """film the first N episodes of every task (MP4s in videos/, each record's video field; needs dsd-bench[video]);
    0: none"""
    video_size: int = 256
    """width and height in pixels of the filmed camera image (even, 64..480)"""

    def __post_init__(self):
        object.__setattr__(self, "workers", _count("workers", self.workers, 1))
        object.__setattr__(self, "video", _count("video", self.video, 0))
        if self.backend not in BACKENDS or (self.ray_address is not None and self.backend != "ray"):
            raise RunConfigError(f"backend: expected one of {list(BACKENDS)} (ray_address only with 'ray'), received "
                                 f"backend={self.backend!r}, ray_address={self.ray_address!r}")
        if self.log is not None and not callable(self.log):
            raise ArgumentTypeError(f"log: expected a callable taking one line, or None, received {self.log!r}")

    def say(self, line: str) -> None:
        """Send one notice to :attr:`log` (stderr by default)."""
        import sys

        (self.log or (lambda msg: print(msg, file=sys.stderr)))(line)
