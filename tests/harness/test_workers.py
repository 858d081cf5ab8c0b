"""Episodes side by side (EpisodeWorker.play_many): the same records as one episode at a time, and as 2 workers."""

from pathlib import Path

import pytest

pytest.importorskip("torch")

from dsd_bench.harness import workers  # noqa: E402
from dsd_bench.harness.config import Execution, RunConfig  # noqa: E402
from dsd_bench.harness.records import episode_key, read_records  # noqa: E402
from dsd_bench.harness.runner import run  # noqa: E402
from dsd_bench.suites import get_suite  # noqa: E402

CKPT = Path(__file__).resolve().parents[1] / "golden" / "checkpoints" / "dsd-bin"


def _records(out):
    return [{k: v for k, v in r.items() if k != "wall_time_s"}
            for r in sorted(read_records(out / "episodes.jsonl"), key=episode_key)]


def _run(out, workers_=1):
    config = RunConfig("lighttrack", str(CKPT), episodes=5, decode="median", env_options={"max_steps": 25})
    run(config, out, execution=Execution(workers=workers_, progress=False, log=lambda *a: None))
    return _records(out)


def test_side_by_side_episodes_record_what_one_at_a_time_records(tmp_path, monkeypatch):
    side_by_side = _run(tmp_path / "slots")
    monkeypatch.setattr(workers, "EPISODE_SLOTS", 1)
    assert _run(tmp_path / "one") == side_by_side and len(side_by_side) == 5


def test_two_workers_record_what_one_records(tmp_path):
    assert _run(tmp_path / "two", workers_=2) == _run(tmp_path / "one")


def test_a_worker_plays_its_batch_side_by_side_only_for_a_batching_policy():
    scripted = workers.EpisodeWorker(workers.EpisodeSpec(get_suite("lighttrack"), "scripted",
                                                         env_options={"max_steps": 3}))
    results = scripted.play_many([(0, 0, 1), (0, 1, 2)])
    assert scripted.slots == 1 and [r["steps"] for r in results] == [3, 3]
    vla = workers.EpisodeWorker(workers.EpisodeSpec(get_suite("lighttrack"), str(CKPT),
                                                    env_options={"max_steps": 4}))
    assert vla.slots == 1   # not known before its policy is loaded
    results = vla.play_many([(0, e, e) for e in range(3)])
    assert vla.slots == workers.EPISODE_SLOTS and [r["steps"] for r in results] == [4, 4, 4]
    assert [vla.play((0, e, e))["steps"] for e in range(3)] == [4, 4, 4]
    bad = vla.play_many([(7, 0, 0), (0, 1, 1)])   # an input error stops the run: every item reports it
    assert all("task_id" in str(r["error"]) for r in bad)
    scripted.close()
    vla.close()
