"""``dsd_bench._orphans``: a study's workers end when the study's process is killed, by the kernel's
request or by the polling fallback; a worker whose parent is already gone is told so."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from dsd_bench.studies.jobs import JobPool


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # a zombie is gone for our purpose: it runs no more code
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (FileNotFoundError, IndexError):
        return True


def _wait_gone(pids, seconds=15.0) -> list[int]:
    end = time.monotonic() + seconds
    while time.monotonic() < end and any(_alive(p) for p in pids):
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def _pids_written(folder: Path, n: int, seconds=60.0) -> list[int]:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        files = list(folder.glob("*.pid"))
        if len(files) >= n and all(f.read_text().strip() for f in files):
            return [int(f.read_text()) for f in files]
        time.sleep(0.1)
    raise AssertionError(f"expected {n} worker pid files in {folder}, found {len(list(folder.glob('*.pid')))}")


def test_a_killed_study_takes_its_job_workers_with_it(tmp_path):
    script = tmp_path / "study.py"   # a file, so that spawned workers can import its job
    script.write_text(textwrap.dedent(f"""
        import os, time
        from pathlib import Path
        from dsd_bench.studies.jobs import JobPool

        def job(i):
            Path({str(tmp_path)!r}, f"{{i}}.pid").write_text(str(os.getpid()))
            time.sleep(120)

        if __name__ == "__main__":
            with JobPool(2) as pool:
                pool.map(job, [0, 1])
        """))
    parent = subprocess.Popen([sys.executable, str(script)])
    try:
        workers = _pids_written(tmp_path, 2)
        assert all(_alive(p) for p in workers)
        parent.send_signal(signal.SIGKILL)   # no handler, no cleanup: only the kernel can tell the workers
        parent.wait(10)
        assert _wait_gone(workers) == []
    finally:
        parent.kill()
        for f in tmp_path.glob("*.pid"):
            try:
                os.kill(int(f.read_text()), signal.SIGKILL)
            except (ProcessLookupError, ValueError):
                pass


def test_without_the_kernels_help_a_thread_notices_the_parent_is_gone(tmp_path):
    pid_file = tmp_path / "child.pid"
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import subprocess, sys, time
        child = subprocess.Popen([sys.executable, "-c", '''
        import os, time
        import dsd_bench._orphans as o
        o._ask_kernel = lambda sig: False
        o.POLL_SECONDS = 0.1
        assert o.die_with_parent()
        open({str(pid_file)!r}, "w").write(str(os.getpid()))
        time.sleep(120)
        '''])
        time.sleep(120)
        """)])
    try:
        child = _pids_written(tmp_path, 1)[0]
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        assert _wait_gone([child]) == []
    finally:
        parent.kill()
        if pid_file.exists():
            try:
                os.kill(int(pid_file.read_text()), signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_a_worker_whose_parent_has_gone_is_told_so():
    out = subprocess.run([sys.executable, "-c", "import os; from dsd_bench._orphans import die_with_parent; "
                          "print(die_with_parent(os.getpid()))"], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "False", out.stderr   # its own pid is not its parent's: a parent that is gone


def test_the_pool_still_returns_its_jobs_results_in_order():
    with JobPool(2) as pool:
        assert pool.map(abs, [-3, 2, -1]) == [3, 2, 1]
    with pytest.raises(ZeroDivisionError, match="division by zero"):
        with JobPool(2) as pool:
            pool.map((1).__truediv__, [1, 0])
