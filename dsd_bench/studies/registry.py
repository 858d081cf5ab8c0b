"""The study registry: ``dsd-bench study NAME`` for every study of the ``dsd_bench.studies`` entry-point group.

A :class:`Study` names, as ``"module:attr"`` import strings loaded on first use, its config class (a frozen
:class:`~dsd_bench.studies.config.StudyConfig` subclass whose field docstrings become ``dsd-bench study NAME
--help``), its run function ``run(config, out, *, progress, command) -> study document`` and its Markdown
renderer ``render(document) -> str``. The built-ins (lighttrack, bridge-mix, libero, rl, robustness, latency)
are declared in dsd-bench's ``pyproject.toml`` as a plugin's would be; :func:`register_study` adds one in process.

>>> study_names()[:4]
['lighttrack', 'bridge-mix', 'libero', 'rl']
>>> get_study("libero").config_class().__name__
'LiberoStudyConfig'
"""

from __future__ import annotations

from dataclasses import dataclass

from dsd_bench.errors import ArgumentTypeError
from dsd_bench.suites.suite import _check_ref, load_ref
from dsd_bench.registry import Registry

__all__ = ["Study", "STUDY_GROUP", "BUILTIN_STUDIES", "register_study", "get_study", "study_names", "study_origins"]

STUDY_GROUP = "dsd_bench.studies"


@dataclass(frozen=True)
class Study:
    """A study's config class, run function and renderer (import strings or the objects themselves)."""

    config: object
    run: object
    render: object

    def __post_init__(self):
        for name in ("config", "run", "render"):
            _check_ref(getattr(self, name), f"Study.{name}")

    def config_class(self) -> type:
        return load_ref(self.config)

    def run_function(self):
        return load_ref(self.run)

    def render_function(self):
        return load_ref(self.render)


def _module_study(module: str, config: str, run: str) -> Study:
    return Study(f"{module}:{config}", f"{module}:{run}", f"{module}:render_markdown")


LIGHTTRACK = _module_study("dsd_bench.studies.lighttrack", "LighttrackStudyConfig", "run_study")
BRIDGE_MIX = _module_study("dsd_bench.studies.bridge_mix", "BridgeMixStudyConfig", "run_bridge_mix_study")
LIBERO = _module_study("dsd_bench.studies.libero", "LiberoStudyConfig", "run_libero_study")
RL = _module_study("dsd_bench.studies.rl", "RLStudyConfig", "run_rl_study")
ROBUSTNESS = _module_study("dsd_bench.studies.robustness", "RobustnessStudyConfig", "run_robustness_study")
LATENCY = _module_study("dsd_bench.studies.latency", "LatencyStudyConfig", "run_latency_study")

#: The built-in studies and the objects their entry points name (dsd-bench's pyproject.toml declares the same).
BUILTIN_STUDIES = {name: f"dsd_bench.studies.registry:{attr}" for name, attr in (
    ("lighttrack", "LIGHTTRACK"), ("bridge-mix", "BRIDGE_MIX"), ("libero", "LIBERO"), ("rl", "RL"),
    ("robustness", "ROBUSTNESS"), ("latency", "LATENCY"))}


def _check(name: str, obj) -> None:
    if not isinstance(obj, Study):
        raise ArgumentTypeError(f"study {name!r}: expected a dsd_bench.studies.registry.Study, received "
                                f"{type(obj).__name__}")


_REGISTRY = Registry(STUDY_GROUP, "study", check=_check, builtins=BUILTIN_STUDIES)


def register_study(name: str, study: Study, *, replace: bool = False) -> None:
    """Make ``dsd-bench study NAME`` run ``study`` in this process."""
    _REGISTRY.register(name, study, replace=replace)


def get_study(name: str) -> Study:
    """The study registered as ``name``, or an error listing the known ones."""
    return _REGISTRY.get(name)


def study_names() -> list[str]:
    """Every registered study name, the built-ins first (in their order), then the others sorted."""
    names = _REGISTRY.names()
    return [n for n in BUILTIN_STUDIES if n in names] + [n for n in names if n not in BUILTIN_STUDIES]


def study_origins() -> dict[str, str]:
    """``{name: where it came from}`` (a distribution and version, or in process)."""
    return _REGISTRY.origins()
