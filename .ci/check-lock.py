"""Fail unless every installed distribution that the lock pins has the locked version (run inside the CI venv).

Usage: python .ci/check-lock.py requirements/lock-py311.txt
Local builds count as their public version (torch 2.13.0+cpu is torch 2.13.0); pins of packages that are not
installed (PyPI torch's CUDA libraries, which the CPU build does not pull) are constraints only and are skipped.
"""

import re
import sys
from importlib import metadata


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


pins = {}
for line in open(sys.argv[1]):
    m = re.match(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;#]+)", line)
    if m:
        pins[canonical(m.group(1))] = m.group(2)
installed = {canonical(d.metadata["Name"]): d.version.split("+")[0] for d in metadata.distributions()}
wrong = [f"{name} {installed[name]} (lock: {want})" for name, want in sorted(pins.items())
         if name in installed and installed[name] != want]
if wrong:
    sys.exit(f"check-lock: installed versions differ from {sys.argv[1]}: " + ", ".join(wrong))
print(f"check-lock: {sum(n in installed for n in pins)} installed distributions match {sys.argv[1]}")
