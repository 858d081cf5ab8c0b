from dataclasses import dataclass

import pytest

from dsd_bench._config_docs import field_docs
from dsd_bench.errors import ArgumentTypeError


@dataclass
class _Base:
    jobs: int = 2
    """processes   side by side"""
    quiet: bool = False


@dataclass
class _Child(_Base):
    seeds: int = 5
    """training seeds"""
    jobs: int = 3
    """jobs, the child's own words"""


def test_docs_fold_whitespace_skip_undocumented_fields_and_merge_the_bases():
    assert field_docs(_Base) == {"jobs": "processes side by side"}
    assert field_docs(_Child) == {"jobs": "jobs, the child's own words", "seeds": "training seeds"}


def test_the_old_import_path_still_works():
    from dsd_bench.baselines.vla.config import field_docs as old

    assert old is field_docs


@pytest.mark.parametrize("bad", [3, _Base(), dict])
def test_only_a_dataclass_has_field_docs(bad):
    with pytest.raises(ArgumentTypeError, match=r"field_docs: expected a dataclass \(the class itself\), received"):
        field_docs(bad)
