"""The object catalogue's meshes, built procedurally from trimesh primitives.

    python -m aquasim.assets              # writes assets/<category>.glb and assets/index.toml
    python -m aquasim.assets sheet OUT.png  # draws every category into one preview image

Nothing can be downloaded where AquaSim is built, so every category is a few
dozen boxes, cylinders, capsules, lofted hulls, swept tubes and convex plates,
at the real thing's size in metres. Frames: z up, x forward (the bow); the
origin is at the waterline for what floats or stands in the water, at the base
for what lies on the bottom, at the bounding box centre for what swims or flies.
Every random-looking choice comes from a fixed seed, so a rebuild writes the
same bytes and a test can hold the committed files to this code.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Callable

import numpy as np
import trimesh
import trimesh.creation as tc
from trimesh.transformations import rotation_matrix, translation_matrix
from trimesh.visual.material import PBRMaterial

from aquasim.scene import Material

ASSETS_DIR = Path(__file__).resolve().parent.parent / "assets"
INDEX_NAME = "index.toml"

Parts = list[tuple[trimesh.Trimesh, Material]]


# ----------------------------------------------------------------------------- materials


def _srgb(hex_colour: str) -> tuple[float, float, float]:
    """A colour picked in sRGB (as on a screen), as the linear RGB that materials hold."""
    srgb = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)]) / 255.0
    linear = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    return tuple(round(float(c), 4) for c in linear)


def _mat(name: str, hex_colour: str, roughness: float = 0.5, metallic: float = 0.0) -> Material:
    return Material(name, _srgb(hex_colour), roughness, metallic)


WOOD = _mat("wood", "#a57a4e", 0.8)
WET_WOOD = _mat("wet_wood", "#4b3b2b", 0.9)
TEAK = _mat("teak", "#b08858", 0.7)
STEEL = _mat("steel", "#a8acb0", 0.35, 1.0)
BLACK = _mat("black_plastic", "#202022", 0.5)
RUBBER = _mat("black_rubber", "#18181a", 0.8)
GLASS = _mat("dark_glass", "#1c2a36", 0.05)
WHITE = _mat("white_paint", "#ecece6", 0.35)
SKIN = _mat("skin", "#d2a07c", 0.6)
WETSUIT = _mat("wetsuit", "#222428", 0.7)
ROPE = _mat("rope", "#c9b68e", 0.9)
ANTIFOULING = _mat("antifouling", "#7e2a22", 0.7)


# ----------------------------------------------------------------------------- geometry helpers


def _clean(vertices, faces) -> trimesh.Trimesh:
    """A mesh with shared vertices merged, zero-area triangles dropped and normals pointing out."""
    mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, np.int64))
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    mesh.fix_normals()
    return mesh


def _moved(mesh: trimesh.Trimesh, *transforms) -> trimesh.Trimesh:
    for transform in transforms:
        mesh.apply_transform(transform)
    return mesh


def _at(xyz) -> np.ndarray:
    return translation_matrix(xyz)


def _turn(angle_deg: float, axis) -> np.ndarray:
    return rotation_matrix(np.radians(angle_deg), axis)


def _box(size, centre=(0.0, 0.0, 0.0), *turns) -> trimesh.Trimesh:
    """A box of size (x, y, z) about centre, turned about its own centre by (angle_deg, axis) pairs."""
    mesh = tc.box(extents=size)
    for angle, axis in turns:
        mesh.apply_transform(_turn(angle, axis))
    return _moved(mesh, _at(centre))


def _along(mesh: trimesh.Trimesh, start, end, side=None) -> trimesh.Trimesh:
    """A z-aligned mesh centred at the origin, moved to lie from start to end, its y axis towards side."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    if side is None:
        transform = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], end - start)
    else:
        z = (end - start) / np.linalg.norm(end - start)
        y = np.asarray(side, float) - z * (np.asarray(side, float) @ z)
        y /= np.linalg.norm(y)
        transform = np.eye(4)
        transform[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    transform[:3, 3] = (start + end) / 2
    return _moved(mesh, transform)


def _rod(start, end, radius: float, sections: int = 8) -> trimesh.Trimesh:
    length = float(np.linalg.norm(np.subtract(end, start)))
    return _along(tc.cylinder(radius=radius, height=length, sections=sections), start, end)


def _limb(start, end, radius: float, widen: float = 1.0, side=None) -> trimesh.Trimesh:
    """A capsule from start to end, stretched by widen towards side (a torso is wider than deep)."""
    length = float(np.linalg.norm(np.subtract(end, start)))
    mesh = tc.capsule(height=length, radius=radius, count=[8, 8])
    mesh.apply_scale((1.0, widen, 1.0))
    return _along(mesh, start, end, side)


def _ball(radius, centre=(0.0, 0.0, 0.0), count=(10, 12)) -> trimesh.Trimesh:
    """A sphere, or an ellipsoid when radius is (rx, ry, rz)."""
    mesh = tc.uv_sphere(radius=1.0, count=list(count))
    mesh.apply_scale(np.broadcast_to(np.asarray(radius, float), 3))
    return _moved(mesh, _at(centre))


def _cone(radius: float, base, tip, sections: int = 12) -> trimesh.Trimesh:
    height = float(np.linalg.norm(np.subtract(tip, base)))
    mesh = tc.cone(radius=radius, height=height, sections=sections)
    mesh.apply_translation((0.0, 0.0, -height / 2))
    return _along(mesh, base, tip)


def _disc(radius: float, z0: float, z1: float, centre_xy=(0.0, 0.0), sections: int = 16) -> trimesh.Trimesh:
    """A vertical cylinder from z0 to z1."""
    return _rod((*centre_xy, z0), (*centre_xy, z1), radius, sections)


def _revolve(profile, sections: int = 20) -> trimesh.Trimesh:
    """A body of revolution about z through (radius, z) points from the bottom axis to the top axis."""
    return tc.revolve(np.asarray(profile, float), sections=sections)


def _plate(outline, thickness: float, transform=None) -> trimesh.Trimesh:
    """A flat convex plate: outline (u, v) points in the x-z plane, thickness along y, then transformed."""
    outline = np.asarray(outline, float)
    half = thickness / 2
    points = np.concatenate([np.column_stack([outline[:, 0], np.full(len(outline), y), outline[:, 1]])
                             for y in (-half, half)])
    mesh = trimesh.convex.convex_hull(points)
    return mesh if transform is None else _moved(mesh, transform)


FLAT = _turn(90, (1, 0, 0))  # turns a _plate from the x-z plane into the x-y plane


def _hull_of(points) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, float))


def _frustum(bottom_xy, top_xy, z0: float, z1: float) -> trimesh.Trimesh:
    """The convex solid between a bottom outline at z0 and a top outline at z1 (deckhouses, roofs)."""
    bottom, top = np.asarray(bottom_xy, float), np.asarray(top_xy, float)
    return _hull_of(np.concatenate([np.column_stack([bottom, np.full(len(bottom), z0)]),
                                    np.column_stack([top, np.full(len(top), z1)])]))


def _rect(length: float, width: float, x: float = 0.0, chamfer: float = 0.0) -> np.ndarray:
    """A rectangle's outline centred on (x, 0), its front corners cut by chamfer."""
    hl, hw = length / 2, width / 2
    return np.array([(x - hl, -hw), (x + hl - chamfer, -hw), (x + hl, -hw + chamfer), (x + hl, hw - chamfer),
                     (x + hl - chamfer, hw), (x - hl, hw)])


def _band(bottom_xy, top_xy, z0: float, z1: float, za: float, zb: float, grow: float = 0.02) -> trimesh.Trimesh:
    """A band (a row of windows) standing grow proud of a _frustum's sides between heights za and zb."""
    bottom, top = np.asarray(bottom_xy, float), np.asarray(top_xy, float)

    def outline(z):
        shape = bottom + (top - bottom) * (z - z0) / (z1 - z0)
        centre = shape.mean(axis=0)
        offset = shape - centre
        return centre + offset * (1 + grow / np.abs(offset).max(axis=0))

    return _frustum(outline(za), outline(zb), za, zb)


def _loft_faces(n_rings: int, n_points: int, closed: bool = False) -> np.ndarray:
    """Triangles joining consecutive rings of n_points (and the last to the first when closed)."""
    index = np.arange(n_rings * n_points).reshape(n_rings, n_points)
    i = np.arange(n_points)
    j = (i + 1) % n_points
    pairs = [(k, k + 1) for k in range(n_rings - 1)] + ([(n_rings - 1, 0)] if closed else [])
    return np.concatenate([np.concatenate([np.column_stack([index[a, i], index[a, j], index[b, j]]),
                                           np.column_stack([index[a, i], index[b, j], index[b, i]])])
                           for a, b in pairs])


def _fan(ring_indices, centre_index: int) -> np.ndarray:
    ring_indices = np.asarray(ring_indices)
    return np.column_stack([np.full(len(ring_indices), centre_index), ring_indices, np.roll(ring_indices, -1)])


def _loft(rings) -> trimesh.Trimesh:
    """A closed surface through rings (K, N, 3), each end closed by a fan from its centroid."""
    rings = np.asarray(rings, float)
    n_rings, n_points = rings.shape[:2]
    vertices = np.concatenate([rings.reshape(-1, 3), rings[0].mean(axis=0)[None], rings[-1].mean(axis=0)[None]])
    last = np.arange((n_rings - 1) * n_points, n_rings * n_points)
    faces = np.concatenate([_loft_faces(n_rings, n_points), _fan(np.arange(n_points), len(vertices) - 2),
                            _fan(last, len(vertices) - 1)])
    return _clean(vertices, faces)


def _tube(path, radius, sections: int = 8, closed: bool = False) -> trimesh.Trimesh:
    """A tube of (per-point) radius swept along a polyline; an open one has flat ends."""
    path = np.asarray(path, float)
    radius = np.broadcast_to(np.asarray(radius, float), len(path))
    if closed:
        tangents = np.roll(path, -1, axis=0) - np.roll(path, 1, axis=0)
    else:
        tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    seed = np.array([0.0, 0.0, 1.0]) if abs(tangents[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    normal = np.cross(tangents[0], seed)
    normals = []
    for tangent in tangents:  # parallel transport: the ring does not twist along the path
        normal = normal - tangent * (normal @ tangent)
        normal /= np.linalg.norm(normal)
        normals.append(normal)
    normals = np.array(normals)
    binormals = np.cross(tangents, normals)
    theta = np.linspace(0.0, 2.0 * np.pi, sections, endpoint=False)
    rings = path[:, None] + radius[:, None, None] * (np.cos(theta)[None, :, None] * normals[:, None]
                                                    + np.sin(theta)[None, :, None] * binormals[:, None])
    if not closed:
        return _loft(rings)
    return _clean(rings.reshape(-1, 3), _loft_faces(len(path), sections, closed=True))


def _arc(centre, radius: float, start_deg: float, end_deg: float, n: int) -> np.ndarray:
    """Points on a circular arc about centre, parallel to the x-y plane."""
    angle = np.radians(np.linspace(start_deg, end_deg, n))
    return np.asarray(centre, float) + np.column_stack([radius * np.cos(angle), radius * np.sin(angle), np.zeros(n)])


def _stadium(length: float, width: float, n: int = 32) -> np.ndarray:
    """A closed outline of two semicircles joined by straight sides (an inflatable's tube path)."""
    r = width / 2
    straight = length / 2 - r
    right = _arc((straight, 0.0, 0.0), r, -90, 90, n // 2)
    left = _arc((-straight, 0.0, 0.0), r, 90, 270, n // 2)
    return np.concatenate([right, left])


# ----------------------------------------------------------------------------- hulls


def _stations(length: float, table: dict[str, list[float]], n: int) -> dict[str, np.ndarray]:
    """Hull stations from stern (u = -1) to bow (u = 1), each column interpolated from (u, value) knots."""
    u = np.linspace(-1.0, 1.0, n)
    knots = np.asarray(table["u"], float)
    out = {key: np.interp(u, knots, np.asarray(values, float)) for key, values in table.items() if key != "u"}
    out["x"] = u * length / 2
    return out


def _section(half_beam: float, keel: float, top: float, exponent: float, n: int, levels=()):
    """One side of a hull section from the keel to the top edge: a superellipse quarter (1: V, 2: round).

    A sample is moved onto each waterline level between keel and top, so faces split exactly there.
    """
    t = np.linspace(0.0, np.pi / 2, n)
    for level in levels:
        if keel < level < top:
            exact = np.arccos(((top - level) / (top - keel)) ** (exponent / 2))
            nearest = 1 + int(np.argmin(np.abs(t[1:-1] - exact)))
            t[nearest] = exact
    y = half_beam * np.sin(t) ** (2 / exponent)
    z = top - (top - keel) * np.cos(t) ** (2 / exponent)
    return y, z


def _closed_hull(length: float, table: dict, exponent: float = 2.0, crown: float = 0.0, stations: int = 14,
                 n: int = 6, levels=()) -> trimesh.Trimesh:
    """A decked hull lofted through stations: keel, bilge and a cambered deck; pointed where beam is 0."""
    s = _stations(length, table, stations)
    rings = []
    for x, b, keel, deck in zip(s["x"], s["beam"] / 2, s["keel"], s["deck"]):
        y, z = _section(b, keel, deck, exponent, n, levels)
        deck_y = np.linspace(b, -b, 5)[1:-1]
        deck_z = deck + crown * (1 - (deck_y / b) ** 2) if b > 0 else np.full(3, deck)
        ys = np.concatenate([-y[:0:-1], y, deck_y])
        zs = np.concatenate([z[:0:-1], z, deck_z])
        rings.append(np.column_stack([np.full(len(ys), x), ys, zs]))
    return _loft(rings)


def _open_hull(length: float, table: dict, thickness: float, exponent: float = 2.0, stations: int = 14,
               n: int = 6) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """An open boat's shell lofted through stations: (outside and gunwale, inside) as two meshes."""
    s = _stations(length, table, stations)
    rings = []
    for x, b, keel, top in zip(s["x"], s["beam"] / 2, s["keel"], s["deck"]):
        y, z = _section(b, keel, top, exponent, n)
        inner_b = max(b - thickness, 0.0)
        depth = np.sqrt(inner_b / b) if b > 0 else 0.0  # the inside shoals towards a pointed stem
        yi, zi = _section(inner_b, top - (top - keel - thickness) * depth, top, exponent, n)
        ys = np.concatenate([-y[:0:-1], y, yi[:0:-1], -yi])
        zs = np.concatenate([z[:0:-1], z, zi[:0:-1], zi])
        rings.append(np.column_stack([np.full(len(ys), x), ys, zs]))
    rings = np.asarray(rings)
    n_rings, n_points = rings.shape[:2]
    half = 2 * n - 1  # outer points per ring; the inner ones follow in reverse
    sides = _loft_faces(n_rings, n_points)
    segment = np.tile(np.arange(n_points), 2 * (n_rings - 1))
    inside = (segment >= half) & (segment < n_points - 1)
    caps = []
    for ring in (0, n_rings - 1):  # a transom: the band between outside and inside
        if s["beam"][ring] > 0:
            base = ring * n_points
            i = np.arange(half - 1)
            a, b, c, d = base + i, base + i + 1, base + n_points - 2 - i, base + n_points - 1 - i
            caps.append(np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])]))
    faces = np.concatenate([sides, *caps])
    inside = np.concatenate([inside, np.zeros(len(faces) - len(sides), bool)])
    mesh = trimesh.Trimesh(rings.reshape(-1, 3), faces)
    keep = mesh.nondegenerate_faces()
    mesh.update_faces(keep)
    mesh.fix_normals()
    inside = inside[keep]
    return mesh.submesh([np.flatnonzero(~inside)], append=True), mesh.submesh([np.flatnonzero(inside)], append=True)


def _split_by_height(mesh: trimesh.Trimesh, levels) -> list[trimesh.Trimesh]:
    """The mesh's faces in bands between increasing z levels (face centroid decides)."""
    band = np.searchsorted(np.asarray(levels, float), mesh.triangles_center[:, 2])
    return [mesh.submesh([np.flatnonzero(band == k)], append=True) for k in range(len(levels) + 1)
            if np.any(band == k)]


def _board(length: float, width: float, thickness: float, draft: float, nose_lift: float, tail: float,
           stations: int = 16) -> trimesh.Trimesh:
    """A board (paddle, surf, windsurf) lofted through lens sections, pointed or round nose, cut tail."""
    u = np.linspace(-1.0, 1.0, stations)
    half = 0.5 * width * np.clip(1 - ((u - 0.1) / 1.1) ** 2, 0, None) ** 0.5 * (1 - 0.6 * np.clip(u, 0, 1) ** 3)
    half = np.maximum(half, tail * width / 2 * (u < -0.95))
    lift = nose_lift * np.clip(u, 0, 1) ** 3
    theta = np.linspace(0.0, 2.0 * np.pi, 10, endpoint=False)
    rings = []
    for x, b, dz in zip(u * length / 2, np.maximum(half, 0.01), lift):
        h = thickness * (0.45 + 0.55 * b / (width / 2))
        z = np.where(np.sin(theta) > 0, h * 0.7, h * 0.3) * np.sin(theta) - draft + thickness * 0.3 + dz
        rings.append(np.column_stack([np.full(10, x), b * np.cos(theta), z]))
    return _loft(rings)


# ----------------------------------------------------------------------------- people


def _person(joints: dict[str, tuple], suit: Material, top: Material, skin: Material = SKIN) -> Parts:
    """A person from joint positions: capsule limbs, a widened torso, a head."""
    j = {k: np.asarray(v, float) for k, v in joints.items()}
    shoulders = j["shoulder_l"] - j["shoulder_r"]
    parts: Parts = [(_limb(j["pelvis"], j["neck"], 0.13, widen=1.35, side=shoulders), top),
                    (_ball(0.105, j["head"], count=(8, 10)), skin)]
    for side in ("l", "r"):
        parts += [(_limb(j["shoulder_" + side], j["elbow_" + side], 0.045), top),
                  (_limb(j["elbow_" + side], j["hand_" + side], 0.038), suit),
                  (_limb(j["hip_" + side], j["knee_" + side], 0.065), suit),
                  (_limb(j["knee_" + side], j["ankle_" + side], 0.05), suit),
                  (_limb(j["ankle_" + side], j["toe_" + side], 0.04), suit)]
    return parts


def _mirror(joints: dict[str, tuple]) -> dict[str, tuple]:
    """Joints given for the left side (y > 0) plus their mirror images as the right side."""
    out = dict(joints)
    for key, (x, y, z) in joints.items():
        if key.endswith("_l"):
            out[key[:-2] + "_r"] = (x, -y, z)
    return out


# ----------------------------------------------------------------------------- categories


def _kayak() -> Parts:
    hull_paint = _mat("hull", "#f0a020", 0.4)
    hull = _closed_hull(4.2, {"u": [-1, -0.85, -0.5, 0, 0.5, 0.85, 1], "beam": [0, 0.26, 0.54, 0.62, 0.5, 0.22, 0],
                              "keel": [0.12, -0.04, -0.11, -0.13, -0.11, -0.03, 0.14],
                              "deck": [0.24, 0.2, 0.19, 0.2, 0.21, 0.23, 0.27]},
                        crown=0.08, stations=16)
    coaming = _moved(tc.torus(major_radius=0.3, minor_radius=0.025, major_sections=20, minor_sections=6),
                     np.diag([1.4, 0.75, 1, 1]), _at((-0.2, 0, 0.285)))
    seat = _moved(tc.cylinder(radius=0.3, height=0.02, sections=20), np.diag([1.4, 0.75, 1, 1]), _at((-0.2, 0, 0.27)))
    shaft = _rod((-1.25, 0.1, 0.32), (0.85, 0.1, 0.32), 0.016)
    blades = [_box((0.45, 0.16, 0.02), (x, 0.1, 0.32)) for x in (-1.4, 1.0)]
    bungee = [_rod((x0, -0.2, 0.29), (x1, 0.2, 0.29), 0.008, 4) for x0, x1 in ((0.6, 1.1), (1.1, 0.6))]
    return ([(hull, hull_paint), (seat, BLACK), (coaming, BLACK), (shaft, BLACK)]
            + [(b, _mat("blade", "#303438", 0.4)) for b in blades] + [(b, BLACK) for b in bungee])


def _canoe() -> Parts:
    outside, inside = _open_hull(4.8, {"u": [-1, -0.8, -0.4, 0, 0.4, 0.8, 1],
                                       "beam": [0, 0.52, 0.84, 0.9, 0.84, 0.52, 0],
                                       "keel": [0.3, -0.08, -0.14, -0.15, -0.14, -0.08, 0.3],
                                       "deck": [0.62, 0.42, 0.36, 0.34, 0.36, 0.42, 0.62]},
                                 thickness=0.025, exponent=2.2, stations=17, n=6)
    thwarts = [_box((0.08, w, 0.03), (x, 0, z)) for x, w, z in ((1.5, 0.62, 0.3), (0.0, 0.88, 0.32), (-1.5, 0.62, 0.3))]
    return ([(outside, _mat("hull", "#2f7d3a", 0.45)), (inside, _mat("inside", "#c89a64", 0.6))]
            + [(t, WOOD) for t in thwarts])


def _rowboat() -> Parts:
    outside, inside = _open_hull(3.4, {"u": [-1, -0.6, 0, 0.5, 0.85, 1],
                                       "beam": [1.0, 1.25, 1.35, 1.2, 0.7, 0],
                                       "keel": [-0.12, -0.22, -0.25, -0.22, -0.1, 0.2],
                                       "deck": [0.44, 0.4, 0.38, 0.42, 0.5, 0.6]},
                                 thickness=0.03, exponent=2.6, stations=14, n=6)
    seats = [_box((0.24, w, 0.04), (x, 0, 0.22)) for x, w in ((-1.35, 0.98), (0.0, 1.28), (0.95, 1.05))]
    oars = []
    for y in (-0.2, 0.2):
        oars += [(_rod((-1.2, y, 0.27), (0.9, y, 0.27), 0.022), WOOD),
                 (_box((0.5, 0.14, 0.015), (1.1, y, 0.27)), WOOD)]
    locks = [_rod((0.15, y, 0.38), (0.15, y, 0.46), 0.015, 6) for y in (-0.66, 0.66)]
    return ([(outside, _mat("hull", "#3d6f9e", 0.5)), (inside, _mat("inside", "#e6e2d6", 0.6))]
            + [(s, WOOD) for s in seats] + oars + [(lock, STEEL) for lock in locks])


def _paddleboard() -> Parts:
    board = _board(3.2, 0.8, 0.14, 0.04, 0.12, 0.55)
    pad = _frustum(_rect(1.0, 0.56), _rect(1.0, 0.56), 0.09, 0.105)
    paddle = [(_rod((-0.6, 0.12, 0.12), (1.25, 0.12, 0.12), 0.016), BLACK),
              (_box((0.45, 0.2, 0.015), (-0.8, 0.12, 0.12)), _mat("blade", "#2a5fa8", 0.4)),
              (_rod((1.25, 0.04, 0.12), (1.25, 0.2, 0.12), 0.016, 6), BLACK)]
    fin = _plate([(-1.55, -0.02), (-1.4, -0.02), (-1.52, -0.2)], 0.01)
    return [(board, _mat("board", "#e8e2d0", 0.3)), (pad, _mat("deck_pad", "#5a5e62", 0.9)), (fin, BLACK)] + paddle


def _surfboard() -> Parts:
    board = _board(2.1, 0.55, 0.07, 0.03, 0.1, 0.3, stations=18)
    stripe = _box((1.9, 0.035, 0.004), (-0.05, 0, 0.05))
    fins = [_plate([(-0.98, 0), (-0.86, 0), (-0.97, -0.12)], 0.008, _at((0, y, -0.02))) for y in (-0.16, 0, 0.16)]
    return ([(board, _mat("board", "#f4f0e6", 0.25)), (stripe, _mat("stripe", "#d23c28", 0.3))]
            + [(f, _mat("fin", "#303030", 0.4)) for f in fins])


def _raft() -> Parts:
    path = _stadium(3.6 - 0.46, 1.7 - 0.46, n=32) + (0, 0, 0.08)
    tube = _tube(path, 0.23, sections=10, closed=True)
    floor = _frustum(_stadium(3.2, 1.3, 16)[:, :2], _stadium(3.2, 1.3, 16)[:, :2], -0.14, -0.08)
    thwarts = [_rod((x, -0.62, 0.05), (x, 0.62, 0.05), 0.12, 10) for x in (-0.55, 0.55)]
    rope = _tube(_stadium(3.6 - 0.06, 1.7 - 0.06, n=32) + (0, 0, 0.2), 0.012, sections=5, closed=True)
    rubber = _mat("tube", "#e0a31c", 0.6)
    return [(tube, rubber), (floor, _mat("floor", "#3c4046", 0.8)), (rope, BLACK)] + [(t, rubber) for t in thwarts]


def _jet_ski() -> Parts:
    table = {"u": [-1, -0.5, 0, 0.5, 0.85, 1], "beam": [1.0, 1.12, 1.15, 1.0, 0.6, 0],
             "keel": [-0.18, -0.2, -0.2, -0.14, 0.0, 0.28], "deck": [0.42, 0.44, 0.46, 0.5, 0.5, 0.44]}
    lower, upper = _split_by_height(_closed_hull(3.0, table, exponent=1.4, crown=0.06, levels=(0.22,)), [0.22])
    hood = _frustum(_rect(0.9, 0.8, 0.75, 0.25), _rect(0.5, 0.5, 0.65, 0.12), 0.45, 0.78)
    seat = _limb((-1.05, 0, 0.62), (0.05, 0, 0.62), 0.15, widen=1.7)
    column = _rod((0.42, 0, 0.72), (0.3, 0, 1.0), 0.05)
    bar = _rod((0.3, -0.38, 1.0), (0.3, 0.38, 1.0), 0.018)
    grips = [_rod((0.3, s * 0.3, 1.0), (0.3, s * 0.42, 1.0), 0.03, 8) for s in (-1, 1)]
    body = _mat("body", "#1d7fd0", 0.35)
    return ([(lower, WHITE), (upper, body), (hood, body), (seat, BLACK), (column, BLACK), (bar, STEEL)]
            + [(g, RUBBER) for g in grips])


def _sailboat() -> Parts:
    table = {"u": [-1, -0.6, 0, 0.5, 0.85, 1], "beam": [1.9, 2.4, 2.5, 2.1, 1.2, 0],
             "keel": [0.05, -0.35, -0.45, -0.35, -0.1, 0.8], "deck": [0.75, 0.78, 0.8, 0.85, 0.9, 0.95]}
    hull = _closed_hull(7.5, table, exponent=2.2, crown=0.05, stations=16, levels=(0.0,))
    bottom, topsides = _split_by_height(hull, [0.0])
    keel = _plate([(0.3, -0.3), (-0.5, -0.3), (-0.7, -1.6), (0.05, -1.6)], 0.12)
    rudder = _plate([(-3.1, 0.0), (-3.4, 0.0), (-3.45, -0.9), (-3.2, -0.9)], 0.06)
    cabin = _frustum(_rect(2.8, 1.8, -0.2, 0.5), _rect(2.5, 1.5, -0.3, 0.5), 0.7, 1.25)
    windows = _frustum(_rect(1.6, 1.74, -0.15), _rect(1.6, 1.66, -0.15), 0.98, 1.12)
    mast = _rod((0.9, 0, 0.8), (0.9, 0, 11.0), 0.07)
    boom = _rod((0.9, 0, 1.9), (-2.6, 0, 1.9), 0.05)
    main = _plate([(0.82, 2.0), (0.82, 10.7), (-2.55, 2.0)], 0.02)
    jib = _plate([(0.75, 9.6), (3.55, 1.05), (0.2, 1.2)], 0.02)
    backstay = _rod((0.9, 0, 10.9), (-3.6, 0, 0.8), 0.008, 4)
    sail = _mat("sail", "#f2f0ea", 0.6)
    return [(bottom, ANTIFOULING), (topsides, _mat("hull", "#f0f0ec", 0.3)), (keel, ANTIFOULING),
            (rudder, ANTIFOULING), (cabin, _mat("cabin", "#d8d4c8", 0.4)), (windows, GLASS), (mast, STEEL),
            (boom, STEEL), (backstay, STEEL), (main, sail), (jib, sail)]


def _fishing_boat() -> Parts:
    table = {"u": [-1, -0.6, 0, 0.5, 0.85, 1], "beam": [2.6, 3.1, 3.2, 2.9, 1.8, 0],
             "keel": [-0.5, -0.75, -0.8, -0.7, -0.3, 0.9], "deck": [1.1, 1.1, 1.15, 1.35, 1.6, 1.8]}
    hull = _closed_hull(9.0, table, exponent=2.0, crown=0.05, stations=16, levels=(0.0, 0.9, 1.0))
    bottom, topsides, strake, bulwark = _split_by_height(hull, [0.0, 0.9, 1.0])
    z = 1.12
    house = _frustum(_rect(2.3, 2.1, 1.2), _rect(2.2, 2.0, 1.2), z, z + 1.9)
    roof = _frustum(_rect(2.6, 2.4, 1.25), _rect(2.6, 2.4, 1.25), z + 1.9, z + 2.0)
    windows = _box((2.32, 2.12, 0.5), (1.2, 0, z + 1.4))
    mast = _rod((1.0, 0, z + 2.0), (1.0, 0, z + 4.6), 0.05)
    yard = _rod((1.0, -0.8, z + 3.9), (1.0, 0.8, z + 3.9), 0.03)
    radar = _box((0.12, 1.1, 0.1), (1.5, 0, z + 2.3))
    drum = _rod((-2.4, -0.9, z + 0.7), (-2.4, 0.9, z + 0.7), 0.55, 16)
    net = _rod((-2.4, -0.85, z + 0.7), (-2.4, 0.85, z + 0.7), 0.6, 16)
    frame = [_rod((-4.0, y, z), (-4.0, y * 0.3, z + 3.0), 0.07) for y in (-1.3, 1.3)]
    frame.append(_rod((-4.0, -0.4, z + 3.0), (-4.0, 0.4, z + 3.0), 0.07))
    paint = _mat("hull", "#1f4f8c", 0.5)
    white = _mat("wheelhouse", "#f0eee6", 0.4)
    orange = _mat("gear", "#e0661e", 0.5)
    return ([(bottom, ANTIFOULING), (topsides, paint), (strake, WHITE), (bulwark, paint), (house, white),
             (roof, white), (mast, white), (yard, white), (radar, BLACK), (drum, orange),
             (net, _mat("net", "#3a6a4a", 0.9)), (windows, GLASS)] + [(f, orange) for f in frame])


def _beach_ball() -> Parts:
    ball = _ball(0.25, (0, 0, 0.21), count=(14, 18))
    centres = ball.triangles_center - (0, 0, 0.21)
    gore = (np.floor((np.arctan2(centres[:, 1], centres[:, 0]) + np.pi) / (np.pi / 3)).astype(int)) % 6
    gore[np.abs(centres[:, 2]) > 0.22] = 6
    colours = [_mat("red", "#e0281e", 0.25), _mat("white", "#f4f4f0", 0.25), _mat("blue", "#1e5ae0", 0.25),
               _mat("yellow", "#f4d21e", 0.25), WHITE, _mat("green", "#1eaa46", 0.25), WHITE]
    return [(ball.submesh([np.flatnonzero(gore == k)], append=True), colours[k]) for k in range(7)]


def _dock() -> Parts:
    planks = [_box((0.2, 2.4, 0.05), (x, 0, 0.775)) for x in np.arange(-3.89, 3.9, 0.222)]
    stringers = [_box((8.0, 0.12, 0.2), (0, y, 0.65)) for y in (-0.9, 0.9)]
    piles = [_disc(0.13, -8.0, 1.0, (x, y), 12) for x in (-3.8, -1.9, 0.0, 1.9, 3.8) for y in (-1.1, 1.1)]
    cleats = [_box((0.3, 0.08, 0.06), (x, 1.0, 0.83)) for x in (-2.8, 2.8)]
    ladder = [_rod((2.6, -1.3, 0.8), (2.6, -1.3, -1.2), 0.02), _rod((3.1, -1.3, 0.8), (3.1, -1.3, -1.2), 0.02)]
    ladder += [_rod((2.6, -1.3, z), (3.1, -1.3, z), 0.015) for z in (-0.9, -0.5, -0.1, 0.3)]
    return ([(p, WOOD) for p in planks] + [(s, WET_WOOD) for s in stringers] + [(p, WET_WOOD) for p in piles]
            + [(c, STEEL) for c in cleats] + [(r, STEEL) for r in ladder])


def _buoy() -> Parts:
    red = _mat("buoy_red", "#c81e14", 0.45)
    float_ = _revolve([(0, -0.5), (0.3, -0.5), (0.45, -0.35), (0.45, 0.3), (0.34, 0.45), (0, 0.45)], 20)
    band = _revolve([(0, -0.05), (0.455, -0.05), (0.455, 0.08), (0, 0.08)], 20)
    legs = [_rod((0.3 * np.cos(a), 0.3 * np.sin(a), 0.4), (0.12 * np.cos(a), 0.12 * np.sin(a), 1.35), 0.03, 6)
            for a in np.radians([90, 210, 330])]
    can = _disc(0.17, 1.3, 1.6, sections=14)
    lamp = _disc(0.06, 1.6, 1.75, sections=10)
    return ([(float_, red), (band, _mat("reflector", "#f0f0f0", 0.2)), (can, red),
             (lamp, _mat("lamp", "#f2e6a0", 0.1))] + [(leg, red) for leg in legs])


def _water_skier() -> Parts:
    joints = _mirror({"head": (-0.28, 0, 1.52), "neck": (-0.22, 0, 1.38), "pelvis": (-0.04, 0, 0.86),
                      "shoulder_l": (-0.18, 0.19, 1.31), "elbow_l": (0.08, 0.22, 1.13), "hand_l": (0.36, 0.13, 1.03),
                      "hip_l": (-0.04, 0.1, 0.84), "knee_l": (0.2, 0.15, 0.46), "ankle_l": (0.0, 0.14, 0.08),
                      "toe_l": (0.18, 0.14, 0.05)})
    vest = _mat("life_vest", "#f05a14", 0.6)
    skis = [_box((1.7, 0.17, 0.03), (0.05, y, -0.005)) for y in (-0.14, 0.14)]
    tips = [_box((0.22, 0.17, 0.03), (0.98, y, 0.03), (-25, (0, 1, 0))) for y in (-0.14, 0.14)]
    handle = _rod((0.38, -0.2, 1.03), (0.38, 0.2, 1.03), 0.018)
    rope = _rod((0.38, 0, 1.03), (1.9, 0, 0.95), 0.006, 4)
    ski = _mat("ski", "#c02a2a", 0.3)
    return (_person(joints, WETSUIT, vest) + [(s, ski) for s in skis + tips] + [(handle, BLACK), (rope, ROPE)])


def _seaplane() -> Parts:
    u = np.linspace(0, 1, 14)  # fuselage stations from the tail (0) to the nose (1)
    x = -3.9 + 7.8 * u
    width = np.interp(u, [0, 0.45, 0.62, 0.8, 0.9, 1], [0.14, 0.6, 1.1, 1.12, 0.9, 0.5])
    height = np.interp(u, [0, 0.45, 0.62, 0.8, 0.9, 1], [0.3, 0.8, 1.35, 1.35, 0.9, 0.55])
    centre_z = np.interp(u, [0, 0.45, 0.62, 1], [2.75, 2.45, 2.25, 2.2])
    theta = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    rings = [np.column_stack([np.full(12, xi), w / 2 * np.cos(theta), zc + h / 2 * np.sin(theta)])
             for xi, w, h, zc in zip(x, width, height, centre_z)]
    fuselage = _loft(rings)
    wing = _frustum(_rect(1.6, 11.0, 0.9), _rect(1.5, 10.8, 0.9), 2.92, 3.05)
    stab = _frustum(_rect(0.7, 3.4, -3.25), _rect(0.6, 3.3, -3.25), 2.72, 2.78)
    fin = _plate([(-3.9, 2.8), (-3.2, 2.8), (-3.65, 4.0), (-3.95, 4.0)], 0.06)
    windows = _frustum(_rect(1.3, 1.14, 1.15, 0.4), _rect(1.1, 1.0, 1.1, 0.3), 2.35, 2.75)
    spinner = _cone(0.18, (3.88, 0, 2.2), (4.2, 0, 2.2), 10)
    blades = [_box((0.04, 0.14, 1.8), (4.0, 0, 2.2), (angle, (1, 0, 0))) for angle in (20,)]
    floats, struts = [], []
    for y in (-1.3, 1.3):
        table = {"u": [-1, -0.6, 0, 0.6, 1], "beam": [0.12, 0.42, 0.5, 0.42, 0],
                 "keel": [0.05, -0.16, -0.22, -0.18, 0.25], "deck": [0.28, 0.34, 0.36, 0.36, 0.34]}
        floats.append(_moved(_closed_hull(6.2, table, exponent=1.5, crown=0.05, stations=12), _at((0.4, y, 0))))
        struts += [_rod((x0, y, 0.34), (x0, y * 0.3, 1.65), 0.035) for x0 in (-0.4, 1.6)]
    wing_struts = [_rod((0.8, s * 0.45, 1.8), (0.9, s * 3.0, 2.95), 0.035) for s in (-1, 1)]
    body = _mat("body", "#f2f2ee", 0.35)
    accent = _mat("accent", "#c8281e", 0.35)
    return ([(fuselage, body), (wing, body), (stab, accent), (fin, accent), (windows, GLASS),
             (spinner, accent)] + [(b, BLACK) for b in blades] + [(f, _mat("floats", "#c8ccd0", 0.4)) for f in floats]
            + [(s, STEEL) for s in struts + wing_struts])


def _diver() -> Parts:
    joints = _mirror({"head": (0.62, 0, 0.03), "neck": (0.47, 0, 0.0), "pelvis": (-0.12, 0, 0.0),
                      "shoulder_l": (0.4, 0.19, 0.0), "elbow_l": (0.18, 0.3, -0.13), "hand_l": (0.42, 0.16, -0.2),
                      "hip_l": (-0.14, 0.1, 0.0), "knee_l": (-0.58, 0.13, 0.05), "ankle_l": (-0.98, 0.12, 0.14),
                      "toe_l": (-1.1, 0.12, 0.14)})
    tank_paint = _mat("tank", "#e8c21c", 0.35, 0.3)
    fin_paint = _mat("fins", "#1e78d2", 0.45)
    fins = [_moved(_plate([(0, -0.05), (0, 0.05), (-0.5, 0.12), (-0.55, 0), (-0.5, -0.12)], 0.015),
                   FLAT, _turn(-10, (0, 1, 0)), _at((-1.05, y, 0.15))) for y in (-0.12, 0.12)]
    tank = _rod((0.32, 0, 0.2), (-0.3, 0, 0.2), 0.09, 12)
    valve = _rod((0.32, 0, 0.2), (0.42, 0, 0.22), 0.025, 6)
    mask = _box((0.05, 0.15, 0.07), (0.7, 0, -0.02), (30, (0, 1, 0)))
    return (_person(joints, WETSUIT, _mat("jacket", "#2a3c5e", 0.7)) + [(f, fin_paint) for f in fins]
            + [(tank, tank_paint), (valve, STEEL), (mask, GLASS)])


def _lifebuoy() -> Parts:
    ring = tc.torus(major_radius=0.36, minor_radius=0.09, major_sections=32, minor_sections=10)
    ring.apply_translation((0, 0, 0.02))
    centres = ring.triangles_center
    segment = (np.floor((np.arctan2(centres[:, 1], centres[:, 0]) + np.pi) / (np.pi / 4)).astype(int)) % 8
    red, white = _mat("lifebuoy_red", "#e03c14", 0.45), _mat("lifebuoy_white", "#f2f2ee", 0.45)
    parts = [(ring.submesh([np.flatnonzero(segment % 2 == k)], append=True), (red, white)[k]) for k in (0, 1)]
    rope = _moved(tc.torus(major_radius=0.455, minor_radius=0.011, major_sections=40, minor_sections=5),
                  _at((0, 0, 0.02)))
    for angle in np.radians([45, 135, 225, 315]):
        at = np.array([0.36 * np.cos(angle), 0.36 * np.sin(angle), 0.02])
        along = np.array([-np.sin(angle), np.cos(angle), 0.0]) * 0.025
        parts.append((_rod(at - along, at + along, 0.098, 10), ROPE))
    return parts + [(rope, ROPE)]


def _water_bike() -> Parts:
    table = {"u": [-1, -0.6, 0, 0.6, 1], "beam": [0.05, 0.34, 0.38, 0.32, 0],
             "keel": [0.02, -0.13, -0.15, -0.12, 0.12], "deck": [0.2, 0.24, 0.25, 0.24, 0.22]}
    pontoons = [_moved(_closed_hull(2.8, table, exponent=2.0, crown=0.05, stations=12), _at((0, y, 0)))
                for y in (-0.55, 0.55)]
    bracket, seat, head = np.array([0.0, 0, 0.42]), np.array([-0.3, 0, 1.0]), np.array([0.35, 0, 1.05])
    frame = [_rod(bracket, seat, 0.025), _rod(bracket, head, 0.03), _rod((-0.28, 0, 0.95), head, 0.025),
             _rod(head, (0.3, 0, 1.22), 0.025), _rod((0.3, -0.3, 1.22), (0.3, 0.3, 1.22), 0.018)]
    frame += [_rod(bracket, (x, y, 0.24), 0.025) for x in (-0.4, 0.4) for y in (-0.55, 0.55)]
    frame += [_rod((x, -0.55, 0.24), (x, 0.55, 0.24), 0.03) for x in (-0.8, 0.75)]
    chainring = _rod((0, -0.06, 0.42), (0, -0.03, 0.42), 0.1, 16)
    cranks = [_rod((0, -0.07, 0.42), (0.12, -0.1, 0.32), 0.012, 6), _rod((0, 0.03, 0.42), (-0.12, 0.1, 0.52), 0.012, 6)]
    saddle = _ball((0.14, 0.08, 0.035), (-0.32, 0, 1.05), count=(6, 10))
    grips = [_rod((0.3, s * 0.22, 1.22), (0.3, s * 0.32, 1.22), 0.022, 8) for s in (-1, 1)]
    paint = _mat("pontoons", "#f0c814", 0.4)
    return ([(p, paint) for p in pontoons] + [(f, STEEL) for f in frame + cranks] + [(chainring, BLACK),
             (saddle, BLACK)] + [(g, RUBBER) for g in grips])


def _windsurfer() -> Parts:
    board = _board(2.5, 0.68, 0.12, 0.05, 0.12, 0.45)
    foot, top = np.array([0.15, 0, 0.1]), np.array([-0.35, 0, 4.6])
    mast = _rod(foot, top, 0.025)
    sail = _plate([(0.12, 0.35), (-0.33, 4.55), (-1.05, 3.4), (-1.95, 1.65), (-0.9, 0.5)], 0.01)
    window = _plate([(-0.35, 1.9), (-0.15, 2.35), (-0.6, 2.6), (-0.85, 2.1)], 0.014)
    clew = np.array([-1.95, 0, 1.65])
    boom_start = foot + (top - foot) * (1.55 - foot[2]) / (top[2] - foot[2])
    s = np.linspace(0, 1, 10)[:, None]
    bulge = np.column_stack([np.zeros(10), 0.3 * np.sin(np.pi * s[:, 0]), np.zeros(10)])  # a wishbone's two arms
    booms = [_tube(boom_start + (clew - boom_start) * s + side * bulge, 0.018, 6) for side in (-1, 1)]
    joints = {"head": (-0.67, 0.7, 1.5), "neck": (-0.67, 0.62, 1.36), "pelvis": (-0.67, 0.36, 0.9),
              "shoulder_l": (-0.84, 0.58, 1.32), "shoulder_r": (-0.5, 0.58, 1.32),
              "elbow_l": (-0.98, 0.44, 1.42), "elbow_r": (-0.38, 0.42, 1.38),
              "hand_l": (-1.0, 0.3, 1.6), "hand_r": (-0.33, 0.19, 1.57),
              "hip_l": (-0.8, 0.36, 0.88), "hip_r": (-0.56, 0.36, 0.88),
              "knee_l": (-0.95, 0.24, 0.5), "knee_r": (-0.42, 0.26, 0.5),
              "ankle_l": (-0.96, 0.08, 0.1), "ankle_r": (-0.36, 0.12, 0.1),
              "toe_l": (-0.95, -0.06, 0.09), "toe_r": (-0.31, -0.02, 0.09)}  # on the port side, facing the sail
    return ([(board, _mat("board", "#f2f2f0", 0.3)), (mast, STEEL), (sail, _mat("sail", "#e02878", 0.5)),
             (window, GLASS)] + [(b, BLACK) for b in booms]
            + _person(joints, WETSUIT, _mat("harness", "#2a64c8", 0.6)))


def _floating_platform() -> Parts:
    planks = [_box((4.0, 0.22, 0.04), (0, y, 0.53)) for y in np.arange(-1.875, 1.9, 0.25)]
    beams = [_box((0.12, 4.0, 0.12), (x, 0, 0.45)) for x in (-1.9, 0.0, 1.9)]
    drums = [_rod((-1.8, y, 0.1), (1.8, y, 0.1), 0.28, 14) for y in (-1.5, -0.5, 0.5, 1.5)]
    rails = [_tube([(1.85, y, 0.55), (1.85, y, 1.05), (2.15, y, 1.05), (2.15, y, -0.9)], 0.022, 6)
             for y in (-0.25, 0.25)]
    rungs = [_rod((2.15, -0.25, z), (2.15, 0.25, z), 0.018, 6) for z in (-0.6, -0.25, 0.1)]
    return ([(p, TEAK) for p in planks] + [(b, WET_WOOD) for b in beams]
            + [(d, _mat("drums", "#2870c8", 0.5)) for d in drums] + [(r, STEEL) for r in rails + rungs])


def _floating_restaurant() -> Parts:
    table = {"u": [-1, -0.92, 0.9, 1], "beam": [6.2, 7.0, 7.0, 5.8],
             "keel": [-0.4, -0.8, -0.8, -0.25], "deck": [0.75, 0.75, 0.75, 0.75]}
    bottom, topsides = _split_by_height(_closed_hull(16.0, table, exponent=5.0, stations=10, levels=(0.0,)), [0.0])
    deck = _frustum(_rect(15.6, 6.7), _rect(15.6, 6.7), 0.74, 0.8)
    walls = _frustum(_rect(11.0, 5.2, -1.0), _rect(11.0, 5.2, -1.0), 0.8, 3.6)
    glass = [_band(_rect(10.2, 5.2, -1.0), _rect(10.2, 5.2, -1.0), 0.8, 3.6, 1.6, 2.9, 0.03),
             _box((0.06, 3.6, 1.3), (4.52, 0, 2.25))]
    mullions = [_box((0.14, 5.3, 1.34), (x, 0, 2.25)) for x in np.linspace(-6.0, 4.0, 9)]
    roof = _hull_of([(-7.1, -3.1, 3.6), (5.1, -3.1, 3.6), (5.1, 3.1, 3.6), (-7.1, 3.1, 3.6),
                     (-7.1, -3.1, 3.7), (5.1, -3.1, 3.7), (5.1, 3.1, 3.7), (-7.1, 3.1, 3.7),
                     (-7.1, 0, 5.0), (5.1, 0, 5.0)])
    chimney = _box((0.5, 0.5, 1.0), (-4.5, 1.2, 4.8))
    corners = np.column_stack([_rect(15.4, 6.5)[[0, 1, 4, 5]], np.full(4, 1.8)])
    rail_path = np.concatenate([np.linspace(corners[i], corners[(i + 1) % 4], 6, endpoint=False) for i in range(4)])
    rail = _tube(rail_path, 0.03, 6, closed=True)
    posts = [_rod((*p[:2], 0.8), (*p[:2], 1.8), 0.03, 6) for p in rail_path[::2]]
    terrace = []
    for y in (-1.6, 1.6):
        terrace += [(_disc(0.45, 1.45, 1.5, (6.4, y), 14), WHITE), (_disc(0.04, 0.8, 2.6, (6.4, y), 6), STEEL),
                    (_cone(1.1, (6.4, y, 2.3), (6.4, y, 2.75), 8), _mat("umbrella", "#d23228", 0.6))]
    return ([(bottom, ANTIFOULING), (topsides, _mat("hull", "#243a5a", 0.5)), (deck, TEAK),
             (walls, _mat("walls", "#efe3c6", 0.6)), (roof, _mat("roof", "#9a3222", 0.7)), (chimney, WHITE),
             (rail, WHITE)] + [(g, GLASS) for g in glass] + [(m, WHITE) for m in mullions]
            + [(p, WHITE) for p in posts] + terrace)


def _outboard(x: float, deck: float) -> Parts:
    """An outboard motor hung on a transom at x: cowl, leg into the water, propeller."""
    cowl = _box((0.45, 0.4, 0.5), (x - 0.25, 0, deck + 0.2))
    leg = _rod((x - 0.28, 0, deck), (x - 0.28, 0, -0.45), 0.05)
    prop = _box((0.05, 0.35, 0.08), (x - 0.2, 0, -0.4))
    return [(cowl, BLACK), (leg, BLACK), (prop, STEEL)]


def _speedboat() -> Parts:
    table = {"u": [-1, -0.5, 0, 0.5, 0.85, 1], "beam": [2.0, 2.3, 2.3, 1.9, 1.0, 0],
             "keel": [-0.3, -0.35, -0.35, -0.25, 0.0, 0.55], "deck": [0.72, 0.75, 0.78, 0.82, 0.85, 0.8]}
    hull = _closed_hull(6.5, table, exponent=1.3, crown=0.06, stations=16, levels=(0.0, 0.42, 0.54))
    bottom, side, stripe, top = _split_by_height(hull, [0.0, 0.42, 0.54])
    cockpit = _frustum(_rect(2.6, 1.8, -1.3), _rect(2.6, 1.8, -1.3), 0.76, 0.82)
    seats = [_box((0.5, 0.55, 0.35), (-0.3, y, 0.98)) for y in (-0.45, 0.45)]
    seats.append(_box((0.6, 1.7, 0.35), (-2.25, 0, 0.98)))
    backs = [_box((0.12, 0.55, 0.4), (-0.55, y, 1.3), (-12, (0, 1, 0))) for y in (-0.45, 0.45)]
    screen = _hull_of([(0.25, -0.95, 0.82), (0.25, 0.95, 0.82), (0.35, -0.95, 0.82), (0.35, 0.95, 0.82),
                       (-0.05, -0.85, 1.25), (-0.05, 0.85, 1.25), (0.0, -0.85, 1.25), (0.0, 0.85, 1.25)])
    cream = _mat("upholstery", "#e8dcc0", 0.7)
    return ([(bottom, _mat("hull_bottom", "#d8dadc", 0.35)), (side, WHITE), (stripe, _mat("stripe", "#c81e28", 0.3)),
             (top, WHITE), (cockpit, _mat("cockpit_floor", "#3a3e44", 0.8)), (screen, GLASS)]
            + [(s, cream) for s in seats + backs] + _outboard(-3.25, 0.75))


def _motorboat() -> Parts:
    table = {"u": [-1, -0.5, 0, 0.5, 0.85, 1], "beam": [1.8, 2.05, 2.1, 1.8, 1.0, 0],
             "keel": [-0.35, -0.42, -0.45, -0.35, -0.1, 0.5], "deck": [0.7, 0.72, 0.75, 0.8, 0.85, 0.85]}
    bottom, topsides = _split_by_height(_closed_hull(5.5, table, exponent=1.7, crown=0.05, levels=(0.0,)), [0.0])
    cabin_bottom, cabin_top = _rect(1.9, 1.7, 0.9, 0.5), _rect(1.6, 1.4, 0.8, 0.4)
    cabin = _frustum(cabin_bottom, cabin_top, 0.78, 1.4)
    windows = _band(cabin_bottom, cabin_top, 0.78, 1.4, 1.08, 1.28, 0.015)
    console = _box((0.5, 0.7, 0.8), (-0.6, 0.3, 1.1))
    canopy = _frustum(_rect(1.8, 1.9, -1.0), _rect(1.8, 1.9, -1.0), 2.0, 2.04)
    poles = [_rod((x, y, 0.75), (x, y, 2.0), 0.02, 6) for x in (-1.85, -0.15) for y in (-0.93, 0.93)]
    return ([(bottom, ANTIFOULING), (topsides, _mat("hull_white", "#ecece8", 0.3)),
             (cabin, _mat("cabin", "#2e6ea8", 0.4)),
             (windows, GLASS), (console, WHITE), (canopy, _mat("canopy", "#2a3a5a", 0.8))]
            + [(p, STEEL) for p in poles] + _outboard(-2.75, 0.7))


def _submarine() -> Parts:
    body = _moved(_revolve([(0, -4.3), (0.25, -4.1), (0.6, -3.2), (0.9, -1.8), (0.9, 2.8), (0.75, 3.7), (0.45, 4.15),
                            (0, 4.35)], 20), _turn(90, (0, 1, 0)))
    sail = _frustum(_rect(1.8, 0.6, 0.8, 0.25), _rect(1.5, 0.5, 0.7, 0.2), 0.6, 1.7)
    ports = [_rod((x, s * 0.82, 0.15), (x, s * 0.93, 0.15), 0.16, 12)
             for x in np.linspace(-1.6, 2.4, 5) for s in (-1, 1)]
    dome = _ball(0.42, (3.95, 0, 0), count=(10, 12))
    fin_outline = [(-3.95, -0.95), (-3.35, -0.95), (-3.0, 0), (-3.35, 0.95), (-3.95, 0.95)]
    fins = [_plate(fin_outline, 0.05), _plate(fin_outline, 0.05, FLAT)]
    planes = _plate([(1.1, -0.9), (0.8, -0.9), (0.7, 0.9), (1.1, 0.9)], 0.04, _at((0, 0, 1.2)) @ FLAT)
    shroud = _moved(tc.torus(major_radius=0.5, minor_radius=0.05, major_sections=20, minor_sections=6),
                    _turn(90, (0, 1, 0)), _at((-4.35, 0, 0)))
    blades = [_box((0.04, 0.08, 0.9), (-4.4, 0, 0), (angle, (1, 0, 0))) for angle in (0, 60, 120)]
    hull, dark = _mat("hull", "#f0c020", 0.4), _mat("fins", "#3a3e44", 0.5)
    return ([(body, hull), (sail, hull), (dome, GLASS), (planes, dark), (shroud, dark)] + [(p, GLASS) for p in ports]
            + [(f, dark) for f in fins] + [(b, _mat("brass", "#c89a48", 0.3, 1.0)) for b in blades])


def _yacht() -> Parts:
    table = {"u": [-1, -0.6, 0, 0.5, 0.85, 1], "beam": [4.2, 4.6, 4.6, 4.0, 2.4, 0],
             "keel": [-0.6, -1.0, -1.1, -0.9, -0.3, 1.6], "deck": [1.6, 1.65, 1.75, 1.9, 2.1, 2.3]}
    hull = _closed_hull(16.0, table, exponent=1.8, crown=0.08, stations=18, levels=(0.0, 0.25))
    bottom, boot, topsides = _split_by_height(hull, [0.0, 0.25])
    house_b, house_t = _rect(9.0, 3.8, -1.0, 1.5), _rect(8.4, 3.5, -1.2, 1.8)
    house = _frustum(house_b, house_t, 1.7, 3.8)
    house_glass = _band(house_b, house_t, 1.7, 3.8, 2.5, 3.3, 0.03)
    fly_b, fly_t = _rect(5.0, 3.2, -1.5, 1.2), _rect(4.6, 3.0, -1.6, 1.0)
    fly = _frustum(fly_b, fly_t, 3.8, 4.8)
    fly_glass = _band(fly_b, fly_t, 3.8, 4.8, 4.1, 4.55, 0.03)
    hardtop = _frustum(_rect(5.6, 3.4, -1.8), _rect(5.4, 3.3, -1.8), 4.8, 4.92)
    mast = _rod((-2.0, 0, 4.92), (-2.0, 0, 5.9), 0.06)
    radar = [(_box((0.15, 1.4, 0.1), (-1.9, 0, 5.65)), BLACK), (_ball(0.25, (-2.0, 0, 6.05), count=(8, 10)), WHITE)]
    platform = _box((1.0, 4.0, 0.12), (-8.45, 0, 0.45))
    aft_deck = _frustum(_rect(2.4, 3.6, -6.5), _rect(2.4, 3.6, -6.5), 1.6, 1.68)
    u = np.linspace(0.05, 0.97, 10)
    rail = [np.column_stack([u * 8.0, side * (np.interp(u, table["u"], table["beam"]) / 2 - 0.12),
                             np.interp(u, table["u"], table["deck"]) + 0.55]) for side in (-1, 1)]
    rail_path = np.concatenate([rail[0], rail[1][::-1]])
    rails = [_tube(rail_path, 0.025, 6)] + [_rod((x, y, z - 0.55), (x, y, z), 0.02, 5) for x, y, z in rail_path[::2]]
    return ([(bottom, _mat("bottom", "#1c2c4c", 0.6)), (boot, _mat("boot_stripe", "#1c4c9c", 0.3)),
             (topsides, WHITE), (house, WHITE), (fly, WHITE), (hardtop, WHITE), (house_glass, GLASS),
             (fly_glass, GLASS), (mast, WHITE), (platform, TEAK), (aft_deck, TEAK)] + radar
            + [(r, STEEL) for r in rails])


def _pedal_boat() -> Parts:
    outside, inside = _open_hull(2.6, {"u": [-1, -0.7, 0, 0.7, 1], "beam": [1.1, 1.4, 1.5, 1.3, 0.6],
                                       "keel": [-0.15, -0.2, -0.22, -0.2, -0.05],
                                       "deck": [0.45, 0.45, 0.45, 0.5, 0.55]},
                                 thickness=0.06, exponent=3.0, stations=12, n=6)
    seat = _box((0.45, 1.2, 0.08), (-0.5, 0, 0.28))
    back = _box((0.08, 1.2, 0.45), (-0.8, 0, 0.52), (-15, (0, 1, 0)))
    t = np.linspace(0, 1, 12)[:, None]
    control = np.array([(1.0, 0, 0.35), (1.7, 0, 0.8), (0.6, 0, 1.3), (1.1, 0, 1.75)])
    neck_path = ((1 - t) ** 3 * control[0] + 3 * (1 - t) ** 2 * t * control[1] + 3 * (1 - t) * t ** 2 * control[2]
                 + t ** 3 * control[3])
    neck = _tube(neck_path, np.linspace(0.2, 0.08, 12), 10)
    head = _ball((0.17, 0.1, 0.1), (1.2, 0, 1.8), count=(8, 10))
    beak = _cone(0.05, (1.32, 0, 1.79), (1.52, 0, 1.72), 8)
    eyes = [_ball(0.02, (1.28, s * 0.085, 1.84), count=(4, 6)) for s in (-1, 1)]
    wings = [_plate([(-1.25, 0.35), (0.6, 0.4), (0.1, 0.8), (-1.05, 1.05), (-1.35, 0.75)], 0.06,
                    _turn(s * -8, (1, 0, 0)) @ _at((0, s * 0.78, 0))) for s in (-1, 1)]
    swan = _mat("swan_white", "#f4f4f0", 0.45)
    return ([(outside, swan), (inside, _mat("inside", "#cfe4f0", 0.6)), (seat, _mat("seat", "#2a80c8", 0.5)),
             (back, _mat("seat", "#2a80c8", 0.5)), (neck, swan), (head, swan), (beak, _mat("beak", "#f07814", 0.4))]
            + [(e, BLACK) for e in eyes] + [(w, swan) for w in wings])


def _anchor() -> Parts:
    iron = _mat("anchor_iron", "#2c2e30", 0.6, 0.7)
    parts: Parts = [(_rod((0.05, 0, 0.05), (1.32, 0, 0.05), 0.05, 10), iron), (_ball(0.075, (0, 0, 0.075)), iron),
                    (_moved(tc.torus(major_radius=0.11, minor_radius=0.025, major_sections=16, minor_sections=6),
                            _at((1.45, 0, 0.025))), iron)]
    for side in (-1, 1):
        arc = _arc((0.62, 0, 0.045), 0.62, 180, 180 - side * 65, 10)
        parts.append((_tube(arc, 0.045, 8), iron))
        tangent = (arc[-1] - arc[-2]) / np.linalg.norm(arc[-1] - arc[-2])
        normal = np.array([-tangent[1], tangent[0], 0.0])
        end = arc[-1, :2]
        outline = [end + tangent[:2] * 0.2, end - tangent[:2] * 0.12 + normal[:2] * 0.14,
                   end - tangent[:2] * 0.12 - normal[:2] * 0.14]
        parts.append((_frustum(outline, outline, 0.0, 0.04), iron))
    parts += [(_rod((0.55, 0.13, 0.035), (1.45, 0.13, 0.035), 0.035, 8), iron)]
    parts += [(_ball(0.05, (x, 0.13, 0.05), count=(6, 8)), iron) for x in (0.55, 1.45)]
    rust = _mat("chain_rust", "#6e4028", 0.8, 0.3)
    for k in range(8):
        link = tc.torus(major_radius=0.06, minor_radius=0.018, major_sections=12, minor_sections=6)
        link.apply_scale((1.5, 1.0, 1.0))
        x, y = 1.62 + 0.15 * k, 0.06 * np.sin(0.5 * k)
        if k % 2:
            link.apply_transform(_turn(90, (1, 0, 0)))
            link.apply_translation((x, y, 0.078))
        else:
            link.apply_translation((x, y, 0.018))
        parts.append((link, rust))
    return parts


def _lighthouse() -> Parts:
    rng = np.random.default_rng(11)
    rock_points = []
    for count, (r_lo, r_hi), (z_lo, z_hi) in ((16, (2.6, 3.2), (-2.0, -2.0)), (16, (2.2, 2.9), (-0.5, 0.3)),
                                              (12, (1.4, 2.1), (0.7, 1.1))):
        angle = rng.uniform(0, 2 * np.pi, count)
        radius = rng.uniform(r_lo, r_hi, count)
        rock_points.append(np.column_stack([radius * np.cos(angle), radius * np.sin(angle),
                                            rng.uniform(z_lo, z_hi, count)]))
    rock = _hull_of(np.concatenate(rock_points))

    def radius(z):
        return 1.25 - (z - 1.0) * 0.045

    red, white = _mat("tower_red", "#c0281e", 0.5), _mat("tower_white", "#f0eee8", 0.5)
    parts: Parts = [(rock, _mat("rock", "#6a645c", 0.9))]
    for k, z0 in enumerate(np.arange(0.9, 11.0, 2.02)):
        z1 = min(z0 + 2.02, 11.0)
        parts.append((_revolve([(0, z0), (radius(z0), z0), (radius(z1), z1), (0, z1)], 20), (white, red)[k % 2]))
    parts.append((_box((0.12, 0.7, 1.4), (radius(1.7) - 0.02, 0, 1.7)), _mat("door", "#3a2a1e", 0.7)))
    parts += [(_box((0.1, 0.3, 0.5), (radius(z) * np.cos(a) - 0.02 * np.cos(a), radius(z) * np.sin(a), z),
                    (np.degrees(a), (0, 0, 1))), GLASS) for z, a in ((4.0, 0.0), (6.5, np.pi), (9.0, 0.0))]
    parts += [(_disc(1.45, 11.0, 11.2, sections=20), BLACK), (_disc(0.7, 11.2, 12.5, sections=16),
                                                               _mat("lantern", "#f6eebc", 0.05))]
    parts += [(_rod((1.38 * np.cos(a), 1.38 * np.sin(a), 11.2), (1.38 * np.cos(a), 1.38 * np.sin(a), 11.9), 0.025, 5),
               BLACK) for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)]
    parts.append((_moved(tc.torus(major_radius=1.38, minor_radius=0.03, major_sections=24, minor_sections=5),
                         _at((0, 0, 11.9))), BLACK))
    parts += [(_cone(0.85, (0, 0, 12.5), (0, 0, 13.3), 16), red), (_ball(0.12, (0, 0, 13.35), count=(6, 8)), BLACK),
              (_rod((0, 0, 13.4), (0, 0, 13.8), 0.015, 4), BLACK)]
    return parts


def _crab_trap() -> Parts:
    wire, frame = _mat("wire_mesh", "#2c6a3c", 0.6), _mat("frame", "#303234", 0.6, 0.5)
    sx, sy, sz, step, t = 0.7, 0.7, 0.45, 0.1, 0.012
    bars = []
    for y in (-sy / 2, sy / 2):
        bars += [_box((t, t, sz), (x, y, sz / 2)) for x in np.arange(-0.3, 0.31, step)]
        bars += [_box((sx, t, t), (0, y, z)) for z in np.arange(0.1, sz - 0.01, step)]
    for x in (-sx / 2, sx / 2):
        bars += [_box((t, t, sz), (x, y, sz / 2)) for y in np.arange(-0.3, 0.31, step)]
        bars += [_box((t, sy, t), (x, 0, z)) for z in np.arange(0.1, sz - 0.01, step)]
    for z in (0.0 + t / 2, sz):
        bars += [_box((t, sy, t), (x, 0, z)) for x in np.arange(-0.3, 0.31, step)]
        bars += [_box((sx, t, t), (0, y, z)) for y in np.arange(-0.3, 0.31, step)]
    edges = [_box((sx + 0.02, 0.025, 0.025), (0, y, z)) for y in (-sy / 2, sy / 2) for z in (0.0125, sz)]
    edges += [_box((0.025, sy + 0.02, 0.025), (x, 0, z)) for x in (-sx / 2, sx / 2) for z in (0.0125, sz)]
    edges += [_box((0.025, 0.025, sz), (x, y, sz / 2)) for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2)]
    bridle = [_rod((x, y, sz), (0, 0, sz + 0.3), 0.008, 4) for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2)]
    ring = _moved(tc.torus(major_radius=0.04, minor_radius=0.008, major_sections=10, minor_sections=4),
                  _turn(90, (1, 0, 0)), _at((0, 0, sz + 0.33)))
    bait = _box((0.14, 0.14, 0.14), (0, 0, 0.09))
    return ([(b, wire) for b in bars] + [(e, frame) for e in edges] + [(b, ROPE) for b in bridle]
            + [(ring, frame), (bait, _mat("bait_box", "#d8d8d0", 0.6))])


def _oyster_bed() -> Parts:
    rng = np.random.default_rng(5)
    angle = np.sort(rng.uniform(0, 2 * np.pi, 14))
    outline = np.column_stack([0.7 * np.cos(angle), 0.5 * np.sin(angle)]) * rng.uniform(0.85, 1.0, (14, 1))
    mound = _frustum(outline, outline * 0.85, 0.0, 0.04)
    shells = [_mat("shell_grey", "#8c8a80", 0.9), _mat("shell_brown", "#80705a", 0.9),
              _mat("shell_light", "#bab2a2", 0.85)]
    parts: Parts = [(mound, _mat("shell_hash", "#6a6252", 0.95))]
    clumps = rng.uniform(-1, 1, (7, 2)) * (0.45, 0.3)
    for k in range(48):  # oysters grow in clumps, leaning on each other
        x, y = clumps[k % 7] + rng.normal(0, 0.07, 2)
        length = rng.uniform(0.09, 0.15)
        oyster = _ball((length / 2, length * 0.33, 0.02), count=(4, 8))
        oyster.apply_transform(_turn(rng.uniform(-45, 45), (1, 0, 0)))
        oyster.apply_transform(_turn(rng.uniform(0, 360), (0, 0, 1)))
        oyster.apply_translation((x, y, 0.05 + rng.uniform(0, 0.04)))
        parts.append((oyster, shells[k % 3]))
    return parts


def _coral_reef() -> Parts:
    rng = np.random.default_rng(3)
    angle = rng.uniform(0, 2 * np.pi, 30)
    height = rng.uniform(0, 1, 30)
    radius = (1 - 0.55 * height) * rng.uniform(0.8, 1.0, 30)
    rock = _hull_of(np.column_stack([1.2 * radius * np.cos(angle), 0.95 * radius * np.sin(angle), 0.35 * height]))
    parts: Parts = [(rock, _mat("reef_rock", "#746a5a", 0.95))]
    brain = _mat("brain_coral", "#c8b464", 0.8)
    parts += [(_ball((0.32, 0.3, 0.24), (x, y, 0.28), count=(10, 14)), brain) for x, y in ((-0.55, 0.3), (0.5, -0.35))]
    staghorn = _mat("staghorn", "#e07a3c", 0.7)
    for root in ((0.1, 0.35, 0.3), (-0.6, -0.35, 0.25)):
        branches = [(np.array(root, float), np.array([0.0, 0.0, 1.0]), 0.3, 0.05)]
        for depth in range(3):
            grown = []
            for start, direction, length, r in branches:
                end = start + direction * length
                parts.append((_tube([start, end], [r, r * 0.7], 6), staghorn))
                for _ in range(3 if depth < 2 else 0):
                    bend = direction + rng.normal(0, 0.55, 3)
                    bend[2] = abs(bend[2]) + 0.3
                    grown.append((end, bend / np.linalg.norm(bend), length * 0.75, r * 0.7))
            branches = grown
    table = _mat("table_coral", "#8a9a5a", 0.8)
    parts += [(_disc(0.06, 0.3, 0.7, (0.7, 0.35), 8), table), (_disc(0.45, 0.68, 0.73, (0.7, 0.35), 16), table)]
    around = np.linspace(0, 2 * np.pi, 14, endpoint=False)
    fan = _plate(np.column_stack([0.35 * np.cos(around), 0.62 + 0.3 * np.sin(around)]), 0.02,
                 _at((-0.1, -0.45, 0)) @ _turn(-55, (0, 0, 1)))
    fan.apply_translation((0, 0, -0.08))
    sea_fan = _mat("sea_fan", "#9a3c9a", 0.8)
    parts += [(fan, sea_fan), (_rod((-0.1, -0.45, 0.1), (-0.1, -0.45, 0.3), 0.025, 6), sea_fan)]
    sponge = _mat("tube_sponge", "#e8c830", 0.8)
    parts += [(_disc(r, 0.25, 0.25 + h, (x, y), 10), sponge)
              for x, y, r, h in ((0.95, -0.2, 0.07, 0.45), (1.05, -0.05, 0.055, 0.32), (0.85, -0.02, 0.06, 0.38))]
    return parts


def _seagull() -> Parts:
    white, grey, black = _mat("gull_white", "#f4f4f2", 0.6), _mat("gull_grey", "#9aa2aa", 0.6), BLACK
    parts: Parts = [(_ball((0.2, 0.07, 0.075), count=(10, 12)), white),
                    (_ball(0.055, (0.2, 0, 0.04), count=(8, 10)), white),
                    (_cone(0.014, (0.245, 0, 0.035), (0.31, 0, 0.025), 6), _mat("beak", "#f0c828", 0.4))]
    parts += [(_ball(0.008, (0.235, s * 0.035, 0.055), count=(4, 6)), black) for s in (-1, 1)]
    parts.append((_plate([(-0.15, -0.04), (-0.15, 0.04), (-0.3, 0.06), (-0.3, -0.06)], 0.01, FLAT),
                  white))
    half = 0.006
    for s in (-1, 1):
        inner = [(0.07, 0.03, 0.02), (-0.1, 0.03, 0.02), (0.08, 0.3, 0.08), (-0.08, 0.3, 0.08)]
        outer = [(0.08, 0.3, 0.08), (-0.08, 0.3, 0.08), (0.0, 0.5, 0.06), (-0.1, 0.5, 0.06)]
        tip = [(0.0, 0.5, 0.06), (-0.1, 0.5, 0.06), (-0.13, 0.6, 0.03)]
        for points, material in ((inner, grey), (outer, grey), (tip, black)):
            points = np.array(points) * (1, s, 1)
            parts.append((_hull_of(np.concatenate([points + (0, 0, half), points - (0, 0, half)])), material))
    parts += [(_rod((-0.08, s * 0.03, -0.06), (-0.18, s * 0.03, -0.07), 0.008, 5), _mat("legs", "#e0a080", 0.6))
              for s in (-1, 1)]
    return parts


# ----------------------------------------------------------------------------- the catalogue


@dataclass(frozen=True)
class Design:
    """How to build one category, and what the index says about it."""

    build: Callable[[], Parts]
    medium: str
    description: str
    paint: tuple[str, ...] = ()  # materials recoloured per instance
    smooth: bool = True  # curved parts dominate: shade smooth (sharp edges kept by angle)


DESIGNS = MappingProxyType({
    "kayak": Design(_kayak, "floating", "sit-in sea kayak with cockpit, deck lines and a paddle", ("hull",)),
    "canoe": Design(_canoe, "floating", "open canoe with raised stems and three thwarts", ("hull",)),
    "rowboat": Design(_rowboat, "floating", "wooden-seated dinghy with a transom and two oars", ("hull",)),
    "paddleboard": Design(_paddleboard, "floating", "stand-up paddleboard with deck pad and paddle", ("board",)),
    "raft": Design(_raft, "floating", "inflatable raft: tube ring, floor, two thwart tubes, lifeline", ("tube",)),
    "surfboard": Design(_surfboard, "floating", "pointed shortboard with stringer and three fins",
                        ("board", "stripe")),
    "jet_ski": Design(_jet_ski, "floating", "sit-down personal watercraft with seat and handlebar", ("body",)),
    "sailboat": Design(_sailboat, "floating", "7.5 m sloop: fin keel, cabin, mast, mainsail and jib"),
    "fishing_boat": Design(_fishing_boat, "floating", "small trawler with wheelhouse, mast, net drum, gantry",
                           ("hull", "gear")),
    "beach_ball": Design(_beach_ball, "floating", "inflatable ball of six coloured gores",
                         ("red", "blue", "yellow", "green")),
    "dock": Design(_dock, "above", "wooden pier on piles reaching to the bottom, with a ladder", smooth=False),
    "buoy": Design(_buoy, "floating", "red lateral buoy: float, tripod tower, can topmark, lamp"),
    "water_skier": Design(_water_skier, "floating", "skier on two skis leaning back on a tow handle",
                          ("life_vest", "ski")),
    "seaplane": Design(_seaplane, "floating", "high-wing floatplane on two floats", ("accent",)),
    "diver": Design(_diver, "below", "scuba diver swimming level, tank on the back, fins", ("tank", "fins")),
    "lifebuoy": Design(_lifebuoy, "floating", "red and white ring buoy with a grab line"),
    "water_bike": Design(_water_bike, "floating", "pedal water bike: a bicycle frame on two pontoons",
                         ("pontoons",)),
    "windsurfer": Design(_windsurfer, "floating", "sailor on a board holding the boom of a raked sail",
                         ("sail", "harness")),
    "floating_platform": Design(_floating_platform, "floating", "4 m swim platform on four drums, with a ladder",
                                ("drums",), smooth=False),
    "floating_restaurant": Design(_floating_restaurant, "floating",
                                  "barge with a glazed dining house, pitched roof, rails and terrace",
                                  ("walls", "umbrella"), smooth=False),
    "speedboat": Design(_speedboat, "floating", "deep-V open speedboat with windscreen, stripe and outboard",
                        ("stripe",)),
    "motorboat": Design(_motorboat, "floating", "small cuddy-cabin motorboat with canopy and outboard",
                        ("cabin", "canopy")),
    "submarine": Design(_submarine, "below", "small tourist submarine with sail, viewports, cross fins", ("hull",)),
    "yacht": Design(_yacht, "floating", "16 m motor yacht with deckhouse, flybridge and bow rail",
                    ("boot_stripe",)),
    "pedal_boat": Design(_pedal_boat, "floating", "swan pedal boat with a bench seat", ("seat",)),
    "anchor": Design(_anchor, "floor", "stocked anchor with folded stock and chain, lying on the bottom"),
    "lighthouse": Design(_lighthouse, "above", "banded lighthouse with gallery and lantern on a rock"),
    "crab_trap": Design(_crab_trap, "floor", "wire crab pot with bait box and bridle", ("wire_mesh",), smooth=False),
    "oyster_bed": Design(_oyster_bed, "floor", "clumps of oysters on a low bed of shell hash"),
    "coral_reef": Design(_coral_reef, "floor", "reef patch: brain, staghorn, table and fan corals, sponges",
                         ("staghorn", "sea_fan", "tube_sponge")),
    "seagull": Design(_seagull, "flying", "gliding gull, grey wings with black tips"),
})


def build_parts(category: str) -> list[tuple[trimesh.Trimesh, Material]]:
    """The category's meshes merged per material (in order of first use), its origin set by its medium."""
    design = DESIGNS[category]
    by_material: dict[Material, list[trimesh.Trimesh]] = {}
    for mesh, material in design.build():
        by_material.setdefault(material, []).append(mesh)
    merged = [(trimesh.util.concatenate(meshes), material) for material, meshes in by_material.items()]
    vertices = np.concatenate([mesh.vertices for mesh, _ in merged])
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    shift = {"floor": (0.0, 0.0, -low[2]), "below": -(low + high) / 2, "flying": -(low + high) / 2}
    offset = np.asarray(shift.get(design.medium, (0.0, 0.0, 0.0)), float)
    return [(trimesh.Trimesh(mesh.vertices + offset, mesh.faces, process=False), material)
            for mesh, material in merged]


Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # glTF is y up: (x, y, z) -> (x, z, -y)


def glb_bytes(parts: list[tuple[trimesh.Trimesh, Material]]) -> bytes:
    """A GLB (y up, as glTF says) with one node and mesh per material, each with its glTF PBR material."""
    scene = trimesh.Scene()
    for index, (part, material) in enumerate(parts):
        mesh = trimesh.Trimesh(part.vertices @ Z_UP_TO_Y_UP.T, part.faces, process=False)
        mesh.visual = trimesh.visual.TextureVisuals(material=PBRMaterial(
            name=material.name, baseColorFactor=(*material.base_color, 1.0), roughnessFactor=material.roughness,
            metallicFactor=material.metallic))
        name = f"{index:02d}_{material.name}"  # the loader reads nodes sorted by name: build order
        scene.add_geometry(mesh, geom_name=name, node_name=name)
    return scene.export(file_type="glb")


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(round(float(value), 2))


def index_text(sizes: dict[str, tuple[float, float, float]]) -> str:
    """assets/index.toml: per category its file, size, typical medium, description, paint and shading."""
    lines = ["# The object catalogue, written by `python -m aquasim.assets` (edit aquasim/assets.py, not this file).",
             "# size_m: extent along x (length, bow forward), y (beam) and z (height) in metres.",
             "# medium: where it typically is; paint: materials recoloured per instance; smooth: shade smooth.", ""]
    for category, design in DESIGNS.items():
        fields = {"file": category + ".glb", "size_m": sizes[category], "medium": design.medium,
                  "description": design.description, "paint": design.paint, "smooth": design.smooth}
        lines += [f"[{category}]"] + [f"{key} = {_toml_value(value)}" for key, value in fields.items()] + [""]
    return "\n".join(lines)


def write_assets(directory: Path = ASSETS_DIR) -> list[Path]:
    """Build every category into directory/<category>.glb and write directory/index.toml."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written, sizes = [], {}
    for category in DESIGNS:
        parts = build_parts(category)
        vertices = np.concatenate([mesh.vertices for mesh, _ in parts]).astype(np.float32)  # as the GLB stores them
        sizes[category] = tuple(float(v) for v in np.ptp(vertices, axis=0))
        path = directory / f"{category}.glb"
        path.write_bytes(glb_bytes(parts))
        written.append(path)
    index = directory / INDEX_NAME
    index.write_text(index_text(sizes))
    return written + [index]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m aquasim.assets", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command")
    build = commands.add_parser("build", help="write <category>.glb and index.toml (the default command)")
    build.add_argument("--out", type=Path, default=ASSETS_DIR, help="directory (default: assets/)")
    sheet = commands.add_parser("sheet", help="draw every category of the catalogue into one image")
    sheet.add_argument("out", type=Path, help="image file to write, e.g. docs/images/objects.png")
    sheet.add_argument("--assets", type=Path, default=ASSETS_DIR, help="catalogue directory (default: assets/)")
    args = parser.parse_args(argv)
    if args.command == "sheet":
        # Imported here: the loader reads the index at import, which a first build has yet to write.
        from aquasim.asset_sheet import write_contact_sheet
        write_contact_sheet(args.assets, args.out)
        print(f"wrote {args.out}")
        return
    paths = write_assets(getattr(args, "out", ASSETS_DIR))
    total = sum(p.stat().st_size for p in paths)
    print(f"wrote {len(paths)} files to {paths[0].parent} ({total / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
