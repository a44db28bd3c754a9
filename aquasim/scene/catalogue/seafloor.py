"""What lies on the bottom: an anchor, a crab pot, an oyster bed, a coral patch."""

from __future__ import annotations

import numpy as np
import trimesh.creation as tc

from aquasim.scene.catalogue.shapes import (
    ROPE,
    Parts,
    arc,
    at,
    ball,
    box,
    disc,
    frustum,
    hull_of,
    mat,
    moved,
    plate,
    rod,
    tube,
    turn,
)


def anchor() -> Parts:
    iron = mat("anchor_iron", "#2c2e30", 0.6, 0.7)
    parts: Parts = [
        (rod((0.05, 0, 0.05), (1.32, 0, 0.05), 0.05, 10), iron),
        (ball(0.075, (0, 0, 0.075)), iron),
        (
            moved(
                tc.torus(major_radius=0.11, minor_radius=0.025, major_sections=16, minor_sections=6),
                at((1.45, 0, 0.025)),
            ),
            iron,
        ),
    ]
    for side in (-1, 1):
        crown = arc((0.62, 0, 0.045), 0.62, 180, 180 - side * 65, 10)
        parts.append((tube(crown, 0.045, 8), iron))
        tangent = (crown[-1] - crown[-2]) / np.linalg.norm(crown[-1] - crown[-2])
        normal = np.array([-tangent[1], tangent[0], 0.0])
        end = crown[-1, :2]
        outline = [
            end + tangent[:2] * 0.2,
            end - tangent[:2] * 0.12 + normal[:2] * 0.14,
            end - tangent[:2] * 0.12 - normal[:2] * 0.14,
        ]
        parts.append((frustum(outline, outline, 0.0, 0.04), iron))
    parts += [(rod((0.55, 0.13, 0.035), (1.45, 0.13, 0.035), 0.035, 8), iron)]
    parts += [(ball(0.05, (x, 0.13, 0.05), count=(6, 8)), iron) for x in (0.55, 1.45)]
    rust = mat("chain_rust", "#6e4028", 0.8, 0.3)
    for k in range(8):
        link = tc.torus(major_radius=0.06, minor_radius=0.018, major_sections=12, minor_sections=6)
        link.apply_scale((1.5, 1.0, 1.0))
        x, y = 1.62 + 0.15 * k, 0.06 * np.sin(0.5 * k)
        if k % 2:
            link.apply_transform(turn(90, (1, 0, 0)))
            link.apply_translation((x, y, 0.078))
        else:
            link.apply_translation((x, y, 0.018))
        parts.append((link, rust))
    return parts


def crab_trap() -> Parts:
    wire, frame = mat("wire_mesh", "#2c6a3c", 0.6), mat("frame", "#303234", 0.6, 0.5)
    sx, sy, sz, step, t = 0.7, 0.7, 0.45, 0.1, 0.012
    bars = []
    for y in (-sy / 2, sy / 2):
        bars += [box((t, t, sz), (x, y, sz / 2)) for x in np.arange(-0.3, 0.31, step)]
        bars += [box((sx, t, t), (0, y, z)) for z in np.arange(0.1, sz - 0.01, step)]
    for x in (-sx / 2, sx / 2):
        bars += [box((t, t, sz), (x, y, sz / 2)) for y in np.arange(-0.3, 0.31, step)]
        bars += [box((t, sy, t), (x, 0, z)) for z in np.arange(0.1, sz - 0.01, step)]
    for z in (0.0 + t / 2, sz):
        bars += [box((t, sy, t), (x, 0, z)) for x in np.arange(-0.3, 0.31, step)]
        bars += [box((sx, t, t), (0, y, z)) for y in np.arange(-0.3, 0.31, step)]
    edges = [box((sx + 0.02, 0.025, 0.025), (0, y, z)) for y in (-sy / 2, sy / 2) for z in (0.0125, sz)]
    edges += [box((0.025, sy + 0.02, 0.025), (x, 0, z)) for x in (-sx / 2, sx / 2) for z in (0.0125, sz)]
    edges += [box((0.025, 0.025, sz), (x, y, sz / 2)) for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2)]
    bridle = [rod((x, y, sz), (0, 0, sz + 0.3), 0.008, 4) for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2)]
    ring = moved(
        tc.torus(major_radius=0.04, minor_radius=0.008, major_sections=10, minor_sections=4),
        turn(90, (1, 0, 0)),
        at((0, 0, sz + 0.33)),
    )
    bait = box((0.14, 0.14, 0.14), (0, 0, 0.09))
    return (
        [(b, wire) for b in bars]
        + [(e, frame) for e in edges]
        + [(b, ROPE) for b in bridle]
        + [(ring, frame), (bait, mat("bait_box", "#d8d8d0", 0.6))]
    )


def oyster_bed() -> Parts:
    rng = np.random.default_rng(5)
    angle = np.sort(rng.uniform(0, 2 * np.pi, 14))
    outline = np.column_stack([0.7 * np.cos(angle), 0.5 * np.sin(angle)]) * rng.uniform(0.85, 1.0, (14, 1))
    mound = frustum(outline, outline * 0.85, 0.0, 0.04)
    shells = [
        mat("shell_grey", "#8c8a80", 0.9),
        mat("shell_brown", "#80705a", 0.9),
        mat("shell_light", "#bab2a2", 0.85),
    ]
    parts: Parts = [(mound, mat("shell_hash", "#6a6252", 0.95))]
    clumps = rng.uniform(-1, 1, (7, 2)) * (0.45, 0.3)
    for k in range(48):  # oysters grow in clumps, leaning on each other
        x, y = clumps[k % 7] + rng.normal(0, 0.07, 2)
        length = rng.uniform(0.09, 0.15)
        oyster = ball((length / 2, length * 0.33, 0.02), count=(4, 8))
        oyster.apply_transform(turn(rng.uniform(-45, 45), (1, 0, 0)))
        oyster.apply_transform(turn(rng.uniform(0, 360), (0, 0, 1)))
        oyster.apply_translation((x, y, 0.05 + rng.uniform(0, 0.04)))
        parts.append((oyster, shells[k % 3]))
    return parts


def coral_reef() -> Parts:
    rng = np.random.default_rng(3)
    angle = rng.uniform(0, 2 * np.pi, 30)
    height = rng.uniform(0, 1, 30)
    radius = (1 - 0.55 * height) * rng.uniform(0.8, 1.0, 30)
    rock = hull_of(np.column_stack([1.2 * radius * np.cos(angle), 0.95 * radius * np.sin(angle), 0.35 * height]))
    parts: Parts = [(rock, mat("reef_rock", "#746a5a", 0.95))]
    brain = mat("brain_coral", "#c8b464", 0.8)
    parts += [(ball((0.32, 0.3, 0.24), (x, y, 0.28), count=(10, 14)), brain) for x, y in ((-0.55, 0.3), (0.5, -0.35))]
    staghorn = mat("staghorn", "#e07a3c", 0.7)
    for root in ((0.1, 0.35, 0.3), (-0.6, -0.35, 0.25)):
        branches = [(np.array(root, float), np.array([0.0, 0.0, 1.0]), 0.3, 0.05)]
        for depth in range(3):
            grown = []
            for start, direction, length, r in branches:
                end = start + direction * length
                parts.append((tube([start, end], [r, r * 0.7], 6), staghorn))
                for _ in range(3 if depth < 2 else 0):
                    bend = direction + rng.normal(0, 0.55, 3)
                    bend[2] = abs(bend[2]) + 0.3
                    grown.append((end, bend / np.linalg.norm(bend), length * 0.75, r * 0.7))
            branches = grown
    table = mat("table_coral", "#8a9a5a", 0.8)
    parts += [(disc(0.06, 0.3, 0.7, (0.7, 0.35), 8), table), (disc(0.45, 0.68, 0.73, (0.7, 0.35), 16), table)]
    around = np.linspace(0, 2 * np.pi, 14, endpoint=False)
    fan_plate = plate(
        np.column_stack([0.35 * np.cos(around), 0.62 + 0.3 * np.sin(around)]),
        0.02,
        at((-0.1, -0.45, 0)) @ turn(-55, (0, 0, 1)),
    )
    fan_plate.apply_translation((0, 0, -0.08))
    sea_fan = mat("sea_fan", "#9a3c9a", 0.8)
    parts += [(fan_plate, sea_fan), (rod((-0.1, -0.45, 0.1), (-0.1, -0.45, 0.3), 0.025, 6), sea_fan)]
    sponge = mat("tube_sponge", "#e8c830", 0.8)
    parts += [
        (disc(r, 0.25, 0.25 + h, (x, y), 10), sponge)
        for x, y, r, h in ((0.95, -0.2, 0.07, 0.45), (1.05, -0.05, 0.055, 0.32), (0.85, -0.02, 0.06, 0.38))
    ]
    return parts
