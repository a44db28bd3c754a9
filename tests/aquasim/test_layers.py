"""The package layout is the layering: a module imports only from its own layer or lower ones (docs/architecture.md)."""

from __future__ import annotations

import pytest

from tests.layering import imported, modules

# Lowest first. errors, progress and the package's version are shared by every layer.
LAYERS = (
    "aquasim",
    "aquasim.errors",
    "aquasim.progress",
    "aquasim.contract",
    "aquasim.sensors",
    "aquasim.scene",
    "aquasim.render",
    "aquasim.dataset",
    "aquasim.cli",
)
SHARED = {"aquasim", "aquasim.errors", "aquasim.progress"}


def _layer(module: str) -> int:
    """Index of the longest layer prefix of a dotted module name."""
    matches = [i for i, name in enumerate(LAYERS) if module == name or module.startswith(name + ".")]
    return max(matches, key=lambda i: len(LAYERS[i]))


@pytest.mark.parametrize("module, tree", list(modules("aquasim")), ids=lambda v: v if isinstance(v, str) else "")
def test_aquasim_imports_only_its_own_layer_or_lower_ones(module, tree):
    own = _layer(module)
    for target in imported(tree, "aquasim"):
        if target.split(".")[0] in ("bpy", "mathutils"):
            assert module.startswith("aquasim.render.blender"), f"{module} imports {target}: only render/blender may"
        assert target.split(".")[0] != "torch", f"{module} imports torch"
        if target.startswith("aquasim") and target not in SHARED and _layer(target) not in map(_layer, SHARED):
            assert _layer(target) <= own, f"{module} ({LAYERS[own]}) imports {target} ({LAYERS[_layer(target)]})"


@pytest.mark.parametrize("module, tree", list(modules("marvis")), ids=lambda v: v if isinstance(v, str) else "")
def test_marvis_reads_the_dataset_on_disk_and_never_imports_aquasim_or_blender(module, tree):
    for target in imported(tree, "marvis"):
        assert target.split(".")[0] not in ("aquasim", "bpy", "mathutils"), f"{module} imports {target}"
