"""The install is reproducible: every dependency is bounded above, the locks satisfy pyproject.toml, and the
README's install, `.ci/run` and `.ci/libero-smoke` go through the locks."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
MAIN_LOCK, LIBERO_LOCK = ROOT / "requirements" / "lock-py311.txt", ROOT / "requirements" / "lock-libero-py311.txt"


def _requirements(extras=None) -> list[Requirement]:
    """The project's own requirements: the runtime ones and those of ``extras`` (all extras for ``None``),
    self-references (``dsd-bench[torch]``) left out."""
    groups = PROJECT["optional-dependencies"]
    reqs = [Requirement(r) for r in PROJECT["dependencies"]]
    for name in groups if extras is None else extras:
        reqs += [Requirement(r) for r in groups[name]]
    return [r for r in reqs if canonicalize_name(r.name) != "dsd-bench"]


def _assert_pinned(lock: Path, pins: dict, requirements) -> None:
    for req in requirements:
        name = canonicalize_name(req.name)
        assert name in pins, f"{lock.name} pins no {req.name} (re-run bash requirements/compile.sh)"
        assert req.specifier.contains(pins[name], prereleases=True), f"{lock.name}: {name}=={pins[name]} outside {req}"


def _pins(lock: Path) -> dict[str, Version]:
    pins = {}
    for line in lock.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)", line)
        if m:
            pins[canonicalize_name(m.group(1))] = Version(m.group(2))
    return pins


@pytest.mark.parametrize("req", _requirements(), ids=str)
def test_every_dependency_is_bounded_above(req):
    assert any(s.operator in ("<", "<=", "==", "~=") for s in req.specifier), (
        f"{req}: no upper bound; a new major release can break a fresh install (as tokenizers 1.0.0 did)")


def test_tokenizers_stays_below_1_whose_bindings_have_no_bpe_trainer():
    (req,) = [r for r in _requirements([]) if r.name == "tokenizers"]
    assert not req.specifier.contains("1.0.0") and req.specifier.contains("0.23.3")


@pytest.mark.parametrize("lock, extras", [(MAIN_LOCK, ["torch", "dev", "sim", "rl", "serve", "ray", "video", "browser",
                                                        "vla-eval"]),
                                          (LIBERO_LOCK, ["torch", "libero", "serve", "ray"])],
                         ids=["main", "libero"])
def test_each_lock_pins_every_requirement_within_its_range(lock, extras):
    pins = _pins(lock)
    _assert_pinned(lock, pins, _requirements(extras))
    assert pins["tokenizers"] < Version("1") and pins["mujoco"] == Version("3.3.0") and pins["numpy"] < Version("2")


def test_the_locks_keep_robosuite_15_and_14_apart():
    assert _pins(MAIN_LOCK)["robosuite"] == Version("1.5.2") and "libero" not in _pins(MAIN_LOCK)
    assert _pins(LIBERO_LOCK)["robosuite"] == Version("1.4.0") and _pins(LIBERO_LOCK)["libero"] == Version("0.1.1")


def test_readme_and_ci_install_through_the_locks():
    readme = (ROOT / "README.md").read_text()
    command_1 = next(line for line in readme.splitlines() if line.startswith("pip install torch==2.13.0"))
    assert 'pip install -c requirements/lock-py311.txt -e ".[all]"' in command_1
    ci = (ROOT / ".ci" / "run").read_text()
    assert 'pip install -q -c requirements/lock-py311.txt -e ".[all]"' in ci
    assert "python .ci/check-lock.py requirements/lock-py311.txt" in ci
    smoke = (ROOT / ".ci" / "libero-smoke").read_text()
    assert '-c requirements/lock-libero-py311.txt -e ".[libero,serve]"' in smoke
    assert "-c requirements/lock-libero-py311.txt" in readme
    assert "bash requirements/compile.sh" in MAIN_LOCK.read_text().splitlines()[1]


def test_the_unlocked_check_runs_weekly_and_does_not_use_the_lock():
    script = (ROOT / ".ci" / "latest-deps").read_text()
    assert "lock-py311" not in script.split("\n# Usage")[1] and "pytest" in script
    workflow = (ROOT / ".github" / "workflows" / "latest-deps.yml").read_text()
    assert "schedule:" in workflow and "bash .ci/latest-deps" in workflow and "continue-on-error: true" in workflow


def test_check_lock_compares_pep440_versions_and_names_a_mismatch(tmp_path):
    import subprocess
    import sys
    from importlib.metadata import version

    numpy = version("numpy")
    good = tmp_path / "good.txt"
    good.write_text(f"numpy=={numpy}.0\n    # via x\nnot-installed-anywhere==1.0\n")   # 1.26.4.0 is 1.26.4
    done = subprocess.run([sys.executable, ROOT / ".ci" / "check-lock.py", good], capture_output=True, text=True)
    assert done.returncode == 0 and "1 installed distributions match" in done.stdout, done.stderr
    bad = tmp_path / "bad.txt"
    bad.write_text("numpy==0.0.1\n")
    done = subprocess.run([sys.executable, ROOT / ".ci" / "check-lock.py", bad], capture_output=True, text=True)
    assert done.returncode == 1 and f"installed versions differ from {bad}: numpy {numpy} (lock: 0.0.1)" in done.stderr


def test_the_lerobot_environment_installs_through_its_own_lock():
    """The lerobot environment's requirements (requirements/lerobot-py311.in) are each pinned within range by its
    lock, which `.ci/lerobot-venv` installs (and checks) before lerobot itself goes in with --no-deps."""
    lock = ROOT / "requirements" / "lock-lerobot-py311.txt"
    pins = _pins(lock)
    wanted = [Requirement(line.split("#")[0].strip()) for line in
              (ROOT / "requirements" / "lerobot-py311.in").read_text().splitlines() if line.split("#")[0].strip()]
    assert wanted, "requirements/lerobot-py311.in names no requirement"
    _assert_pinned(lock, pins, wanted)
    assert pins["numpy"] >= Version("2") and "lerobot" not in pins and "dsd-bench" not in pins
    script = (ROOT / ".ci" / "lerobot-venv").read_text()
    assert 'install -q -r requirements/lock-lerobot-py311.txt' in script and "--no-deps" in script
    assert "python\" .ci/check-lock.py requirements/lock-lerobot-py311.txt" in script
    assert "bash .ci/lerobot-venv .venv-lerobot" in (ROOT / ".ci" / "run").read_text()
