"""What stands in or on the water: a pier, platforms, a floating restaurant, a lighthouse."""

from __future__ import annotations

import numpy as np
import trimesh.creation as tc

from aquasim.scene.catalogue.shapes import (
    ANTIFOULING,
    BLACK,
    GLASS,
    STEEL,
    TEAK,
    WET_WOOD,
    WHITE,
    WOOD,
    Parts,
    at,
    ball,
    band,
    box,
    closed_hull,
    cone,
    disc,
    frustum,
    hull_of,
    mat,
    moved,
    rect,
    revolve,
    rod,
    split_by_height,
    tube,
)


def dock() -> Parts:
    planks = [box((0.2, 2.4, 0.05), (x, 0, 0.775)) for x in np.arange(-3.89, 3.9, 0.222)]
    stringers = [box((8.0, 0.12, 0.2), (0, y, 0.65)) for y in (-0.9, 0.9)]
    piles = [disc(0.13, -8.0, 1.0, (x, y), 12) for x in (-3.8, -1.9, 0.0, 1.9, 3.8) for y in (-1.1, 1.1)]
    cleats = [box((0.3, 0.08, 0.06), (x, 1.0, 0.83)) for x in (-2.8, 2.8)]
    ladder = [rod((2.6, -1.3, 0.8), (2.6, -1.3, -1.2), 0.02), rod((3.1, -1.3, 0.8), (3.1, -1.3, -1.2), 0.02)]
    ladder += [rod((2.6, -1.3, z), (3.1, -1.3, z), 0.015) for z in (-0.9, -0.5, -0.1, 0.3)]
    return (
        [(p, WOOD) for p in planks]
        + [(s, WET_WOOD) for s in stringers]
        + [(p, WET_WOOD) for p in piles]
        + [(c, STEEL) for c in cleats]
        + [(r, STEEL) for r in ladder]
    )


def floating_platform() -> Parts:
    planks = [box((4.0, 0.22, 0.04), (0, y, 0.53)) for y in np.arange(-1.875, 1.9, 0.25)]
    beams = [box((0.12, 4.0, 0.12), (x, 0, 0.45)) for x in (-1.9, 0.0, 1.9)]
    drums = [rod((-1.8, y, 0.1), (1.8, y, 0.1), 0.28, 14) for y in (-1.5, -0.5, 0.5, 1.5)]
    rails = [
        tube([(1.85, y, 0.55), (1.85, y, 1.05), (2.15, y, 1.05), (2.15, y, -0.9)], 0.022, 6) for y in (-0.25, 0.25)
    ]
    rungs = [rod((2.15, -0.25, z), (2.15, 0.25, z), 0.018, 6) for z in (-0.6, -0.25, 0.1)]
    return (
        [(p, TEAK) for p in planks]
        + [(b, WET_WOOD) for b in beams]
        + [(d, mat("drums", "#2870c8", 0.5)) for d in drums]
        + [(r, STEEL) for r in rails + rungs]
    )


def floating_restaurant() -> Parts:
    table = {
        "u": [-1, -0.92, 0.9, 1],
        "beam": [6.2, 7.0, 7.0, 5.8],
        "keel": [-0.4, -0.8, -0.8, -0.25],
        "deck": [0.75, 0.75, 0.75, 0.75],
    }
    bottom, topsides = split_by_height(closed_hull(16.0, table, exponent=5.0, stations=10, levels=(0.0,)), [0.0])
    deck = frustum(rect(15.6, 6.7), rect(15.6, 6.7), 0.74, 0.8)
    walls = frustum(rect(11.0, 5.2, -1.0), rect(11.0, 5.2, -1.0), 0.8, 3.6)
    glass = [
        band(rect(10.2, 5.2, -1.0), rect(10.2, 5.2, -1.0), 0.8, 3.6, 1.6, 2.9, 0.03),
        box((0.06, 3.6, 1.3), (4.52, 0, 2.25)),
    ]
    mullions = [box((0.14, 5.3, 1.34), (x, 0, 2.25)) for x in np.linspace(-6.0, 4.0, 9)]
    roof = hull_of(
        [
            (-7.1, -3.1, 3.6),
            (5.1, -3.1, 3.6),
            (5.1, 3.1, 3.6),
            (-7.1, 3.1, 3.6),
            (-7.1, -3.1, 3.7),
            (5.1, -3.1, 3.7),
            (5.1, 3.1, 3.7),
            (-7.1, 3.1, 3.7),
            (-7.1, 0, 5.0),
            (5.1, 0, 5.0),
        ]
    )
    chimney = box((0.5, 0.5, 1.0), (-4.5, 1.2, 4.8))
    corners = np.column_stack([rect(15.4, 6.5)[[0, 1, 4, 5]], np.full(4, 1.8)])
    rail_path = np.concatenate([np.linspace(corners[i], corners[(i + 1) % 4], 6, endpoint=False) for i in range(4)])
    rail = tube(rail_path, 0.03, 6, closed=True)
    posts = [rod((*p[:2], 0.8), (*p[:2], 1.8), 0.03, 6) for p in rail_path[::2]]
    terrace = []
    for y in (-1.6, 1.6):
        terrace += [
            (disc(0.45, 1.45, 1.5, (6.4, y), 14), WHITE),
            (disc(0.04, 0.8, 2.6, (6.4, y), 6), STEEL),
            (cone(1.1, (6.4, y, 2.3), (6.4, y, 2.75), 8), mat("umbrella", "#d23228", 0.6)),
        ]
    return (
        [
            (bottom, ANTIFOULING),
            (topsides, mat("hull", "#243a5a", 0.5)),
            (deck, TEAK),
            (walls, mat("walls", "#efe3c6", 0.6)),
            (roof, mat("roof", "#9a3222", 0.7)),
            (chimney, WHITE),
            (rail, WHITE),
        ]
        + [(g, GLASS) for g in glass]
        + [(m, WHITE) for m in mullions]
        + [(p, WHITE) for p in posts]
        + terrace
    )


def lighthouse() -> Parts:
    rng = np.random.default_rng(11)
    rock_points = []
    for count, (r_lo, r_hi), (z_lo, z_hi) in (
        (16, (2.6, 3.2), (-2.0, -2.0)),
        (16, (2.2, 2.9), (-0.5, 0.3)),
        (12, (1.4, 2.1), (0.7, 1.1)),
    ):
        angle = rng.uniform(0, 2 * np.pi, count)
        radius = rng.uniform(r_lo, r_hi, count)
        rock_points.append(
            np.column_stack([radius * np.cos(angle), radius * np.sin(angle), rng.uniform(z_lo, z_hi, count)])
        )
    rock = hull_of(np.concatenate(rock_points))

    def radius(z):
        return 1.25 - (z - 1.0) * 0.045

    red, white = mat("tower_red", "#c0281e", 0.5), mat("tower_white", "#f0eee8", 0.5)
    parts: Parts = [(rock, mat("rock", "#6a645c", 0.9))]
    for k, z0 in enumerate(np.arange(0.9, 11.0, 2.02)):
        z1 = min(z0 + 2.02, 11.0)
        parts.append((revolve([(0, z0), (radius(z0), z0), (radius(z1), z1), (0, z1)], 20), (white, red)[k % 2]))
    parts.append((box((0.12, 0.7, 1.4), (radius(1.7) - 0.02, 0, 1.7)), mat("door", "#3a2a1e", 0.7)))
    parts += [
        (
            box(
                (0.1, 0.3, 0.5),
                (radius(z) * np.cos(a) - 0.02 * np.cos(a), radius(z) * np.sin(a), z),
                (np.degrees(a), (0, 0, 1)),
            ),
            GLASS,
        )
        for z, a in ((4.0, 0.0), (6.5, np.pi), (9.0, 0.0))
    ]
    parts += [
        (disc(1.45, 11.0, 11.2, sections=20), BLACK),
        (disc(0.7, 11.2, 12.5, sections=16), mat("lantern", "#f6eebc", 0.05)),
    ]
    parts += [
        (rod((1.38 * np.cos(a), 1.38 * np.sin(a), 11.2), (1.38 * np.cos(a), 1.38 * np.sin(a), 11.9), 0.025, 5), BLACK)
        for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)
    ]
    parts.append(
        (
            moved(
                tc.torus(major_radius=1.38, minor_radius=0.03, major_sections=24, minor_sections=5), at((0, 0, 11.9))
            ),
            BLACK,
        )
    )
    parts += [
        (cone(0.85, (0, 0, 12.5), (0, 0, 13.3), 16), red),
        (ball(0.12, (0, 0, 13.35), count=(6, 8)), BLACK),
        (rod((0, 0, 13.4), (0, 0, 13.8), 0.015, 4), BLACK),
    ]
    return parts
