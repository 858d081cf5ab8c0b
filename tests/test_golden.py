"""Nothing moves a number: the golden runs (``tests/golden/cases.py``) play today exactly as their committed records.

Each case is a seeded run: scripted LightTrack and LIBERO-style Spatial, random Bridge, a tiny committed
reference-VLA checkpoint under BIN and DSD-BIN with argmax and median decoding, and the DSD-BIN checkpoint
served over the websocket protocol. Records are compared field by field, floats bit for bit (JSON keeps every
digit of a float64), leaving out only the wall time and, for checkpoints, the path-bound policy and settings hash.
A failure here means the change moved what a run records: if that was meant, regenerate with
``MUJOCO_GL=egl python tests/golden/cases.py``, say so in the commit, and re-derive the tables that rest on it.
"""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import cases  # noqa: E402

HINT = ("the golden records moved: if the change is meant to move them, regenerate with "
        "`MUJOCO_GL=egl python tests/golden/cases.py`, say so in the commit, and re-derive what rests on them")


def _golden(name):
    return [json.loads(line) for line in (cases.RECORDS / f"{name}.jsonl").read_text().splitlines()]


def _first_difference(got, want):
    if len(got) != len(want):
        return f"{len(got)} records, expected {len(want)}"
    for i, (g, w) in enumerate(zip(got, want)):
        for key in sorted(set(g) | set(w)):
            if g.get(key) != w.get(key):
                return f"record {i} (task {w.get('task_id')}, episode {w.get('episode')}): {key} = " \
                       f"{str(g.get(key))[:80]}, expected {str(w.get(key))[:80]}"
    return None


@pytest.mark.parametrize("name", list(cases.CASES))
def test_a_golden_run_records_what_it_recorded(name, tmp_path):
    if name.startswith("vla-"):
        pytest.importorskip("torch")
    diff = _first_difference(cases.play(name, tmp_path / name), _golden(name))
    assert diff is None, f"{name}: {diff}; {HINT}"


def test_the_served_checkpoint_records_the_in_process_golden_records(tmp_path):
    pytest.importorskip("torch")
    pytest.importorskip("websockets")
    import dataclasses

    from dsd_bench.harness.config import RunConfig
    from dsd_bench.harness.runner import run
    from dsd_bench.serving.serve import PolicyServer

    config = RunConfig(**cases.CASES["vla-dsd-bin-argmax"])
    server = PolicyServer(config.policy, config.suite, port=0, decode=config.decode).start()
    try:   # a served policy brings its own decoding: the run's is the default, as `dsd-bench run ws://...` makes it
        run(dataclasses.replace(config, policy=server.url, decode="argmax"), tmp_path / "served",
            execution=cases.quiet())
    finally:
        server.stop()
    got = cases.comparable(tmp_path / "served" / "episodes.jsonl", "vla-served")
    diff = _first_difference(got, _golden("vla-dsd-bin-argmax"))
    assert diff is None, f"served: {diff}; {HINT}"


def test_every_case_has_committed_records_and_the_checkpoints_are_committed():
    assert sorted(p.stem for p in cases.RECORDS.glob("*.jsonl")) == sorted(cases.CASES)
    for name in ("bin", "dsd-bin"):
        config = json.loads((cases.CHECKPOINTS / name / "config.json").read_text())
        assert set(config["sha256"]) == {"model.safetensors", "codec.json", "dataset_statistics.json", "config.json"}
