"""marvis's package layout is its layering (docs/architecture.md): a module imports only its own floor or lower ones."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# Floors, lowest first. The base modules (errors, files, config, device and the package's version) serve every floor.
FLOORS = (
    ("marvis", "marvis.errors", "marvis.files", "marvis.config", "marvis.device"),
    ("marvis.nn",),
    ("marvis.data",),
    ("marvis.training",),
    ("marvis.deploy",),
    ("marvis.studies",),
    ("marvis.cli",),
)


def floor_of(module: str) -> int:
    """The floor of the longest matching prefix of a dotted module name."""
    matches = [
        (len(name), floor)
        for floor, names in enumerate(FLOORS)
        for name in names
        if module == name or module.startswith(name + ".")
    ]
    return max(matches)[1]


def modules():
    for path in sorted((ROOT / "marvis").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        yield name, ast.parse(path.read_text(), str(path))


def imported(tree: ast.AST):
    """Every module a tree imports, at any depth (marvis imports torch lazily inside functions)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module
            if node.module == "marvis":
                yield from (f"marvis.{alias.name}" for alias in node.names)


@pytest.mark.parametrize("module, tree", list(modules()), ids=lambda v: v if isinstance(v, str) else "")
def test_marvis_imports_only_its_own_floor_or_lower_ones(module, tree):
    own = floor_of(module)
    for target in imported(tree):
        top = target.split(".")[0]
        assert top not in ("bench", "tests", "aquasim", "bpy", "mathutils"), f"{module} imports {target}"
        if top == "marvis" and target != "marvis.__version__":
            assert floor_of(target) <= own, f"{module} (floor {own}) imports {target} (floor {floor_of(target)})"


def test_every_marvis_module_has_a_floor():
    names = {name for name, _ in modules()}
    assert {"marvis.nn.model", "marvis.data.manifest", "marvis.training.train", "marvis.deploy.predict"} <= names
    for name in names:
        floor_of(name)
