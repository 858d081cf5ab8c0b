"""LIBERO-style demos: the Long suite's come from DSD/LIBERO-Long-v1 and say so."""

from __future__ import annotations

import json

import pytest

from dsd_bench.demos.libero_style import generate_libero_dataset
from dsd_bench.errors import UnknownNameError


def test_long_demos_are_v1_and_record_the_env_id(tmp_path):
    path, kept, tried = generate_libero_dataset(tmp_path, "long", states_per_task=1, tasks=[5], progress=False)
    meta = json.loads((path / "generation.json").read_text())
    assert (kept, tried, path.name) == (1, 1, "libero-long-scripted-v1")
    assert meta["env_id"] == "DSD/LIBERO-Long-v1" and meta["tasks"] == [5]


def test_unknown_suite_names_the_choices(tmp_path):
    with pytest.raises(UnknownNameError, match=r"suite: expected one of \['spatial', 'object', 'goal', 'long'\], "
                                               r"received 'long-v0'"):
        generate_libero_dataset(tmp_path, "long-v0", states_per_task=1, progress=False)
