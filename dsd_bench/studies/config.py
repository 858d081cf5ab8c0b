"""What every study's typed config shares: the base :class:`StudyConfig` and the old keyword call, deprecated.

A study's options are one frozen dataclass (``LighttrackStudyConfig``, ...): each field's
docstring is its ``--help`` (:func:`~dsd_bench._config_docs.field_docs`), a field with
``metadata={"cli": False}`` is for Python callers only (toy sizes in the tests), and
``dsd-bench study NAME`` has one flag per other field. Where it runs (``out``) and how it
reports (``progress``, ``log``) are arguments of the study's ``run_*`` function.

>>> from dsd_bench.studies.lighttrack import LighttrackStudyConfig
>>> LighttrackStudyConfig(codecs=["BIN", "DSD-BIN"], seeds=2).to_command()
'dsd-bench study lighttrack --codecs BIN DSD-BIN --seeds 2'
"""

from __future__ import annotations

import shlex
import warnings
from dataclasses import MISSING, dataclass, field, fields
from typing import ClassVar

from dsd_bench.errors import ArgumentTypeError, OutOfRangeError

__all__ = ["StudyConfig", "TrainedStudyConfig", "cli_fields", "default_of", "study_call"]

#: The release that drops the old keyword form of the studies' ``run_*`` functions.
REMOVED_IN = "0.2.0"


def cli_fields(cls) -> list:
    """The fields of a config class that are command-line flags (all but ``metadata={"cli": False}``)."""
    return [f for f in fields(cls) if f.metadata.get("cli", True)]


def default_of(f):
    """A dataclass field's default value (its factory called)."""
    return f.default_factory() if f.default is MISSING else f.default


def _flag_words(name: str, value, default) -> list[str]:
    """The command-line words of one field's value (none for a default)."""
    if value == default:
        return []
    flag = "--" + name.replace("_", "-")
    if isinstance(value, bool):
        return [flag if value else "--no-" + name.replace("_", "-")]
    if isinstance(value, (tuple, list)):
        return [flag, *map(str, value)]
    return [flag, str(value)]


@dataclass(frozen=True)
class StudyConfig:
    """Options every study has; a study's config adds its own (see the module docstring)."""

    NAME: ClassVar[str] = ""
    DEFAULT_OUT: ClassVar[str] = ""

    jobs: int = 2
    """policies trained and evaluated side by side (1: in this process)"""
    reduction: str | None = None
    """note stating how this run is reduced from the full study"""

    def __post_init__(self):
        if int(self.jobs) < 1:
            raise OutOfRangeError(f"jobs: expected an integer >= 1, received {self.jobs!r}")
        for f in fields(self):       # lists become tuples: a frozen config holds no mutable sequence
            if isinstance(getattr(self, f.name), list):
                object.__setattr__(self, f.name, tuple(getattr(self, f.name)))

    def to_command(self) -> str:
        """``dsd-bench study NAME`` with the flags of the fields that differ from their defaults."""
        words = [w for f in cli_fields(self) for w in _flag_words(f.name, getattr(self, f.name), default_of(f))]
        return " ".join(["dsd-bench", "study", self.NAME] + [shlex.quote(w) for w in words])


@dataclass(frozen=True)
class TrainedStudyConfig(StudyConfig):
    """A study that trains the reference policy on a preset: ``--steps`` and Python-only preset overrides."""

    steps: int | None = None
    """override the preset's optimizer steps"""
    train_overrides: dict = field(default_factory=dict, metadata={"cli": False})
    """further TrainConfig overrides of the study's preset (Python only: toy sizes)"""

    def overrides(self) -> dict:
        """The TrainConfig overrides of the preset: ``train_overrides``, then ``steps``.

        >>> TrainedStudyConfig(steps=4, train_overrides={"steps": 9, "lr": 0.1}).overrides()
        {'steps': 4, 'lr': 0.1}
        """
        return {**self.train_overrides, **({} if self.steps is None else {"steps": self.steps})}


def study_call(cls, config, args: tuple, legacy: dict, *, positional: tuple, renames: dict, caller: str):
    """``(config, out)`` of a study's ``run_*`` call: ``run(config, out=None)``, or the old keyword form
    ``run(<positional>..., **options)``, which still works with a ``DeprecationWarning``."""
    out = legacy.pop("out", None)
    if isinstance(config, cls):
        if legacy or len(args) > 1:
            raise ArgumentTypeError(f"{caller}: expected ({cls.__name__}, out), received also {len(args)} "
                                    f"positional and the keywords {sorted(legacy)}")
        out = args[0] if args else out
        return config, cls.DEFAULT_OUT if out is None else out
    warnings.warn(f"{caller}(<options>...) is deprecated and removed in dsd-bench {REMOVED_IN}; pass a "
                  f"{cls.__name__} and out", DeprecationWarning, stacklevel=3)
    values = dict(zip(positional, ((config,) if config is not None else ()) + tuple(args)))
    values.update(legacy)
    out = values.pop("out", out)
    values = {renames.get(k, k): v for k, v in values.items()}
    unknown = sorted(set(values) - {f.name for f in fields(cls)})
    if unknown:
        raise ArgumentTypeError(f"{caller}: unknown options {unknown}; expected fields of {cls.__name__}")
    return cls(**values), cls.DEFAULT_OUT if out is None else out
