"""Every deprecation shim (moved names, env ids, call forms) names the release that removes it."""

import ast
import importlib
import re
import warnings
from pathlib import Path

import gymnasium as gym
import pytest

import dsd_bench
from dsd_bench._deprecated import MOVED_MODULES, REMOVED_IN, moved_to, removal

PACKAGE = Path(dsd_bench.__file__).parent

MOVED = {   # old module -> (new module, the names it forwards)
    "dsd_bench.demos.tracker": ("dsd_bench.experts.tracker", ["OperatorStyle", "PathTracer"]),
    "dsd_bench.baselines.scripted": ("dsd_bench.experts.lighttrack", ["LightTrackScriptedPolicy", "demo_mean_path"]),
    "dsd_bench.baselines.libero_scripted": ("dsd_bench.experts.libero", [
        "ScriptedLiberoPolicy", "LiberoSpatialScriptedPolicy", "LiberoObjectScriptedPolicy",
        "LiberoGoalScriptedPolicy", "LiberoLongScriptedPolicy", "PLANNERS", "plan", "grasp_height"]),
    "dsd_bench.baselines.bridge_scripted": ("dsd_bench.experts.bridge", ["BridgeScriptedPolicy", "pick_place"]),
}
DEPRECATED_ENV_IDS = ["DSD/LIBERO-Long-v0"]
VERSION = re.escape(f"removed in dsd-bench {REMOVED_IN}")


def test_the_removal_version_is_a_later_release():
    assert REMOVED_IN == "0.2.0" and removal() == "removed in dsd-bench 0.2.0"
    assert tuple(map(int, REMOVED_IN.split("."))) > tuple(map(int, dsd_bench.__version__.split(".")))


def test_the_list_holds_every_moved_to_shim():
    """A new ``moved_to`` module must be added to MOVED (and so to the test below)."""
    found = {".".join(("dsd_bench",) + p.relative_to(PACKAGE).with_suffix("").parts)
             for p in PACKAGE.rglob("*.py") if p.name != "_deprecated.py" and "moved_to(" in p.read_text()}
    assert found == set(MOVED)


def _deprecation_warnings():
    """``(path, line, message source)`` of every ``warnings.warn(..., DeprecationWarning, ...)`` in the package."""
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text()
        for node in ast.walk(ast.parse(text)):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "warn"
                    and len(node.args) > 1 and getattr(node.args[1], "id", None) == "DeprecationWarning"):
                yield path.relative_to(PACKAGE).as_posix(), node.lineno, ast.get_source_segment(text, node.args[0])


def test_every_deprecation_warning_names_the_removal_version():
    """Each shim, listed here or added later, says 'removed in dsd-bench <REMOVED_IN>' (or builds it)."""
    found = list(_deprecation_warnings())
    assert {"_deprecated.py", "envs/libero_style.py", "harness/runner.py"} <= {path for path, _, _ in found}
    silent = [(path, line) for path, line, message in found
              if not any(s in message for s in ("removed in dsd-bench", "removal(", "REMOVED_IN"))]
    assert silent == []


@pytest.mark.parametrize("old", sorted(MOVED))
def test_each_moved_name_warns_with_the_version_and_forwards(old):
    new, names = MOVED[old]
    module = importlib.import_module(old)
    assert module.__doc__.startswith(f"Deprecated: moved to :mod:`{new}`; this alias is removed in dsd-bench 0.2.0")
    for name in names:
        with pytest.warns(DeprecationWarning, match=rf"^{re.escape(f'{old}.{name} moved to {new}.{name}')}.*{VERSION}"):
            value = getattr(module, name)
        assert value is getattr(importlib.import_module(new), name)
    with pytest.raises(AttributeError, match=rf"module '{re.escape(old)}' has no attribute 'nothing_here'"):
        module.nothing_here


@pytest.mark.parametrize("old", sorted(MOVED_MODULES))
def test_each_moved_module_imports_under_its_old_name_with_a_warning(old):
    import sys

    new = MOVED_MODULES[old]
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=rf"^module {re.escape(old)} moved to {re.escape(new)}; .*{VERSION}"):
        module = importlib.import_module(old)
    assert module is importlib.import_module(new)
    assert not (PACKAGE.parent / (old.replace(".", "/") + ".py")).exists()   # the alias is not a stale file


def test_the_old_eval_package_is_an_empty_alias():
    eval_package = importlib.import_module("dsd_bench.eval")
    assert "dsd_bench.harness" in eval_package.__doc__ and removal() in eval_package.__doc__
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from dsd_bench.eval import stats
    assert stats.__name__ == "dsd_bench.metrics.stats"
    with pytest.raises(ModuleNotFoundError, match="dsd_bench.eval.nothing_here"):
        importlib.import_module("dsd_bench.eval.nothing_here")


def test_moved_to_takes_an_explicit_version():
    getter = moved_to("json", ["dumps"], old="old_json", removed_in="9.9.9")
    with pytest.warns(DeprecationWarning, match=r"old_json.dumps moved to json.dumps; .*removed in dsd-bench 9\.9\.9"):
        getter("dumps")


@pytest.mark.filterwarnings("ignore:.*is out of date")  # gymnasium's own note on a v0 with a v1
@pytest.mark.parametrize("env_id", DEPRECATED_ENV_IDS)
def test_each_deprecated_env_id_warns_with_the_version(env_id):
    with pytest.warns(DeprecationWarning, match=rf"{re.escape(env_id)} is deprecated and {VERSION}"):
        env = gym.make(env_id, task_id=0, obs_mode="state")
    env.close()


def test_the_flat_run_form_warns_with_the_version(tmp_path):
    from dsd_bench.harness.runner import run

    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        with pytest.raises(DeprecationWarning, match=rf"run\(suite, policy, \*\*keywords\) is deprecated and {VERSION}"):
            run("lighttrack", "random", episodes=1, out=tmp_path)
