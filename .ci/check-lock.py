"""Fail unless every installed distribution that the lock pins has the locked version (run inside the CI venv).

Usage: python .ci/check-lock.py requirements/lock-py311.txt
Versions compare by PEP 440, local builds as their public version (torch 2.13.0+cpu is torch 2.13.0); pins of packages that are not
installed (PyPI torch's CUDA libraries, which the CPU build does not pull) are constraints only and are skipped.
"""

import re
import sys
from importlib import metadata

try:
    from packaging.version import InvalidVersion, Version
except ImportError:   # a venv without packaging: pip's own copy
    from pip._vendor.packaging.version import InvalidVersion, Version


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


pins = {}
for line in open(sys.argv[1]):
    m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)", line)
    if m:
        pins[canonical(m.group(1))] = m.group(2)


def same(installed_version: str, locked: str) -> bool:
    """PEP 440 equality of the public versions (thop's '0.1.1-2209072238' is the lock's '0.1.1.post2209072238')."""
    try:
        return Version(Version(installed_version).public) == Version(Version(locked).public)
    except InvalidVersion:
        return installed_version.split("+")[0] == locked


installed = {canonical(d.metadata["Name"]): d.version for d in metadata.distributions()}
wrong = [f"{name} {installed[name]} (lock: {want})" for name, want in sorted(pins.items())
         if name in installed and not same(installed[name], want)]
if wrong:
    sys.exit(f"check-lock: installed versions differ from {sys.argv[1]}: " + ", ".join(wrong))
print(f"check-lock: {sum(n in installed for n in pins)} installed distributions match {sys.argv[1]}")
