"""The leaderboard: submissions checked against ``leaderboard/schema.json``, re-run here, and a generated README.

A submission is one run of ``dsd-bench run`` on one suite, as JSON in
``leaderboard/submissions/<slug>.json`` (data only). ``leaderboard/README.md`` and
``leaderboard/plots/*.png`` are generated from the submissions by :func:`build`; :func:`check`
verifies that every submission validates and that the README is what :func:`build` would write.

* :func:`make_submission` (:mod:`~dsd_bench.leaderboard.submit`): a submission dict from a
  run's ``summary.json`` (or its directory); per-task, overall and per-episode blocks are
  recomputed from the run's episode records, and ``provenance`` records the run's
  settings (with ``settings_hash``, the hash its records carry), its git commit and
  command, and for a checkpoint policy the SHA-256 of its files and the command that
  rebuilds them.
* :func:`validate_submission` (:mod:`~dsd_bench.leaderboard.schema`): the JSON Schema plus
  the checks a schema cannot state (counts add up, rates and Wilson intervals match the
  counts, the episodes give the blocks, the hash is the settings'); a failure raises
  :class:`SubmissionError` whose message starts with the offending field's JSON path.
* :func:`verify_submission` (:mod:`~dsd_bench.leaderboard.verify`): re-run a submission
  here and compare every episode (success, and LightTrack DTW to 1e-6); the first
  difference is named. :func:`record_verification` sets the row's ``status``:
  ``reproduced`` after a full match, else ``reported``.

A submission records how its policy decoded tokens (``decode``: one of
:data:`~dsd_bench.tokenizers.decoding.DECODINGS`, or ``"n/a"`` for a policy that emits
actions; ``temperature``). Both are optional: a submission without them decoded by
``argmax`` at temperature 1 (``"n/a"`` for the built-in ``scripted`` and ``random``
policies, which decode no tokens). The tables show them in a ``decode`` column (``-``
for ``"n/a"``; ``sample T=0.5`` where the temperature is not 1), and each row's status
with a link to its command and provenance.

A committed robustness study (``leaderboard/robustness_study/study.json``, ``dsd-bench study robustness``) adds
its table (:mod:`~dsd_bench.leaderboard.robustness_table`): one row per method, one column per perturbation axis,
the drop against the control with the study's interval; without one there is no such section.

>>> import json, tempfile, pathlib
>>> board = pathlib.Path(tempfile.mkdtemp())
>>> (board / "schema.json").write_text(SCHEMA_PATH.read_text()) > 0
True
>>> print(render_readme([]).splitlines()[-1])
No submissions yet.
>>> try:
...     validate_submission({"schema_version": 2}, board)
... except SubmissionError as exc:
...     print(str(exc).split(":")[0])
submission $
"""

from __future__ import annotations

from dsd_bench.leaderboard.readme import build, check, decode_cell, find_studies, read_submissions, render_readme
from dsd_bench.leaderboard.robustness_table import StudyFileError, read_robustness, render_robustness
from dsd_bench.leaderboard.schema import (DEFAULT_DIR, DTW_TOLERANCE, SCHEMA_PATH, SCHEMA_VERSION, STATUSES,
                                          SubmissionError, files_digest, load_schema, policy_kind, slugify,
                                          validate_submission)
from dsd_bench.leaderboard.submit import checkpoint_files, make_submission, submit
from dsd_bench.leaderboard.verify import (VerifyResult, episode_differences, record_verification, required_extras,
                                          resolve_submission, verify_submission)

__all__ = ["SubmissionError", "SCHEMA_PATH", "SCHEMA_VERSION", "DEFAULT_DIR", "STATUSES", "DTW_TOLERANCE", "slugify",
           "load_schema", "validate_submission", "policy_kind", "files_digest", "make_submission", "submit",
           "checkpoint_files", "render_readme", "build", "check", "find_studies", "decode_cell", "read_submissions",
           "StudyFileError", "read_robustness", "render_robustness", "VerifyResult", "verify_submission", "episode_differences", "record_verification", "required_extras",
           "resolve_submission"]
