"""The recorded environment: what it holds, what it never imports, and how two are compared."""

import json
import subprocess
import sys

import pytest

from dsd_bench.errors import ArgumentTypeError
from dsd_bench.provenance import ALWAYS, cpu_model, environment, environment_differences, git_commit


def test_environment_is_json_and_names_the_always_present_packages():
    env = environment()
    assert json.loads(json.dumps(env)) == env
    assert set(ALWAYS) <= set(env["packages"]) and env["packages"]["numpy"]
    assert env["dsd_bench"]["git_commit"] == git_commit()
    assert any(b["library"] for b in env["blas"]) and all("threads" in b for b in env["blas"])


def test_recording_imports_neither_torch_nor_robosuite():
    code = ("import sys, dsd_bench.provenance as p; e = p.environment(); "
            "print(sorted(m for m in ('torch', 'robosuite', 'libero') if m in sys.modules or m in e['packages']))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_an_imported_optional_package_is_recorded(monkeypatch):
    fake = type(sys)("robosuite")
    fake.__version__ = "9.9.9"
    monkeypatch.setitem(sys.modules, "robosuite", fake)
    from importlib import metadata

    try:
        installed = metadata.version("robosuite")
    except metadata.PackageNotFoundError:
        installed = None
    assert environment()["packages"]["robosuite"] == (installed or "9.9.9")


def test_cpu_model_falls_back_without_cpuinfo(tmp_path):
    assert isinstance(cpu_model(tmp_path / "absent"), str) and cpu_model(tmp_path / "absent")


def test_differences_are_one_line_each_versions_then_machine():
    now = environment()
    old = json.loads(json.dumps(now))
    old["packages"]["numpy"] = "1.0.0"
    old["dsd_bench"]["git_commit"] = "0" * 40
    old["cpu"], old["platform"] = "Other CPU", "Other-OS"
    old["blas"] = [{"library": "mkl", "version": "2024.0", "threads": 1}]
    lines = environment_differences(old, now)
    assert lines == [f"dsd-bench commit {'0' * 40} (recorded) != {now['dsd_bench']['git_commit']} (now)",
                     f"numpy 1.0.0 (recorded) != {now['packages']['numpy']} (now)",
                     lines[2], f"platform Other-OS (recorded) != {now['platform']} (now)",
                     f"CPU Other CPU (recorded) != {now['cpu']} (now)"]
    assert lines[2].startswith("BLAS mkl 2024.0 (recorded) != ")


def test_thread_counts_and_unimported_optional_packages_are_not_differences():
    now = environment()
    old = json.loads(json.dumps(now))
    old["packages"]["torch"] = "2.5.1"   # recorded by a process that had imported torch
    old["blas"] = [{**b, "threads": 99} for b in old["blas"]]
    now["packages"].pop("torch", None)
    assert environment_differences(old, now) == []
    assert environment_differences(None, now) == []


def test_a_blas_loaded_by_one_side_only_is_not_a_difference_but_a_changed_one_is():
    numpy_blas = {"library": "openblas", "version": "0.3.23.dev", "architecture": "Cooperlake", "threads": 2}
    scipy_blas = {"library": "openblas", "version": "0.3.30", "architecture": "SkylakeX", "threads": 2}
    now = {**environment(), "blas": [numpy_blas]}
    assert environment_differences({**now, "blas": [numpy_blas, scipy_blas]}, now) == []
    assert environment_differences(now, {**now, "blas": [numpy_blas, scipy_blas]}) == []
    upgraded = {**numpy_blas, "version": "0.3.27"}
    assert environment_differences({**now, "blas": [upgraded, scipy_blas]}, now) == [
        "BLAS openblas 0.3.27 Cooperlake, openblas 0.3.30 SkylakeX (recorded) != openblas 0.3.23.dev Cooperlake (now)"]
    assert environment_differences({**now, "blas": []}, now) == ["BLAS none (recorded) != openblas 0.3.23.dev "
                                                                  "Cooperlake (now)"]


def test_a_recorded_environment_that_is_not_a_dict_is_refused():
    with pytest.raises(ArgumentTypeError, match="recorded: expected an environment dict .* received list"):
        environment_differences([1, 2])
    with pytest.raises(ArgumentTypeError, match="now: expected an environment dict .* received str"):
        environment_differences({}, "now")


def test_the_source_fingerprint_follows_every_byte_of_the_named_code(monkeypatch):
    from pathlib import Path

    from dsd_bench.suites.suite import REFERENCE_SOURCES, LightTrackScorer
    from dsd_bench.provenance import source_fingerprint

    before = source_fingerprint(*REFERENCE_SOURCES)
    assert LightTrackScorer()._key["code"] == before   # the LightTrack reference's cache key
    read = Path.read_bytes
    monkeypatch.setattr(Path, "read_bytes",
                        lambda self: read(self) + (b" " if self.name == "controller.py" else b""))
    assert source_fingerprint(*REFERENCE_SOURCES) != before
    assert source_fingerprint("eval") == source_fingerprint("eval")   # controller.py is not in eval/
