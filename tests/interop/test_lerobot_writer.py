"""dsd_bench/interop/lerobot_writer.py runs in the lerobot environment, where dsd-bench is not installed: it imports
nothing of dsd-bench and nothing beyond the standard library and numpy until it is called (its lerobot round trip
is tested in test_lerobot_export.py)."""

import ast
import importlib.util
import subprocess
import sys

import pytest

from dsd_bench.interop import lerobot_writer
from dsd_bench.interop.lerobot_export import WRITER

STDLIB_AND_NUMPY = {"__future__", "argparse", "json", "sys", "pathlib", "numpy"}


def test_the_writer_imports_no_dsd_bench_and_lerobot_only_when_called():
    tree = ast.parse(WRITER.read_text())
    top = {alias.name.split(".")[0] for node in tree.body if isinstance(node, ast.Import) for alias in node.names}
    top |= {node.module.split(".")[0] for node in tree.body if isinstance(node, ast.ImportFrom)}
    assert top <= STDLIB_AND_NUMPY, top - STDLIB_AND_NUMPY
    every = {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    every |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any(name.startswith("dsd_bench") for name in every)


def test_the_writer_runs_by_path_and_refuses_a_bad_command_line(tmp_path):
    proc = subprocess.run([sys.executable, str(WRITER), "convert"], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2 and "invalid choice: 'convert'" in proc.stderr
    with pytest.raises(SystemExit, match="2"):
        lerobot_writer.main(["read", str(tmp_path)])


def test_without_lerobot_the_writer_fails_on_the_import(tmp_path):
    if importlib.util.find_spec("lerobot"):
        pytest.skip("lerobot is importable here")
    with pytest.raises(ModuleNotFoundError, match="No module named 'lerobot'"):
        lerobot_writer.main(["read", str(tmp_path), "dsd-bench/x", str(tmp_path / "out.npz")])
