import subprocess
import sys

import pytest

from dsd_bench.cli import main


def test_convert_prints_table_with_exact_round_trip(capsys):
    assert main(["convert", "--n", "6"]) == 0
    out = capsys.readouterr().out
    assert "| s_pos" in out and out.count("\n|") >= 7
    err = float(out.strip().rsplit(" ", 1)[-1])
    assert err < 1e-9


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "usage: dsd-bench" in capsys.readouterr().out


def test_unknown_command_exits_with_usage_error():
    with pytest.raises(SystemExit) as exc:
        main(["frobnicate"])
    assert exc.value.code == 2


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "dsd_bench.cli", "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.startswith("dsd-bench ")
