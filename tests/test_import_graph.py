"""The package's layers import one way (DESIGN.md): actions <- tokenizers <- codecs <- wrappers, envs <- metrics
<- experts <- demos <- suites <- harness <- serving, analysis <- leaderboard, baselines <- studies <- interop <- cli.
Inside baselines, the reference VLA (baselines/vla) never imports the RL baselines (baselines/rl). Every import is
checked, at module level and inside functions."""

import ast
from pathlib import Path

import pytest

import dsd_bench

ROOT = Path(dsd_bench.__file__).parent
MAX_LINES = 450

# the internal packages each layer may import (besides itself and the shared base modules)
BASE = {"errors", "_io", "_threads", "_deprecated", "provenance", "_exact", "_libm", "_libm_kernels", "registry",
        "_config_docs", "_orphans"}
ALLOWED = {
    "actions": set(),
    "tokenizers": {"actions"},
    "codecs": {"actions", "tokenizers"},
    "wrappers": {"actions", "tokenizers", "codecs"},
    "envs": {"actions"},
    "metrics": {"actions", "tokenizers", "codecs"},
    "experts": {"actions", "envs", "metrics"},
    "demos": {"actions", "tokenizers", "codecs", "wrappers", "envs", "metrics", "experts"},
}
ALLOWED["suites"] = ALLOWED["demos"] | {"demos"}
ALLOWED["harness"] = ALLOWED["suites"] | {"suites"}
ALLOWED["serving"] = ALLOWED["harness"] | {"harness"}
ALLOWED["analysis"] = ALLOWED["harness"] | {"harness"}
ALLOWED["leaderboard"] = ALLOWED["serving"] | {"serving", "analysis"}
ALLOWED["baselines"] = ALLOWED["serving"] | {"serving", "analysis"}
ALLOWED["studies"] = ALLOWED["baselines"] | {"baselines", "leaderboard"}
ALLOWED["interop"] = ALLOWED["studies"] | {"studies"}   # the field's tools (vla-eval): the top layer below cli
# rooms inside a layer that one of its siblings must not import
SIBLINGS_FORBIDDEN = {("baselines", "vla"): {"dsd_bench.baselines.rl"}}
TOP = {"", "__init__"}  # dsd_bench/__init__.py registers the env ids


def _layer(path: Path) -> str:
    rel = path.relative_to(ROOT)
    name = rel.parts[0] if len(rel.parts) > 1 else rel.stem
    return "cli" if name.startswith("cli") else name


def _imported_names(path: Path):
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + ([f"{node.module}.{a.name}" for a in node.names] if node.module == "dsd_bench"
                                     else [])
        else:
            continue
        for name in names:
            if name.startswith("dsd_bench."):
                yield node.lineno, name


def _imported_layers(path: Path):
    for line, name in _imported_names(path):
        target = name.split(".")[1]
        yield line, "cli" if target.startswith("cli") else target


def _violations(path: Path, layer: str | None = None):
    layer = _layer(path) if layer is None else layer
    if layer in TOP or layer == "cli" or layer in BASE:
        return []
    allowed = ALLOWED[layer] | BASE | {layer, "__version__"}
    return [f"{path.name}:{line} ({layer}) imports dsd_bench.{target}"
            for line, target in _imported_layers(path) if target not in allowed]


MODULES = sorted(ROOT.rglob("*.py"))


def test_every_layer_is_known():
    assert {_layer(p) for p in MODULES} - TOP - {"cli"} - BASE <= set(ALLOWED)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_point_one_way(path):
    assert _violations(path) == []


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_sibling_rooms_keep_apart(path):
    room = path.relative_to(ROOT).parts[:2]
    forbidden = SIBLINGS_FORBIDDEN.get(room, set())
    assert [f"{line}: {name}" for line, name in _imported_names(path)
            if any(name == f or name.startswith(f + ".") for f in forbidden)] == []


def test_the_checker_catches_an_upward_import_inside_a_function(tmp_path):
    fake = tmp_path / "probe.py"
    fake.write_text("import numpy\nfrom dsd_bench.experts import TaskInfo\n\n\ndef f():\n"
                    "    from dsd_bench.serving import remote\n    import dsd_bench.studies.common\n")
    assert [v.split(" imports ")[1] for v in _violations(fake, "harness")] == ["dsd_bench.serving",
                                                                              "dsd_bench.studies"]


def test_the_checker_sees_a_sibling_import(tmp_path):
    fake = tmp_path / "probe.py"
    fake.write_text("def f():\n    from dsd_bench.baselines.rl import policy\n")
    assert [name for _, name in _imported_names(fake)] == ["dsd_bench.baselines.rl"]


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_is_over_450_lines(path):
    assert len(path.read_text().splitlines()) <= MAX_LINES
