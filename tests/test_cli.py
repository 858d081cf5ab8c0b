import re
import signal
import subprocess
import sys
import time
from pathlib import Path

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
    err = capsys.readouterr().err
    assert re.match("error: " + message, err) and err.count("\n") == 1, err


@pytest.mark.parametrize("extra, message", [
    (["--suite", "kitchen"], "argument --suite: invalid choice: 'kitchen'"),
    (["--profile", "sharp"], "argument --profile: invalid choice: 'sharp'"),
    (["--horizon", "0"], "argument --horizon: expected an integer >= 1, received 0"),
])
def test_analyze_replay_parser_errors(capsys, extra, message):
    with pytest.raises(SystemExit) as exc:
        main(["analyze", "--replay"] + extra)
    assert exc.value.code == 2 and message in capsys.readouterr().err


# -- one error path for the whole CLI (issue 22: items 2, 3, 11, 16) ----------------------------------------------


@pytest.fixture(scope="module")
def bad_inputs(tmp_path_factory):
    """A file where a directory is expected, a finished tiny run, a corrupt copy of it, an empty checkpoint dir."""
    root = tmp_path_factory.mktemp("bad-inputs")
    (root / "afile").write_text("not a directory\n")
    run_dir = root / "done"
    argv = ["run", "--suite", "lighttrack", "--policy", "random", "--episodes", "1", "--max-steps", "2",
            "--out", str(run_dir), "--quiet"]
    assert main(argv) == 0
    corrupt = root / "corrupt"
    corrupt.mkdir()
    for f in run_dir.iterdir():
        (corrupt / f.name).write_bytes(f.read_bytes())
    with open(corrupt / "episodes.jsonl", "a") as fh:
        fh.write('{"oops": \n{"whole": "line"}\n')  # a broken line that is not the last: never dropped silently
    (root / "emptyck").mkdir()
    return {"root": root, "file": root / "afile", "run": run_dir, "corrupt": corrupt, "ck": root / "emptyck",
            "argv": argv}


def _cases(p):
    f, run_dir, root = str(p["file"]), str(p["run"]), p["root"]
    runargs = ["run", "--suite", "lighttrack", "--policy", "random", "--quiet"]
    return [
        ("convert", ["convert", "--n", "x"], r"argument --n: invalid int value: 'x'"),
        ("demos", ["demos", "--speeds", "0", "--out", str(root / "d")], r"argument --speeds: expected an integer >= 1"),
        ("demos", ["demos", "--suite", "libero-spatial", "--profile", "corners", "--out", str(root / "d")],
         r"--profile corners: only for --suite lighttrack"),
        ("demos", ["demos", "--out", f], r"argument --out: expected a directory \(existing or new\), received '.*afile'"),
        ("analyze", ["analyze", "--mixture", "/nonexistent"], r"/nonexistent: no mixture\.json"),
        ("analyze", ["analyze", "--data", "/nonexistent.npz"], r"/nonexistent\.npz: no such file or directory"),
        ("analyze", ["analyze", "--data", f], r"--data: expected a \.npz file of raw chunks"),
        ("analyze", ["analyze", "--codecs", "FOO"], r"argument --codecs: invalid codec name 'FOO'"),
        ("analyze", ["analyze", "--n-chunks", "-5"], r"argument --n-chunks: expected an integer >= 1, received -5"),
        ("analyze", ["analyze", "--chunk-len", "x"], r"argument --chunk-len: expected an integer >= 1, received 'x'"),
        ("analyze", ["analyze", "--out", f + "/sub"], r"argument --out: expected a directory .* an existing file"),
        ("run", ["run", "--suite", "nosuch", "--policy", "random"], r"suite: expected one of \[.*'lighttrack'.*\], "
                                                                   r"received 'nosuch'"),
        ("run", runargs + ["--codec", "FOO", "--out", str(root / "r")], r"codec: expected one of .*received 'FOO'"),
        ("run", ["run", "--suite", "lighttrack", "--policy", "scriptd", "--out", str(root / "r")],
         r"policy: expected one of \['scripted', 'random'\].*received 'scriptd'"),
        ("run", runargs + ["--episodes", "0", "--out", str(root / "r")], r"expected >= 1, received episodes=0"),
        ("run", runargs + ["--episodes", "-3", "--out", str(root / "r")], r"expected >= 1, received episodes=-3"),
        ("run", runargs + ["--workers", "0", "--out", str(root / "r")], r"expected >= 1, .*workers=0"),
        ("run", runargs + ["--out", f], r"argument --out: expected a directory \(existing or new\), received "
                                        r"'.*afile', an existing file"),
        ("run", runargs + ["--out", f + "/sub"], r"argument --out: .* under '.*afile', an existing file"),
        ("run", ["run", "--suite", "lighttrack", "--policy", str(p["ck"]), "--out", str(root / "r")],
         r"checkpoint '.*emptyck': expected a config\.json"),
        ("run", p["argv"], r"episodes\.jsonl: already holds 1 episodes; pass --resume"),
        ("run", p["argv"][:-1] + ["--episodes", "3", "--resume"], r"different settings"),
        ("run", ["run", "--suite", "lighttrack"], r"the following arguments are required: --policy"),
        ("run", runargs + ["--out", str(p["corrupt"]), "--resume", "--episodes", "1", "--max-steps", "2"],
         r"corrupt.*episodes\.jsonl:\d+: not a valid JSON record"),
        ("run", runargs + ["--shard", "2/2", "--out", str(root / "r")], r"--shard '2/2': expected I/N with integers "
                                                                        r"0 <= I < N"),
        ("run", runargs + ["--backend", "dask"], r"argument --backend: invalid choice: 'dask'"),
        ("run", runargs + ["--seed", "-1", "--out", str(root / "r")], r"argument --seed: expected an integer >= 0, "
                                                                       r"received -1"),
        ("run", runargs + ["--shard", "-1/2", "--out", str(root / "r")], r"--shard '-1/2': expected I/N with integers "
                                                                         r"0 <= I < N"),
        ("run", ["run", "--suite", "lighttrack", "--policy", "os:getcwd", "--out", str(root / "r")],
         r"policy 'os:getcwd': getcwd\(\) cannot be called as getcwd\(suite=\.\.\., codec=\.\.\.\) \(.*\); expected a "
         r"factory\(suite=\.\.\., codec=\.\.\.\) that returns a policy"),
        ("run", ["run", "--suite", "lighttrack", "--policy", "os:sep", "--out", str(root / "r")],
         r"policy 'os:sep': sep is a str, not callable"),
        *([("run", runargs + ["--out", "/proc/dsd-bench-x"], r"argument --out: cannot create directory "
                                                            r"'/proc/dsd-bench-x': the OS refuses a new directory in "
                                                            r"'/proc' \(.+\); expected a directory that exists")]
          if sys.platform.startswith("linux") and Path("/proc/self").is_dir() else []),
        ("serve", ["serve", "--policy", "random", "--max-batch", "0"], r"max_batch: expected an integer >= 1, "
                                                                       r"received 0"),
        ("serve", ["serve", "--policy", "ws://127.0.0.1:1"], r"a served policy cannot be served again"),
        ("serve", ["serve", "--policy", "random", "--port", "99999"], r"port: expected an integer in \[0, 65535\] "
                                                                      r"\(0: a free one\), received 99999"),
        ("serve", ["serve", "--policy", "random", "--suite", "nosuch"], r"suite: expected one of"),
        ("merge", ["merge", str(root / "nowhere"), "--out", str(root / "m")],
         r"nowhere: expected a run directory written by `dsd-bench run`"),
        ("merge", ["merge", run_dir, "--out", run_dir], r"--out '.*done' is one of the shards; expected a new directory"),
        ("report", ["report", "/nonexistent"], r"/nonexistent: expected a run directory"),
        ("report", ["report", str(p["corrupt"])], r"episodes\.jsonl:\d+: not a valid JSON record"),
        ("report", ["report", run_dir, "--plots", "--reference", f], r"--reference: expected a JSON list"),
        ("report", ["report", run_dir, "--out", f], r"argument --out: expected a directory"),
        ("compare", ["compare", "/nonexistent", run_dir], r"/nonexistent: expected a run directory"),
        ("compare", ["compare", run_dir, run_dir, "--n-boot", "x"], r"argument --n-boot: invalid int value"),
        ("leaderboard submit", ["leaderboard", "submit", run_dir, "--name", "x"],
         r"--dir 'leaderboard': expected a leaderboard directory .* 'leaderboard' does not exist; run this from the "
         r"root of a dsd-bench checkout, or pass --dir"),
        ("leaderboard build", ["leaderboard", "build"], r"'leaderboard' does not exist; run this from the root"),
        ("leaderboard build", ["leaderboard", "build", "--dir", str(root)], r"'.*schema\.json' does not exist"),
        ("leaderboard check", ["leaderboard", "check"], r"'leaderboard' does not exist; run this from the root"),
        ("leaderboard verify", ["leaderboard", "verify"], r"'leaderboard' does not exist; run this from the root"),
        ("leaderboard", ["leaderboard", "frobnicate"], r"argument ACTION: invalid choice: 'frobnicate'"),
        ("train", ["train", "--out", str(root / "ck"), "--codec", "FOO"], r"argument --codec: invalid codec name"),
        ("train", ["train", "--out", str(root / "ck"), "--demos", "/nonexistent"],
         r"--demos: expected a dataset directory .*received '/nonexistent'"),
        ("train", ["train", "--out", f], r"argument --out: expected a directory"),
        ("study lighttrack", ["study", "lighttrack", "--codecs", "FOO", "--out", str(root / "st")],
         r"method 'FOO': codec: expected one of"),
        ("study lighttrack", ["study", "lighttrack", "--states", "3"],
         r"--states is a flag of `dsd-bench study libero \| robustness \| latency`, not of `dsd-bench study "
         r"lighttrack`"),
        ("study bridge-mix", ["study", "bridge-mix", "--configs", "26", "--out", str(root / "st"), "--quiet"],
         r"configs: expected 1\.\.25, received 26"),
        ("study libero", ["study", "libero", "--states", "51", "--out", str(root / "st")],
         r"states: expected 1\.\.50, received 51"),
        ("study robustness", ["study", "robustness", "--states", "51", "--out", str(root / "st")],
         r"states: expected 1\.\.50, received 51"),
        ("study rl", ["study", "rl", "--jobs", "0", "--out", str(root / "st")],
         r"jobs: expected an integer >= 1, received 0"),
        ("study latency", ["study", "latency", "--latencies", "0", "--out", str(root / "st")],
         r"latencies: expected at least one K > 0 \(K = 0 is the reference\), received \[0\]"),
        ("study", ["study", "nosuch"], r"argument STUDY: invalid choice: 'nosuch'"),
        ("rl", ["rl", "--suite", "lighttrack", "--algo", "sac", "--action", "BIN", "--out", str(root / "rl")],
         r"action: SAC needs a continuous action space"),
        ("rl", ["rl", "--suite", "libero-real-spatial", "--algo", "ppo", "--action", "raw", "--out", str(root / "rl")],
         r"suite: 'libero-real-spatial' is not an RL suite \(its Suite.rl is False"),
        ("rl", ["rl", "--suite", "nosuch", "--algo", "ppo", "--action", "raw", "--out", str(root / "rl")],
         r"argument --suite: unknown suite 'nosuch': expected one of \["),
        ("suites", ["suites", "--bogus"], r"unrecognized arguments: --bogus"),
        ("export", ["export", "/nonexistent", "--format", "vla-eval", "--out", str(root / "ex")],
         r"RUN '/nonexistent': expected a dsd-bench run directory \(run.json and episodes.jsonl"),
        ("verdicts", ["verdicts"], r"--studies-dir 'leaderboard': not a directory; expected the leaderboard/ folder"),
        ("codecs", ["codecs", "--bogus"], r"unrecognized arguments: --bogus"),
        ("rl", ["rl", "--suite", "lighttrack", "--algo", "ppo", "--action", "polar", "--out", str(root / "rl")],
         r"action: expected 'raw', 'dsd' or a codec name"),
        ("rl", ["rl", "--suite", "lighttrack", "--algo", "ppo", "--action", "raw", "--eval-every", "1000", "--out",
                str(root / "rl")], r"eval_every: expected a multiple of PPO's n_steps \(1024\)"),
        ("rl", ["rl", "--suite", "lighttrack", "--algo", "dqn", "--action", "raw", "--out", str(root / "rl")],
         r"argument --algo: invalid choice: 'dqn'"),
    ]


def _commands():
    """Every sub-command in ``dsd-bench --help``, with the actions of those that have them."""
    import argparse

    from dsd_bench.cli import build_parser

    def walk(parser, prefix):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    yield f"{prefix} {name}".strip()
                    yield from walk(sub, f"{prefix} {name}")

    return set(walk(build_parser(), ""))


def _run_main(argv):
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own exit
        return exc.code


def test_every_sub_command_reports_a_bad_argument_in_one_line(bad_inputs, capsys, monkeypatch):
    monkeypatch.chdir(bad_inputs["root"])  # outside the repository: no ./leaderboard
    monkeypatch.delenv("DSD_BENCH_DEBUG", raising=False)
    cases = _cases(bad_inputs)
    assert {name for name, _, _ in cases} == _commands()  # a new sub-command needs a case here
    capsys.readouterr()
    for name, argv, message in cases:
        code = _run_main(argv)
        err = capsys.readouterr().err
        assert code == 2, (argv, code, err)
        assert err.count("\n") == 1 and err.endswith("\n"), (argv, err)
        assert err.startswith("error: ") and re.search(message, err), (argv, err)
        assert "Traceback" not in err


def test_debug_flag_and_env_show_the_traceback(tmp_path):
    base = [sys.executable, "-m", "dsd_bench.cli"]
    env = {k: v for k, v in __import__("os").environ.items() if k != "DSD_BENCH_DEBUG"}
    plain = subprocess.run(base + ["report", str(tmp_path / "none")], capture_output=True, text=True, env=env)
    assert plain.returncode == 2 and plain.stderr.startswith("error: ") and plain.stderr.count("\n") == 1
    for argv, extra in ((["--debug", "report", str(tmp_path / "none")], {}),
                        (["report", str(tmp_path / "none"), "--debug"], {}),
                        (["report", str(tmp_path / "none")], {"DSD_BENCH_DEBUG": "1"})):
        out = subprocess.run(base + argv, capture_output=True, text=True, env={**env, **extra})
        assert out.returncode == 2, argv
        assert out.stderr.startswith("Traceback (most recent call last):"), (argv, out.stderr)
        assert out.stderr.rstrip("\n").splitlines()[-1] == plain.stderr.rstrip("\n")
    off = subprocess.run(base + ["report", str(tmp_path / "none")], capture_output=True, text=True,
                         env={**env, "DSD_BENCH_DEBUG": "0"})
    assert off.stderr == plain.stderr


def test_os_errors_about_a_path_are_one_line_and_bugs_keep_their_traceback(monkeypatch, capsys):
    import dsd_bench.harness.runner as runner

    def raise_(exc):
        def fake(*args, **kwargs):
            raise exc
        return fake

    argv = ["run", "--suite", "lighttrack", "--policy", "random", "--out", "x", "--quiet"]
    monkeypatch.setattr(runner, "run", raise_(FileExistsError(17, "File exists", "x/run.json")))
    assert main(argv) == 2
    assert capsys.readouterr().err == ("error: x/run.json: exists and is not a directory (expected a directory, or a "
                                       "path that does not exist yet)\n")
    monkeypatch.setattr(runner, "run", raise_(NotADirectoryError(20, "Not a directory", "x/run.json")))
    assert main(argv) == 2
    assert "x/run.json: a part of this path is a file (expected a directory)" in capsys.readouterr().err
    monkeypatch.setattr(runner, "run", raise_(RuntimeError("a bug")))
    with pytest.raises(RuntimeError, match="a bug"):
        main(argv)


@pytest.mark.parametrize("argv, module, attr, line", [
    (["run", "--suite", "lighttrack", "--policy", "random", "--out", "x"], "dsd_bench.harness.runner", "run",
     "interrupted; rerun with --resume to continue"),
    (["report", "x"], "dsd_bench.analysis.report", "load_runs", "interrupted"),
])
def test_ctrl_c_prints_one_line_and_exits_130(monkeypatch, capsys, argv, module, attr, line):
    import importlib

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib.import_module(module), attr, interrupted)
    monkeypatch.delenv("DSD_BENCH_DEBUG", raising=False)
    assert main(argv) == 130
    assert capsys.readouterr().err == line + "\n"


def test_ctrl_c_wrapped_by_a_compiled_extension_still_exits_130(monkeypatch, capsys):
    """numba turns a KeyboardInterrupt raised in a jitted call's Python callback into a chained SystemError."""
    import dsd_bench.harness.runner as runner_module

    def wrapped(*args, **kwargs):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as interrupt:
            raise SystemError("CPUDispatcher(<function track_update>) returned a result with an exception set") \
                from interrupt

    monkeypatch.setattr(runner_module, "run", wrapped)
    monkeypatch.delenv("DSD_BENCH_DEBUG", raising=False)
    assert main(["run", "--suite", "lighttrack", "--policy", "random", "--out", "x"]) == 130
    assert capsys.readouterr().err == "interrupted; rerun with --resume to continue\n"


def test_parser_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--suite"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err == "error: argument --suite: expected one argument (see `dsd-bench run --help`)\n"


# -- issue 28, item 4: a new user's pass -------------------------------------------------------------------------


def test_help_shows_no_rst_markup():
    """Help derived from docstrings: no ``literals`` nor :role:`targets` in any --help."""
    import argparse

    from dsd_bench.cli import build_parser

    def walk(parser):
        yield parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    yield from walk(sub)

    for parser in walk(build_parser()):
        text = parser.format_help()
        assert not re.search(r"``|:[a-z]+:`", text), (parser.prog, text)
    assert "The dsd-bench command line" in build_parser().format_help()


def test_a_run_started_with_sigint_ignored_still_stops_on_ctrl_c(tmp_path):
    """A shell's background job (``dsd-bench run ... &``) inherits an ignored SIGINT; kill -INT must stop it."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "dsd_bench.cli", "run", "--suite", "lighttrack", "--policy",
                             "scripted", "--episodes", "500", "--max-steps", "50", "--out", str(out), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        deadline = time.monotonic() + 120
        while not ((out / "episodes.jsonl").is_file() and (out / "episodes.jsonl").stat().st_size):
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert err.splitlines()[-1] == "interrupted; rerun with --resume to continue", err


def test_a_factory_that_raises_a_type_error_itself_keeps_it(monkeypatch):
    """Only a factory whose signature does not take (suite=, codec=) is refused in one line; a TypeError from
    inside a factory of the right signature is the factory's own (a bug), with its traceback."""
    import types

    from dsd_bench.errors import ArgumentTypeError
    from dsd_bench.harness.policies import load_policy
    from dsd_bench.suites.suite import get_suite

    def broken(suite, codec):
        return len(3)

    mod = types.ModuleType("dsd_cli_test_factories")
    mod.broken, mod.positional_only = broken, lambda suite, /, codec: None
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    suite = get_suite("lighttrack")
    with pytest.raises(TypeError, match=r"object of type 'int' has no len\(\)") as info:
        load_policy("dsd_cli_test_factories:broken", suite)
    assert not isinstance(info.value, ArgumentTypeError)
    with pytest.raises(ArgumentTypeError, match=r"policy 'dsd_cli_test_factories:positional_only': "
                                                r"positional_only\(suite, /, codec\) cannot be called as "
                                                r"positional_only\(suite=\.\.\., codec=\.\.\.\)"):
        load_policy("dsd_cli_test_factories:positional_only", suite)


def test_analyze_says_when_it_replaces_an_earlier_analysis(tmp_path, capsys):
    argv = ["analyze", "--codecs", "BIN", "--n-chunks", "20", "--chunk-len", "4", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert "note:" not in capsys.readouterr().err
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert err == (f"note: {tmp_path} holds an earlier analysis.md and analysis.json: this analysis replaces them "
                   "(pass --out DIR to keep them)\n")


def test_int_arg_bounds():
    import argparse

    from dsd_bench.cli.common import int_arg

    assert int_arg(0)("0") == 0 and int_arg(0, 65535)("65535") == 65535
    with pytest.raises(argparse.ArgumentTypeError, match=r"expected an integer in \[0, 65535\], received 65536"):
        int_arg(0, 65535)("65536")
    with pytest.raises(argparse.ArgumentTypeError, match=r"expected an integer >= 1, received '1.5'"):
        int_arg(1)("1.5")


def test_a_run_started_from_python_records_its_own_command_line(tmp_path):
    """main([...]) in a process whose sys.argv is another program's (pytest here) records the run's own argv."""
    import json

    out = tmp_path / "r"
    assert main(["run", "--suite", "lighttrack", "--policy", "random", "--episodes", "1", "--max-steps", "3",
                 "--quiet", "--out", str(out)]) == 0
    command = json.loads((out / "summary.json").read_text())["command"]
    assert command == f"dsd-bench run --suite lighttrack --policy random --episodes 1 --max-steps 3 --quiet --out {out}"
