"""Save a built scene as a .blend that renders, in Blender's own window, what `aquasim render` renders.

build_scene already keys every per-frame state (the Ocean modifier's time, the
floating objects riding it, both cameras along the trajectory); this adds the
colour render's settings and the names a user looks for, and writes the file
with relative paths and anything external packed, so it opens on another machine.
"""

from __future__ import annotations

import os
from pathlib import Path

import bpy

from aquasim.contract.output_file import temporary_sibling
from aquasim.errors import AquaSimError
from aquasim.render.blender.build import BuiltScene, blender_frame, show_caustics
from aquasim.render.blender.render import configure_colour_render, use_views
from aquasim.scene.description import INTERFACE_ID, SceneDescription

#: Custom properties on every object of the saved file: what the dataset calls it.
CATEGORY_PROPERTY = "aquasim_category"
INSTANCE_PROPERTY = "aquasim_instance_id"


def _name_objects(desc: SceneDescription) -> None:
    """Each object's category and instance id as custom properties (its pass_index is the id too)."""
    for obj in desc.objects:
        blender_object = next(o for o in bpy.data.objects if o.type == "MESH" and o.pass_index == obj.instance_id)
        blender_object[CATEGORY_PROPERTY] = obj.category
        blender_object[INSTANCE_PROPERTY] = obj.instance_id
    for name, category, instance in (("water", "water", INTERFACE_ID), ("floor", "floor", 0)):
        if name in bpy.data.objects:
            bpy.data.objects[name][CATEGORY_PROPERTY] = category
            bpy.data.objects[name][INSTANCE_PROPERTY] = instance


def save_blend(built: BuiltScene, desc: SceneDescription, path: Path) -> None:
    """Write path atomically: colour-render settings, both cameras as the views of one multiview render (as
    aquasim renders them: the second view's noise depends on it), frame 0 current, 8-bit RGB PNG output.
    Sun caustics are frame 0's at every frame: the file holds one caustic map, packed."""
    scene = built.scene
    configure_colour_render(built, desc.seed)
    use_views(built, (0, 1))
    scene.frame_set(blender_frame(0))
    show_caustics(built, 0)
    if built.caustic_image is not None:
        built.caustic_image.pack()  # a generated image would be saved empty
    image = scene.render.image_settings
    image.media_type = "IMAGE"
    image.file_format = "PNG"
    image.color_mode = "RGB"
    image.color_depth = "8"
    image.views_format = "INDIVIDUAL"  # one file per camera, named by its view's suffix
    scene.render.filepath = "//render/"  # F12 / Ctrl+F12 output beside the file, wherever it is opened
    _name_objects(desc)
    for modifier in (m for o in bpy.data.objects for m in o.modifiers if m.type == "OCEAN"):
        modifier.filepath = "//ocean_cache"  # the bake folder (none is baked) defaults to this machine's temp
    bpy.ops.file.pack_all()
    path = Path(path).resolve()
    tmp = temporary_sibling(path)
    try:
        result = bpy.ops.wm.save_as_mainfile(
            filepath=str(tmp), check_existing=False, relative_remap=True, compress=True
        )
    except RuntimeError as exc:
        tmp.unlink(missing_ok=True)
        raise AquaSimError(f"--out {path}: Blender could not save there ({exc})") from None
    if result != {"FINISHED"} or not tmp.is_file():
        tmp.unlink(missing_ok=True)
        raise AquaSimError(f"--out {path}: Blender could not save there")
    os.replace(tmp, path)
