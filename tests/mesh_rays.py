"""Rays against triangle meshes (Moller-Trumbore, numpy only): the truth for tests of objects that are not
spheres, boxes or planes."""

from __future__ import annotations

import numpy as np


def hit_mesh(
    origins: np.ndarray, directions: np.ndarray, vertices: np.ndarray, faces: np.ndarray, chunk: int = 128
) -> np.ndarray:
    """Ray parameter t of the nearest hit (origin + t * direction, t > 0) per ray, NaN where the ray misses."""
    origins, directions = origins.reshape(-1, 3), directions.reshape(-1, 3)
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    e1, e2 = b - a, c - a
    best = np.full(len(origins), np.nan)
    for start in range(0, len(origins), chunk):
        o, d = origins[start : start + chunk, None, :], directions[start : start + chunk, None, :]
        p = np.cross(d, e2[None])
        det = np.einsum("rfk,fk->rf", p, e1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            s = o - a[None]
            u = np.einsum("rfk,rfk->rf", s, p) * inv
            q = np.cross(s, e1[None])
            v = np.einsum("rfk,rfk->rf", d, q) * inv
            t = np.einsum("fk,rfk->rf", e2, q) * inv
            ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
        t = np.where(ok, t, np.inf).min(axis=1)
        best[start : start + chunk] = np.where(np.isfinite(t), t, np.nan)
    return best
