"""Buoys, rings and balls: the small round things that float."""

from __future__ import annotations

import numpy as np
import trimesh.creation as tc

from aquasim.scene.catalogue.shapes import ROPE, WHITE, Parts, at, ball, disc, mat, moved, revolve, rod


def beach_ball() -> Parts:
    sphere = ball(0.25, (0, 0, 0.21), count=(14, 18))
    centres = sphere.triangles_center - (0, 0, 0.21)
    gore = (np.floor((np.arctan2(centres[:, 1], centres[:, 0]) + np.pi) / (np.pi / 3)).astype(int)) % 6
    gore[np.abs(centres[:, 2]) > 0.22] = 6
    colours = [
        mat("red", "#e0281e", 0.25),
        mat("white", "#f4f4f0", 0.25),
        mat("blue", "#1e5ae0", 0.25),
        mat("yellow", "#f4d21e", 0.25),
        WHITE,
        mat("green", "#1eaa46", 0.25),
        WHITE,
    ]
    return [(sphere.submesh([np.flatnonzero(gore == k)], append=True), colours[k]) for k in range(7)]


def buoy() -> Parts:
    red = mat("buoy_red", "#c81e14", 0.45)
    float_ = revolve([(0, -0.5), (0.3, -0.5), (0.45, -0.35), (0.45, 0.3), (0.34, 0.45), (0, 0.45)], 20)
    reflector = revolve([(0, -0.05), (0.455, -0.05), (0.455, 0.08), (0, 0.08)], 20)
    legs = [
        rod((0.3 * np.cos(a), 0.3 * np.sin(a), 0.4), (0.12 * np.cos(a), 0.12 * np.sin(a), 1.35), 0.03, 6)
        for a in np.radians([90, 210, 330])
    ]
    can = disc(0.17, 1.3, 1.6, sections=14)
    lamp = disc(0.06, 1.6, 1.75, sections=10)
    return [
        (float_, red),
        (reflector, mat("reflector", "#f0f0f0", 0.2)),
        (can, red),
        (lamp, mat("lamp", "#f2e6a0", 0.1)),
    ] + [(leg, red) for leg in legs]


def lifebuoy() -> Parts:
    ring = tc.torus(major_radius=0.36, minor_radius=0.09, major_sections=32, minor_sections=10)
    ring.apply_translation((0, 0, 0.02))
    centres = ring.triangles_center
    segment = (np.floor((np.arctan2(centres[:, 1], centres[:, 0]) + np.pi) / (np.pi / 4)).astype(int)) % 8
    red, white = mat("lifebuoy_red", "#e03c14", 0.45), mat("lifebuoy_white", "#f2f2ee", 0.45)
    parts = [(ring.submesh([np.flatnonzero(segment % 2 == k)], append=True), (red, white)[k]) for k in (0, 1)]
    rope = moved(
        tc.torus(major_radius=0.455, minor_radius=0.011, major_sections=40, minor_sections=5), at((0, 0, 0.02))
    )
    for angle in np.radians([45, 135, 225, 315]):
        centre = np.array([0.36 * np.cos(angle), 0.36 * np.sin(angle), 0.02])
        half_span = np.array([-np.sin(angle), np.cos(angle), 0.0]) * 0.025
        parts.append((rod(centre - half_span, centre + half_span, 0.098, 10), ROPE))
    return parts + [(rope, ROPE)]
