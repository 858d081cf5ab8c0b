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


# -- analyze --replay ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_demos(tmp_path_factory):
    """Two full constant-speed demos on disk and two corners ones (dataset directories)."""
    from dsd_bench.demos.lighttrack import generate_lighttrack_dataset

    out = tmp_path_factory.mktemp("replay-demos")
    return {p: generate_lighttrack_dataset(out, n_speeds=2, reps=1, profile=p, progress=False)
            for p in ("constant", "corners")}


def test_analyze_replay_prints_a_row_per_codec(tiny_demos, tmp_path, capsys):
    import json

    argv = ["analyze", "--replay", "--suite", "lighttrack", "--demos", str(tiny_demos["corners"]),
            "--codecs", "BIN", "BIN[minmax]", "--out", str(tmp_path), "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "| codec | DTW mean (x1e-2) | first-lap DTW mean (x1e-2) | score mean | success |" in out
    rows = [line for line in out.splitlines() if re.match(r"\| (none|BIN|BIN\[minmax\]) \|", line)]
    assert [r.split(" | ")[0] for r in rows] == ["| none", "| BIN", "| BIN[minmax]"]
    assert "100 % (2/2)" in rows[0] and "profile `corners`" in out
    doc = json.loads((tmp_path / "replay.json").read_text())
    assert doc["settings"]["profiles"] == ["corners"] and (tmp_path / "replay.md").read_text().startswith("# Codec")


@pytest.mark.parametrize("extra, message", [
    (["--replay"], "--replay: expected --suite lighttrack"),
    (["--suite", "lighttrack"], "--suite: only with --replay"),
    (["--profile", "corners"], "--profile: only with --replay"),
    (["--replay", "--suite", "lighttrack", "--data", "x.npz"], "--data: not used with --replay"),
    (["--replay", "--suite", "lighttrack", "--demos", "/nonexistent/dir"],
     "--demos: expected a dataset directory written by `dsd-bench demos"),
    (["--replay", "--suite", "lighttrack", "--demos", "{constant}", "--profile", "corners"],
     "--profile: the demos in .* were generated with profile 'constant', but --profile corners was asked for"),
    (["--replay", "--suite", "lighttrack", "--demos", "{constant}", "--horizon", "21"],
     r"horizon: expected 1 <= horizon <= chunk_len \(20\), received 21"),
])
def test_analyze_replay_argument_errors(tiny_demos, tmp_path, capsys, extra, message):
    extra = [a.format(constant=tiny_demos["constant"]) for a in extra]
    assert main(["analyze", "--out", str(tmp_path), "--quiet", "--codecs", "BIN"] + extra) == 2
    assert re.search("dsd-bench analyze: " + message, capsys.readouterr().err)


@pytest.mark.parametrize("extra, message", [
    (["--suite", "bridge"], "argument --suite: invalid choice: 'bridge'"),
    (["--profile", "sharp"], "argument --profile: invalid choice: 'sharp'"),
    (["--horizon", "0"], "argument --horizon: expected an integer >= 1, received 0"),
])
def test_analyze_replay_parser_errors(capsys, extra, message):
    with pytest.raises(SystemExit) as exc:
        main(["analyze", "--replay"] + extra)
    assert exc.value.code == 2 and message in capsys.readouterr().err
