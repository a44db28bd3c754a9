"""Scene objects from meshes: the built-in catalogue (assets/index.toml) and a user's own mesh files.

Everything is loaded through trimesh, so the catalogue's GLB files and a
user's GLB/GLTF/OBJ/PLY/STL take the same path: every part's triangles with
the scene graph's transforms applied, and a material per part. A file that is
missing, unreadable, empty or absurd for a scene object is refused with one
line naming it. The catalogue's meshes are built by aquasim.scene.catalogue.
"""

from __future__ import annotations

import colorsys
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType

import numpy as np
import trimesh
import trimesh.creation as tc

from aquasim.errors import AquaSimError
from aquasim.scene.description import MEDIA, Material, SceneObject
from aquasim.scene.ranges import draw_range

ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"
INDEX_NAME = "index.toml"
MESH_SUFFIXES = (".glb", ".gltf", ".obj", ".ply", ".stl")
#: The up axis each format is read with unless told otherwise, as Blender's importers assume:
#: glTF's specification and OBJ's habit say y, PLY and STL files are taken as stored (z up).
UP_AXIS = {".glb": "y", ".gltf": "y", ".obj": "y", ".ply": "z", ".stl": "z"}
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # exact: (x, y, z) -> (x, -z, y)
GREY = (0.6, 0.6, 0.6)
#: A part with more distinct face colours than this (a coloured scan) gets one material of their mean colour.
MAX_COLOUR_MATERIALS = 16


@dataclass(frozen=True)
class MeshLimits:
    """What one object's mesh file may hold: more is a mistake (a city model, millimetres read as metres)."""

    max_file_bytes: int = 256 * 2**20
    max_faces: int = 2_000_000
    max_extent_m: float = 1000.0


@dataclass(frozen=True, eq=False)
class Mesh:
    """Triangles in the object's frame with a material index per face."""

    vertices: np.ndarray  # (V, 3) float64, metres
    faces: np.ndarray  # (F, 3) int64
    face_materials: np.ndarray  # (F,) int64 index into materials
    materials: tuple[Material, ...]


@dataclass(frozen=True)
class CatalogueEntry:
    """One category of assets/index.toml."""

    category: str
    file: Path
    size_m: tuple[float, float, float]  # extent along x (length, bow forward), y (beam), z (height)
    medium: str  # where it typically is: one of aquasim.scene.description.MEDIA
    description: str
    paint: tuple[str, ...]  # names of the materials whose colour varies per instance
    smooth: bool


def load_index(directory: Path = ASSETS_DIR) -> dict[str, CatalogueEntry]:
    """The categories of directory/index.toml, checked so a bad entry fails here and not mid-render."""
    path = Path(directory) / INDEX_NAME
    if not path.is_file():
        raise AquaSimError(f"{path}: missing; build the catalogue with: python -m aquasim.scene.catalogue")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise AquaSimError(f"{path}: not valid TOML ({exc})") from None
    entries = {}
    for category, table in raw.items():
        try:
            entry = CatalogueEntry(
                category=category,
                file=path.parent / table["file"],
                size_m=tuple(float(v) for v in table["size_m"]),
                medium=table["medium"],
                description=table["description"],
                paint=tuple(table.get("paint", ())),
                smooth=bool(table.get("smooth", False)),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise AquaSimError(
                f"{path}: [{category}] needs file, size_m = [x, y, z], medium and description ({exc!r})"
            ) from None
        if entry.medium not in MEDIA:
            raise AquaSimError(f"{path}: [{category}] medium = {entry.medium!r}; allowed: {', '.join(MEDIA)}")
        entries[category] = entry
    return entries


def _first_line(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _srgb_to_linear(srgb: np.ndarray) -> np.ndarray:
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


def _rgb(rgba_uint8) -> tuple[float, float, float]:
    return tuple(round(float(c) / 255.0, 4) for c in np.asarray(rgba_uint8)[:3])


def _material_of(material, fallback_name: str) -> Material:
    """A trimesh material as ours: glTF base colour (times a texture's mean colour), roughness, metallic."""
    name = material.name or fallback_name  # an unnamed glTF material is named after its part
    if isinstance(material, trimesh.visual.material.SimpleMaterial):  # OBJ + MTL: Kd, and Ns as glossiness
        roughness = (2.0 / (material.glossiness + 2.0)) ** 0.25
        return Material(name, _rgb(material.diffuse), round(float(roughness), 4), 0.0)
    if not isinstance(material, trimesh.visual.material.PBRMaterial):
        return Material(name, GREY)
    colour = np.asarray(_rgb(material.main_color))
    texture = material.baseColorTexture
    if texture is not None:  # a texture is encoded in sRGB; its mean tints the base colour
        pixels = np.asarray(texture.convert("RGB"), float).reshape(-1, 3) / 255.0
        colour = colour * _srgb_to_linear(pixels).mean(axis=0)
    # glTF's defaults when a factor is absent are 1.0 (rough and fully metallic).
    roughness = 1.0 if material.roughnessFactor is None else float(material.roughnessFactor)
    metallic = 1.0 if material.metallicFactor is None else float(material.metallicFactor)
    return Material(name, tuple(round(float(c), 4) for c in colour), round(roughness, 4), round(metallic, 4))


def _face_materials_of(geometry: trimesh.Trimesh, fallback_name: str) -> tuple[np.ndarray, list[Material]]:
    """Per-face materials of one part: its material, or one per distinct face colour (PLY), or grey."""
    visual = geometry.visual
    if isinstance(visual, trimesh.visual.TextureVisuals) and visual.material is not None:
        return np.zeros(len(geometry.faces), np.int64), [_material_of(visual.material, fallback_name)]
    if visual.kind in ("face", "vertex"):
        face_colours = np.asarray(visual.face_colors)[:, :3]
        colours, inverse = np.unique(face_colours, axis=0, return_inverse=True)
        if len(colours) > MAX_COLOUR_MATERIALS:
            mean = _srgb_to_linear(face_colours / 255.0).mean(axis=0)
            return np.zeros(len(geometry.faces), np.int64), [
                Material(fallback_name, tuple(round(float(c), 4) for c in mean))
            ]
        linear = _srgb_to_linear(colours / 255.0)
        materials = [
            Material(f"{fallback_name}_{''.join(f'{c:02x}' for c in rgb)}", tuple(round(float(c), 4) for c in lin))
            for rgb, lin in zip(colours, linear)
        ]
        return inverse.reshape(-1).astype(np.int64), materials
    return np.zeros(len(geometry.faces), np.int64), [Material(fallback_name, GREY)]


def load_mesh(path: Path | str, limits: MeshLimits = MeshLimits(), up: str | None = None) -> Mesh:
    """Every triangle of a mesh file in metres, z up: the scene graph's transforms applied, then y-up turned z-up.

    up is the file's up axis, "y" or "z"; by default the format's (UP_AXIS).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise AquaSimError(f"{path}: unsupported mesh format {path.suffix!r}; allowed: {', '.join(MESH_SUFFIXES)}")
    up = UP_AXIS[suffix] if up is None else up
    if up not in ("y", "z"):
        raise AquaSimError(f"{path}: up axis {up!r}; allowed: y, z")
    if not path.is_file():
        raise AquaSimError(f"{path}: no such mesh file")
    if path.stat().st_size > limits.max_file_bytes:
        raise AquaSimError(
            f"{path}: {path.stat().st_size / 2**20:.0f} MiB is more than the"
            f" {limits.max_file_bytes / 2**20:.0f} MiB a scene object may have"
        )
    try:
        scene = trimesh.load(path, force="scene")
    except Exception as exc:  # a malformed file makes trimesh's parsers raise anything from IndexError up
        raise AquaSimError(f"{path}: not a readable {suffix[1:].upper()} mesh ({_first_line(exc)})") from None
    instances = []
    for node in sorted(scene.graph.nodes_geometry):  # sorted: the same file always gives the same order
        transform, name = scene.graph[node]
        geometry = scene.geometry[name]
        if isinstance(geometry, trimesh.Trimesh) and len(geometry.faces) > 0:
            instances.append((transform, geometry, str(name)))
    n_faces = sum(len(g.faces) for _, g, _ in instances)
    if n_faces == 0:
        raise AquaSimError(f"{path}: no triangles (an empty file, a point cloud, or not a mesh)")
    if n_faces > limits.max_faces:
        raise AquaSimError(f"{path}: {n_faces} triangles is more than the {limits.max_faces} a scene object may have")
    vertices, faces, face_materials, materials, offset = [], [], [], {}, 0
    for transform, geometry, name in instances:
        part_faces, part_materials = _face_materials_of(geometry, name)
        index = np.array([materials.setdefault(m, len(materials)) for m in part_materials], np.int64)
        vertices.append(trimesh.transform_points(np.asarray(geometry.vertices, float), transform))
        faces.append(np.asarray(geometry.faces, np.int64) + offset)
        face_materials.append(index[part_faces])
        offset += len(geometry.vertices)
    vertices = np.concatenate(vertices)  # trimesh has already dropped vertices that are not finite
    if up == "y":
        vertices = vertices @ Y_UP_TO_Z_UP.T
    extent = float(np.ptp(vertices, axis=0).max())
    if extent > limits.max_extent_m:
        raise AquaSimError(
            f"{path}: {extent:.0f} m across is more than the {limits.max_extent_m:.0f} m a scene"
            " object may span (units in millimetres? scale it)"
        )
    return Mesh(
        vertices=vertices,
        faces=np.concatenate(faces),
        face_materials=np.concatenate(face_materials),
        materials=tuple(materials),
    )


def repaint(material: Material, rng: np.random.Generator) -> Material:
    """The material in another paint: any hue, brightness 60-120 %, saturation kept (white stays white)."""
    hue, saturation, value = colorsys.rgb_to_hsv(*material.base_color)
    hue = (hue + rng.uniform(0.0, 1.0)) % 1.0
    value = min(1.0, value * rng.uniform(0.6, 1.2))
    colour = colorsys.hsv_to_rgb(hue, saturation, value)
    return replace(material, base_color=tuple(round(float(c), 4) for c in colour))


#: A material's default pattern, by a word in its name: wood shows grain, steel rusts, paint wears.
PATTERN_WORDS = (
    ("grain", ("wood", "teak", "plank", "oar", "deck", "bench")),
    ("rust", ("steel", "iron", "chain", "anchor", "wire", "metal", "rail")),
    ("wear", ("paint", "hull", "cabin", "stripe", "board", "body", "accent", "drums", "pontoon")),
)


def default_pattern(material: Material) -> str:
    """The pattern that looks like the thing: by the material's name, mottled noise when nothing matches."""
    name = material.name.lower()
    return next((pattern for pattern, words in PATTERN_WORDS if any(w in name for w in words)), "noise")


def vary_material(material: Material, rng: np.random.Generator, ranges: dict) -> Material:
    """The material as one sequence shows it: brightness and roughness jittered, its pattern at a drawn strength.

    ranges holds [materials] values of a scene file (aquasim.scene.ranges); absent keys change nothing.
    """

    def draw(key, default):
        return float(draw_range(rng, ranges.get(key, default)))

    value = draw("value_jitter", 1.0)
    colour = tuple(round(float(np.clip(c * value, 0.0, 1.0)), 4) for c in material.base_color)
    roughness = round(float(np.clip(material.roughness + draw("roughness_jitter", 0.0), 0.02, 1.0)), 4)
    return replace(
        material,
        base_color=colour,
        roughness=roughness,
        pattern=default_pattern(material),
        pattern_strength=round(draw("pattern_strength", 0.0), 4),
        pattern_scale_m=round(draw("pattern_scale_m", 0.5), 4),
    )


def load_mesh_object(
    path: Path | str,
    instance_id: int,
    category: str,
    medium: str,
    poses: np.ndarray,
    rng: np.random.Generator,
    scale=(1.0, 1.0, 1.0),
    paint: tuple[str, ...] = (),
    smooth: bool = False,
    up: str | None = None,
) -> SceneObject:
    """A SceneObject from a mesh file; the materials named in paint get a new colour drawn from rng."""
    mesh = load_mesh(path, up=up)
    materials = tuple(repaint(m, rng) if m.name in paint else m for m in mesh.materials)
    return SceneObject(
        instance_id=instance_id,
        category=category,
        medium=medium,
        vertices=mesh.vertices * np.asarray(scale, float),
        faces=mesh.faces,
        face_materials=mesh.face_materials,
        materials=materials,
        poses=np.asarray(poses, float).reshape(-1, 4, 4),
        smooth=smooth,
    )


def _primitive(category: str) -> tuple[trimesh.Trimesh, bool]:
    """The analytic tests' shapes: a unit-radius sphere (shaded smooth) and a unit cube."""
    if category == "sphere":
        return tc.uv_sphere(radius=1.0, count=[64, 64]), True
    return tc.box(extents=(1.0, 1.0, 1.0)), False


PRIMITIVES = ("sphere", "box")
CATALOGUE = MappingProxyType(load_index())
CATEGORIES = PRIMITIVES + tuple(CATALOGUE)


def make_object(
    category: str, instance_id: int, medium: str, poses: np.ndarray, rng: np.random.Generator, scale=(1.0, 1.0, 1.0)
) -> SceneObject:
    """A SceneObject of the category, scaled per axis, with per-frame poses (k, 4, 4)."""
    if category in PRIMITIVES:
        mesh, smooth = _primitive(category)
        return SceneObject(
            instance_id=instance_id,
            category=category,
            medium=medium,
            vertices=mesh.vertices * np.asarray(scale, float),
            faces=np.asarray(mesh.faces, np.int64),
            face_materials=np.zeros(len(mesh.faces), np.int64),
            materials=(Material("grey", GREY),),
            poses=np.asarray(poses, float).reshape(-1, 4, 4),
            smooth=smooth,
        )
    if category not in CATALOGUE:
        raise AquaSimError(f"object category {category!r}: allowed are {', '.join(CATEGORIES)}")
    entry = CATALOGUE[category]
    return load_mesh_object(
        entry.file, instance_id, category, medium, poses, rng, scale=scale, paint=entry.paint, smooth=entry.smooth
    )
