"""The codec ceiling on held-out demos (dsd_bench.analysis.ceiling) and ``dsd-bench analyze --replay`` on every suite."""

from __future__ import annotations

import json
import os
import re

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from dsd_bench.analysis import ceiling  # noqa: E402
from dsd_bench.analysis.ceiling import (CEILING_SUITES, format_held_out, held_out_ceiling,  # noqa: E402
                                        make_ceiling_codec, reconstruction, scripted_demos, study_ceiling_section)
from dsd_bench.analysis.replay import NO_CODEC, demo_chunks  # noqa: E402
from dsd_bench.cli.main import main  # noqa: E402
from dsd_bench.codecs import make_codec  # noqa: E402
from dsd_bench.errors import ArgumentTypeError, OutOfRangeError, ShapeError, UnknownNameError  # noqa: E402
from dsd_bench.suites.suite import LightTrackScorer  # noqa: E402


@pytest.fixture(scope="module")
def bridge_table():
    return held_out_ceiling("bridge", ["BIN", "DSD-BEAST[hold,fitdir]"], demos_per_task=2, held_out=1, tasks=[0])


def test_bridge_held_out_rows(bridge_table):
    rows = bridge_table["rows"]
    assert [r["codec"] for r in rows] == [NO_CODEC, "BIN", "DSD-BEAST[hold,fitdir]"]
    assert rows[0]["success"] == [True] and rows[0]["termination"] == ["success"]  # the raw demo from its own start
    assert rows[0]["recon"] == pytest.approx({"trans_mm": 0.0, "dir_p95_deg": 0.0, "rot_flip": 0.0, "yaw_mrad": 0.0},
                                             abs=1e-5)  # arccos of a rounded 1
    assert all(r["n"] == 1 and r["steps"] == [60] for r in rows)
    assert rows[1]["recon"]["trans_mm"] > 0 and "dtw_mean" not in rows[1]  # Bridge has no scorer
    st = bridge_table["settings"]
    assert (st["suite"], st["tasks"], st["n_fit"], st["n_replayed"], st["short"]) == ("bridge", [0], 2, 1, {})
    assert st["fit_chunks"] == sum(len(d.actions) for d in scripted_demos("bridge", 0, 2))


def test_the_held_out_demos_are_the_next_ones_and_never_fitted():
    demos = scripted_demos("bridge", 1, 3)
    assert [d.seed for d in demos[:2]] == [d.seed for d in scripted_demos("bridge", 1, 2)]
    assert all(d.task_id == 1 and d.seed % 4 == 1 and d.qpos is not None for d in demos)  # the mixture's round-robin
    fit = np.concatenate([demo_chunks(d.actions, 20) for d in demos[:2]])
    held = demo_chunks(demos[2].actions, 20)
    codec = make_codec("BIN").fit({"lighttrack": fit})
    table = held_out_ceiling("bridge", ["BIN"], demos_per_task=2, held_out=1, tasks=[1], include_none=False)
    assert [r["codec"] for r in table["rows"]] == ["BIN"] and table["settings"]["held_chunks"] == len(held)
    assert table["rows"][0]["recon"] == reconstruction(codec, held)
    inside = held_out_ceiling("bridge", ["BIN"], demos_per_task=2, held_out=1, tasks=[1], in_sample=True)
    assert inside["settings"]["n_replayed"] == inside["settings"]["n_fit"] == 2


def test_lighttrack_is_scored_and_its_demos_span_the_speeds(monkeypatch):
    table = held_out_ceiling("lighttrack", ["BIN"], demos_per_task=2, held_out=1,
                             scorer=LightTrackScorer(n_speeds=3, reps=1))
    none = table["rows"][0]
    assert none["success_rate"] == 1.0 and none["dtw_mean"] < 0.01 and none["score_mean"] > 99
    calls = []

    class Fake:
        def __init__(self, j):
            self.actions, self.seed = np.full((3, 7), j, float), j

    def fake(n_speeds, reps, seed, profile, progress):
        calls.append((n_speeds, reps, seed, profile))
        return [Fake(j) for j in range(n_speeds * reps)]   # speed-major, as generate_demos

    monkeypatch.setattr("dsd_bench.demos.lighttrack.generate_demos", fake)
    demos = scripted_demos("lighttrack", 0, 7, seed=3, profile="corners")
    assert calls == [(5, 2, 3, "corners")] and [d.seed for d in demos] == [0, 2, 4, 6, 8, 1, 3]


def test_format_held_out_of_several_suites():
    def row(codec, rate, **extra):
        return {"codec": codec, "success_rate": rate, **extra,
                "recon": {"trans_mm": 1.0, "dir_p95_deg": 2.0, "rot_flip": 0.5, "yaw_mrad": 3.0}}

    tables = {"lighttrack": {"rows": [row("none", 1.0, dtw_mean=0.005, first_lap_dtw_mean=0.004, score_mean=99.5),
                                      row("BIN", 0.5, dtw_mean=None, first_lap_dtw_mean=None, score_mean=None)]},
              "bridge": {"rows": [row("none", 1.0), row("DSD-BIN", 0.25)]}}
    text = format_held_out(tables)
    assert "| codec | lighttrack | bridge |" in text and "| BIN | 50 | - |" in text and "| DSD-BIN | - | 25 |" in text
    assert "| none | 0.500 | 0.400 | 99.5 |" in text and "| BIN | n/a | n/a | n/a |" in text
    assert "| bridge | DSD-BIN | 1.00 | 2.00 | 50.0 % | 3.00 |" in text
    assert text.count("| codec | DTW mean") == 1 and "lighttrack, scored like the harness:" in text  # only LightTrack


def test_study_section_caches_each_suite(tmp_path, monkeypatch):
    made = []

    def fake(suite, codecs, **kw):
        made.append(suite)
        return {"settings": {"suite": suite, "in_sample": False, "held_out": kw["held_out"], "n_replayed": 4,
                             "chunk_len": kw["chunk_len"], "horizon": kw["horizon"],
                             "demos_per_task": kw["demos_per_task"]},
                "rows": [{"codec": c, "success_rate": 1.0, "recon": {"trans_mm": 0, "dir_p95_deg": 0, "rot_flip": 0,
                                                                      "yaw_mrad": 0}}
                         for c in ["none"] * kw.get("include_none", True) + list(codecs)]}

    monkeypatch.setattr(ceiling, "held_out_ceiling", fake)
    cache = tmp_path / "ceiling.json"
    first = study_ceiling_section(["libero-spatial"], ["BIN"], cache=cache, demos_per_task=3, held_out=2)
    assert first.startswith("## Codec ceiling (held-out demos)\n\nOpen-loop replay of 2 held-out demos per task")
    assert "| BIN | 100 |" in first and made == ["libero-spatial"]
    both = study_ceiling_section(["libero-spatial", "bridge"], ["BIN"], cache=cache, demos_per_task=3, held_out=2)
    assert made == ["libero-spatial", "bridge"] and "| codec | libero-spatial | bridge |" in both
    assert set(json.loads(cache.read_text())["tables"]) == {"libero-spatial", "bridge"}
    study_ceiling_section(["bridge"], ["BIN"], cache=cache, demos_per_task=4, held_out=2)  # another request
    assert made == ["libero-spatial", "bridge", "bridge"]
    # a study grown by a codec measures only that codec, and the cache answers any subset without measuring
    made.clear()
    grown = study_ceiling_section(["bridge"], ["DSD-BIN", "BIN"], cache=cache, demos_per_task=4, held_out=2)
    assert made == ["bridge"] and [r["codec"] for r in json.loads(cache.read_text())["tables"]["bridge"]["rows"]] \
        == ["none", "BIN", "DSD-BIN"]
    assert grown.index("| DSD-BIN |") < grown.index("| BIN |")   # the rows in the order asked for
    assert study_ceiling_section(["bridge"], ["DSD-BIN"], cache=cache, demos_per_task=4, held_out=2,
                                 measure=False) is not None and made == ["bridge"]
    assert study_ceiling_section(["bridge"], ["FAST"], cache=cache, demos_per_task=4, held_out=2,
                                 measure=False) is None


def test_errors():
    with pytest.raises(UnknownNameError, match=r"suite: expected one of \['lighttrack', 'libero-spatial'.*'bridge'\], "
                                               r"received 'oxe5'"):
        held_out_ceiling("oxe5", ["BIN"])
    with pytest.raises(ArgumentTypeError, match="codecs: expected a list of codec names, received the string 'BIN'"):
        held_out_ceiling("bridge", "BIN")
    with pytest.raises(OutOfRangeError, match="held_out: expected at least 1 held-out demo per task"):
        held_out_ceiling("bridge", ["BIN"], held_out=0)
    with pytest.raises(OutOfRangeError, match="demos_per_task: expected an integer >= 1, received 0"):
        held_out_ceiling("bridge", ["BIN"], demos_per_task=0)
    with pytest.raises(OutOfRangeError, match=r"horizon: expected 1 <= horizon <= chunk_len \(20\), received 21"):
        held_out_ceiling("bridge", ["BIN"], horizon=21)
    with pytest.raises(UnknownNameError, match="task_id: expected 0..3 for suite 'bridge', received 4"):
        held_out_ceiling("bridge", ["BIN"], tasks=[4])
    with pytest.raises(ArgumentTypeError, match="profile: only LightTrack's demos have a speed profile"):
        scripted_demos("libero-goal", 0, 1, profile="corners")
    with pytest.raises(OutOfRangeError, match="n: expected an integer >= 1, received True"):
        scripted_demos("bridge", 0, True)
    with pytest.raises(ShapeError, match=r"chunks: expected a non-empty \(N, T, 7\) array, received shape \(2, 20\)"):
        reconstruction(None, np.zeros((2, 20)))
    with pytest.raises(ArgumentTypeError, match="tables: expected held_out_ceiling's result"):
        format_held_out([])
    with pytest.raises(ArgumentTypeError, match="suites: expected a list of suite names, received the string 'bridge'"):
        study_ceiling_section("bridge", ["BIN"])
    assert CEILING_SUITES[0] == "lighttrack" and len(CEILING_SUITES) == 6


def test_cli_held_out_table_and_json(tmp_path, capsys):
    out = tmp_path / "replay"
    argv = ["analyze", "--replay", "--suite", "bridge", "--codecs", "BIN", "--demos-per-task", "2", "--held-out", "1",
            "--tasks", "0", "--out", str(out), "--json", str(tmp_path / "bridge.json"), "--quiet"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "# Codec ceiling: open-loop replay of the bridge demos" in text and "| codec | bridge |" in text
    assert re.search(r"\| none \| 100 \|", text) and "| bridge | BIN |" in text
    doc = json.loads((tmp_path / "bridge.json").read_text())
    assert doc == json.loads((out / "replay.json").read_text())
    assert doc["settings"]["held_out"] == 1 and [r["codec"] for r in doc["rows"]] == ["none", "BIN"]


@pytest.mark.parametrize("extra, message", [
    (["--replay"], r"--replay: expected --suite lighttrack or another of \['libero-spatial'"),
    (["--held-out", "2"], "--held-out: only with --replay"),
    (["--tasks", "0"], "--tasks: only with --replay"),
    (["--replay", "--suite", "lighttrack", "--in-sample"], r"--in-sample: only with the held-out ceiling"),
    (["--replay", "--suite", "lighttrack", "--tasks", "0"], r"--tasks: only with the held-out ceiling"),
    (["--replay", "--suite", "bridge", "--demos", "x"], "--demos: not with the held-out ceiling"),
    (["--replay", "--suite", "libero-goal", "--profile", "corners"],
     "--profile: only LightTrack's demos have a speed profile, received --suite libero-goal"),
    (["--replay", "--suite", "bridge", "--tasks", "7"], "task_id: expected 0..3 for suite 'bridge', received 7"),
])
def test_cli_errors(tmp_path, capsys, extra, message):
    assert main(["analyze", "--out", str(tmp_path), "--quiet", "--codecs", "BIN"] + extra) == 2
    err = capsys.readouterr().err
    assert re.match("error: " + message, err) and err.count("\n") == 1, err


def test_cli_parser_errors(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["analyze", "--replay", "--suite", "oxe5"])
    assert exc.value.code == 2 and "argument --suite: invalid choice: 'oxe5'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["analyze", "--replay", "--suite", "bridge", "--held-out", "0"])
    assert "argument --held-out: expected an integer >= 1, received 0" in capsys.readouterr().err


def test_beast_options_after_a_slash():
    assert make_ceiling_codec("BEAST/n_ctrl=6/degree=2").options == {"n_ctrl": 6, "degree": 2}
    assert make_ceiling_codec("DSD-BEAST[hold,fitdir]/degree=1").name == "DSD-BEAST[hold,fitdir]"
    table = held_out_ceiling("bridge", ["BEAST/degree=2", "BEAST"], demos_per_task=2, held_out=1, tasks=[0],
                             include_none=False)
    low, default = table["rows"]
    assert (low["codec"], low["codec_name"], default["codec"]) == ("BEAST/degree=2", "BEAST", "BEAST")
    assert low["recon"] != default["recon"]
    with pytest.raises(UnknownNameError, match=r"codec 'BEAST/deg=2': expected options field=value with field in "
                                               r"\['degree', 'n_ctrl'\], received \['deg=2'\]"):
        make_ceiling_codec("BEAST/deg=2")
    with pytest.raises(ArgumentTypeError, match=r"codec 'BEAST/degree=x': \['degree', 'n_ctrl'\]: expected "
                                                r"integers, received \['x'\]"):
        make_ceiling_codec("BEAST/degree=x")
    with pytest.raises(UnknownNameError, match=r"codec 'BIN/degree=2': \['degree'\] are options of the BEAST codecs"):
        held_out_ceiling("bridge", ["BIN/degree=2"])   # refused before any demo is made
    with pytest.raises(ShapeError, match=r"degree: expected degree < n_ctrl \(3\), received 3"):
        make_ceiling_codec("BEAST/n_ctrl=3/degree=3")


@pytest.mark.parametrize("extra", [["--codecs", "BEAST/degree=2"],
                                   ["--replay", "--suite", "lighttrack", "--codecs", "BEAST/degree=2"]])
def test_cli_slash_options_only_for_the_held_out_ceiling(tmp_path, capsys, extra):
    assert main(["analyze", "--out", str(tmp_path), "--quiet"] + extra) == 2
    assert re.match(r"error: --codecs: \['BEAST/degree=2'\]: codec options after a slash are for the held-out "
                    "ceiling only", capsys.readouterr().err)
