"""marvis's package layout is its layering (docs/architecture.md): a module imports only its own floor or lower ones."""

from __future__ import annotations

import pytest

from tests.layering import imported, modules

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


@pytest.mark.parametrize("module, tree", list(modules("marvis")), ids=lambda v: v if isinstance(v, str) else "")
def test_marvis_imports_only_its_own_floor_or_lower_ones(module, tree):
    own = floor_of(module)
    for target in imported(tree, "marvis"):
        top = target.split(".")[0]
        assert top not in ("bench", "tests", "aquasim", "bpy", "mathutils"), f"{module} imports {target}"
        if top == "marvis" and target != "marvis.__version__":
            assert floor_of(target) <= own, f"{module} (floor {own}) imports {target} (floor {floor_of(target)})"


def test_every_marvis_module_has_a_floor():
    names = {name for name, _ in modules("marvis")}
    assert {"marvis.nn.model", "marvis.data.manifest", "marvis.training.train", "marvis.deploy.predict"} <= names
    for name in names:
        floor_of(name)
