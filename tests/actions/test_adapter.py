"""ActionAdapter lives in dsd_bench.actions (it needs only the action layout) and is re-exported by the wrappers."""

import ast
import warnings
from pathlib import Path

import numpy as np
import pytest

import dsd_bench.actions.adapter as adapter_module
from dsd_bench.actions import ActionLayout
from dsd_bench.actions.adapter import ActionAdapter
from dsd_bench.errors import AdapterError


def test_the_wrappers_names_are_the_same_class_without_a_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from dsd_bench.wrappers import ActionAdapter as from_wrappers
        from dsd_bench.wrappers.adapters import ActionAdapter as from_adapters
    assert from_wrappers is ActionAdapter and from_adapters is ActionAdapter
    assert ActionAdapter.__module__ == "dsd_bench.actions.adapter"


def test_it_imports_only_the_actions_layer_and_the_errors():
    tree = ast.parse(Path(adapter_module.__file__).read_text())
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module}
    assert {m for m in imported if m.startswith("dsd_bench")} == {"dsd_bench.actions.layout", "dsd_bench.errors"}


def test_a_linear_adapter_round_trips_and_checks_its_units():
    adapter = ActionAdapter.linear("probe", ActionLayout(rotation="none"), units=[0.05] * 3 + [1.0])
    raw = np.array([0.01, -0.02, 0.0, 1.0])
    np.testing.assert_allclose(adapter.to_raw(adapter.to_native(raw)), raw)
    with pytest.raises(AdapterError, match=r"adapter 'probe': units must be non-zero, received \[0.05, 0.0, 0.05, 1.0\]"):
        ActionAdapter.linear("probe", ActionLayout(rotation="none"), units=[0.05, 0.0, 0.05, 1.0])
