import re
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


@pytest.mark.parametrize("argv, dest", [(["train", "--out", "ck", "--codec"], "codec"),
                                        (["analyze", "--codecs"], "codecs"),
                                        (["study", "lighttrack", "--codecs"], "codecs")])
def test_codec_flags_accept_names_with_bounds(argv, dest):
    from dsd_bench.cli import build_parser

    args = build_parser().parse_args(argv + ["BIN[minmax]"])
    value = getattr(args, dest)
    assert (value if dest == "codec" else value[0]) == "BIN[minmax]"
    args = build_parser().parse_args(argv + ["FAST[q0.05-0.95]"])
    value = getattr(args, dest)
    assert (value if dest == "codec" else value[0]) == "FAST[q0.05-0.95]"


def test_train_codec_flag_canonicalizes_the_default_bounds():
    from dsd_bench.cli import build_parser

    assert build_parser().parse_args(["train", "--out", "ck", "--codec", "BIN[q99]"]).codec == "BIN"


@pytest.mark.parametrize("name, reason", [("FOO", ""), ("DSD-BIN[minmax]", r" \(codec name: DSD codecs take no bounds"),
                                          ("BIN[q0.9-0.1]", r" \(.*0.9.*")])
def test_train_codec_flag_rejects_unknown_names_with_the_syntax(capsys, name, reason):
    from dsd_bench.cli import build_parser

    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["train", "--out", "ck", "--codec", name])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert re.search(rf"argument --codec: invalid codec name '{re.escape(name)}'{reason}", err), err
    assert "expected one of BIN, DSD-BIN, BEAST, DSD-BEAST, FAST, DSD-FAST" in err
    assert "NAME[minmax]" in err and "NAME[q<q_lo>-<q_hi>]" in err
