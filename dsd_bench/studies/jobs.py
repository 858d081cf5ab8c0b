"""The job pool every study shares: one process start method, one seed list, one resume rule.

* :func:`seed_list`: the training seeds of a study (``0..N-1`` for a count);
* :class:`JobPool`: jobs side by side in worker processes started with :data:`START_METHOD`
  (in this process for ``jobs <= 1``), which end with the process that started them;
* :func:`finished_run`: the resume rule: a harness run is done when its summary is
  written and its episodes file holds every episode asked for; a rerun skips it.

>>> seed_list(3), seed_list([4, 2])
([0, 1, 2], [4, 2])
>>> with JobPool(1) as pool:
...     pool.map(abs, [-1, 2]), sorted(pool.as_completed(abs, [-3, 4]))
([1, 2], [(-3, 3), (4, 4)])
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from dsd_bench.errors import ArgumentTypeError, OutOfRangeError

__all__ = ["START_METHOD", "seed_list", "JobPool", "finished_run"]

#: How worker processes start: a fresh interpreter per worker (portable, and safe with torch's and tqdm's threads).
START_METHOD = "spawn"


def seed_list(seeds) -> list[int]:
    """``0..seeds-1`` for a count, else the given seeds as ints.

    >>> seed_list(-1)
    Traceback (most recent call last):
    ...
    dsd_bench.errors.OutOfRangeError: seeds: expected a count >= 0 or a list of seeds, received -1
    """
    if isinstance(seeds, bool):
        raise ArgumentTypeError(f"seeds: expected a count or a list of seeds, received {seeds!r}")
    if isinstance(seeds, int):
        if seeds < 0:
            raise OutOfRangeError(f"seeds: expected a count >= 0 or a list of seeds, received {seeds!r}")
        return list(range(seeds))
    return [int(s) for s in seeds]


def _worker_start(parent_pid: int) -> None:
    from dsd_bench._orphans import die_with_parent

    if not die_with_parent(parent_pid):
        os._exit(1)   # the study is gone already: start no job for it


class JobPool:
    """``jobs`` worker processes (:data:`START_METHOD`) as a context manager; ``jobs <= 1`` runs in this process.

    A killed study takes its workers with it (:func:`dsd_bench._orphans.die_with_parent`), so a resumed
    one never races a leftover worker over the same run.
    """

    def __init__(self, jobs: int):
        self.jobs = int(jobs)
        self._pool = None

    def __enter__(self) -> "JobPool":
        if self.jobs > 1:
            self._pool = ProcessPoolExecutor(self.jobs, mp_context=get_context(START_METHOD),
                                             initializer=_worker_start, initargs=(os.getpid(),))
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def map(self, fn, items) -> list:
        """``[fn(item) for item in items]``, in the items' order."""
        items = list(items)
        return list(self._pool.map(fn, items)) if self._pool else [fn(item) for item in items]

    def as_completed(self, fn, items):
        """``(item, fn(item))`` pairs as each job finishes (in order without workers)."""
        items = list(items)
        if self._pool is None:
            for item in items:
                yield item, fn(item)
            return
        futures = {self._pool.submit(fn, item): i for i, item in enumerate(items)}
        for fut in as_completed(futures):
            yield items[futures[fut]], fut.result()


def finished_run(run_dir, episodes: int) -> bool:
    """Whether the harness run in ``run_dir`` is done: ``summary.json`` written and ``episodes`` records kept."""
    from dsd_bench.harness.runner import EPISODES_FILE, SUMMARY_FILE

    run_dir = Path(run_dir)
    records = run_dir / EPISODES_FILE
    if not (run_dir / SUMMARY_FILE).exists() or not records.exists():
        return False
    with open(records) as f:
        return sum(1 for line in f if line.strip()) >= episodes
