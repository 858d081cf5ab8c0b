"""The reference VLA served: requests of several connections batched, records equal to the in-process run."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("websockets")

from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.policies import TaskInfo  # noqa: E402
from dsd_bench.harness.records import episode_key, read_records  # noqa: E402
from dsd_bench.harness.runner import run  # noqa: E402
from dsd_bench.serving.serve import PolicyServer, _Connection  # noqa: E402
from dsd_bench.serving.wire import unpackb  # noqa: E402

INSTR = "trace the triangle with the light and return to the start"
STEPS = {"max_steps": 10}
QUIET = Execution(progress=False)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A tiny state-only DSD-BIN checkpoint (chunks of 4, 2 executed per call), trained for 6 steps: the golden
    runs' committed one (tests/golden/cases.py), copied."""
    import shutil

    out = tmp_path_factory.mktemp("vla") / "dsd-bin"
    shutil.copytree(Path(__file__).resolve().parents[1] / "golden" / "checkpoints" / "dsd-bin", out)
    return str(out)


def comparable(out):
    return [{k: v for k, v in r.items() if k != "wall_time_s"}
            for r in sorted(read_records(out / "episodes.jsonl"), key=episode_key)]


def _request(i, seed=None):
    state = np.full(7, 0.1 * i, np.float32)
    return {"state": state, "instruction": INSTR, **({} if seed is None else {"__task__": {"seed": seed}})}


def test_a_batch_of_connections_gets_what_each_policy_acts(checkpoint):
    server = PolicyServer(checkpoint, "lighttrack", port=0, max_batch=8)
    assert server.batched and server.metadata["batching"]["batched"] and server.metadata["chunk_len"] == 2
    assert server.metadata["codec"] == "DSD-BIN" and server.metadata["env_overrides"] == {"obs_mode": "state"}
    conns = [_Connection() for _ in range(3)]
    replies = server._infer([(c, _request(i, seed=i)) for i, c in enumerate(conns)])
    assert conns[0].policy is not conns[1].policy and conns[0].policy.model is conns[1].policy.model
    for i, reply in enumerate(replies):
        got = unpackb(reply)
        assert got["server_timing"]["batch_size"] == 3
        alone = conns[i].policy.act({k: v for k, v in _request(i).items()})
        np.testing.assert_array_equal(got["actions"], alone)
    # one observation the network cannot take: only its request gets the error
    bad = {"instruction": INSTR}
    replies = server._infer([(conns[0], _request(0)), (conns[1], bad), (conns[2], _request(2))])
    assert replies[1].startswith("error: ShapeError: observation: this policy's state input needs ['state']")
    assert unpackb(replies[0])["actions"].shape == unpackb(replies[2])["actions"].shape == (2, 7)


def test_a_served_checkpoint_records_what_the_in_process_run_records(checkpoint, tmp_path):
    server = PolicyServer(checkpoint, "lighttrack", port=0, max_batch=8, max_wait_ms=5).start()
    try:
        served = run(RunConfig("lighttrack", server.url, episodes=4, env_options=STEPS), tmp_path / "served",
                     execution=Execution(progress=False, workers=2))
    finally:
        server.stop()
    local = run(RunConfig("lighttrack", checkpoint, episodes=4, env_options=STEPS), tmp_path / "local", execution=QUIET)
    assert comparable(tmp_path / "served") == comparable(tmp_path / "local")
    assert (served["codec"], served["decode"], served["temperature"]) == ("DSD-BIN", "argmax", 1.0)
    assert served["settings_hash"] == local["settings_hash"]


def test_sampled_decoding_is_served_per_connection_and_seeded_per_episode(checkpoint, tmp_path):
    server = PolicyServer(checkpoint, "lighttrack", port=0, decode="sample", temperature=0.7).start()
    try:
        assert not server.batched and server._new_policy().model is server._proto.model   # shared, not reloaded
        served = run(RunConfig("lighttrack", server.url, episodes=3, env_options=STEPS), tmp_path / "served",
                     execution=QUIET)
    finally:
        server.stop()
    run(RunConfig("lighttrack", checkpoint, episodes=3, decode="sample", temperature=0.7, env_options=STEPS),
        tmp_path / "local", execution=QUIET)
    assert comparable(tmp_path / "served") == comparable(tmp_path / "local")
    assert (served["decode"], served["temperature"], served["settings"]["decode"]) == ("sample", 0.7, "sample")
    policy = server._proto
    policy.reset(TaskInfo("lighttrack", 0, INSTR, seed=1))
    assert policy.act(_request(0)).shape == (2, 7)
