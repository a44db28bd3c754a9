"""Procedural object meshes, built with trimesh so they are testable without Blender.

Each category is a few primitives in its own frame (z up, origin at the
waterline for floating things, at the base for the rest), with a material per
part. Sizes are in metres and sensible for the real thing.
"""

from __future__ import annotations

import numpy as np
import trimesh
import trimesh.creation as tc

from aquasim.errors import AquaSimError
from aquasim.scene import Material, SceneObject


def _translate(mesh: trimesh.Trimesh, xyz) -> trimesh.Trimesh:
    mesh.apply_translation(xyz)
    return mesh


def _hull(length: float, beam: float, depth: float, freeboard: float) -> trimesh.Trimesh:
    """A boat hull as the convex hull of a pointed deck outline and a narrower keel line."""
    half_l, half_b = length / 2, beam / 2
    deck = [(-half_l, -half_b * 0.8), (-half_l * 0.6, -half_b), (half_l * 0.4, -half_b * 0.9), (half_l, 0.0),
            (half_l * 0.4, half_b * 0.9), (-half_l * 0.6, half_b), (-half_l, half_b * 0.8)]
    keel = [(-half_l * 0.9, -half_b * 0.3), (half_l * 0.8, 0.0), (-half_l * 0.9, half_b * 0.3)]
    points = [(x, y, freeboard) for x, y in deck] + [(x, y, -depth) for x, y in keel]
    return trimesh.convex.convex_hull(np.array(points))


def _parts(category: str, rng: np.random.Generator) -> tuple[list[tuple[trimesh.Trimesh, int]], list[Material], bool]:
    """The category's parts as (mesh, material index), its materials, and whether to shade smooth."""
    hue = rng.uniform(0.2, 0.9, size=3)
    if category == "sphere":
        return [(tc.uv_sphere(radius=1.0, count=[64, 64]), 0)], [Material("grey", (0.6, 0.6, 0.6))], True
    if category == "box":
        return [(tc.box(extents=(1.0, 1.0, 1.0)), 0)], [Material("grey", (0.6, 0.6, 0.6))], False
    if category == "buoy":
        body = _translate(tc.cylinder(radius=0.35, height=1.0, sections=32), (0, 0, 0.1))
        top = _translate(tc.cone(radius=0.3, height=0.6, sections=32), (0, 0, 0.6))
        red = Material("buoy_red", (0.7, 0.05, 0.03), roughness=0.4)
        return [(body, 0), (top, 1)], [red, Material("buoy_white", (0.85, 0.85, 0.8))], True
    if category == "beach_ball":
        return [(tc.uv_sphere(radius=0.3, count=[32, 32]), 0)], [Material("ball", tuple(hue), roughness=0.2)], True
    if category == "lifebuoy":
        ring = tc.torus(major_radius=0.38, minor_radius=0.09, major_sections=48, minor_sections=16)
        return [(ring, 0)], [Material("lifebuoy_orange", (0.9, 0.25, 0.02), roughness=0.4)], True
    if category == "rowboat":
        hull = _hull(3.2, 1.3, 0.25, 0.35)
        seat = _translate(tc.box(extents=(0.3, 1.1, 0.05)), (0, 0, 0.25))
        return [(hull, 0), (seat, 1)], [Material("hull", tuple(hue), roughness=0.6),
                                        Material("wood", (0.45, 0.3, 0.15))], False
    if category == "motorboat":
        hull = _hull(5.5, 2.1, 0.45, 0.6)
        cabin = _translate(tc.box(extents=(1.6, 1.4, 0.9)), (-0.6, 0, 1.0))
        return [(hull, 0), (cabin, 1)], [Material("hull_white", (0.85, 0.85, 0.85), roughness=0.3),
                                         Material("cabin", tuple(hue), roughness=0.4)], False
    if category == "dock":
        deck = _translate(tc.box(extents=(8.0, 2.0, 0.2)), (0, 0, 0.7))
        piles = [_translate(tc.cylinder(radius=0.12, height=8.0, sections=16), (x, y, -3.2))
                 for x in (-3.8, -1.3, 1.3, 3.8) for y in (-0.85, 0.85)]
        wood = Material("dock_wood", (0.35, 0.24, 0.13), roughness=0.8)
        return [(deck, 0)] + [(p, 1) for p in piles], [wood, Material("pile", (0.2, 0.16, 0.1))], False
    raise AquaSimError(f"object category {category!r}: allowed are {', '.join(CATEGORIES)}")


CATEGORIES = ("sphere", "box", "buoy", "beach_ball", "lifebuoy", "rowboat", "motorboat", "dock")


def make_object(category: str, instance_id: int, medium: str, poses: np.ndarray,
                rng: np.random.Generator, scale=(1.0, 1.0, 1.0)) -> SceneObject:
    """A SceneObject of the category, scaled per axis, with per-frame poses (k, 4, 4)."""
    parts, materials, smooth = _parts(category, rng)
    vertices, faces, face_materials, offset = [], [], [], 0
    for mesh, material in parts:
        vertices.append(mesh.vertices)
        faces.append(mesh.faces + offset)
        face_materials.append(np.full(len(mesh.faces), material))
        offset += len(mesh.vertices)
    return SceneObject(
        instance_id=instance_id,
        category=category,
        medium=medium,
        vertices=np.concatenate(vertices) * np.asarray(scale, float),
        faces=np.concatenate(faces).astype(np.int64),
        face_materials=np.concatenate(face_materials).astype(np.int64),
        materials=tuple(materials),
        poses=np.asarray(poses, float).reshape(-1, 4, 4),
        smooth=smooth,
    )
