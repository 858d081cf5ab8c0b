"""The software and machine a result was produced on: versions, platform, CPU, BLAS (internal, base layer).

:func:`environment` returns a JSON-able dict::

    {"python": "3.11.9", "platform": "Linux-...", "cpu": "AMD EPYC ...",
     "packages": {"numpy": "1.26.4", "mujoco": "3.3.0", "gymnasium": "1.0.0", "tokenizers": "0.20.3",
                  "torch": "2.5.1", ...},
     "blas": [{"library": "openblas", "version": "0.3.23.dev", "architecture": "Haswell", "threads": 2,
              "threading_layer": "pthreads"}],
     "dsd_bench": {"version": "0.1.0", "git_commit": "0123abc..."}}

``packages`` always names :data:`ALWAYS` (``None``: not installed); the heavy optional
ones in :data:`WHEN_IMPORTED` (torch, robosuite, libero, Stable-Baselines3) only when
this process has already imported them: recording never imports torch or robosuite.
Versions are the installed distributions' (``importlib.metadata``). ``blas`` is what
``threadpoolctl.threadpool_info()`` finds loaded; ``threads`` is recorded but not
compared (it follows the run's own limits, not the software).

Where it is recorded: a run's ``environment.json`` (the environment that started the
run; ``run.json`` holds only the hashed settings, so a resume on a patched numpy is
allowed) and its ``summary.json`` (``"environment"``, of the call that wrote it), a
study's ``study.json``, a checkpoint's ``config.json`` and a leaderboard submission's
``provenance.environment``. :func:`environment_differences` compares a recorded one
to this process's, one human-readable line per difference: ``--resume`` prints them,
``leaderboard verify`` adds them to a mismatch.

>>> env = environment()
>>> sorted(env)
['blas', 'cpu', 'dsd_bench', 'packages', 'platform', 'python']
>>> environment_differences(env, env)
[]
>>> environment_differences({**env, "packages": {**env["packages"], "numpy": "0.0.1"}}, env)[0].startswith(
...     "numpy 0.0.1 (recorded) != ")
True
"""

from __future__ import annotations

import platform
import subprocess
import sys
from pathlib import Path

__all__ = ["ALWAYS", "WHEN_IMPORTED", "environment", "environment_differences", "cpu_model", "git_commit",
           "package_versions", "blas_libraries", "source_fingerprint"]

ALWAYS = {"numpy": "numpy", "mujoco": "mujoco", "gymnasium": "gymnasium", "tokenizers": "tokenizers"}
"""module name -> distribution name of the packages always recorded"""
WHEN_IMPORTED = {"torch": "torch", "robosuite": "robosuite", "libero": "libero",
                 "stable_baselines3": "stable-baselines3"}
"""module name -> distribution name of the packages recorded only when already imported"""


def _head() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                              cwd=Path(__file__).resolve().parent, check=True).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


_HEAD_AT_LOAD = _head()


def git_commit() -> str | None:
    """The checkout's ``HEAD`` commit when this process loaded dsd-bench, i.e. the code it runs (``None``
    outside a git checkout): a run that lasts while commits land still names the code that played it.

    >>> git_commit() is None or len(git_commit()) == 40
    True
    """
    return _HEAD_AT_LOAD


def cpu_model(cpuinfo="/proc/cpuinfo") -> str:
    """The CPU's name: the first ``model name`` of ``cpuinfo`` (Linux), else ``platform.processor()``.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "cpuinfo"
    >>> _ = p.write_text("processor\\t: 0\\nmodel name\\t: Example CPU @ 2.0GHz\\n")
    >>> cpu_model(p)
    'Example CPU @ 2.0GHz'
    """
    try:
        for line in Path(cpuinfo).read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _installed(distribution: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def package_versions() -> dict:
    """``{module: version}``: :data:`ALWAYS` (``None`` when not installed), then those of
    :data:`WHEN_IMPORTED` that ``sys.modules`` holds (their module's ``__version__`` when no
    distribution names them).

    >>> v = package_versions()
    >>> v["numpy"] is not None, "torch" in v or "torch" not in __import__("sys").modules
    (True, True)
    """
    out = {module: _installed(dist) for module, dist in ALWAYS.items()}
    for module, dist in WHEN_IMPORTED.items():
        if module in sys.modules:
            out[module] = _installed(dist) or getattr(sys.modules[module], "__version__", None)
    return out


def blas_libraries() -> list[dict]:
    """The BLAS libraries this process has loaded (``threadpoolctl``): library, version, kernel architecture (the
    CPU-specific code path OpenBLAS picked, e.g. ``"Haswell"``), threads, threading layer.

    >>> all({"library", "version", "architecture", "threads"} <= set(b) for b in blas_libraries())
    True
    """
    from threadpoolctl import threadpool_info

    return [{"library": i.get("internal_api"), "version": i.get("version"), "architecture": i.get("architecture"),
             "threads": i.get("num_threads"), "threading_layer": i.get("threading_layer")}
            for i in threadpool_info() if i.get("user_api") == "blas"]


def environment() -> dict:
    """This process's environment as a JSON-able dict (the module doc has its layout)."""
    from dsd_bench import __version__

    return {"python": platform.python_version(), "platform": platform.platform(), "cpu": cpu_model(),
            "packages": package_versions(), "blas": blas_libraries(),
            "dsd_bench": {"version": __version__, "git_commit": git_commit()}}


def _blas_text(env: dict) -> str:
    libs = env.get("blas") or []
    return ", ".join(" ".join(str(b[k]) for k in ("library", "version", "architecture") if b.get(k))
                     for b in libs) or "none"


def _comparable(env: dict) -> dict:
    """``{label: value}`` of what :func:`environment_differences` compares; optional packages only if present."""
    packages = env.get("packages") or {}
    dsd = env.get("dsd_bench") or {}
    return {"python": env.get("python"), "dsd-bench": dsd.get("version"), "dsd-bench commit": dsd.get("git_commit"),
            **{m: packages.get(m) for m in ALWAYS}, **{m: packages[m] for m in WHEN_IMPORTED if m in packages},
            "BLAS": _blas_text(env), "platform": env.get("platform"), "CPU": env.get("cpu")}


def environment_differences(recorded, now: dict | None = None) -> list[str]:
    """One line per difference between a ``recorded`` environment and ``now`` (default: this process's), e.g.
    ``"numpy 1.26.4 (recorded) != 2.0.0 (now)"``: versions, then BLAS, platform and CPU, each on its own line.
    A package recorded only when imported (torch, ...) is compared only where both sides have it; likewise
    BLAS libraries, where one side's are a part of the other's (scipy's loads on import); thread counts are
    not compared. ``recorded=None`` (a result from before environments were recorded): no lines.

    >>> old = {"python": "3.11.9", "packages": {"numpy": "1.26.4"}, "cpu": "A"}
    >>> environment_differences(old, {**old, "packages": {"numpy": "2.0.0"}, "cpu": "B"})
    ['numpy 1.26.4 (recorded) != 2.0.0 (now)', 'CPU A (recorded) != B (now)']
    """
    from dsd_bench.errors import ArgumentTypeError

    if recorded is None:
        return []
    now = environment() if now is None else now
    for name, env in (("recorded", recorded), ("now", now)):
        if not isinstance(env, dict):
            raise ArgumentTypeError(f"environment_differences: {name}: expected an environment dict (from "
                                    f"environment()), received {type(env).__name__}")
    old, new = _comparable(recorded), _comparable(now)
    if _blas_loaded_by_import_order(recorded, now):
        old["BLAS"] = new["BLAS"]
    return [f"{label} {old.get(label)} (recorded) != {new.get(label)} (now)"
            for label in dict.fromkeys([*old, *new]) if old.get(label) != new.get(label)
            and (label not in WHEN_IMPORTED or (label in old and label in new))]


def _blas_loaded_by_import_order(recorded: dict, now: dict) -> bool:
    """Whether one side's BLAS libraries are a part of the other's: each package loads its own BLAS when it is
    imported (numpy's, then scipy's on the first ``scipy.linalg``), so two processes of one installation list
    different libraries only by what they had imported, as with :data:`WHEN_IMPORTED` packages.

    >>> a, b = {"library": "openblas", "version": "0.3.23"}, {"library": "openblas", "version": "0.3.30"}
    >>> _blas_loaded_by_import_order({"blas": [a, b]}, {"blas": [a]}), _blas_loaded_by_import_order(
    ...     {"blas": [b]}, {"blas": [a]})
    (True, False)
    """
    from collections import Counter

    def kinds(env):
        return Counter(tuple(str(b.get(k)) for k in ("library", "version", "architecture"))
                       for b in env.get("blas") or [])

    old, new = kinds(recorded), kinds(now)
    return bool(old) and bool(new) and (old <= new or new <= old)


def source_fingerprint(*parts: str) -> str:
    """16 hex digits of the SHA-256 of dsd-bench's own source files under ``parts`` (paths relative to the
    package, files or folders; their ``.py`` files in sorted order, with their names), plus the MuJoCo version:
    the key of data generated from that code, so that a cache never outlives the code that made it.

    >>> a = source_fingerprint("envs", "experts")
    >>> len(a), a == source_fingerprint("experts", "envs"), a == source_fingerprint("envs")
    (16, True, False)
    """
    import hashlib

    root = Path(__file__).resolve().parent
    files = sorted({f for part in parts for f in ([root / part] if (root / part).is_file()
                                                  else (root / part).rglob("*.py"))})
    digest = hashlib.sha256(f"mujoco {_installed('mujoco')}\n".encode())
    for f in files:
        digest.update(f"{f.relative_to(root).as_posix()}\n".encode() + f.read_bytes())
    return digest.hexdigest()[:16]
