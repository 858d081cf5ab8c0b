#!/usr/bin/env bash
# Regenerates the lock files from pyproject.toml with uv (pip install uv). The supported platform is Linux x86-64 on
# Python 3.11, the version CI runs. Each lock is a pip constraints file: `pip install -c LOCK -e ".[EXTRAS]"` installs
# exactly the pinned versions of whatever the extras pull in. Run it after changing a dependency, and commit the locks.
#   requirements/lock-py311.txt         the main environment, every extra but [libero] (README, .ci/run)
#   requirements/lock-libero-py311.txt  the real-LIBERO environment, [libero,serve,ray] (robosuite 1.4; .ci/libero-smoke)
#   requirements/lock-lerobot-py311.txt the lerobot environment, requirements/lerobot-py311.in (.ci/lerobot-venv)
# Usage: bash requirements/compile.sh [--upgrade]   (without --upgrade, uv keeps the versions already locked)
set -euo pipefail
cd "$(dirname "$0")/.."
common=(--python-version 3.11 --python-platform x86_64-manylinux_2_28 --quiet
        --custom-compile-command "bash requirements/compile.sh")
uv pip compile pyproject.toml --extra all "${common[@]}" "$@" -o requirements/lock-py311.txt
uv pip compile pyproject.toml --extra libero --extra serve --extra ray "${common[@]}" "$@" -o requirements/lock-libero-py311.txt
uv pip compile requirements/lerobot-py311.in "${common[@]}" "$@" -o requirements/lock-lerobot-py311.txt
