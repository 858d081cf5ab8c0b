import json

import pytest

from dsd_bench.errors import ArgumentTypeError, OutOfRangeError
from dsd_bench.studies.jobs import START_METHOD, JobPool, finished_run, seed_list


def _square(x):
    return x * x


def test_seed_list_counts_from_zero_or_keeps_the_given_seeds():
    assert seed_list(0) == [] and seed_list(2) == [0, 1] and seed_list((3, "1")) == [3, 1]


@pytest.mark.parametrize("bad, error, message", [(-2, OutOfRangeError, r"seeds: expected a count >= 0 .*received -2"),
                                                  (True, ArgumentTypeError, r"seeds: expected a count .*received True")])
def test_seed_list_refuses_a_bad_count(bad, error, message):
    with pytest.raises(error, match=message):
        seed_list(bad)


@pytest.mark.parametrize("jobs", [1, 2])
def test_pool_gives_the_same_results_in_process_and_in_workers(jobs):
    with JobPool(jobs) as pool:
        assert pool.map(_square, [3, 1, 2]) == [9, 1, 4]
        assert sorted(pool.as_completed(_square, [3, 1])) == [(1, 1), (3, 9)]
    assert START_METHOD == "spawn"


def test_a_run_is_finished_with_its_summary_and_every_episode(tmp_path):
    assert not finished_run(tmp_path / "none", 1)
    (tmp_path / "episodes.jsonl").write_text("\n".join(json.dumps({"episode": e}) for e in range(3)) + "\n\n")
    assert not finished_run(tmp_path, 3)               # no summary yet: the harness did not finish
    (tmp_path / "summary.json").write_text("{}")
    assert finished_run(tmp_path, 3) and not finished_run(tmp_path, 4)
