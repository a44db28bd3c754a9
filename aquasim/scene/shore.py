"""Shorelines: the land around the water, as plain meshes (a bank, a quay wall, a skyline, a tree line).

A shore is an arc of a ring centred on the water body: its waterline runs at the shore distance, so within
its span the water meets land at the horizon and beyond it the water runs out to its edge. The land rises
out of the water and its front reaches down to the floor, so what is under the surface is seen through it.
Every part is a SceneObject with its own instance id and category, labelled like any object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh
import trimesh.creation as tc

from aquasim.scene.description import Material, SceneObject

KINDS = ("none", "bank", "quay")
GROUNDS = {
    "grass": Material("grass", (0.05, 0.11, 0.03), 0.9),
    "sand": Material("sand", (0.42, 0.35, 0.22), 0.9),
    "mud": Material("mud", (0.10, 0.08, 0.05), 0.6),
    "rock": Material("rock", (0.16, 0.15, 0.14), 0.8),
}
WET = {
    "grass": Material("wet_earth", (0.06, 0.05, 0.03), 0.5),
    "sand": Material("wet_sand", (0.22, 0.18, 0.11), 0.4),
    "mud": Material("wet_mud", (0.05, 0.04, 0.03), 0.3),
    "rock": Material("wet_rock", (0.07, 0.07, 0.06), 0.4),
}
CONCRETE = Material("concrete", (0.35, 0.34, 0.32), 0.85)
PAVING = Material("paving", (0.25, 0.24, 0.23), 0.9)
BARK = Material("bark", (0.08, 0.05, 0.03), 0.9)
ROOF = Material("roof", (0.12, 0.06, 0.05), 0.8)
FACADES = ((0.62, 0.50, 0.36), (0.55, 0.55, 0.52), (0.70, 0.62, 0.48), (0.45, 0.30, 0.22), (0.75, 0.72, 0.66))


@dataclass(frozen=True)
class Shore:
    """One sequence's shore, every choice made; distances from the water's centre, angles about z from +x."""

    kind: str = "none"  # one of KINDS
    distance_m: float = 25.0  # radius of the waterline
    span_rad: float = 2 * math.pi  # the arc the shore covers, centred on bearing_rad
    bearing_rad: float = 0.0
    height_m: float = 2.0  # how high the land (or the quay's top) stands above the water
    slope: float = 0.3  # a bank's rise per metre at the waterline
    width_m: float = 30.0  # how far the land reaches behind the waterline
    ground: str = "grass"  # one of GROUNDS: what the land is covered with
    trees: int = 0
    buildings: int = 0
    seed: int = 0


def shore_objects(shore: Shore, first_id: int, floor_depth_m: float) -> tuple[SceneObject, ...]:
    """The shore's parts: the land (category bank or quay), then a skyline and a tree line when it has them."""
    if shore.kind == "none":
        return ()
    rng = np.random.default_rng(shore.seed)
    land = _Land(shore, floor_depth_m, rng)
    parts = [(shore.kind, land.mesh())]
    if shore.buildings:
        parts.append(("skyline", _skyline(shore, land, rng)))
    if shore.trees:
        parts.append(("tree_line", _tree_line(shore, land, rng)))
    return tuple(_scene_object(first_id + i, category, pieces) for i, (category, pieces) in enumerate(parts))


class _Land:
    """The land's surface as a height field over (bearing, radius), its waterline wobbling along the arc."""

    def __init__(self, shore: Shore, floor_depth_m: float, rng: np.random.Generator):
        self.shore, self.depth = shore, floor_depth_m + 0.3  # the front reaches just below the floor
        self.closed = shore.span_rad >= 2 * math.pi - 1e-9
        count = max(12, int(math.degrees(shore.span_rad) / 2.5)) + (0 if self.closed else 1)  # 2.5 degree steps
        self.angles = shore.bearing_rad + np.linspace(
            -shore.span_rad / 2, shore.span_rad / 2, count, endpoint=not self.closed
        )
        # Waves of a few wavelengths along the arc: the waterline wanders, the land rolls (whole turns when closed).
        self.wobble = [
            (int(rng.integers(1, 7)), float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(0.2, 1.0)))
            for _ in range(4)
        ]
        self.roll = [
            (int(rng.integers(2, 12)), float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(0.05, 0.35)))
            for _ in range(3)
        ]

    def _series(self, terms, angle):
        """A sum of sines along the arc, scaled into -1..1."""
        turns = 2 * math.pi / max(self.shore.span_rad, 1e-6)
        total = sum(a * np.sin(k * turns * (angle - self.shore.bearing_rad) + p) for k, p, a in terms)
        return total / sum(a for _, _, a in terms)

    def waterline(self, angle) -> np.ndarray:
        return self.shore.distance_m * (1.0 + 0.04 * self._series(self.wobble, angle))  # within 4 %

    def height(self, angle, radius) -> np.ndarray:
        """Height of the land at (bearing, radius): under water it falls to the floor, behind it levels off."""
        s = radius - self.waterline(angle)
        shore = self.shore
        if shore.kind == "quay":
            return np.where(s < 0.0, -self.depth, shore.height_m)
        top = shore.height_m * (1.0 + 0.3 * self._series(self.roll, angle))  # rolling within 30 %
        rise = top * np.tanh(shore.slope * np.maximum(s, 0.0) / top)
        return np.where(s < 0.0, np.maximum(shore.slope * s, -self.depth), rise)

    def radii(self) -> np.ndarray:
        """Radii of the rings, relative to the waterline: dense where the land meets the water."""
        shore = self.shore
        if shore.kind == "quay":
            return np.array([-0.01, 0.0, 0.5 * shore.width_m, shore.width_m])  # the wall, then the top
        reach_down = min(self.depth / shore.slope, 0.6 * shore.distance_m)
        under = -reach_down * np.linspace(1.0, 0.0, 6, endpoint=False)
        over = shore.width_m * np.linspace(0.0, 1.0, 16) ** 1.6
        return np.concatenate([under, over])

    def mesh(self) -> list[tuple[trimesh.Trimesh, Material]]:
        offsets = self.radii()
        a = self.angles[:, None]
        radius = self.waterline(a) + offsets[None, :]
        z = self.height(a, radius)
        z[:, 0] = -self.depth  # the front always meets the floor, however far the slope would take to get there
        vertices = np.stack([radius * np.cos(a), radius * np.sin(a), z], axis=-1).reshape(-1, 3)
        n_a, n_r = radius.shape
        rows = n_a if self.closed else n_a - 1
        quads = [
            (i * n_r + j, ((i + 1) % n_a) * n_r + j, ((i + 1) % n_a) * n_r + j + 1, i * n_r + j + 1)
            for i in range(rows)
            for j in range(n_r - 1)
        ]
        faces = np.array([f for q in quads for f in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))])
        if not self.closed:  # close both ends of the arc down to below the floor: a cut, not a paper-thin edge
            faces, vertices = _close_ends(faces, vertices, n_a, n_r, -self.depth)
        surface = trimesh.Trimesh(vertices, faces, process=False)
        return _by_material(surface, self.shore)


def _close_ends(faces, vertices, n_a, n_r, bottom):
    extra, extra_faces = [], []
    for i in (0, n_a - 1):
        ring = vertices[i * n_r : (i + 1) * n_r]
        base = len(vertices) + len(extra)
        extra.extend(np.column_stack([ring[:, :2], np.full(n_r, bottom)]))
        for j in range(n_r - 1):
            top0, top1, low0, low1 = i * n_r + j, i * n_r + j + 1, base + j, base + j + 1
            extra_faces += [(top0, low0, low1), (top0, low1, top1)]
    return np.vstack([faces, extra_faces]), np.vstack([vertices, extra])


def _by_material(surface: trimesh.Trimesh, shore: Shore) -> list[tuple[trimesh.Trimesh, Material]]:
    """Faces by what they are: near the waterline wet, steep ones rock (a quay: wall and paving), the rest ground."""
    centres, normals = surface.triangles_center, surface.face_normals
    steep = np.abs(normals[:, 2]) < 0.6
    if shore.kind == "quay":
        groups = [(steep, CONCRETE), (~steep, PAVING)]
    else:
        wet = (centres[:, 2] < 0.25) & ~steep
        groups = [(wet, WET[shore.ground]), (steep, GROUNDS["rock"]), (~wet & ~steep, GROUNDS[shore.ground])]
    return [
        (surface.submesh([np.flatnonzero(mask)], append=True), material) for mask, material in groups if np.any(mask)
    ]


def _on_land(shore: Shore, land: _Land, rng, count: int, margin: float):
    """count (bearing, radius, ground height) spots on the land, margin metres from its edges."""
    angle = shore.bearing_rad + rng.uniform(-0.48, 0.48, count) * shore.span_rad
    radius = land.waterline(angle) + rng.uniform(margin, max(margin + 0.1, shore.width_m - margin), count)
    return angle, radius, land.height(angle, radius)


def _skyline(shore: Shore, land: _Land, rng) -> list[tuple[trimesh.Trimesh, Material]]:
    parts = []
    for angle, radius, ground in zip(*_on_land(shore, land, rng, shore.buildings, 6.0)):
        width, depth, height = rng.uniform(6.0, 14.0), rng.uniform(6.0, 10.0), rng.uniform(5.0, 24.0)
        block = tc.box(extents=(depth, width, height + 1.0))  # 1 m sunk into the ground
        block.apply_translation((radius + depth / 2, 0.0, ground + (height - 1.0) / 2))
        block.apply_transform(trimesh.transformations.rotation_matrix(angle, (0, 0, 1)))
        roof = tc.box(extents=(depth * 1.02, width * 1.02, 0.4))
        roof.apply_translation((radius + depth / 2, 0.0, ground + height + 0.2))
        roof.apply_transform(trimesh.transformations.rotation_matrix(angle, (0, 0, 1)))
        colour = np.asarray(FACADES[int(rng.integers(0, len(FACADES)))]) * rng.uniform(0.8, 1.1)
        parts += [
            (block, Material(f"facade_{len(parts) // 2}", tuple(np.round(np.clip(colour, 0, 1), 4)), 0.8)),
            (roof, ROOF),
        ]
    return parts


def _tree_line(shore: Shore, land: _Land, rng) -> list[tuple[trimesh.Trimesh, Material]]:
    greens = [
        Material(f"foliage_{i}", tuple(np.round(c, 4)), 0.85)
        for i, c in enumerate(rng.uniform((0.02, 0.06, 0.01), (0.08, 0.16, 0.05), (3, 3)))
    ]
    parts = []
    for angle, radius, ground in zip(*_on_land(shore, land, rng, shore.trees, 1.5)):
        x, y = radius * math.cos(angle), radius * math.sin(angle)
        trunk_height, crown = rng.uniform(1.5, 4.0), rng.uniform(1.5, 3.5)
        trunk = tc.cylinder(radius=rng.uniform(0.12, 0.3), height=trunk_height + 0.5, sections=8)
        trunk.apply_translation((x, y, ground + (trunk_height - 0.5) / 2))
        if rng.uniform() < 0.4:  # a conifer: a tall cone
            top = tc.cone(radius=crown * 0.6, height=crown * 2.5, sections=10)
            top.apply_translation((x, y, ground + trunk_height * 0.7))
        else:  # a broadleaf: a squashed ball
            top = tc.icosphere(subdivisions=1, radius=1.0)
            top.apply_scale((crown, crown * rng.uniform(0.8, 1.2), crown * rng.uniform(0.8, 1.3)))
            top.apply_translation((x, y, ground + trunk_height + crown * 0.7))
        parts += [(trunk, BARK), (top, greens[int(rng.integers(0, len(greens)))])]
    return parts


def _scene_object(instance_id: int, category: str, pieces) -> SceneObject:
    materials: list[Material] = []
    vertices, faces, face_materials, offset = [], [], [], 0
    for mesh, material in pieces:
        if material not in materials:
            materials.append(material)
        vertices.append(np.asarray(mesh.vertices, float))
        faces.append(np.asarray(mesh.faces, np.int64) + offset)
        face_materials.append(np.full(len(mesh.faces), materials.index(material), np.int64))
        offset += len(mesh.vertices)
    return SceneObject(
        instance_id=instance_id,
        category=category,
        medium="above",
        vertices=np.vstack(vertices),
        faces=np.vstack(faces),
        face_materials=np.concatenate(face_materials),
        materials=tuple(materials),
        poses=np.eye(4)[None],
        smooth=category != "skyline",
    )
