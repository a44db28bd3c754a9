"""The only part of aquasim that talks to Blender.

`build_scene` turns a SceneDescription into Blender state; `render_stereo`
renders both cameras of the rig at one frame (`render_view` one camera) and
returns their passes as numpy arrays; `auto_expose` meters a sequence's exposure. The
layer knows nothing of the dataset layout and makes no random choice.
"""

from aquasim.errors import AquaSimError

try:
    import bpy  # noqa: F401  (the one guarded import of Blender)
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise AquaSimError(
        "Blender's Python module is missing: `pip install bpy==5.0.1` (CPython 3.11 only), or run `make install`"
    ) from exc

from aquasim.render.blender.build import BuiltScene, build_scene  # noqa: E402
from aquasim.render.blender.device import select_device  # noqa: E402
from aquasim.render.blender.render import auto_expose, blender_version, render_stereo, render_view  # noqa: E402

__all__ = [
    "BuiltScene",
    "auto_expose",
    "build_scene",
    "render_stereo",
    "render_view",
    "blender_version",
    "select_device",
]
