"""The package tree shows its layers, and each layer imports only the layers before it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import basil_gp

PACKAGE = Path(basil_gp.__file__).parent
# Lowest first: a module may import its own layer and those before it, never one after.
# The package root re-exports the public API of every layer, so it sits with the top one.
LAYERS = ("base", "language", "engine", "search", "app")


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if p != PACKAGE / "__init__.py")


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else LAYERS[-1]


def _upward_imports(source: str, module: str, is_package: bool = False) -> list[str]:
    """The imports of ``module`` (its source, lazy imports included) from a higher layer."""
    package = module.split(".") if is_package else module.split(".")[:-1]
    own = LAYERS.index(_layer(module))
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                targets = [".".join(base + ([node.module] if node.module else []))]
            else:
                targets = [node.module or ""]
        elif isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        else:
            continue
        found += [
            f"line {node.lineno}: {target}"
            for target in targets
            if target.split(".")[0] == "basil_gp" and LAYERS.index(_layer(target)) > own
        ]
    return found


def test_every_module_sits_in_a_layer():
    loose = [p.name for p in PACKAGE.glob("*.py") if p.name != "__init__.py"]
    assert not loose, f"modules outside the layers: {loose}"
    packages = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists())
    assert packages == sorted(LAYERS)


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_go_down_the_layers(path):
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    is_package = parts[-1] == "__init__"
    module = ".".join(parts[:-1] if is_package else parts)
    upward = _upward_imports(path.read_text(encoding="utf-8"), module, is_package)
    assert not upward, f"{module} imports a layer above its own: {upward}"


def test_an_upward_import_is_caught():
    lazy = "def f():\n    from ..search import toolbox\n    from .errors import TaskError\n"
    assert _upward_imports(lazy, "basil_gp.base.tasks") == ["line 2: basil_gp.search"]
    assert _upward_imports("import basil_gp.app.cli\n", "basil_gp.engine.rollouts") == [
        "line 1: basil_gp.app.cli"
    ]
    assert _upward_imports("from .. import __version__\n", "basil_gp.app.cli") == []
    assert _upward_imports("from .. import __version__\n", "basil_gp.search.toolbox") == [
        "line 1: basil_gp"
    ]
