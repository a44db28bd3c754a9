"""The catalogue's building blocks: materials, primitives placed in the object frame, hulls and people.

Frames: z up, x forward (the bow), metres. The category designs in boats, buoys, structures, life and
seafloor combine these into parts: (mesh, material) pairs.
"""

from __future__ import annotations

import numpy as np
import trimesh
import trimesh.creation as tc
from trimesh.transformations import rotation_matrix, translation_matrix

from aquasim.scene.description import Material

Parts = list[tuple[trimesh.Trimesh, Material]]


# ----------------------------------------------------------------------------- materials


def srgb(hex_colour: str) -> tuple[float, float, float]:
    """A colour picked in sRGB (as on a screen), as the linear RGB that materials hold."""
    encoded = np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)]) / 255.0
    linear = np.where(encoded <= 0.04045, encoded / 12.92, ((encoded + 0.055) / 1.055) ** 2.4)
    return tuple(round(float(c), 4) for c in linear)


def mat(name: str, hex_colour: str, roughness: float = 0.5, metallic: float = 0.0) -> Material:
    return Material(name, srgb(hex_colour), roughness, metallic)


WOOD = mat("wood", "#a57a4e", 0.8)
WET_WOOD = mat("wet_wood", "#4b3b2b", 0.9)
TEAK = mat("teak", "#b08858", 0.7)
STEEL = mat("steel", "#a8acb0", 0.35, 1.0)
BLACK = mat("black_plastic", "#202022", 0.5)
RUBBER = mat("black_rubber", "#18181a", 0.8)
GLASS = mat("dark_glass", "#1c2a36", 0.05)
WHITE = mat("white_paint", "#ecece6", 0.35)
SKIN = mat("skin", "#d2a07c", 0.6)
WETSUIT = mat("wetsuit", "#222428", 0.7)
ROPE = mat("rope", "#c9b68e", 0.9)
ANTIFOULING = mat("antifouling", "#7e2a22", 0.7)


# ----------------------------------------------------------------------------- geometry helpers


def clean(vertices, faces) -> trimesh.Trimesh:
    """A mesh with shared vertices merged, zero-area triangles dropped and normals pointing out."""
    mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, np.int64))
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    mesh.fix_normals()
    return mesh


def moved(mesh: trimesh.Trimesh, *transforms) -> trimesh.Trimesh:
    for transform in transforms:
        mesh.apply_transform(transform)
    return mesh


def at(xyz) -> np.ndarray:
    return translation_matrix(xyz)


def turn(angle_deg: float, axis) -> np.ndarray:
    return rotation_matrix(np.radians(angle_deg), axis)


def box(size, centre=(0.0, 0.0, 0.0), *turns) -> trimesh.Trimesh:
    """A box of size (x, y, z) about centre, turned about its own centre by (angle_deg, axis) pairs."""
    mesh = tc.box(extents=size)
    for angle, axis in turns:
        mesh.apply_transform(turn(angle, axis))
    return moved(mesh, at(centre))


def along(mesh: trimesh.Trimesh, start, end, side=None) -> trimesh.Trimesh:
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
    return moved(mesh, transform)


def rod(start, end, radius: float, sections: int = 8) -> trimesh.Trimesh:
    length = float(np.linalg.norm(np.subtract(end, start)))
    return along(tc.cylinder(radius=radius, height=length, sections=sections), start, end)


def limb(start, end, radius: float, widen: float = 1.0, side=None) -> trimesh.Trimesh:
    """A capsule from start to end, stretched by widen towards side (a torso is wider than deep)."""
    length = float(np.linalg.norm(np.subtract(end, start)))
    mesh = tc.capsule(height=length, radius=radius, count=[8, 8])
    mesh.apply_scale((1.0, widen, 1.0))
    return along(mesh, start, end, side)


def ball(radius, centre=(0.0, 0.0, 0.0), count=(10, 12)) -> trimesh.Trimesh:
    """A sphere, or an ellipsoid when radius is (rx, ry, rz)."""
    mesh = tc.uv_sphere(radius=1.0, count=list(count))
    mesh.apply_scale(np.broadcast_to(np.asarray(radius, float), 3))
    return moved(mesh, at(centre))


def cone(radius: float, base, tip, sections: int = 12) -> trimesh.Trimesh:
    height = float(np.linalg.norm(np.subtract(tip, base)))
    mesh = tc.cone(radius=radius, height=height, sections=sections)
    mesh.apply_translation((0.0, 0.0, -height / 2))
    return along(mesh, base, tip)


def disc(radius: float, z0: float, z1: float, centre_xy=(0.0, 0.0), sections: int = 16) -> trimesh.Trimesh:
    """A vertical cylinder from z0 to z1."""
    return rod((*centre_xy, z0), (*centre_xy, z1), radius, sections)


def revolve(profile, sections: int = 20) -> trimesh.Trimesh:
    """A body of revolution about z through (radius, z) points from the bottom axis to the top axis."""
    return tc.revolve(np.asarray(profile, float), sections=sections)


def plate(outline, thickness: float, transform=None) -> trimesh.Trimesh:
    """A flat convex plate: outline (u, v) points in the x-z plane, thickness along y, then transformed."""
    outline = np.asarray(outline, float)
    half = thickness / 2
    points = np.concatenate(
        [np.column_stack([outline[:, 0], np.full(len(outline), y), outline[:, 1]]) for y in (-half, half)]
    )
    mesh = trimesh.convex.convex_hull(points)
    return mesh if transform is None else moved(mesh, transform)


FLAT = turn(90, (1, 0, 0))  # turns a _plate from the x-z plane into the x-y plane


def hull_of(points) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, float))


def frustum(bottom_xy, top_xy, z0: float, z1: float) -> trimesh.Trimesh:
    """The convex solid between a bottom outline at z0 and a top outline at z1 (deckhouses, roofs)."""
    bottom, top = np.asarray(bottom_xy, float), np.asarray(top_xy, float)
    return hull_of(
        np.concatenate(
            [np.column_stack([bottom, np.full(len(bottom), z0)]), np.column_stack([top, np.full(len(top), z1)])]
        )
    )


def rect(length: float, width: float, x: float = 0.0, chamfer: float = 0.0) -> np.ndarray:
    """A rectangle's outline centred on (x, 0), its front corners cut by chamfer."""
    hl, hw = length / 2, width / 2
    return np.array(
        [
            (x - hl, -hw),
            (x + hl - chamfer, -hw),
            (x + hl, -hw + chamfer),
            (x + hl, hw - chamfer),
            (x + hl - chamfer, hw),
            (x - hl, hw),
        ]
    )


def band(bottom_xy, top_xy, z0: float, z1: float, za: float, zb: float, grow: float = 0.02) -> trimesh.Trimesh:
    """A band (a row of windows) standing grow proud of a frustum's sides between heights za and zb."""
    bottom, top = np.asarray(bottom_xy, float), np.asarray(top_xy, float)

    def outline(z):
        shape = bottom + (top - bottom) * (z - z0) / (z1 - z0)
        centre = shape.mean(axis=0)
        offset = shape - centre
        return centre + offset * (1 + grow / np.abs(offset).max(axis=0))

    return frustum(outline(za), outline(zb), za, zb)


def loft_faces(n_rings: int, n_points: int, closed: bool = False) -> np.ndarray:
    """Triangles joining consecutive rings of n_points (and the last to the first when closed)."""
    index = np.arange(n_rings * n_points).reshape(n_rings, n_points)
    i = np.arange(n_points)
    j = (i + 1) % n_points
    pairs = [(k, k + 1) for k in range(n_rings - 1)] + ([(n_rings - 1, 0)] if closed else [])
    return np.concatenate(
        [
            np.concatenate(
                [
                    np.column_stack([index[a, i], index[a, j], index[b, j]]),
                    np.column_stack([index[a, i], index[b, j], index[b, i]]),
                ]
            )
            for a, b in pairs
        ]
    )


def fan(ring_indices, centre_index: int) -> np.ndarray:
    ring_indices = np.asarray(ring_indices)
    return np.column_stack([np.full(len(ring_indices), centre_index), ring_indices, np.roll(ring_indices, -1)])


def loft(rings) -> trimesh.Trimesh:
    """A closed surface through rings (K, N, 3), each end closed by a fan from its centroid."""
    rings = np.asarray(rings, float)
    n_rings, n_points = rings.shape[:2]
    vertices = np.concatenate([rings.reshape(-1, 3), rings[0].mean(axis=0)[None], rings[-1].mean(axis=0)[None]])
    last = np.arange((n_rings - 1) * n_points, n_rings * n_points)
    faces = np.concatenate(
        [loft_faces(n_rings, n_points), fan(np.arange(n_points), len(vertices) - 2), fan(last, len(vertices) - 1)]
    )
    return clean(vertices, faces)


def tube(path, radius, sections: int = 8, closed: bool = False) -> trimesh.Trimesh:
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
    rings = path[:, None] + radius[:, None, None] * (
        np.cos(theta)[None, :, None] * normals[:, None] + np.sin(theta)[None, :, None] * binormals[:, None]
    )
    if not closed:
        return loft(rings)
    return clean(rings.reshape(-1, 3), loft_faces(len(path), sections, closed=True))


def arc(centre, radius: float, start_deg: float, end_deg: float, n: int) -> np.ndarray:
    """Points on a circular arc about centre, parallel to the x-y plane."""
    angle = np.radians(np.linspace(start_deg, end_deg, n))
    return np.asarray(centre, float) + np.column_stack([radius * np.cos(angle), radius * np.sin(angle), np.zeros(n)])


def stadium(length: float, width: float, n: int = 32) -> np.ndarray:
    """A closed outline of two semicircles joined by straight sides (an inflatable's tube path)."""
    r = width / 2
    straight = length / 2 - r
    right = arc((straight, 0.0, 0.0), r, -90, 90, n // 2)
    left = arc((-straight, 0.0, 0.0), r, 90, 270, n // 2)
    return np.concatenate([right, left])


# ----------------------------------------------------------------------------- hulls


def station_table(length: float, table: dict[str, list[float]], n: int) -> dict[str, np.ndarray]:
    """Hull stations from stern (u = -1) to bow (u = 1), each column interpolated from (u, value) knots."""
    u = np.linspace(-1.0, 1.0, n)
    knots = np.asarray(table["u"], float)
    out = {key: np.interp(u, knots, np.asarray(values, float)) for key, values in table.items() if key != "u"}
    out["x"] = u * length / 2
    return out


def section(half_beam: float, keel: float, top: float, exponent: float, n: int, levels=()):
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


def closed_hull(
    length: float, table: dict, exponent: float = 2.0, crown: float = 0.0, stations: int = 14, n: int = 6, levels=()
) -> trimesh.Trimesh:
    """A decked hull lofted through stations: keel, bilge and a cambered deck; pointed where beam is 0."""
    s = station_table(length, table, stations)
    rings = []
    for x, b, keel, deck in zip(s["x"], s["beam"] / 2, s["keel"], s["deck"]):
        y, z = section(b, keel, deck, exponent, n, levels)
        deck_y = np.linspace(b, -b, 5)[1:-1]
        deck_z = deck + crown * (1 - (deck_y / b) ** 2) if b > 0 else np.full(3, deck)
        ys = np.concatenate([-y[:0:-1], y, deck_y])
        zs = np.concatenate([z[:0:-1], z, deck_z])
        rings.append(np.column_stack([np.full(len(ys), x), ys, zs]))
    return loft(rings)


def open_hull(
    length: float, table: dict, thickness: float, exponent: float = 2.0, stations: int = 14, n: int = 6
) -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """An open boat's shell lofted through stations: (outside and gunwale, inside) as two meshes."""
    s = station_table(length, table, stations)
    rings = []
    for x, b, keel, top in zip(s["x"], s["beam"] / 2, s["keel"], s["deck"]):
        y, z = section(b, keel, top, exponent, n)
        inner_b = max(b - thickness, 0.0)
        depth = np.sqrt(inner_b / b) if b > 0 else 0.0  # the inside shoals towards a pointed stem
        yi, zi = section(inner_b, top - (top - keel - thickness) * depth, top, exponent, n)
        ys = np.concatenate([-y[:0:-1], y, yi[:0:-1], -yi])
        zs = np.concatenate([z[:0:-1], z, zi[:0:-1], zi])
        rings.append(np.column_stack([np.full(len(ys), x), ys, zs]))
    rings = np.asarray(rings)
    n_rings, n_points = rings.shape[:2]
    half = 2 * n - 1  # outer points per ring; the inner ones follow in reverse
    sides = loft_faces(n_rings, n_points)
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


def split_by_height(mesh: trimesh.Trimesh, levels) -> list[trimesh.Trimesh]:
    """The mesh's faces in bands between increasing z levels (face centroid decides)."""
    level = np.searchsorted(np.asarray(levels, float), mesh.triangles_center[:, 2])
    return [
        mesh.submesh([np.flatnonzero(level == k)], append=True) for k in range(len(levels) + 1) if np.any(level == k)
    ]


def shaped_board(
    length: float, width: float, thickness: float, draft: float, nose_lift: float, tail: float, stations: int = 16
) -> trimesh.Trimesh:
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
    return loft(rings)


# ----------------------------------------------------------------------------- people


def person(joints: dict[str, tuple], suit: Material, top: Material, skin: Material = SKIN) -> Parts:
    """A person from joint positions: capsule limbs, a widened torso, a head."""
    j = {k: np.asarray(v, float) for k, v in joints.items()}
    shoulders = j["shoulder_l"] - j["shoulder_r"]
    parts: Parts = [
        (limb(j["pelvis"], j["neck"], 0.13, widen=1.35, side=shoulders), top),
        (ball(0.105, j["head"], count=(8, 10)), skin),
    ]
    for side in ("l", "r"):
        parts += [
            (limb(j["shoulder_" + side], j["elbow_" + side], 0.045), top),
            (limb(j["elbow_" + side], j["hand_" + side], 0.038), suit),
            (limb(j["hip_" + side], j["knee_" + side], 0.065), suit),
            (limb(j["knee_" + side], j["ankle_" + side], 0.05), suit),
            (limb(j["ankle_" + side], j["toe_" + side], 0.04), suit),
        ]
    return parts


def mirror(joints: dict[str, tuple]) -> dict[str, tuple]:
    """Joints given for the left side (y > 0) plus their mirror images as the right side."""
    out = dict(joints)
    for key, (x, y, z) in joints.items():
        if key.endswith("_l"):
            out[key[:-2] + "_r"] = (x, -y, z)
    return out
