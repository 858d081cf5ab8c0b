"""Checkpoint formats live in a Registry (group dsd_bench.checkpoint_formats) and behave as before it."""

import json

import pytest

from dsd_bench.errors import UnknownNameError
from dsd_bench.harness import policies
from dsd_bench.registry import IN_PROCESS, Registry


@pytest.fixture
def fmt(request):
    """A format name that is unregistered again after the test."""
    request.addfinalizer(lambda: policies.CHECKPOINT_FORMATS.unregister("test-format"))
    return "test-format"


def _checkpoint(tmp_path, fmt):
    (tmp_path / "config.json").write_text(json.dumps({"format": fmt}))
    return tmp_path


def test_the_registry_is_the_entry_point_group_and_holds_the_built_ins():
    reg = policies.CHECKPOINT_FORMATS
    assert isinstance(reg, Registry)
    assert reg.group == policies.CHECKPOINT_FORMATS_GROUP == "dsd_bench.checkpoint_formats"
    origins = policies.checkpoint_formats()
    assert {"dsd-bench-vla", "dsd-bench-sb3"} <= set(origins)
    assert "dsd_bench.baselines:load_checkpoint_policy" in origins["dsd-bench-vla"]


def test_a_registered_loader_loads_its_checkpoints_and_a_later_one_replaces_it(tmp_path, fmt):
    policies.register_checkpoint_format(fmt, lambda path, **kw: ("first", path, kw))
    policies.register_checkpoint_format(fmt, lambda path, **kw: ("second", path, kw))
    assert policies.checkpoint_formats()[fmt] == IN_PROCESS
    assert policies.load_checkpoint(_checkpoint(tmp_path, fmt), decode="median") == ("second", tmp_path,
                                                                                      {"decode": "median"})


@pytest.mark.parametrize("name, loader, err, match", [
    ("", lambda p: None, UnknownNameError, r"checkpoint format: expected a non-empty name, received ''"),
    (None, lambda p: None, UnknownNameError, r"received None"),
    ("test-format", "not callable", TypeError, r"checkpoint format 'test-format': expected a callable loader, "
                                               r"received str"),
])
def test_a_bad_registration_is_refused(name, loader, err, match, fmt):
    with pytest.raises(err, match=match):
        policies.register_checkpoint_format(name, loader)
    assert fmt not in policies.checkpoint_formats()


def test_an_unknown_format_names_the_known_ones(tmp_path):
    with pytest.raises(policies.CheckpointFormatError, match=r"format 'nope' is unknown; expected one of \[.*"
                                                             r"'dsd-bench-vla'.*\] \(is the package that writes it"):
        policies.load_checkpoint(_checkpoint(tmp_path, "nope"))
