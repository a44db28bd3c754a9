"""Submerged structure seen from below: piles, a mooring, boulders, kelp and fish, fitted to the floor's depth,
where they should be in the labels, and mirrored by the surface's underside (total internal reflection)."""

from __future__ import annotations

import numpy as np
import pytest

from aquasim.contract.files import read_png
from aquasim.scene.description import INTERFACE_ID, Floor, SceneDescription, Water
from aquasim.scene.objects import make_object
from aquasim.scene.spec import load_scene, sample_scene
from aquasim.scene.submerged import fitted_to_depth
from tests.aquasim.helpers import intrinsics, read_frame, still

WATER = Water(size_m=40.0, bottom_m=-8.0, grid_step_m=1.0)
DEPTH_M = 5.0


def placed(category, instance_id, xyz, medium, floor_depth=DEPTH_M):
    pose = np.eye(4)
    pose[:3, 3] = xyz
    return fitted_to_depth(
        make_object(category, instance_id, medium, pose[None], np.random.default_rng(0)), floor_depth
    )


def lowest_z(obj) -> float:
    return float(np.min(obj.vertices[:, 2] + obj.poses[0][2, 3]))


@pytest.mark.parametrize("floor_depth", [1.5, 6.0, 14.0])
def test_a_mooring_reaches_the_floor_and_a_pile_goes_into_it(floor_depth):
    for medium in ("above", "floor", "below"):  # its waterline stays at the surface whatever the medium
        mooring = placed("mooring", 2, (0.0, 0.0, -floor_depth), medium, floor_depth)
        assert mooring.poses[0][2, 3] == 0.0
        assert lowest_z(mooring) == pytest.approx(-floor_depth, abs=1e-9)
        assert np.max(mooring.vertices[:, 2]) > 0.3  # the buoy, unstretched, floats at the surface
    pile = placed("pile", 3, (0.0, 0.0, 0.0), "above", floor_depth)
    assert lowest_z(pile) <= -floor_depth - 0.5
    rock = placed("boulders", 4, (0.0, 0.0, -floor_depth), "floor", floor_depth)
    assert lowest_z(rock) == pytest.approx(-floor_depth, abs=1e-3)  # everything else: as its medium puts it


def test_a_scene_file_places_the_mooring_on_its_floor(tmp_path):
    (tmp_path / "moor.toml").write_text(
        'name = "moor"\n[water]\nfloor_depth_m = 7.5\n[rig]\ncamera = "below"\n'
        '[[objects]]\ncategory = "mooring"\nmedium = "floor"\ncount = 2\n'
    )
    desc = sample_scene(load_scene("moor", tmp_path), 4, 1, 32, 18)
    moorings = [o for o in desc.objects if o.category == "mooring"]
    assert len(moorings) == 2
    assert all(lowest_z(o) == pytest.approx(-7.5, abs=1e-9) for o in moorings)


def _scene(name, eye, target, objects):
    intr = intrinsics()
    poses = still(eye, target)
    floor = Floor(depth_m=DEPTH_M)
    return intr, poses, SceneDescription(name, 3, 30.0, intr, poses, water=WATER, floor=floor, objects=tuple(objects))


def _column_of(intr, T_world_cam, xyz) -> float:
    p = np.linalg.inv(T_world_cam) @ np.array([*xyz, 1.0])
    return float(intr.K[0, 0] * p[0] / p[2] + intr.K[0, 2])


@pytest.mark.render
def test_each_structure_shows_its_id_where_it_stands(render_scene):
    objects = [
        placed("pile", 2, (-2.5, 7.0, 0.0), "above"),
        placed("mooring", 3, (1.0, 6.0, 0.0), "above"),
        placed("boulders", 4, (3.2, 8.0, -DEPTH_M), "floor"),
        placed("kelp", 5, (-0.6, 5.0, -DEPTH_M), "floor"),
        placed("fish_school", 6, (0.8, 8.5, -2.2), "below"),
    ]
    intr, poses, desc = _scene("structure", (0.0, 0.0, -2.5), (0.0, 6.0, -2.9), objects)
    _, root = render_scene(desc, virtual_labels=False)
    frame = read_frame(root, "structure/seq_0000")
    labels = frame["labels"]
    for obj in objects:
        seen = labels == obj.instance_id
        assert seen.sum() >= 15, obj.category
        assert np.all(frame["mask"][seen] == 0)  # seen directly under water: real
    for obj in objects[:2]:  # the pile and the mooring line stand where their axes project
        columns = np.flatnonzero((labels == obj.instance_id).any(axis=0))
        expected = _column_of(intr, poses[0, 0], obj.poses[0][:3, 3] + (0, 0, -2.5))
        assert columns.min() - 2 <= expected <= columns.max() + 2, obj.category
    mooring_rows = np.flatnonzero((labels == 3).any(axis=1))
    foot = np.linalg.inv(poses[0, 0]) @ np.array([1.0, 6.0, -DEPTH_M + 0.1, 1.0])
    foot_row = intr.K[1, 1] * foot[1] / foot[2] + intr.K[1, 2]
    assert abs(mooring_rows.max() - foot_row) <= 3  # its sinker sits on the floor


@pytest.mark.render
def test_the_underside_mirrors_a_pile_by_total_internal_reflection(render_scene):
    # 1.2 m deep, looking 8 deg up: the surface beyond about 1.6 m ahead lies outside Snell's window (48.6 deg).
    pile = placed("pile", 2, (0.0, 9.0, 0.0), "above")
    intr, poses, desc = _scene("tir_pile", (0.0, 0.0, -1.2), (0.0, 6.0, -1.2 + 6.0 * np.tan(np.radians(8))), [pile])
    entry, root = render_scene(desc, virtual_labels=True)
    files = entry["frames"][0]["cam0"]
    virtual = read_png(root / files["virtual_labels"])
    labels, mask = read_png(root / files["labels"]), read_png(root / files["mask"])
    mirrored = (virtual == 2) & (labels == INTERFACE_ID)
    assert mirrored.sum() >= 10  # the underside shows the pile's image
    assert np.all(mask[mirrored] == 255)  # and those pixels are virtual, not the pile
    direct_rows = np.flatnonzero((labels == 2).any(axis=1))
    assert np.flatnonzero(mirrored.any(axis=1)).max() < direct_rows.min()  # above the pile itself in the image


@pytest.mark.render
def test_a_hull_bottom_seen_from_below_is_real(render_scene):
    # A rowboat 4 m ahead, seen from 1.5 m deep looking 25 deg up: its hull under the waterline is seen directly
    # (real); what stands above the water shows only through the surface, on the interface's pixels.
    boat = placed("rowboat", 2, (0.0, 4.0, 0.0), "floating")
    intr, poses, desc = _scene("hull", (0.0, 0.0, -1.5), (0.0, 4.0, -1.5 + 4.0 * np.tan(np.radians(25))), [boat])
    _, root = render_scene(desc)
    frame = read_frame(root, "hull/seq_0000")
    hull = frame["labels"] == 2
    assert hull.sum() >= 40
    assert np.all(frame["mask"][hull] == 0)
    # Every hull pixel's ray meets the boat below the waterline (its planar depth puts the hit under z = 0).
    rows, columns = np.nonzero(hull)
    rays = np.linalg.inv(intr.K) @ np.stack([columns, rows, np.ones_like(rows)]).astype(float)
    points = poses[0, 0][:3, :3] @ (rays * frame["depth"][hull]) + poses[0, 0][:3, 3:4]
    assert np.all(points[2] < 0.02)
