"""Worker processes that end with the process that started them (internal).

A study's jobs run in child processes (:class:`dsd_bench.studies.jobs.JobPool`). When the parent is killed
(``kill PID``, ``kill -9``, a session that ends), Python's pools do not stop their children: they go on
training and writing into the study folder, and a resumed study then races them over the same run.
:func:`die_with_parent` makes a worker ask the kernel for a signal when its parent goes (Linux's
``PR_SET_PDEATHSIG``); elsewhere a daemon thread polls the parent's pid. Either way the worker ends
within about a second and leaves no half-run behind it that the resume rule would trust
(:func:`dsd_bench.studies.jobs.finished_run` needs the summary written last).

The kernel's signal comes when the *thread* that started the worker ends. :class:`~dsd_bench.studies.jobs.JobPool`
starts its workers as jobs are submitted, from the thread that submits them (a study's main thread), so the
two lifetimes agree; a pool driven from a short-lived thread would lose its workers with that thread.

>>> import subprocess, sys   # a worker calls it first thing; here, a child process of this one:
>>> code = "from dsd_bench._orphans import die_with_parent; print(die_with_parent())"
>>> subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip()
'True'
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

__all__ = ["die_with_parent"]

_PR_SET_PDEATHSIG = 1
POLL_SECONDS = 1.0


def _ask_kernel(sig: int) -> bool:
    """``prctl(PR_SET_PDEATHSIG, sig)``; False where the call is not available."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(POLL_SECONDS)
    os.kill(os.getpid(), signal.SIGTERM)


def die_with_parent(parent_pid: int | None = None) -> bool:
    """End this process (``SIGTERM``) when ``parent_pid`` (default: the current parent) exits.

    Returns False, and does nothing, when the parent is already gone (the caller should then exit).
    """
    parent_pid = os.getppid() if parent_pid is None else int(parent_pid)
    if not _ask_kernel(signal.SIGTERM):
        threading.Thread(target=_watch, args=(parent_pid,), name="die-with-parent", daemon=True).start()
    return os.getppid() == parent_pid   # the parent may have gone before the request was made
