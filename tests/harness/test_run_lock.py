"""One writer per run directory: a second harness run on the same --out is refused before it writes."""

import subprocess
import sys

import pytest

from dsd_bench.errors import DirectoryBusyError
from dsd_bench.harness.config import Execution, RunConfig
from dsd_bench.harness.runner import run

HOLD = """
import sys, time
from dsd_bench._io import exclusive_directory
with exclusive_directory(sys.argv[1], "--out"):
    print("held", flush=True)
    time.sleep(60)
"""

QUIET = Execution(progress=False)


def test_a_second_writer_in_another_process_is_refused(tmp_path):
    out = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(DirectoryBusyError, match=r"--out .*run': another process is writing to it \(it holds "
                                                      r".*\.lock\); expected one writer at a time"):
            run(RunConfig("lighttrack", "random", episodes=1, env_options={"max_steps": 2}), out, execution=QUIET)
        assert not (out / "episodes.jsonl").exists()
    finally:
        holder.kill()
        holder.wait()
    # free again
    summary = run(RunConfig("lighttrack", "random", episodes=1, env_options={"max_steps": 2}), out, execution=QUIET)
    assert summary["overall"]["n"] == 1
