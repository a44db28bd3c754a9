"""What stands in the water column: a pile with marine growth, a mooring, boulders, kelp and a school of fish."""

from __future__ import annotations

import numpy as np

from aquasim.scene.catalogue.shapes import ROPE, Parts, ball, disc, hull_of, mat, moved, plate, rod, tube, turn

#: The catalogue's mooring is drawn for this depth; aquasim.scene.submerged stretches it to the floor's.
MOORING_DEPTH_M = 4.0
#: A pile reaches this far below the waterline: through the floor of any scene up to 15 m deep.
PILE_DEPTH_M = 16.0


def pile() -> Parts:
    """A 0.6 m timber pile from 1.5 m above the waterline to PILE_DEPTH_M below, mussels and weed on its wet part."""
    timber = mat("pile_timber", "#5a4a38", 0.85)
    growth = mat("growth", "#2f3a22", 0.9)
    mussels = mat("mussels", "#1c1e26", 0.4)
    rng = np.random.default_rng(11)
    parts: Parts = [(disc(0.3, -PILE_DEPTH_M, 1.5, sections=16), timber)]
    parts.append((disc(0.34, -PILE_DEPTH_M, -0.35, sections=12), growth))  # the fouled sleeve below low tide
    for _ in range(26):  # mussel clumps, densest just under the surface
        z = -0.4 - rng.exponential(2.5)
        angle = rng.uniform(0, 2 * np.pi)
        centre = (0.34 * np.cos(angle), 0.34 * np.sin(angle), max(z, -PILE_DEPTH_M + 0.3))
        parts.append((ball((0.08, 0.08, 0.12), centre, count=(5, 7)), mussels))
    for k in range(6):  # weed tufts hanging off the growth
        angle = k * np.pi / 3 + rng.uniform(-0.3, 0.3)
        z = -0.5 - 1.2 * k
        outline = [(0.0, 0.0), (0.09, -0.15), (0.03, -0.55), (-0.05, -0.4)]
        root = _at(0.34 * np.cos(angle), 0.34 * np.sin(angle), z)
        blade = plate(outline, 0.01, root @ turn(np.degrees(angle), (0, 0, 1)))
        parts.append((blade, growth))
    return parts


def _at(x: float, y: float, z: float) -> np.ndarray:
    transform = np.eye(4)
    transform[:3, 3] = (x, y, z)
    return transform


def mooring() -> Parts:
    """A mooring buoy at the waterline on a rope, then a chain over the last 1.6 m to a concrete sinker."""
    float_mat = mat("mooring_float", "#e8661c", 0.35)
    chain = mat("mooring_chain", "#4a3a2e", 0.7, 0.4)
    sinker = mat("sinker", "#7a7a72", 0.95)
    parts: Parts = [(ball(0.4, (0.0, 0.0, 0.1), count=(10, 12)), float_mat)]
    z = np.linspace(-0.25, -MOORING_DEPTH_M + 1.6, 12)
    sway = 0.25 * np.sin(np.linspace(0, np.pi, len(z)))  # slack in the line
    parts.append((tube(np.column_stack([sway, 0.2 * sway, z]), 0.02, 6), ROPE))
    for k in range(6):  # chain links down to the sinker
        top = -MOORING_DEPTH_M + 1.6 - 0.22 * k
        parts.append((rod((0.0, 0.0, top), (0.0, 0.0, top - 0.2), 0.03, 6), chain))
    parts.append((moved(hull_of(_block(0.45, 0.3)), _at(0.0, 0.0, -MOORING_DEPTH_M)), sinker))
    return parts


def _block(half: float, height: float) -> np.ndarray:
    corners = [(sx * half, sy * half, z) for sx in (-1, 1) for sy in (-1, 1) for z in (0.0, height)]
    return np.array(corners)


def boulders() -> Parts:
    """Three weathered boulders, the largest 1.4 m across, half-buried (their base at the origin)."""
    stone = mat("stone", "#6b665c", 0.9)
    crust = mat("coralline_crust", "#8a5a66", 0.85)
    rng = np.random.default_rng(23)
    parts: Parts = []
    for centre, size in (((0.0, 0.0), 0.7), ((1.1, 0.5), 0.45), ((-0.6, 0.9), 0.3)):
        direction = rng.normal(size=(40, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        points = direction * size * rng.uniform(0.75, 1.0, (40, 1)) * (1.0, 0.85, 0.7)
        points[:, 2] = np.maximum(points[:, 2], -0.1 * size) + 0.1 * size
        parts.append((moved(hull_of(points), _at(*centre, 0.0)), stone))
        parts.append((ball((size * 0.4, size * 0.35, size * 0.12), (*centre, 0.62 * size), count=(5, 8)), crust))
    return parts


def kelp() -> Parts:
    """A kelp plant: a holdfast, stipes swaying up 3 to 4.5 m, blades along them and gas floats at the top."""
    holdfast = mat("holdfast", "#3b2f1a", 0.9)
    frond = mat("kelp_frond", "#5b5a1e", 0.6)
    rng = np.random.default_rng(31)
    parts: Parts = [(ball((0.25, 0.25, 0.12), (0.0, 0.0, 0.08), count=(6, 8)), holdfast)]
    for k in range(5):
        height = rng.uniform(3.0, 4.5)
        z = np.linspace(0.1, height, 10)
        lean = rng.uniform(0.2, 0.7) * (z / height) ** 2
        heading = k * 2 * np.pi / 5
        path = np.column_stack([lean * np.cos(heading) + 0.05 * np.sin(3 * z), lean * np.sin(heading), z])
        parts.append((tube(path, 0.012, 5), frond))
        for point in path[2::2]:
            outline = [(0.0, 0.0), (0.08, 0.12), (0.05, 0.55), (-0.02, 0.35)]
            side = turn(np.degrees(heading + rng.uniform(-1.2, 1.2)), (0, 0, 1))
            parts.append((plate(outline, 0.006, _at(*point) @ side @ turn(-25, (1, 0, 0))), frond))
        parts.append((ball(0.035, path[-1], count=(5, 6)), holdfast))
    return parts


def fish_school() -> Parts:
    """Twenty-four 25 cm fish heading the same way in a loose ball 2.5 m across, silver backs darker."""
    belly = mat("fish_silver", "#b8bec2", 0.3, 0.6)
    back = mat("fish_back", "#39474f", 0.4)
    rng = np.random.default_rng(41)
    parts: Parts = []
    for _ in range(24):
        centre = rng.normal(scale=(0.9, 0.6, 0.4))
        yaw = rng.normal(scale=12.0)
        pose = _at(*centre) @ turn(yaw, (0, 0, 1))
        parts.append((moved(ball((0.12, 0.035, 0.05), count=(5, 8)), pose), belly))
        parts.append((moved(ball((0.09, 0.02, 0.02), (0.0, 0.0, 0.03), count=(4, 6)), pose), back))
        tail = plate([(-0.11, 0.0), (-0.19, 0.06), (-0.19, -0.06)], 0.004)
        parts.append((moved(tail, pose), back))
    return parts
