"""SceneDescription -> Blender scene: water body, floor, objects, sky, sun and the stereo cameras.

Instance ids go into `pass_index`, so the Object Index pass is the label image.
The water is one closed mesh with two materials: the interface (top faces)
refracts and reflects; the closing faces (sides and bottom) are fully
transparent, so every pass looks straight through them, and they only bound
the volume.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix, Vector

from aquasim.errors import AquaSimError
from aquasim.render.blender.device import select_device
from aquasim.render.caustics import caustic_map
from aquasim.render.settings import RenderSettings
from aquasim.scene.camera import CV_TO_BLENDER_CAMERA
from aquasim.scene.description import (
    BUNDLED_HDRIS,
    INTERFACE_ID,
    Environment,
    Floor,
    Light,
    Material,
    SceneDescription,
    SceneObject,
    Water,
)
from aquasim.scene.floating import float_on_surface, footprint, rides_hull, with_hull_on_surface
from aquasim.scene.seabed import RELIEFS, Detail, detail_region, floor_mesh, seagrass_blades
from aquasim.scene.water import adaptive_water_body_mesh, grid_top_vertices, water_body_mesh


@dataclass
class BuiltScene:
    """Handles into the Blender scene that the renderer needs."""

    scene: bpy.types.Scene
    cameras: tuple[bpy.types.Object, bpy.types.Object]
    settings: RenderSettings
    volume_scales: list  # the water materials' Value nodes that scale their volume densities
    object_poses: dict  # instance id -> (n_frames + 1, 4, 4) poses as keyed, floating ones riding the waves
    virtual_source_material: bpy.types.Material
    sun: bpy.types.Object
    compute_device: str  # 'CPU' or the Cycles GPU backend in use
    shutter: float = 0.0  # the colour image's motion blur: the fraction of a frame the shutter is open
    exposure_ev: float = 0.0  # the colour image's film exposure, in stops (auto_expose meters it)
    caustic_maps: list = field(default_factory=list)  # per dataset frame, the sun caustics' factor map (or none)
    caustic_image: bpy.types.Image | None = None  # the image the interface's shadow rays read them from
    cam_poses: np.ndarray | None = None  # (2, n_frames + 1, 4, 4) as keyed: a hull rig's ride the waves
    trajectory: object = None  # the rig's motion as built (a hull's on the waves), for the IMU


#: The rig's cameras are CAMERA_BASE_NAME + index: multiview renders find each view's camera by that suffix.
CAMERA_BASE_NAME = "cam"


def blender_frame(index: int) -> int:
    """Dataset frame i is Blender frame i + 1, so frame 0's previous frame is not negative."""
    return index + 1


def build_scene(desc: SceneDescription, settings: RenderSettings) -> BuiltScene:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.edit.keyframe_new_interpolation_type = "LINEAR"
    scene = bpy.context.scene
    scene.render.fps = int(round(desc.fps))
    scene.render.resolution_x, scene.render.resolution_y = settings.width, settings.height
    scene.render.resolution_percentage = 100
    scene.frame_start, scene.frame_end = blender_frame(0), blender_frame(desc.n_frames - 1)
    _add_world(scene, desc.light, desc.environment)
    sun = _add_sun(scene, desc.light)
    water = grid = None
    if desc.water is not None:
        water, grid = _add_water(scene, desc, settings)
    if desc.floor is not None:
        size = desc.water.size_m if desc.water is not None else 200.0
        _add_floor(scene, desc.floor, size, detail_region(desc.cam_poses[:, :, :2, 3].reshape(-1, 2)))
    object_poses = {obj.instance_id: obj.poses for obj in desc.objects}
    floating = [o for o in desc.objects if o.medium == "floating"]
    if grid is not None and grid.modifiers and floating:
        object_poses |= _ride_the_waves(scene, grid, desc.water.size_m, floating, desc.n_frames)
    if grid is not None and rides_hull(desc):  # the rig's hull rides the surface the render shows
        desc = with_hull_on_surface(desc, _surface_by_frame(scene, grid, desc.n_frames))
    for obj in desc.objects:
        _add_object(scene, obj, object_poses[obj.instance_id])
    cameras = tuple(_add_camera(scene, f"{CAMERA_BASE_NAME}{c}", desc, c) for c in range(2))
    caustic_maps, caustic_image = [], None
    if settings.sun_caustics and grid is not None and grid.modifiers and desc.floor is not None:
        caustic_maps = _sun_caustic_maps(scene, grid, desc, sun)
        caustic_image = _add_caustic_image(water.data.materials[0], desc.water.size_m, caustic_maps[0].shape)
    if grid is not water:  # the wave field has been read from it: only the adaptive surface is rendered
        mesh = grid.data
        bpy.data.objects.remove(grid)
        bpy.data.meshes.remove(mesh)
    volume_scales = [
        m.node_tree.nodes[VOLUME_SCALE]
        for m in bpy.data.materials
        if m.node_tree is not None and VOLUME_SCALE in m.node_tree.nodes
    ]
    ior = desc.water.ior if desc.water is not None else 1.333
    built = BuiltScene(
        scene=scene,
        cameras=cameras,
        settings=settings,
        volume_scales=volume_scales,
        object_poses=object_poses,
        virtual_source_material=_virtual_source_material(ior),
        sun=sun,
        compute_device=select_device(settings.device),
        shutter=desc.shutter,
        caustic_maps=caustic_maps,
        caustic_image=caustic_image,
        cam_poses=desc.cam_poses,
        trajectory=desc.trajectory,
    )
    show_caustics(built, 0)
    return built


def show_caustics(built: BuiltScene, frame: int) -> None:
    """Load dataset frame `frame`'s caustic map into the image the interface reads (nothing without caustics)."""
    if built.caustic_image is None:
        return
    factor = built.caustic_maps[frame]
    rgba = np.ones((*factor.shape, 4), dtype=np.float32)
    rgba[..., :3] = factor[..., None]
    built.caustic_image.pixels.foreach_set(rgba.ravel())
    built.caustic_image.update()


def _sun_caustic_maps(scene, water_obj, desc: SceneDescription, sun) -> list[np.ndarray]:
    """The sun caustics' factor map of every dataset frame, traced through the evaluated (rendered) surface."""
    to_sun = np.array(_to_sun(desc.light))
    maps = []
    for frame in range(desc.n_frames):
        scene.frame_set(blender_frame(frame))
        maps.append(
            caustic_map(
                _top_grid_points(water_obj),
                to_sun,
                desc.water.ior,
                desc.floor.depth_m,
                desc.water.size_m,
                sun.data.angle,
            )
        )
    return maps


def _add_caustic_image(interface: bpy.types.Material, size_m: float, shape: tuple[int, int]) -> bpy.types.Image:
    """Shadow rays through the interface pass as much light as the caustic map says where they cross it."""
    image = bpy.data.images.new("sun_caustics", shape[1], shape[0], float_buffer=True, is_data=True)
    tree = interface.node_tree
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    to_uv = tree.nodes.new("ShaderNodeMapping")  # object x, y in -size/2 .. size/2 -> image u, v in 0 .. 1
    to_uv.inputs["Location"].default_value = (0.5, 0.5, 0.0)
    to_uv.inputs["Scale"].default_value = (1.0 / size_m, 1.0 / size_m, 1.0)
    texture = tree.nodes.new("ShaderNodeTexImage")
    texture.image = image
    texture.interpolation = "Linear"
    texture.extension = "EXTEND"
    tree.links.new(coordinates.outputs["Object"], to_uv.inputs["Vector"])
    tree.links.new(to_uv.outputs["Vector"], texture.inputs["Vector"])
    through = tree.nodes[SHADOW_THROUGH]
    tree.links.new(texture.outputs["Color"], through.inputs["Color"])
    return image


def _node_tree(owner):
    """The owner's emptied node tree (Blender 5 creates materials and worlds with one already)."""
    if owner.node_tree is None:
        owner.use_nodes = True
    tree = owner.node_tree
    tree.nodes.clear()
    return tree


def _add_world(scene, light: Light, environment: Environment) -> None:
    world = bpy.data.worlds.new("sky")
    scene.world = world
    # Cycles rebuilds the world's importance map at every sync; at its automatic size (1024) that
    # costs seconds per render, at 256 a few milliseconds, and the sky's sun is a lamp of its own anyway.
    world.cycles.sampling_method = "MANUAL"
    world.cycles.sample_map_resolution = 256
    tree = _node_tree(world)
    background = tree.nodes.new("ShaderNodeBackground")
    if environment.is_hdri:
        colour = _photographed_environment(tree, environment)
        background.inputs["Strength"].default_value = 2.0**environment.exposure_ev
    else:
        colour = _procedural_sky(tree, light, environment)
        background.inputs["Strength"].default_value = light.sky_strength
    output = tree.nodes.new("ShaderNodeOutputWorld")
    tree.links.new(colour, background.inputs["Color"])
    tree.links.new(background.outputs["Background"], output.inputs["Surface"])


def _procedural_sky(tree, light: Light, environment: Environment):
    sky = tree.nodes.new("ShaderNodeTexSky")
    sky.sky_type = "SINGLE_SCATTERING"
    sky.sun_disc = False
    sky.sun_elevation = light.sun_elevation_rad
    sky.sun_rotation = light.sun_azimuth_rad
    if environment.cloud_coverage <= 0.0:
        return sky.outputs["Color"]
    return _cloud_layer(tree, sky.outputs["Color"], light, environment)


def _cloud_layer(tree, sky_colour, light: Light, environment: Environment):
    """Noise clouds on a plane at cloud height, seen along the view direction and faded towards the horizon."""
    direction = tree.nodes.new("ShaderNodeTexCoord").outputs["Generated"]  # a world's Generated is the view direction
    up = tree.nodes.new("ShaderNodeSeparateXYZ")
    tree.links.new(direction, up.inputs["Vector"])
    above = _math(tree, "MAXIMUM", up.outputs["Z"], 0.02)  # the plane is met at distance height / z
    reach = _math(tree, "DIVIDE", environment.cloud_height_m / environment.cloud_scale_m, above)
    on_plane = tree.nodes.new("ShaderNodeVectorMath")
    on_plane.operation = "SCALE"
    tree.links.new(direction, on_plane.inputs[0])
    tree.links.new(reach, on_plane.inputs["Scale"])
    noise = tree.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 1.0
    noise.inputs["Detail"].default_value = 6.0
    noise.inputs["Roughness"].default_value = 0.55
    tree.links.new(on_plane.outputs["Vector"], noise.inputs["Vector"])
    # The noise's values cluster around 0.5: a threshold that falls as coverage rises turns it into cloud.
    threshold = 0.68 - 0.36 * environment.cloud_coverage
    cloud = tree.nodes.new("ShaderNodeMapRange")
    cloud.inputs["From Min"].default_value = threshold - 0.05
    cloud.inputs["From Max"].default_value = threshold + 0.05
    tree.links.new(noise.outputs["Fac"], cloud.inputs["Value"])
    horizon = tree.nodes.new("ShaderNodeMapRange")
    horizon.inputs["From Min"].default_value = 0.0
    horizon.inputs["From Max"].default_value = 0.2  # low clouds shrink below a pixel: fade them out
    tree.links.new(up.outputs["Z"], horizon.inputs["Value"])
    amount = _math(tree, "MULTIPLY", cloud.outputs["Result"], horizon.outputs["Result"])
    # Clouds are white: brighter than the sky around them (by more under a high sun) and without its blue.
    grey = tree.nodes.new("ShaderNodeRGBToBW")
    tree.links.new(sky_colour, grey.inputs["Color"])
    white = _math(tree, "MULTIPLY", grey.outputs["Val"], 1.3 + 0.7 * math.sin(max(light.sun_elevation_rad, 0.0)))
    mix = tree.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    tree.links.new(amount, mix.inputs["Factor"])
    tree.links.new(sky_colour, mix.inputs["A"])
    tree.links.new(white, mix.inputs["B"])
    return mix.outputs["Result"]


def _math(tree, operation: str, first, second):
    node = tree.nodes.new("ShaderNodeMath")
    node.operation = operation
    for socket, value in zip(node.inputs, (first, second)):
        if isinstance(value, float):
            socket.default_value = value
        else:
            tree.links.new(value, socket)
    return node.outputs["Value"]


def _photographed_environment(tree, environment: Environment):
    """An equirectangular map turned about z by the rotation, its colour scaled towards grey by the saturation."""
    direction = tree.nodes.new("ShaderNodeTexCoord").outputs["Generated"]
    turn = tree.nodes.new("ShaderNodeMapping")
    turn.vector_type = "VECTOR"
    turn.inputs["Rotation"].default_value = (0.0, 0.0, -environment.rotation_rad)  # look up where it came from
    tree.links.new(direction, turn.inputs["Vector"])
    texture = tree.nodes.new("ShaderNodeTexEnvironment")
    texture.projection = "EQUIRECTANGULAR"
    texture.image = bpy.data.images.load(str(environment_map_path(environment.source)), check_existing=True)
    tree.links.new(turn.outputs["Vector"], texture.inputs["Vector"])
    saturation = tree.nodes.new("ShaderNodeHueSaturation")
    saturation.inputs["Saturation"].default_value = environment.saturation
    tree.links.new(texture.outputs["Color"], saturation.inputs["Color"])
    return saturation.outputs["Color"]


def environment_map_path(source: str) -> Path:
    """A bundled HDRI's file inside the bpy wheel (found through Blender's own data path), or a user's map file."""
    if source in BUNDLED_HDRIS:
        path = Path(bpy.utils.system_resource("DATAFILES", path="studiolights/world")) / f"{source}.exr"
    else:
        path = Path(source)
    if not path.is_file():
        raise AquaSimError(f"environment {source!r}: no map file at {path}")
    return path


def _add_sun(scene, light: Light):
    data = bpy.data.lights.new("sun", "SUN")
    data.energy = light.sun_strength
    data.color = light.sun_colour
    data.angle = math.radians(0.6)
    sun = bpy.data.objects.new("sun", data)
    to_sun = Vector(_to_sun(light))
    sun.rotation_mode = "QUATERNION"
    sun.rotation_quaternion = (-to_sun).to_track_quat("-Z", "Y")
    scene.collection.objects.link(sun)
    return sun


def _to_sun(light: Light) -> tuple[float, float, float]:
    """Unit vector from the scene towards the sun (z up)."""
    return (
        math.cos(light.sun_elevation_rad) * math.cos(light.sun_azimuth_rad),
        math.cos(light.sun_elevation_rad) * math.sin(light.sun_azimuth_rad),
        math.sin(light.sun_elevation_rad),
    )


def _mix_shader(tree, factor, first, second):
    """A Mix Shader node: `first` where factor is 0, `second` where it is 1 (sockets in, node out)."""
    mix = tree.nodes.new("ShaderNodeMixShader")
    tree.links.new(factor, mix.inputs["Fac"])
    tree.links.new(first, mix.inputs[1])
    tree.links.new(second, mix.inputs[2])
    return mix


def _metric_noise(tree):
    """A noise texture over object coordinates, so its scale is in features per metre whatever the object's size."""
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    noise = tree.nodes.new("ShaderNodeTexNoise")
    tree.links.new(coordinates.outputs["Object"], noise.inputs["Vector"])
    return noise


def _principled(tree, material: Material):
    bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Base Color"].default_value = (*material.base_color, 1.0)
    bsdf.inputs["Roughness"].default_value = material.roughness
    bsdf.inputs["Metallic"].default_value = material.metallic
    return bsdf


def _surface_material(material: Material) -> bpy.types.Material:
    mat = bpy.data.materials.new(material.name)
    tree = _node_tree(mat)
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    bsdf = _principled(tree, material)
    if material.pattern != "none" and material.pattern_strength > 0.0:
        _add_pattern(tree, bsdf, material)
    tree.links.new(bsdf.outputs["BSDF"], output.inputs["Surface"])
    return mat


#: What a pattern blends in where it shows: (colour, or None for the base colour darkened; roughness added).
PATTERN_LOOKS = {
    "noise": (None, 0.1),
    "wear": ((0.30, 0.30, 0.29), 0.3),
    "grain": (None, 0.05),
    "rust": ((0.23, 0.08, 0.03), 0.45),
}


def _add_pattern(tree, bsdf, material: Material) -> None:
    """A procedural pattern in object space (it moves with the object): where it shows, the colour blends
    towards the pattern's colour and the surface roughens, both by the material's pattern strength."""
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    scaled = tree.nodes.new("ShaderNodeMapping")
    scaled.inputs["Scale"].default_value = (1.0 / material.pattern_scale_m,) * 3
    tree.links.new(coordinates.outputs["Object"], scaled.inputs["Vector"])
    if material.pattern == "grain":
        texture = tree.nodes.new("ShaderNodeTexWave")
        texture.wave_type, texture.bands_direction = "BANDS", "X"
        texture.inputs["Distortion"].default_value = 6.0
        texture.inputs["Detail"].default_value = 2.0
        edges = (0.2, 0.8)
    else:
        texture = tree.nodes.new("ShaderNodeTexNoise")
        texture.inputs["Detail"].default_value = 6.0 if material.pattern == "noise" else 8.0
        edges = {"noise": (0.3, 0.7), "wear": (0.52, 0.56), "rust": (0.5, 0.62)}[material.pattern]  # noise ~ 0.5
    tree.links.new(scaled.outputs["Vector"], texture.inputs["Vector"])
    where = tree.nodes.new("ShaderNodeMapRange")
    where.inputs["From Min"].default_value, where.inputs["From Max"].default_value = edges
    where.inputs["To Max"].default_value = material.pattern_strength
    tree.links.new(texture.outputs["Fac"], where.inputs["Value"])
    colour, roughen = PATTERN_LOOKS[material.pattern]
    mix = tree.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    mix.inputs["A"].default_value = (*material.base_color, 1.0)
    mix.inputs["B"].default_value = (*(colour or tuple(0.45 * c for c in material.base_color)), 1.0)
    tree.links.new(where.outputs["Result"], mix.inputs["Factor"])
    tree.links.new(mix.outputs["Result"], bsdf.inputs["Base Color"])
    rough = tree.nodes.new("ShaderNodeMapRange")
    rough.inputs["To Min"].default_value = material.roughness
    rough.inputs["To Max"].default_value = min(1.0, material.roughness + roughen)
    tree.links.new(where.outputs["Result"], rough.inputs["Value"])
    tree.links.new(rough.outputs["Result"], bsdf.inputs["Roughness"])


#: Name of the Value node in each water material that multiplies its volume densities.
#: Ground-truth renders set it to 0: a camera ray that scatters or is absorbed in the water
#: before its first hit records no hit at all in Cycles' data passes.
VOLUME_SCALE = "aquasim_volume_scale"


def _water_volume(tree, water: Water):
    """Absorption and scattering as one Volume Coefficients closure, scaled by the material's VOLUME_SCALE value.

    The per-channel sigma_a and sigma_s (1/m) are the water's (Water.volume_coefficients: a Jerlov type's a
    and b, or the free colour's absorption * (1 - colour) and turbidity * colour, what an Absorption and a
    Scatter node of that colour give), but in one closure: Cycles sizes its closure buffer for every volume
    closure times the volume stack depth, and two of them overflowed its limit of 64 (a warning on every render).
    """
    volume_scale = tree.nodes.new("ShaderNodeValue")
    volume_scale.name = VOLUME_SCALE
    volume_scale.outputs["Value"].default_value = 1.0
    volume = tree.nodes.new("ShaderNodeVolumeCoefficients")
    volume.phase = "HENYEY_GREENSTEIN"
    volume.inputs["Anisotropy"].default_value = 0.8
    volume.inputs["Emission Coefficients"].default_value = (0.0, 0.0, 0.0)
    absorption, scattering = water.volume_coefficients()
    for socket, coefficients in (("Absorption Coefficients", absorption), ("Scatter Coefficients", scattering)):
        scaled = tree.nodes.new("ShaderNodeVectorMath")
        scaled.operation = "SCALE"
        scaled.inputs[0].default_value = tuple(coefficients)
        tree.links.new(volume_scale.outputs["Value"], scaled.inputs["Scale"])
        tree.links.new(scaled.outputs["Vector"], volume.inputs[socket])
    return volume


#: The interface's node that shadow rays pass through.
SHADOW_THROUGH = "shadow_through"


def _interface_material(water: Water) -> bpy.types.Material:
    mat = bpy.data.materials.new("water_interface")
    mat.pass_index = INTERFACE_ID
    tree = _node_tree(mat)
    bsdf = _principled(tree, Material("water", (1.0, 1.0, 1.0), water.roughness, water.texture.metallic))
    bsdf.inputs["Transmission Weight"].default_value = 1.0
    bsdf.inputs["IOR"].default_value = water.ior
    texture = water.texture
    if texture.strength > 0.0:
        noise = _metric_noise(tree)
        noise.noise_dimensions = "3D"
        noise.noise_type = "FBM"
        noise.inputs["Scale"].default_value = texture.scale
        noise.inputs["Detail"].default_value = texture.detail
        noise.inputs["Roughness"].default_value = texture.dimension
        noise.inputs["Lacunarity"].default_value = texture.lacunarity
        bump = tree.nodes.new("ShaderNodeBump")
        bump.inputs["Strength"].default_value = 1.0
        bump.inputs["Distance"].default_value = texture.strength  # ripple height in metres (noise spans 0..1)
        tree.links.new(noise.outputs["Fac"], bump.inputs["Height"])
        tree.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    # Shadow rays pass the interface as if it were not there, so sunlight reaches what is under
    # water without caustic paths (which a path tracer converges on very slowly).
    light_path = tree.nodes.new("ShaderNodeLightPath")
    through = tree.nodes.new("ShaderNodeBsdfTransparent")
    through.name = SHADOW_THROUGH  # sun caustics colour it (_add_caustic_image)
    surface = _mix_shader(tree, light_path.outputs["Is Shadow Ray"], bsdf.outputs["BSDF"], through.outputs["BSDF"])
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(surface.outputs["Shader"], output.inputs["Surface"])
    tree.links.new(_water_volume(tree, water).outputs["Volume"], output.inputs["Volume"])
    return mat


def _closing_material(water: Water) -> bpy.types.Material:
    mat = bpy.data.materials.new("water_closing")
    tree = _node_tree(mat)
    transparent = tree.nodes.new("ShaderNodeBsdfTransparent")
    transparent.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(transparent.outputs["BSDF"], output.inputs["Surface"])
    tree.links.new(_water_volume(tree, water).outputs["Volume"], output.inputs["Volume"])
    return mat


#: Face attribute of the water mesh: 1 on the faces that only close the volume, 0 on the interface.
CLOSING_ATTRIBUTE = "aquasim_closing"


def _virtual_source_material(ior: float) -> bpy.types.Material:
    """The override of the virtual-source render: objects emit their instance id (red channel), the
    interface is a perfect mirror or refractor, whichever of the two Fresnel weighs more, and the
    closing faces stay transparent. A virtual pixel then reads the id of what its image shows."""
    mat = bpy.data.materials.new("virtual_source")
    # Camera rays read the emission where they hit it; sampled as lights, every object would be one, and Cycles
    # built a light tree over all their triangles at every render (1.5 s of a 192x108 stereo frame).
    mat.cycles.emission_sampling = "NONE"
    tree = _node_tree(mat)
    info = tree.nodes.new("ShaderNodeObjectInfo")
    emission = tree.nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = 1.0
    combine = tree.nodes.new("ShaderNodeCombineColor")
    tree.links.new(info.outputs["Object Index"], combine.inputs["Red"])
    tree.links.new(combine.outputs["Color"], emission.inputs["Color"])
    fresnel = tree.nodes.new("ShaderNodeFresnel")
    fresnel.inputs["IOR"].default_value = ior
    mostly_reflected = tree.nodes.new("ShaderNodeMath")
    mostly_reflected.operation = "GREATER_THAN"
    mostly_reflected.inputs[1].default_value = 0.5
    tree.links.new(fresnel.outputs["Fac"], mostly_reflected.inputs[0])
    refraction = tree.nodes.new("ShaderNodeBsdfRefraction")
    refraction.inputs["IOR"].default_value = ior
    refraction.inputs["Roughness"].default_value = 0.0
    mirror = tree.nodes.new("ShaderNodeBsdfGlossy")
    mirror.inputs["Roughness"].default_value = 0.0
    for lobe in (refraction, mirror):  # white: a bounce must not scale the id the ray carries
        lobe.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    interface = _mix_shader(tree, mostly_reflected.outputs["Value"], refraction.outputs["BSDF"], mirror.outputs["BSDF"])
    closing = tree.nodes.new("ShaderNodeAttribute")
    closing.attribute_type = "GEOMETRY"
    closing.attribute_name = CLOSING_ATTRIBUTE
    water = _mix_shader(
        tree,
        closing.outputs["Fac"],
        interface.outputs["Shader"],
        tree.nodes.new("ShaderNodeBsdfTransparent").outputs["BSDF"],
    )
    is_water = tree.nodes.new("ShaderNodeMath")
    is_water.operation = "COMPARE"
    is_water.inputs[1].default_value = float(INTERFACE_ID)
    is_water.inputs[2].default_value = 0.5
    tree.links.new(info.outputs["Object Index"], is_water.inputs[0])
    surface = _mix_shader(tree, is_water.outputs["Value"], emission.outputs["Emission"], water.outputs["Shader"])
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(surface.outputs["Shader"], output.inputs["Surface"])
    return mat


def _add_water(scene, desc: SceneDescription, settings: RenderSettings):
    """(rendered water body, uniform grid): one object with water_mesh "grid"; with "adaptive" the grid is a second,
    unrendered object of its top's vertices with the same waves, from which the wave height, the floating objects'
    poses and the sun caustics are read during the build (as with the grid), and which build_scene then removes."""
    water = desc.water
    materials = (_interface_material(water), _closing_material(water))
    if settings.water_mesh == "grid":
        body = water_body_mesh(water.size_m, water.grid_step_m, water.bottom_m)
        rendered = grid = _water_object(scene, "water", body, materials)
    else:
        grid = _grid_points_object(scene, water)
        body = adaptive_water_body_mesh(
            water.size_m,
            water.grid_step_m,
            water.bottom_m,
            desc.cam_poses[:, :, :3, 3].reshape(-1, 3),
            settings.water_cell_pixels / float(desc.intrinsics.K[0, 0]),
            _floating_boxes(desc, water),
        )
        rendered = _water_object(scene, "water", body, materials)
    grid.data["aquasim_top_vertices"] = len(grid_top_vertices(water.size_m, water.grid_step_m))  # they come first
    waves = water.waves
    if waves.height_m <= 0.0:
        return rendered, grid
    oceans = [
        _add_ocean(obj, waves, desc.fps, desc.n_frames) for obj in ([grid] if rendered is grid else [grid, rendered])
    ]
    scale = _wave_scale_for_height(scene, grid, waves.height_m)
    for ocean in oceans:
        ocean.wave_scale = scale
    return rendered, grid


def _water_object(scene, name: str, body, materials):
    """A water body mesh (vertices, faces, per-face material) as an object with the interface's pass index."""
    vertices, faces, face_materials = body
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices.tolist(), [], faces)
    for material in materials:
        mesh.materials.append(material)
    mesh.polygons.foreach_set("material_index", face_materials)
    mesh.validate()
    closing = mesh.attributes.new(CLOSING_ATTRIBUTE, "FLOAT", "FACE")
    closing.data.foreach_set("value", [float(m) for m in face_materials])
    obj = bpy.data.objects.new(name, mesh)
    obj.pass_index = INTERFACE_ID
    scene.collection.objects.link(obj)
    return obj


def _grid_points_object(scene, water: Water):
    """The uniform grid's top as loose, unrendered vertices: the Ocean modifier displaces them as the grid's."""
    vertices = grid_top_vertices(water.size_m, water.grid_step_m)
    mesh = bpy.data.meshes.new("water_grid")
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.ravel())
    mesh.update()
    obj = bpy.data.objects.new("water_grid", mesh)
    obj.hide_render = True
    scene.collection.objects.link(obj)
    return obj


def _floating_boxes(desc: SceneDescription, water: Water) -> np.ndarray:
    """(k, 4) xy boxes that hold each floating object's footprint over the sequence, one grid step wider:
    the adaptive surface keeps the grid's cells there, so the objects sit on the surface they are posed on."""
    boxes = []
    for obj in (o for o in desc.objects if o.medium == "floating"):
        points = footprint(obj.vertices)
        world = np.concatenate([points @ pose[:2, :2].T + pose[:2, 3] for pose in obj.poses])
        boxes.append([*(world.min(axis=0) - water.grid_step_m), *(world.max(axis=0) + water.grid_step_m)])
    return np.reshape(boxes, (-1, 4))


def _add_ocean(obj, waves, fps: float, n_frames: int):
    """The Ocean modifier of the waves on obj, its time keyed on every frame, at wave_scale 1."""
    ocean = obj.modifiers.new("ocean", "OCEAN")
    ocean.geometry_mode = "DISPLACE"
    ocean.spectrum = waves.spectrum
    ocean.spatial_size = waves.spatial_size_m
    # The same resolution in the viewport: floating objects and the wave height are read from the evaluated
    # (viewport) mesh, and at its default of 7 they rode a surface 3 mm RMS off the rendered one.
    ocean.resolution = ocean.viewport_resolution = waves.resolution
    ocean.choppiness = waves.choppiness
    ocean.wave_alignment = waves.alignment
    ocean.wave_direction = waves.direction_rad
    ocean.random_seed = waves.seed
    ocean.wave_scale = 1.0
    # Frames 0 .. n_frames + 1 cover the previous and next frame of every rendered one (vector pass).
    for frame in range(0, blender_frame(n_frames) + 1):
        ocean.time = (frame - blender_frame(0)) / fps * waves.time_scale
        ocean.keyframe_insert("time", frame=frame)
    return ocean


def _top_grid_points(water_obj) -> np.ndarray:
    """The displaced water's top grid (its first vertices) at the current frame, as a square (row = y, col = x)
    array of x, y, z."""
    evaluated = water_obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    n_top = int(round(math.sqrt(water_obj.data["aquasim_top_vertices"])))
    return co.reshape(-1, 3)[: n_top * n_top].reshape(n_top, n_top, 3)


def _top_grid_z(water_obj) -> np.ndarray:
    """The displaced z of the water's top grid at the current frame (row = y, col = x)."""
    return _top_grid_points(water_obj)[..., 2]


def _ride_the_waves(scene, water_obj, size_m: float, floating, n_frames: int) -> dict:
    """Per-frame poses of the floating objects on the animated surface (one more frame for the flow)."""
    prints = {o.instance_id: footprint(o.vertices) for o in floating}
    poses = {o.instance_id: np.empty((n_frames + 1, 4, 4)) for o in floating}
    for frame in range(n_frames + 1):
        scene.frame_set(blender_frame(frame))
        z_grid = _top_grid_z(water_obj)
        for o in floating:
            poses[o.instance_id][frame] = float_on_surface(o.pose(frame), prints[o.instance_id], z_grid, size_m)
    return poses


def _surface_by_frame(scene, water_obj, n_frames: int) -> list[np.ndarray]:
    """The displaced points of the water's top grid at dataset frames 0 .. n_frames (one more for the flow)."""
    grids = []
    for frame in range(n_frames + 1):
        scene.frame_set(blender_frame(frame))
        grids.append(_top_grid_points(water_obj))
    return grids


def _wave_scale_for_height(scene, obj, height_m: float) -> float:
    """The Ocean modifier's wave_scale that gives this significant height (4 sigma) at frame 0."""
    scene.frame_set(blender_frame(0))
    sigma = float(np.std(_top_grid_z(obj)))
    return height_m / (4.0 * sigma) if sigma > 0 else 0.0


def _add_floor(scene, floor: Floor, size_m: float, detail: Detail) -> None:
    """The floor as scenery (pass index 0: real, no instance): the flat plane, or a relief's height grid, its
    detail about the cameras, and for seagrass the blades there."""
    vertices, quads = floor_mesh(floor, size_m, detail)
    mesh = bpy.data.meshes.new("floor")
    _fill_mesh(mesh, vertices, quads)
    relief = RELIEFS.get(floor.kind)
    look = (1.5, 0.35, 0.0) if relief is None else (relief.texture_scale, relief.dark, relief.bump_m)
    mesh.materials.append(_floor_material(f"floor_{floor.kind}", floor.colour, *look))
    _add_scenery(scene, "floor", mesh)
    if floor.kind == "seagrass":
        blades = bpy.data.meshes.new("seagrass")
        _fill_mesh(blades, *seagrass_blades(floor, detail))
        blades.materials.append(_surface_material(Material("seagrass", (0.10, 0.22, 0.05), roughness=0.6)))
        _add_scenery(scene, "seagrass", blades)


def _fill_mesh(mesh, vertices: np.ndarray, polygons: np.ndarray) -> None:
    """Vertices and same-sized polygons into an empty mesh, through foreach_set (from_pydata's lists are slow)."""
    corners = polygons.shape[1]
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    mesh.loops.add(polygons.size)
    mesh.loops.foreach_set("vertex_index", polygons.astype(np.int32).ravel())
    mesh.polygons.add(len(polygons))
    mesh.polygons.foreach_set("loop_start", np.arange(0, polygons.size, corners, dtype=np.int32))
    mesh.update()
    mesh.validate()


def _add_scenery(scene, name: str, mesh) -> None:
    obj = bpy.data.objects.new(name, mesh)
    obj.pass_index = 0
    scene.collection.objects.link(obj)


def _floor_material(name: str, colour, texture_scale: float, dark: float, bump_m: float) -> bpy.types.Material:
    """Light and dark patches of the colour (flow and SIFT find texture), with a fine bump where bump_m > 0."""
    mat = bpy.data.materials.new(name)
    tree = _node_tree(mat)
    bsdf = _principled(tree, Material(name, tuple(colour), roughness=0.9))
    noise = _metric_noise(tree)
    noise.inputs["Scale"].default_value = texture_scale
    noise.inputs["Detail"].default_value = 6.0
    ramp = tree.nodes.new("ShaderNodeValToRGB")
    ramp.color_ramp.elements[0].color = (*[c * dark for c in colour], 1.0)
    ramp.color_ramp.elements[1].color = (*colour, 1.0)
    tree.links.new(noise.outputs["Fac"], ramp.inputs["Fac"])
    tree.links.new(ramp.outputs["Color"], bsdf.inputs["Base Color"])
    if bump_m > 0.0:
        grain = _metric_noise(tree)
        grain.inputs["Scale"].default_value = 12.0
        bump = tree.nodes.new("ShaderNodeBump")
        bump.inputs["Distance"].default_value = bump_m
        tree.links.new(grain.outputs["Fac"], bump.inputs["Height"])
        tree.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(bsdf.outputs["BSDF"], output.inputs["Surface"])
    return mat


def _matrix(array: np.ndarray) -> Matrix:
    return Matrix([list(row) for row in np.asarray(array, float)])


def _keyframe_poses(obj, poses: np.ndarray) -> None:
    """Pose per dataset frame; a static pose is set once, a moving one keyed on every frame."""
    obj.rotation_mode = "QUATERNION"
    if len(poses) == 1:
        obj.matrix_world = _matrix(poses[0])
        return
    previous = None
    for index, pose in enumerate(poses):
        obj.matrix_world = _matrix(pose)
        if previous is not None and previous.dot(obj.rotation_quaternion) < 0:
            obj.rotation_quaternion = -obj.rotation_quaternion  # keep the shortest interpolation path
        previous = obj.rotation_quaternion.copy()
        obj.keyframe_insert("location", frame=blender_frame(index))
        obj.keyframe_insert("rotation_quaternion", frame=blender_frame(index))


def _add_object(scene, spec: SceneObject, poses: np.ndarray) -> None:
    mesh = bpy.data.meshes.new(f"{spec.category}_{spec.instance_id}")
    mesh.from_pydata(spec.vertices.tolist(), [], spec.faces.tolist())
    for material in spec.materials:
        mesh.materials.append(_surface_material(material))
    mesh.polygons.foreach_set("material_index", spec.face_materials.tolist())
    if spec.smooth:
        mesh.shade_smooth()
        mesh.set_sharp_from_angle(angle=math.radians(40.0))  # keep box edges, caps and chines crisp
    mesh.validate()
    obj = bpy.data.objects.new(mesh.name, mesh)
    obj.pass_index = spec.instance_id
    scene.collection.objects.link(obj)
    _keyframe_poses(obj, poses)


def _add_camera(scene, name: str, desc: SceneDescription, index: int):
    data = bpy.data.cameras.new(name)
    data.sensor_fit = "HORIZONTAL"
    data.sensor_width = desc.intrinsics.sensor_width_mm
    data.lens = desc.intrinsics.focal_mm
    data.clip_start, data.clip_end = 0.01, 1000.0
    cam = bpy.data.objects.new(name, data)
    scene.collection.objects.link(cam)
    # Keyed from the frame before the first to the one after the last, for the vector pass.
    poses = desc.cam_poses[index] @ CV_TO_BLENDER_CAMERA
    _keyframe_poses(cam, poses)
    return cam
