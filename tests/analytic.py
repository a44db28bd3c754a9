"""An independent ray caster for the analytic mask tests: planes, spheres and axis-aligned boxes.

It computes, per pixel centre, the id of the first surface hit using only the
camera's K and pose: the truth the Blender labels are checked against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aquasim.scene.camera import pixel_rays


@dataclass(frozen=True)
class Sphere:
    centre: tuple[float, float, float]
    radius: float
    label: int


@dataclass(frozen=True)
class Box:
    centre: tuple[float, float, float]
    size: tuple[float, float, float]
    label: int


@dataclass(frozen=True)
class HorizontalRect:
    """A horizontal rectangle at height z, |x|,|y| <= half_size (the calm interface, or the floor)."""

    z: float
    half_size: float
    label: int


def _hit_sphere(origin, d, s: Sphere):
    oc = origin - np.asarray(s.centre)
    a = np.einsum("...i,...i", d, d)
    b = 2 * np.einsum("...i,...i", d, oc)
    c = np.einsum("...i,...i", oc, oc) - s.radius**2
    disc = b * b - 4 * a * c
    sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
    t0, t1 = (-b - sq) / (2 * a), (-b + sq) / (2 * a)
    t = np.where(t0 > 1e-9, t0, np.where(t1 > 1e-9, t1, np.nan))
    return t


def _hit_box(origin, d, b: Box):
    lo = np.asarray(b.centre) - np.asarray(b.size) / 2
    hi = np.asarray(b.centre) + np.asarray(b.size) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t_a = (lo - origin) / d
        t_b = (hi - origin) / d
    t_near = np.nanmax(np.minimum(t_a, t_b), axis=-1)
    t_far = np.nanmin(np.maximum(t_a, t_b), axis=-1)
    ok = (t_far >= t_near) & (t_far > 1e-9)
    return np.where(ok, np.where(t_near > 1e-9, t_near, t_far), np.nan)


def _hit_rect(origin, d, r: HorizontalRect):
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (r.z - origin[..., 2]) / d[..., 2]
    p = origin + t[..., None] * d
    inside = (np.abs(p[..., 0]) <= r.half_size) & (np.abs(p[..., 1]) <= r.half_size) & (t > 1e-9)
    return np.where(inside, t, np.nan)


def first_hit_labels(K, T_world_cam, width, height, surfaces) -> tuple[np.ndarray, np.ndarray]:
    """(labels, planar depth) of the first hit at each pixel centre; label 0 and inf where nothing is hit."""
    origin, d = pixel_rays(K, T_world_cam, width, height)
    return _first_hit(origin, d, surfaces)  # d has camera z = 1, so t is the planar depth


def _first_hit(origin, d, surfaces):
    best_t = np.full(d.shape[:-1], np.inf)
    labels = np.zeros(d.shape[:-1], dtype=np.int64)
    for s in surfaces:
        hit = {Sphere: _hit_sphere, Box: _hit_box, HorizontalRect: _hit_rect}[type(s)]
        t = hit(origin, d, s)
        closer = np.isfinite(t) & (t < best_t)
        best_t[closer] = t[closer]
        labels[closer] = s.label
    return labels, best_t


def fresnel_reflectance(cos_i: np.ndarray, n1: float | np.ndarray, n2: float | np.ndarray) -> np.ndarray:
    """Unpolarised Fresnel reflectance of a smooth dielectric interface (1 under total internal reflection)."""
    sin_t = n1 / n2 * np.sqrt(np.clip(1 - cos_i**2, 0, 1))
    cos_t = np.sqrt(np.clip(1 - sin_t**2, 0, 1))
    rs = ((n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t)) ** 2
    rp = ((n1 * cos_t - n2 * cos_i) / (n1 * cos_t + n2 * cos_i)) ** 2
    return np.where(sin_t >= 1, 1.0, (rs + rp) / 2)


def virtual_source_labels(
    K, T_world_cam, width, height, interface: HorizontalRect, surfaces, ior: float = 1.333
) -> np.ndarray:
    """At pixels whose ray first meets the calm interface, the label that the reflected ray (where Fresnel
    reflectance exceeds 1/2) or else the refracted ray reaches next; 0 elsewhere and where nothing is hit."""
    origin, d = pixel_rays(K, T_world_cam, width, height)
    labels, t_obj = _first_hit(origin, d, surfaces)
    t_plane = _hit_rect(origin, d, interface)
    virtual = np.isfinite(t_plane) & (t_plane < t_obj)
    point = origin + t_plane[..., None] * d
    di = d / np.linalg.norm(d, axis=-1, keepdims=True)
    from_below = di[..., 2] > 0
    n1, n2 = np.where(from_below, ior, 1.0), np.where(from_below, 1.0, ior)
    cos_i = np.abs(di[..., 2])
    reflect = fresnel_reflectance(cos_i, n1, n2) > 0.5
    eta = n1 / n2
    cos_t = np.sqrt(np.clip(1 - eta**2 * (1 - cos_i**2), 0, 1))
    towards_incident = np.zeros_like(di)
    towards_incident[..., 2] = np.where(from_below, -1.0, 1.0)
    refracted = eta[..., None] * di + (eta * cos_i - cos_t)[..., None] * towards_incident
    reflected = di * np.array([1.0, 1.0, -1.0])
    secondary = np.where(reflect[..., None], reflected, refracted)
    start = np.where(virtual[..., None], point + 1e-6 * secondary, origin)
    seen, _ = _first_hit(start, secondary, surfaces)
    return np.where(virtual, seen, 0)


def boundary_band(labels: np.ndarray, width: int = 1) -> np.ndarray:
    """Pixels within `width` pixels of a label change (where pixel-filter jitter may move a label)."""
    band = np.zeros(labels.shape, bool)
    for axis in (0, 1):
        diff = np.diff(labels, axis=axis) != 0
        pad = [(0, 0), (0, 0)]
        pad[axis] = (1, 0)
        band |= np.pad(diff, pad)
        pad[axis] = (0, 1)
        band |= np.pad(diff, pad)
    for _ in range(width - 1):
        grown = band.copy()
        grown[1:] |= band[:-1]
        grown[:-1] |= band[1:]
        grown[:, 1:] |= band[:, :-1]
        grown[:, :-1] |= band[:, 1:]
        band = grown
    return band
