"""Boats and boards: hulls lofted from station tables, decks, rigs, outboards."""

from __future__ import annotations

import numpy as np
import trimesh.creation as tc

from aquasim.scene.catalogue.shapes import (
    ANTIFOULING,
    BLACK,
    FLAT,
    GLASS,
    RUBBER,
    STEEL,
    TEAK,
    WHITE,
    WOOD,
    Parts,
    at,
    ball,
    band,
    box,
    closed_hull,
    cone,
    frustum,
    hull_of,
    limb,
    loft,
    mat,
    moved,
    open_hull,
    plate,
    rect,
    revolve,
    rod,
    shaped_board,
    split_by_height,
    stadium,
    tube,
    turn,
)


def kayak() -> Parts:
    hull_paint = mat("hull", "#f0a020", 0.4)
    hull = closed_hull(
        4.2,
        {
            "u": [-1, -0.85, -0.5, 0, 0.5, 0.85, 1],
            "beam": [0, 0.26, 0.54, 0.62, 0.5, 0.22, 0],
            "keel": [0.12, -0.04, -0.11, -0.13, -0.11, -0.03, 0.14],
            "deck": [0.24, 0.2, 0.19, 0.2, 0.21, 0.23, 0.27],
        },
        crown=0.08,
        stations=16,
    )
    coaming = moved(
        tc.torus(major_radius=0.3, minor_radius=0.025, major_sections=20, minor_sections=6),
        np.diag([1.4, 0.75, 1, 1]),
        at((-0.2, 0, 0.285)),
    )
    seat = moved(tc.cylinder(radius=0.3, height=0.02, sections=20), np.diag([1.4, 0.75, 1, 1]), at((-0.2, 0, 0.27)))
    shaft = rod((-1.25, 0.1, 0.32), (0.85, 0.1, 0.32), 0.016)
    blades = [box((0.45, 0.16, 0.02), (x, 0.1, 0.32)) for x in (-1.4, 1.0)]
    bungee = [rod((x0, -0.2, 0.29), (x1, 0.2, 0.29), 0.008, 4) for x0, x1 in ((0.6, 1.1), (1.1, 0.6))]
    return (
        [(hull, hull_paint), (seat, BLACK), (coaming, BLACK), (shaft, BLACK)]
        + [(b, mat("blade", "#303438", 0.4)) for b in blades]
        + [(b, BLACK) for b in bungee]
    )


def canoe() -> Parts:
    outside, inside = open_hull(
        4.8,
        {
            "u": [-1, -0.8, -0.4, 0, 0.4, 0.8, 1],
            "beam": [0, 0.52, 0.84, 0.9, 0.84, 0.52, 0],
            "keel": [0.3, -0.08, -0.14, -0.15, -0.14, -0.08, 0.3],
            "deck": [0.62, 0.42, 0.36, 0.34, 0.36, 0.42, 0.62],
        },
        thickness=0.025,
        exponent=2.2,
        stations=17,
        n=6,
    )
    thwarts = [box((0.08, w, 0.03), (x, 0, z)) for x, w, z in ((1.5, 0.62, 0.3), (0.0, 0.88, 0.32), (-1.5, 0.62, 0.3))]
    return [(outside, mat("hull", "#2f7d3a", 0.45)), (inside, mat("inside", "#c89a64", 0.6))] + [
        (t, WOOD) for t in thwarts
    ]


def rowboat() -> Parts:
    outside, inside = open_hull(
        3.4,
        {
            "u": [-1, -0.6, 0, 0.5, 0.85, 1],
            "beam": [1.0, 1.25, 1.35, 1.2, 0.7, 0],
            "keel": [-0.12, -0.22, -0.25, -0.22, -0.1, 0.2],
            "deck": [0.44, 0.4, 0.38, 0.42, 0.5, 0.6],
        },
        thickness=0.03,
        exponent=2.6,
        stations=14,
        n=6,
    )
    seats = [box((0.24, w, 0.04), (x, 0, 0.22)) for x, w in ((-1.35, 0.98), (0.0, 1.28), (0.95, 1.05))]
    oars = []
    for y in (-0.2, 0.2):
        oars += [(rod((-1.2, y, 0.27), (0.9, y, 0.27), 0.022), WOOD), (box((0.5, 0.14, 0.015), (1.1, y, 0.27)), WOOD)]
    locks = [rod((0.15, y, 0.38), (0.15, y, 0.46), 0.015, 6) for y in (-0.66, 0.66)]
    return (
        [(outside, mat("hull", "#3d6f9e", 0.5)), (inside, mat("inside", "#e6e2d6", 0.6))]
        + [(s, WOOD) for s in seats]
        + oars
        + [(lock, STEEL) for lock in locks]
    )


def paddleboard() -> Parts:
    board = shaped_board(3.2, 0.8, 0.14, 0.04, 0.12, 0.55)
    pad = frustum(rect(1.0, 0.56), rect(1.0, 0.56), 0.09, 0.105)
    paddle = [
        (rod((-0.6, 0.12, 0.12), (1.25, 0.12, 0.12), 0.016), BLACK),
        (box((0.45, 0.2, 0.015), (-0.8, 0.12, 0.12)), mat("blade", "#2a5fa8", 0.4)),
        (rod((1.25, 0.04, 0.12), (1.25, 0.2, 0.12), 0.016, 6), BLACK),
    ]
    fin = plate([(-1.55, -0.02), (-1.4, -0.02), (-1.52, -0.2)], 0.01)
    return [(board, mat("board", "#e8e2d0", 0.3)), (pad, mat("deck_pad", "#5a5e62", 0.9)), (fin, BLACK)] + paddle


def surfboard() -> Parts:
    board = shaped_board(2.1, 0.55, 0.07, 0.03, 0.1, 0.3, stations=18)
    stripe = box((1.9, 0.035, 0.004), (-0.05, 0, 0.05))
    fins = [plate([(-0.98, 0), (-0.86, 0), (-0.97, -0.12)], 0.008, at((0, y, -0.02))) for y in (-0.16, 0, 0.16)]
    return [(board, mat("board", "#f4f0e6", 0.25)), (stripe, mat("stripe", "#d23c28", 0.3))] + [
        (f, mat("fin", "#303030", 0.4)) for f in fins
    ]


def raft() -> Parts:
    path = stadium(3.6 - 0.46, 1.7 - 0.46, n=32) + (0, 0, 0.08)
    ring = tube(path, 0.23, sections=10, closed=True)
    floor = frustum(stadium(3.2, 1.3, 16)[:, :2], stadium(3.2, 1.3, 16)[:, :2], -0.14, -0.08)
    thwarts = [rod((x, -0.62, 0.05), (x, 0.62, 0.05), 0.12, 10) for x in (-0.55, 0.55)]
    rope = tube(stadium(3.6 - 0.06, 1.7 - 0.06, n=32) + (0, 0, 0.2), 0.012, sections=5, closed=True)
    rubber = mat("tube", "#e0a31c", 0.6)
    return [(ring, rubber), (floor, mat("floor", "#3c4046", 0.8)), (rope, BLACK)] + [(t, rubber) for t in thwarts]


def jet_ski() -> Parts:
    table = {
        "u": [-1, -0.5, 0, 0.5, 0.85, 1],
        "beam": [1.0, 1.12, 1.15, 1.0, 0.6, 0],
        "keel": [-0.18, -0.2, -0.2, -0.14, 0.0, 0.28],
        "deck": [0.42, 0.44, 0.46, 0.5, 0.5, 0.44],
    }
    lower, upper = split_by_height(closed_hull(3.0, table, exponent=1.4, crown=0.06, levels=(0.22,)), [0.22])
    hood = frustum(rect(0.9, 0.8, 0.75, 0.25), rect(0.5, 0.5, 0.65, 0.12), 0.45, 0.78)
    seat = limb((-1.05, 0, 0.62), (0.05, 0, 0.62), 0.15, widen=1.7)
    column = rod((0.42, 0, 0.72), (0.3, 0, 1.0), 0.05)
    bar = rod((0.3, -0.38, 1.0), (0.3, 0.38, 1.0), 0.018)
    grips = [rod((0.3, s * 0.3, 1.0), (0.3, s * 0.42, 1.0), 0.03, 8) for s in (-1, 1)]
    body = mat("body", "#1d7fd0", 0.35)
    return [(lower, WHITE), (upper, body), (hood, body), (seat, BLACK), (column, BLACK), (bar, STEEL)] + [
        (g, RUBBER) for g in grips
    ]


def sailboat() -> Parts:
    table = {
        "u": [-1, -0.6, 0, 0.5, 0.85, 1],
        "beam": [1.9, 2.4, 2.5, 2.1, 1.2, 0],
        "keel": [0.05, -0.35, -0.45, -0.35, -0.1, 0.8],
        "deck": [0.75, 0.78, 0.8, 0.85, 0.9, 0.95],
    }
    hull = closed_hull(7.5, table, exponent=2.2, crown=0.05, stations=16, levels=(0.0,))
    bottom, topsides = split_by_height(hull, [0.0])
    keel = plate([(0.3, -0.3), (-0.5, -0.3), (-0.7, -1.6), (0.05, -1.6)], 0.12)
    rudder = plate([(-3.1, 0.0), (-3.4, 0.0), (-3.45, -0.9), (-3.2, -0.9)], 0.06)
    cabin = frustum(rect(2.8, 1.8, -0.2, 0.5), rect(2.5, 1.5, -0.3, 0.5), 0.7, 1.25)
    windows = frustum(rect(1.6, 1.74, -0.15), rect(1.6, 1.66, -0.15), 0.98, 1.12)
    mast = rod((0.9, 0, 0.8), (0.9, 0, 11.0), 0.07)
    boom = rod((0.9, 0, 1.9), (-2.6, 0, 1.9), 0.05)
    main = plate([(0.82, 2.0), (0.82, 10.7), (-2.55, 2.0)], 0.02)
    jib = plate([(0.75, 9.6), (3.55, 1.05), (0.2, 1.2)], 0.02)
    backstay = rod((0.9, 0, 10.9), (-3.6, 0, 0.8), 0.008, 4)
    sail = mat("sail", "#f2f0ea", 0.6)
    return [
        (bottom, ANTIFOULING),
        (topsides, mat("hull", "#f0f0ec", 0.3)),
        (keel, ANTIFOULING),
        (rudder, ANTIFOULING),
        (cabin, mat("cabin", "#d8d4c8", 0.4)),
        (windows, GLASS),
        (mast, STEEL),
        (boom, STEEL),
        (backstay, STEEL),
        (main, sail),
        (jib, sail),
    ]


def fishing_boat() -> Parts:
    table = {
        "u": [-1, -0.6, 0, 0.5, 0.85, 1],
        "beam": [2.6, 3.1, 3.2, 2.9, 1.8, 0],
        "keel": [-0.5, -0.75, -0.8, -0.7, -0.3, 0.9],
        "deck": [1.1, 1.1, 1.15, 1.35, 1.6, 1.8],
    }
    hull = closed_hull(9.0, table, exponent=2.0, crown=0.05, stations=16, levels=(0.0, 0.9, 1.0))
    bottom, topsides, strake, bulwark = split_by_height(hull, [0.0, 0.9, 1.0])
    z = 1.12
    house = frustum(rect(2.3, 2.1, 1.2), rect(2.2, 2.0, 1.2), z, z + 1.9)
    roof = frustum(rect(2.6, 2.4, 1.25), rect(2.6, 2.4, 1.25), z + 1.9, z + 2.0)
    windows = box((2.32, 2.12, 0.5), (1.2, 0, z + 1.4))
    mast = rod((1.0, 0, z + 2.0), (1.0, 0, z + 4.6), 0.05)
    yard = rod((1.0, -0.8, z + 3.9), (1.0, 0.8, z + 3.9), 0.03)
    radar = box((0.12, 1.1, 0.1), (1.5, 0, z + 2.3))
    drum = rod((-2.4, -0.9, z + 0.7), (-2.4, 0.9, z + 0.7), 0.55, 16)
    net = rod((-2.4, -0.85, z + 0.7), (-2.4, 0.85, z + 0.7), 0.6, 16)
    frame = [rod((-4.0, y, z), (-4.0, y * 0.3, z + 3.0), 0.07) for y in (-1.3, 1.3)]
    frame.append(rod((-4.0, -0.4, z + 3.0), (-4.0, 0.4, z + 3.0), 0.07))
    paint = mat("hull", "#1f4f8c", 0.5)
    white = mat("wheelhouse", "#f0eee6", 0.4)
    orange = mat("gear", "#e0661e", 0.5)
    return [
        (bottom, ANTIFOULING),
        (topsides, paint),
        (strake, WHITE),
        (bulwark, paint),
        (house, white),
        (roof, white),
        (mast, white),
        (yard, white),
        (radar, BLACK),
        (drum, orange),
        (net, mat("net", "#3a6a4a", 0.9)),
        (windows, GLASS),
    ] + [(f, orange) for f in frame]


def seaplane() -> Parts:
    u = np.linspace(0, 1, 14)  # fuselage stations from the tail (0) to the nose (1)
    x = -3.9 + 7.8 * u
    width = np.interp(u, [0, 0.45, 0.62, 0.8, 0.9, 1], [0.14, 0.6, 1.1, 1.12, 0.9, 0.5])
    height = np.interp(u, [0, 0.45, 0.62, 0.8, 0.9, 1], [0.3, 0.8, 1.35, 1.35, 0.9, 0.55])
    centre_z = np.interp(u, [0, 0.45, 0.62, 1], [2.75, 2.45, 2.25, 2.2])
    theta = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    rings = [
        np.column_stack([np.full(12, xi), w / 2 * np.cos(theta), zc + h / 2 * np.sin(theta)])
        for xi, w, h, zc in zip(x, width, height, centre_z)
    ]
    fuselage = loft(rings)
    wing = frustum(rect(1.6, 11.0, 0.9), rect(1.5, 10.8, 0.9), 2.92, 3.05)
    stab = frustum(rect(0.7, 3.4, -3.25), rect(0.6, 3.3, -3.25), 2.72, 2.78)
    fin = plate([(-3.9, 2.8), (-3.2, 2.8), (-3.65, 4.0), (-3.95, 4.0)], 0.06)
    windows = frustum(rect(1.3, 1.14, 1.15, 0.4), rect(1.1, 1.0, 1.1, 0.3), 2.35, 2.75)
    spinner = cone(0.18, (3.88, 0, 2.2), (4.2, 0, 2.2), 10)
    blades = [box((0.04, 0.14, 1.8), (4.0, 0, 2.2), (angle, (1, 0, 0))) for angle in (20,)]
    floats, struts = [], []
    for y in (-1.3, 1.3):
        table = {
            "u": [-1, -0.6, 0, 0.6, 1],
            "beam": [0.12, 0.42, 0.5, 0.42, 0],
            "keel": [0.05, -0.16, -0.22, -0.18, 0.25],
            "deck": [0.28, 0.34, 0.36, 0.36, 0.34],
        }
        floats.append(moved(closed_hull(6.2, table, exponent=1.5, crown=0.05, stations=12), at((0.4, y, 0))))
        struts += [rod((x0, y, 0.34), (x0, y * 0.3, 1.65), 0.035) for x0 in (-0.4, 1.6)]
    wing_struts = [rod((0.8, s * 0.45, 1.8), (0.9, s * 3.0, 2.95), 0.035) for s in (-1, 1)]
    body = mat("body", "#f2f2ee", 0.35)
    accent = mat("accent", "#c8281e", 0.35)
    return (
        [(fuselage, body), (wing, body), (stab, accent), (fin, accent), (windows, GLASS), (spinner, accent)]
        + [(b, BLACK) for b in blades]
        + [(f, mat("floats", "#c8ccd0", 0.4)) for f in floats]
        + [(s, STEEL) for s in struts + wing_struts]
    )


def water_bike() -> Parts:
    table = {
        "u": [-1, -0.6, 0, 0.6, 1],
        "beam": [0.05, 0.34, 0.38, 0.32, 0],
        "keel": [0.02, -0.13, -0.15, -0.12, 0.12],
        "deck": [0.2, 0.24, 0.25, 0.24, 0.22],
    }
    pontoons = [
        moved(closed_hull(2.8, table, exponent=2.0, crown=0.05, stations=12), at((0, y, 0))) for y in (-0.55, 0.55)
    ]
    bracket, seat, head = np.array([0.0, 0, 0.42]), np.array([-0.3, 0, 1.0]), np.array([0.35, 0, 1.05])
    frame = [
        rod(bracket, seat, 0.025),
        rod(bracket, head, 0.03),
        rod((-0.28, 0, 0.95), head, 0.025),
        rod(head, (0.3, 0, 1.22), 0.025),
        rod((0.3, -0.3, 1.22), (0.3, 0.3, 1.22), 0.018),
    ]
    frame += [rod(bracket, (x, y, 0.24), 0.025) for x in (-0.4, 0.4) for y in (-0.55, 0.55)]
    frame += [rod((x, -0.55, 0.24), (x, 0.55, 0.24), 0.03) for x in (-0.8, 0.75)]
    chainring = rod((0, -0.06, 0.42), (0, -0.03, 0.42), 0.1, 16)
    cranks = [rod((0, -0.07, 0.42), (0.12, -0.1, 0.32), 0.012, 6), rod((0, 0.03, 0.42), (-0.12, 0.1, 0.52), 0.012, 6)]
    saddle = ball((0.14, 0.08, 0.035), (-0.32, 0, 1.05), count=(6, 10))
    grips = [rod((0.3, s * 0.22, 1.22), (0.3, s * 0.32, 1.22), 0.022, 8) for s in (-1, 1)]
    paint = mat("pontoons", "#f0c814", 0.4)
    return (
        [(p, paint) for p in pontoons]
        + [(f, STEEL) for f in frame + cranks]
        + [(chainring, BLACK), (saddle, BLACK)]
        + [(g, RUBBER) for g in grips]
    )


def outboard(x: float, deck: float) -> Parts:
    """An outboard motor hung on a transom at x: cowl, leg into the water, propeller."""
    cowl = box((0.45, 0.4, 0.5), (x - 0.25, 0, deck + 0.2))
    leg = rod((x - 0.28, 0, deck), (x - 0.28, 0, -0.45), 0.05)
    prop = box((0.05, 0.35, 0.08), (x - 0.2, 0, -0.4))
    return [(cowl, BLACK), (leg, BLACK), (prop, STEEL)]


def speedboat() -> Parts:
    table = {
        "u": [-1, -0.5, 0, 0.5, 0.85, 1],
        "beam": [2.0, 2.3, 2.3, 1.9, 1.0, 0],
        "keel": [-0.3, -0.35, -0.35, -0.25, 0.0, 0.55],
        "deck": [0.72, 0.75, 0.78, 0.82, 0.85, 0.8],
    }
    hull = closed_hull(6.5, table, exponent=1.3, crown=0.06, stations=16, levels=(0.0, 0.42, 0.54))
    bottom, side, stripe, top = split_by_height(hull, [0.0, 0.42, 0.54])
    cockpit = frustum(rect(2.6, 1.8, -1.3), rect(2.6, 1.8, -1.3), 0.76, 0.82)
    seats = [box((0.5, 0.55, 0.35), (-0.3, y, 0.98)) for y in (-0.45, 0.45)]
    seats.append(box((0.6, 1.7, 0.35), (-2.25, 0, 0.98)))
    backs = [box((0.12, 0.55, 0.4), (-0.55, y, 1.3), (-12, (0, 1, 0))) for y in (-0.45, 0.45)]
    screen = hull_of(
        [
            (0.25, -0.95, 0.82),
            (0.25, 0.95, 0.82),
            (0.35, -0.95, 0.82),
            (0.35, 0.95, 0.82),
            (-0.05, -0.85, 1.25),
            (-0.05, 0.85, 1.25),
            (0.0, -0.85, 1.25),
            (0.0, 0.85, 1.25),
        ]
    )
    cream = mat("upholstery", "#e8dcc0", 0.7)
    return (
        [
            (bottom, mat("hull_bottom", "#d8dadc", 0.35)),
            (side, WHITE),
            (stripe, mat("stripe", "#c81e28", 0.3)),
            (top, WHITE),
            (cockpit, mat("cockpit_floor", "#3a3e44", 0.8)),
            (screen, GLASS),
        ]
        + [(s, cream) for s in seats + backs]
        + outboard(-3.25, 0.75)
    )


def motorboat() -> Parts:
    table = {
        "u": [-1, -0.5, 0, 0.5, 0.85, 1],
        "beam": [1.8, 2.05, 2.1, 1.8, 1.0, 0],
        "keel": [-0.35, -0.42, -0.45, -0.35, -0.1, 0.5],
        "deck": [0.7, 0.72, 0.75, 0.8, 0.85, 0.85],
    }
    bottom, topsides = split_by_height(closed_hull(5.5, table, exponent=1.7, crown=0.05, levels=(0.0,)), [0.0])
    cabin_bottom, cabin_top = rect(1.9, 1.7, 0.9, 0.5), rect(1.6, 1.4, 0.8, 0.4)
    cabin = frustum(cabin_bottom, cabin_top, 0.78, 1.4)
    windows = band(cabin_bottom, cabin_top, 0.78, 1.4, 1.08, 1.28, 0.015)
    console = box((0.5, 0.7, 0.8), (-0.6, 0.3, 1.1))
    canopy = frustum(rect(1.8, 1.9, -1.0), rect(1.8, 1.9, -1.0), 2.0, 2.04)
    poles = [rod((x, y, 0.75), (x, y, 2.0), 0.02, 6) for x in (-1.85, -0.15) for y in (-0.93, 0.93)]
    return (
        [
            (bottom, ANTIFOULING),
            (topsides, mat("hull_white", "#ecece8", 0.3)),
            (cabin, mat("cabin", "#2e6ea8", 0.4)),
            (windows, GLASS),
            (console, WHITE),
            (canopy, mat("canopy", "#2a3a5a", 0.8)),
        ]
        + [(p, STEEL) for p in poles]
        + outboard(-2.75, 0.7)
    )


def submarine() -> Parts:
    body = moved(
        revolve(
            [(0, -4.3), (0.25, -4.1), (0.6, -3.2), (0.9, -1.8), (0.9, 2.8), (0.75, 3.7), (0.45, 4.15), (0, 4.35)], 20
        ),
        turn(90, (0, 1, 0)),
    )
    sail = frustum(rect(1.8, 0.6, 0.8, 0.25), rect(1.5, 0.5, 0.7, 0.2), 0.6, 1.7)
    ports = [
        rod((x, s * 0.82, 0.15), (x, s * 0.93, 0.15), 0.16, 12) for x in np.linspace(-1.6, 2.4, 5) for s in (-1, 1)
    ]
    dome = ball(0.42, (3.95, 0, 0), count=(10, 12))
    fin_outline = [(-3.95, -0.95), (-3.35, -0.95), (-3.0, 0), (-3.35, 0.95), (-3.95, 0.95)]
    fins = [plate(fin_outline, 0.05), plate(fin_outline, 0.05, FLAT)]
    planes = plate([(1.1, -0.9), (0.8, -0.9), (0.7, 0.9), (1.1, 0.9)], 0.04, at((0, 0, 1.2)) @ FLAT)
    shroud = moved(
        tc.torus(major_radius=0.5, minor_radius=0.05, major_sections=20, minor_sections=6),
        turn(90, (0, 1, 0)),
        at((-4.35, 0, 0)),
    )
    blades = [box((0.04, 0.08, 0.9), (-4.4, 0, 0), (angle, (1, 0, 0))) for angle in (0, 60, 120)]
    hull, dark = mat("hull", "#f0c020", 0.4), mat("fins", "#3a3e44", 0.5)
    return (
        [(body, hull), (sail, hull), (dome, GLASS), (planes, dark), (shroud, dark)]
        + [(p, GLASS) for p in ports]
        + [(f, dark) for f in fins]
        + [(b, mat("brass", "#c89a48", 0.3, 1.0)) for b in blades]
    )


def yacht() -> Parts:
    table = {
        "u": [-1, -0.6, 0, 0.5, 0.85, 1],
        "beam": [4.2, 4.6, 4.6, 4.0, 2.4, 0],
        "keel": [-0.6, -1.0, -1.1, -0.9, -0.3, 1.6],
        "deck": [1.6, 1.65, 1.75, 1.9, 2.1, 2.3],
    }
    hull = closed_hull(16.0, table, exponent=1.8, crown=0.08, stations=18, levels=(0.0, 0.25))
    bottom, boot, topsides = split_by_height(hull, [0.0, 0.25])
    house_b, house_t = rect(9.0, 3.8, -1.0, 1.5), rect(8.4, 3.5, -1.2, 1.8)
    house = frustum(house_b, house_t, 1.7, 3.8)
    house_glass = band(house_b, house_t, 1.7, 3.8, 2.5, 3.3, 0.03)
    fly_b, fly_t = rect(5.0, 3.2, -1.5, 1.2), rect(4.6, 3.0, -1.6, 1.0)
    fly = frustum(fly_b, fly_t, 3.8, 4.8)
    fly_glass = band(fly_b, fly_t, 3.8, 4.8, 4.1, 4.55, 0.03)
    hardtop = frustum(rect(5.6, 3.4, -1.8), rect(5.4, 3.3, -1.8), 4.8, 4.92)
    mast = rod((-2.0, 0, 4.92), (-2.0, 0, 5.9), 0.06)
    radar = [(box((0.15, 1.4, 0.1), (-1.9, 0, 5.65)), BLACK), (ball(0.25, (-2.0, 0, 6.05), count=(8, 10)), WHITE)]
    platform = box((1.0, 4.0, 0.12), (-8.45, 0, 0.45))
    aft_deck = frustum(rect(2.4, 3.6, -6.5), rect(2.4, 3.6, -6.5), 1.6, 1.68)
    u = np.linspace(0.05, 0.97, 10)
    rail = [
        np.column_stack(
            [
                u * 8.0,
                side * (np.interp(u, table["u"], table["beam"]) / 2 - 0.12),
                np.interp(u, table["u"], table["deck"]) + 0.55,
            ]
        )
        for side in (-1, 1)
    ]
    rail_path = np.concatenate([rail[0], rail[1][::-1]])
    rails = [tube(rail_path, 0.025, 6)] + [rod((x, y, z - 0.55), (x, y, z), 0.02, 5) for x, y, z in rail_path[::2]]
    return (
        [
            (bottom, mat("bottom", "#1c2c4c", 0.6)),
            (boot, mat("boot_stripe", "#1c4c9c", 0.3)),
            (topsides, WHITE),
            (house, WHITE),
            (fly, WHITE),
            (hardtop, WHITE),
            (house_glass, GLASS),
            (fly_glass, GLASS),
            (mast, WHITE),
            (platform, TEAK),
            (aft_deck, TEAK),
        ]
        + radar
        + [(r, STEEL) for r in rails]
    )


def pedal_boat() -> Parts:
    outside, inside = open_hull(
        2.6,
        {
            "u": [-1, -0.7, 0, 0.7, 1],
            "beam": [1.1, 1.4, 1.5, 1.3, 0.6],
            "keel": [-0.15, -0.2, -0.22, -0.2, -0.05],
            "deck": [0.45, 0.45, 0.45, 0.5, 0.55],
        },
        thickness=0.06,
        exponent=3.0,
        stations=12,
        n=6,
    )
    seat = box((0.45, 1.2, 0.08), (-0.5, 0, 0.28))
    back = box((0.08, 1.2, 0.45), (-0.8, 0, 0.52), (-15, (0, 1, 0)))
    t = np.linspace(0, 1, 12)[:, None]
    control = np.array([(1.0, 0, 0.35), (1.7, 0, 0.8), (0.6, 0, 1.3), (1.1, 0, 1.75)])
    neck_path = (
        (1 - t) ** 3 * control[0]
        + 3 * (1 - t) ** 2 * t * control[1]
        + 3 * (1 - t) * t**2 * control[2]
        + t**3 * control[3]
    )
    neck = tube(neck_path, np.linspace(0.2, 0.08, 12), 10)
    head = ball((0.17, 0.1, 0.1), (1.2, 0, 1.8), count=(8, 10))
    beak = cone(0.05, (1.32, 0, 1.79), (1.52, 0, 1.72), 8)
    eyes = [ball(0.02, (1.28, s * 0.085, 1.84), count=(4, 6)) for s in (-1, 1)]
    wings = [
        plate(
            [(-1.25, 0.35), (0.6, 0.4), (0.1, 0.8), (-1.05, 1.05), (-1.35, 0.75)],
            0.06,
            turn(s * -8, (1, 0, 0)) @ at((0, s * 0.78, 0)),
        )
        for s in (-1, 1)
    ]
    swan = mat("swan_white", "#f4f4f0", 0.45)
    return (
        [
            (outside, swan),
            (inside, mat("inside", "#cfe4f0", 0.6)),
            (seat, mat("seat", "#2a80c8", 0.5)),
            (back, mat("seat", "#2a80c8", 0.5)),
            (neck, swan),
            (head, swan),
            (beak, mat("beak", "#f07814", 0.4)),
        ]
        + [(e, BLACK) for e in eyes]
        + [(w, swan) for w in wings]
    )
