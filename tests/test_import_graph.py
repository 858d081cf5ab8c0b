"""The package's layers import one way (DESIGN.md): actions <- tokenizers <- codecs <- wrappers, envs <- experts
<- demos <- eval <- baselines <- studies <- cli. Every import is checked, at module level and inside functions."""

import ast
from pathlib import Path

import pytest

import dsd_bench

ROOT = Path(dsd_bench.__file__).parent
MAX_LINES = 450

# the internal packages each layer may import (besides itself and the shared base modules)
BASE = {"errors", "_io", "_threads", "_deprecated", "provenance", "_exact", "registry", "_config_docs"}
ALLOWED = {
    "actions": set(),
    "tokenizers": {"actions"},
    "codecs": {"actions", "tokenizers"},
    "wrappers": {"actions", "tokenizers", "codecs"},
    "envs": {"actions"},
    "metrics": {"actions", "tokenizers", "codecs"},
    "experts": {"actions", "envs", "metrics"},
    "demos": {"actions", "tokenizers", "codecs", "wrappers", "envs", "metrics", "experts"},
    "eval": {"actions", "tokenizers", "codecs", "wrappers", "envs", "metrics", "experts", "demos"},
    "leaderboard": {"actions", "tokenizers", "codecs", "wrappers", "envs", "metrics", "experts", "demos", "eval"},
    "baselines": {"actions", "tokenizers", "codecs", "wrappers", "envs", "metrics", "experts", "demos", "eval"},
    "studies": {"actions", "tokenizers", "codecs", "wrappers", "envs", "metrics", "experts", "demos", "eval",
                "baselines", "leaderboard"},
}
TOP = {"", "__init__"}  # dsd_bench/__init__.py registers the env ids


def _layer(path: Path) -> str:
    rel = path.relative_to(ROOT)
    name = rel.parts[0] if len(rel.parts) > 1 else rel.stem
    return "cli" if name.startswith("cli") else name


def _imported_layers(path: Path):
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
            parts = name.split(".")
            if parts[0] == "dsd_bench" and len(parts) > 1:
                target = parts[1]
                yield node.lineno, "cli" if target.startswith("cli") else target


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


def test_the_checker_catches_an_upward_import_inside_a_function(tmp_path):
    fake = tmp_path / "probe.py"
    fake.write_text("import numpy\nfrom dsd_bench.experts import TaskInfo\n\n\ndef f():\n"
                    "    from dsd_bench.baselines import vla\n    import dsd_bench.studies.common\n")
    assert [v.split(" imports ")[1] for v in _violations(fake, "eval")] == ["dsd_bench.baselines",
                                                                           "dsd_bench.studies"]


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_is_over_450_lines(path):
    assert len(path.read_text().splitlines()) <= MAX_LINES
