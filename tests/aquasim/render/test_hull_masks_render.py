"""A hull rig's frames on real renders, checked pixel by pixel against a ray cast written here in numpy: rays from
the written calibration (calib.yaml's K, radtan lens and T_cam_imu, groundtruth.csv's IMU pose) through the
triangles of the very surface Blender rendered."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import numpy as np
import pytest
import yaml

from aquasim.render.distortion import lens_render_setup
from aquasim.render.settings import RenderSettings
from aquasim.scene.spec import load_scene, sample_scene, with_overrides
from tests.analytic import boundary_band
from tests.aquasim.helpers import read_frame

pytestmark = pytest.mark.render

#: Short waves under a 3 m hull whose cameras hang 5 cm under its waterline, looking 25 deg up: with seed 1 the
#: camera is 7 cm under the water above it at frame 0 and 9 cm above the trough under it at frame 9 (the hull
#: follows the mean surface under its length, which waves shorter than it leave level).
SEED, FRAMES, UNDER, ABOVE = 1, 10, 0, 9
SETTINGS = RenderSettings(width=64, height=36, samples=4, denoise=False, water_mesh="grid")
IOR = 1.333
HALF_PIXEL_SHIFTS = ((0.0, 0.0), (0.5, 0.0), (-0.5, 0.0), (0.0, 0.5), (0.0, -0.5))


def hull_sequence():
    spec = with_overrides(
        load_scene("hull_gopro"),
        {
            "water": {"size_m": 20.0, "grid_step_m": 0.25},
            "waves": {"height_m": 0.4, "spatial_size_m": 8, "choppiness": 1.0, "alignment": 0.0},
            "shore": {"kind": "none"},
            "rig": {
                "hull_depth_m": 0.05,
                "hull_pitch_deg": -25.0,
                "hull_length_m": 3.0,
                "hull_beam_m": 1.5,
                "speed_m_s": 0.5,
                "fov_deg": 88.0,
                "k1": -0.15,
                "k2": 0.04,
                "baseline_m": 0.12,
            },
        },
    )
    return sample_scene(replace(spec, objects=()), SEED, FRAMES, SETTINGS.width, SETTINGS.height)


def surface_triangles(desc, frames) -> list[np.ndarray]:
    """(k, 3, 3) world triangles of the rendered water's top (its interface faces) at each dataset frame, as
    Cycles triangulates them, from the scene build_scene makes for the sequence."""
    import bpy

    from aquasim.render.blender import build_scene
    from aquasim.render.blender.build import blender_frame

    pinhole, settings, _ = lens_render_setup(desc, SETTINGS)
    built = build_scene(pinhole, settings)
    water = bpy.data.objects["water"]
    out = []
    for frame in frames:
        built.scene.frame_set(blender_frame(frame))
        evaluated = water.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mesh = evaluated.to_mesh()
        mesh.calc_loop_triangles()
        co = np.empty(len(mesh.vertices) * 3)
        mesh.vertices.foreach_get("co", co)
        corners = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int64)
        mesh.loop_triangles.foreach_get("vertices", corners)
        material = np.empty(len(mesh.loop_triangles), dtype=np.int64)
        mesh.loop_triangles.foreach_get("material_index", material)
        evaluated.to_mesh_clear()
        out.append(co.reshape(-1, 3)[corners.reshape(-1, 3)[material == 0]])
    return out


def written_camera(root, entry, frame: int, camera: str = "cam0"):
    """A camera's K, lens and T_world_cam at a frame, from calib.yaml and groundtruth.csv only."""
    calib = yaml.safe_load((root / entry["files"]["calib"]).read_text())[camera]
    fu, fv, cu, cv = calib["intrinsics"]
    stamp = entry["frames"][frame]["timestamp_ns"]
    with open(root / entry["files"]["groundtruth"], newline="") as f:
        row = next(r for r in csv.reader(f) if not r[0].startswith("#") and int(r[0]) == stamp)
    p, (w, x, y, z) = np.array(row[1:4], float), np.array(row[4:8], float)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    T_world_imu = np.eye(4)
    T_world_imu[:3, :3], T_world_imu[:3, 3] = R, p
    return (fu, fv, cu, cv), calib["distortion_coeffs"], T_world_imu @ np.linalg.inv(np.array(calib["T_cam_imu"]))


def pixel_rays(intrinsics, lens, T_world_cam, width: int, height: int, shift=(0.0, 0.0)):
    """Origin and (H*W, 3) world directions through every distorted pixel's centre (moved by shift, in pixels):
    the radial lens inverted by Newton's method (this lens has no tangential terms)."""
    fu, fv, cu, cv = intrinsics
    k1, k2, p1, p2 = lens
    assert p1 == p2 == 0.0
    v, u = np.mgrid[0:height, 0:width].astype(float)
    xd, yd = ((u + shift[0] - cu) / fu).ravel(), ((v + shift[1] - cv) / fv).ravel()
    rd = np.hypot(xd, yd)
    r = rd.copy()
    for _ in range(50):
        r -= (r * (1 + k1 * r**2 + k2 * r**4) - rd) / (1 + 3 * k1 * r**2 + 5 * k2 * r**4)
    scale = np.where(rd > 0, r / np.maximum(rd, 1e-300), 1.0)
    directions = np.stack([xd * scale, yd * scale, np.ones_like(xd)], axis=1) @ T_world_cam[:3, :3].T
    return T_world_cam[:3, 3], directions / np.linalg.norm(directions, axis=1, keepdims=True)


def first_surface_hit(origin, directions, triangles):
    """Per ray: whether it meets a triangle at all (beyond the camera's 1 cm clip), and the cosine between it and
    the normal of the first one it meets (Moller-Trumbore)."""
    a, e1, e2 = triangles[:, 0], triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    s = origin - a
    hit_t = np.full(len(directions), np.inf)
    cosine = np.zeros(len(directions))
    normals = np.cross(e1, e2)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    for start in range(0, len(directions), 64):
        d = directions[start : start + 64, None, :]
        p = np.cross(d, e2)
        det = np.sum(p * e1, axis=-1)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        bu = np.sum(p * s, axis=-1) * inv
        q = np.cross(s, e1)
        bv = np.sum(q * d, axis=-1) * inv
        t = np.sum(q * e2, axis=-1) * inv
        valid = ok & (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t > 0.01)
        t = np.where(valid, t, np.inf)
        nearest = np.argmin(t, axis=1)
        rows = np.arange(len(nearest))
        hit_t[start : start + 64] = t[rows, nearest]
        cosine[start : start + 64] = np.abs(np.sum(normals[nearest] * directions[start : start + 64], axis=1))
    return np.isfinite(hit_t), cosine


@pytest.fixture(scope="module")
def hull_frames(render_shared):
    """The two frames rendered through the pipeline, each with its independent truth."""
    desc = hull_sequence()
    for frame in (UNDER, ABOVE):
        entry, root = render_shared(desc, SETTINGS, frames=range(frame, frame + 1))
    out = {}
    for frame, triangles in zip((UNDER, ABOVE), surface_triangles(desc, (UNDER, ABOVE))):
        camera = written_camera(root, entry, frame)
        casts = [
            first_surface_hit(*pixel_rays(*camera, SETTINGS.width, SETTINGS.height, shift), triangles)
            for shift in HALF_PIXEL_SHIFTS
        ]
        hits, cosine = (part.reshape(SETTINGS.height, SETTINGS.width) for part in casts[0])
        # Away from edges: where the label stays the same within half a pixel, as it must for a render that
        # takes each pixel's ids from the nearest pixel of its pinhole render.
        clear = np.all([cast[0].reshape(hits.shape) == hits for cast in casts], axis=0)
        origin, directions = pixel_rays(*camera, SETTINGS.width, SETTINGS.height)
        straight_up, _ = first_surface_hit(origin, np.array([[0.0, 0.0, 1.0]]), triangles)
        out[frame] = {
            "frame": read_frame(root, entry["id"], frame),
            "hits": hits,
            "cosine": cosine,
            "keep": clear & ~boundary_band(hits.astype(int)),
            "directions": directions,
            "under_water": bool(straight_up[0]),  # the surface is above the camera
            "triangles": triangles,
            "centres": [written_camera(root, entry, frame, cam)[2][:3, 3] for cam in ("cam0", "cam1")],
        }
    out["hull"] = json.loads((root / entry["files"]["scene"]).read_text())["trajectory"]
    out["times"] = [entry["frames"][frame]["timestamp_ns"] / 1e9 for frame in range(FRAMES)]
    return out


def test_the_written_lens_is_a_barrel_wider_than_its_pinhole(hull_frames):
    directions = hull_frames[UNDER]["directions"]
    left, right = directions.reshape(SETTINGS.height, SETTINGS.width, 3)[SETTINGS.height // 2, [0, -1]]
    pinhole = 2 * np.degrees(np.arctan((SETTINGS.width - 1) / 2 / (SETTINGS.width / 2 / np.tan(np.radians(44)))))
    assert np.degrees(np.arccos(left @ right)) > pinhole + 5  # the barrel widens the 88 deg pinhole


def test_under_the_surface_every_ray_that_meets_it_is_virtual_through_total_internal_reflection(hull_frames):
    frame, hits, cosine, keep = (hull_frames[UNDER][k] for k in ("frame", "hits", "cosine", "keep"))
    assert hull_frames[UNDER]["under_water"] and keep.mean() > 0.9
    assert hits.mean() > 0.3 and (~hits).mean() > 0.05  # the surface above and the water below both in view
    np.testing.assert_array_equal((frame["mask"] == 255)[keep], hits[keep])
    # Outside Snell's window (incidence beyond the critical angle) the underside mirrors the dim water below;
    # inside it the sky shines through: the render shows total internal reflection, and both stay virtual.
    sine = np.sqrt(1 - cosine**2)
    mirrored, window = hits & keep & (sine > 1 / IOR + 0.05), hits & keep & (sine < 1 / IOR - 0.05)
    assert mirrored.sum() > 50 and window.sum() > 20
    luminance = frame["rgb"].astype(float).mean(axis=-1)
    assert luminance[window].mean() > 1.5 * luminance[mirrored].mean()
    assert np.all(frame["mask"][mirrored] == 255)


def test_when_the_camera_clears_a_trough_the_waterline_crosses_the_view_and_the_air_above_is_real(hull_frames):
    frame, hits, keep, directions = (hull_frames[ABOVE][k] for k in ("frame", "hits", "keep", "directions"))
    assert not hull_frames[ABOVE]["under_water"] and keep.mean() > 0.9
    np.testing.assert_array_equal((frame["mask"] == 255)[keep], hits[keep])
    up = directions[:, 2].reshape(hits.shape) > 0
    # Water below the waterline, seen from the air (virtual), and the air above it seen directly (real).
    assert (hits & keep).sum() > 50 and (~hits & keep & up).sum() > 50
    assert np.all(frame["labels"][~hits & keep] == 0)


def heights_under(points_xy: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The rendered surface's height straight under each point, by a vertical ray cast onto its triangles."""
    heights = []
    for x, y in points_xy:
        a, e1, e2 = triangles[:, 0], triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
        # Barycentric coordinates of (x, y) in each triangle's footprint.
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        ok = np.abs(det) > 1e-12
        dx, dy = x - a[:, 0], y - a[:, 1]
        u = np.where(ok, (dx * e2[:, 1] - dy * e2[:, 0]) / np.where(ok, det, 1), -1)
        v = np.where(ok, (e1[:, 0] * dy - e1[:, 1] * dx) / np.where(ok, det, 1), -1)
        inside = (u >= 0) & (v >= 0) & (u + v <= 1)
        heights.append((a[:, 2] + u * e1[:, 2] + v * e2[:, 2])[inside].max())
    return np.array(heights)


@pytest.mark.parametrize("frame", [UNDER, ABOVE])
def test_the_hull_hangs_the_cameras_at_the_drawn_depth_under_the_rendered_mean_surface(hull_frames, frame):
    hull, seen = hull_frames["hull"], hull_frames[frame]
    heading, t = hull["heading_rad"], hull_frames["times"][frame]
    along, across = np.array([math.cos(heading), math.sin(heading)]), np.array([-math.sin(heading), math.cos(heading)])
    centre = np.array(hull["origin"]) + hull["speed_m_s"] * t * along  # the hull drifts along its heading
    # A denser lattice of its own (every 5 cm) over the hull's waterplane: the mean surface over its area.
    u, v = np.meshgrid(
        *(np.linspace(-0.5, 0.5, 1 + math.ceil(hull[k] / 0.05)) * hull[k] for k in ("length_m", "beam_m"))
    )
    points = centre + u.reshape(-1, 1) * along + v.reshape(-1, 1) * across
    design = np.column_stack([np.ones(len(points)), points - centre])
    plane, *_ = np.linalg.lstsq(design, heights_under(points, seen["triangles"]), rcond=None)
    midpoint = (seen["centres"][0] + seen["centres"][1]) / 2
    depth = plane[0] + plane[1:] @ (midpoint[:2] - centre) - midpoint[2]
    assert depth == pytest.approx(hull["depth_m"], abs=0.003)  # 0.05 m drawn; measured within 0.3 mm
