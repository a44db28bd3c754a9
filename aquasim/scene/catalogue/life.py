"""People and animals: a skier, a diver, a windsurfer, a gull."""

from __future__ import annotations

import numpy as np

from aquasim.scene.catalogue.shapes import (
    BLACK,
    FLAT,
    GLASS,
    ROPE,
    STEEL,
    WETSUIT,
    Parts,
    at,
    ball,
    box,
    cone,
    hull_of,
    mat,
    mirror,
    moved,
    person,
    plate,
    rod,
    shaped_board,
    tube,
    turn,
)


def water_skier() -> Parts:
    joints = mirror(
        {
            "head": (-0.28, 0, 1.52),
            "neck": (-0.22, 0, 1.38),
            "pelvis": (-0.04, 0, 0.86),
            "shoulder_l": (-0.18, 0.19, 1.31),
            "elbow_l": (0.08, 0.22, 1.13),
            "hand_l": (0.36, 0.13, 1.03),
            "hip_l": (-0.04, 0.1, 0.84),
            "knee_l": (0.2, 0.15, 0.46),
            "ankle_l": (0.0, 0.14, 0.08),
            "toe_l": (0.18, 0.14, 0.05),
        }
    )
    vest = mat("life_vest", "#f05a14", 0.6)
    skis = [box((1.7, 0.17, 0.03), (0.05, y, -0.005)) for y in (-0.14, 0.14)]
    tips = [box((0.22, 0.17, 0.03), (0.98, y, 0.03), (-25, (0, 1, 0))) for y in (-0.14, 0.14)]
    handle = rod((0.38, -0.2, 1.03), (0.38, 0.2, 1.03), 0.018)
    rope = rod((0.38, 0, 1.03), (1.9, 0, 0.95), 0.006, 4)
    ski = mat("ski", "#c02a2a", 0.3)
    return person(joints, WETSUIT, vest) + [(s, ski) for s in skis + tips] + [(handle, BLACK), (rope, ROPE)]


def diver() -> Parts:
    joints = mirror(
        {
            "head": (0.62, 0, 0.03),
            "neck": (0.47, 0, 0.0),
            "pelvis": (-0.12, 0, 0.0),
            "shoulder_l": (0.4, 0.19, 0.0),
            "elbow_l": (0.18, 0.3, -0.13),
            "hand_l": (0.42, 0.16, -0.2),
            "hip_l": (-0.14, 0.1, 0.0),
            "knee_l": (-0.58, 0.13, 0.05),
            "ankle_l": (-0.98, 0.12, 0.14),
            "toe_l": (-1.1, 0.12, 0.14),
        }
    )
    tank_paint = mat("tank", "#e8c21c", 0.35, 0.3)
    fin_paint = mat("fins", "#1e78d2", 0.45)
    fins = [
        moved(
            plate([(0, -0.05), (0, 0.05), (-0.5, 0.12), (-0.55, 0), (-0.5, -0.12)], 0.015),
            FLAT,
            turn(-10, (0, 1, 0)),
            at((-1.05, y, 0.15)),
        )
        for y in (-0.12, 0.12)
    ]
    tank = rod((0.32, 0, 0.2), (-0.3, 0, 0.2), 0.09, 12)
    valve = rod((0.32, 0, 0.2), (0.42, 0, 0.22), 0.025, 6)
    mask = box((0.05, 0.15, 0.07), (0.7, 0, -0.02), (30, (0, 1, 0)))
    return (
        person(joints, WETSUIT, mat("jacket", "#2a3c5e", 0.7))
        + [(f, fin_paint) for f in fins]
        + [(tank, tank_paint), (valve, STEEL), (mask, GLASS)]
    )


def windsurfer() -> Parts:
    board = shaped_board(2.5, 0.68, 0.12, 0.05, 0.12, 0.45)
    foot, top = np.array([0.15, 0, 0.1]), np.array([-0.35, 0, 4.6])
    mast = rod(foot, top, 0.025)
    sail = plate([(0.12, 0.35), (-0.33, 4.55), (-1.05, 3.4), (-1.95, 1.65), (-0.9, 0.5)], 0.01)
    window = plate([(-0.35, 1.9), (-0.15, 2.35), (-0.6, 2.6), (-0.85, 2.1)], 0.014)
    clew = np.array([-1.95, 0, 1.65])
    boom_start = foot + (top - foot) * (1.55 - foot[2]) / (top[2] - foot[2])
    s = np.linspace(0, 1, 10)[:, None]
    bulge = np.column_stack([np.zeros(10), 0.3 * np.sin(np.pi * s[:, 0]), np.zeros(10)])  # a wishbone's two arms
    booms = [tube(boom_start + (clew - boom_start) * s + side * bulge, 0.018, 6) for side in (-1, 1)]
    joints = {
        "head": (-0.67, 0.7, 1.5),
        "neck": (-0.67, 0.62, 1.36),
        "pelvis": (-0.67, 0.36, 0.9),
        "shoulder_l": (-0.84, 0.58, 1.32),
        "shoulder_r": (-0.5, 0.58, 1.32),
        "elbow_l": (-0.98, 0.44, 1.42),
        "elbow_r": (-0.38, 0.42, 1.38),
        "hand_l": (-1.0, 0.3, 1.6),
        "hand_r": (-0.33, 0.19, 1.57),
        "hip_l": (-0.8, 0.36, 0.88),
        "hip_r": (-0.56, 0.36, 0.88),
        "knee_l": (-0.95, 0.24, 0.5),
        "knee_r": (-0.42, 0.26, 0.5),
        "ankle_l": (-0.96, 0.08, 0.1),
        "ankle_r": (-0.36, 0.12, 0.1),
        "toe_l": (-0.95, -0.06, 0.09),
        "toe_r": (-0.31, -0.02, 0.09),
    }  # on the port side, facing the sail
    return (
        [(board, mat("board", "#f2f2f0", 0.3)), (mast, STEEL), (sail, mat("sail", "#e02878", 0.5)), (window, GLASS)]
        + [(b, BLACK) for b in booms]
        + person(joints, WETSUIT, mat("harness", "#2a64c8", 0.6))
    )


def seagull() -> Parts:
    white, grey, black = mat("gull_white", "#f4f4f2", 0.6), mat("gull_grey", "#9aa2aa", 0.6), BLACK
    parts: Parts = [
        (ball((0.2, 0.07, 0.075), count=(10, 12)), white),
        (ball(0.055, (0.2, 0, 0.04), count=(8, 10)), white),
        (cone(0.014, (0.245, 0, 0.035), (0.31, 0, 0.025), 6), mat("beak", "#f0c828", 0.4)),
    ]
    parts += [(ball(0.008, (0.235, s * 0.035, 0.055), count=(4, 6)), black) for s in (-1, 1)]
    parts.append((plate([(-0.15, -0.04), (-0.15, 0.04), (-0.3, 0.06), (-0.3, -0.06)], 0.01, FLAT), white))
    half = 0.006
    for s in (-1, 1):
        inner = [(0.07, 0.03, 0.02), (-0.1, 0.03, 0.02), (0.08, 0.3, 0.08), (-0.08, 0.3, 0.08)]
        outer = [(0.08, 0.3, 0.08), (-0.08, 0.3, 0.08), (0.0, 0.5, 0.06), (-0.1, 0.5, 0.06)]
        tip = [(0.0, 0.5, 0.06), (-0.1, 0.5, 0.06), (-0.13, 0.6, 0.03)]
        for points, material in ((inner, grey), (outer, grey), (tip, black)):
            points = np.array(points) * (1, s, 1)
            parts.append((hull_of(np.concatenate([points + (0, 0, half), points - (0, 0, half)])), material))
    parts += [
        (rod((-0.08, s * 0.03, -0.06), (-0.18, s * 0.03, -0.07), 0.008, 5), mat("legs", "#e0a080", 0.6))
        for s in (-1, 1)
    ]
    return parts
