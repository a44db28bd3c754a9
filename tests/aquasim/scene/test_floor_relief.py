"""Floor kinds: real relief geometry that the depth pass follows, seagrass blades, and the scene file's choice."""

from __future__ import annotations

import numpy as np
import pytest

from aquasim.errors import AquaSimError
from aquasim.scene.camera import pixel_rays
from aquasim.scene.description import SceneDescription, Water
from aquasim.scene.seabed import RELIEFS, detail_region, floor_height, floor_of
from aquasim.scene.spec import load_scene, sample_scene
from tests.aquasim.helpers import intrinsics, read_frame, still

WATER = Water(size_m=30.0, bottom_m=-6.0, grid_step_m=1.0)
EYE, TARGET = (0.0, 0.0, -1.0), (0.0, 0.8, -4.0)  # 3 m over the floor, 15 deg off straight down


def marched_depth(floor, K, poses, width, height, step=0.01, far=20.0) -> np.ndarray:
    """Planar depth of the first crossing of each of cam0's pixel rays with the analytic height field (march, then
    bisect); its short components lie about the rig's positions, as the renderer puts them."""
    origin, d = pixel_rays(K, poses[0, 0], width, height)
    detail = detail_region(poses[:, :, :2, 3].reshape(-1, 2))

    def above(t):
        p = origin + t[..., None] * d
        return p[..., 2] - floor_height(floor, p[..., 0], p[..., 1], detail)

    low = np.zeros(d.shape[:-1])
    high = np.full(d.shape[:-1], np.inf)
    for t in np.arange(step, far, step):
        crossed = np.isinf(high) & (above(np.full_like(low, t)) < 0)
        high[crossed] = t
        low[np.isinf(high)] = t
    for _ in range(20):
        mid = np.where(np.isfinite(high), (low + high) / 2, low)
        below = above(mid) < 0
        high, low = np.where(below, mid, high), np.where(below, low, mid)
    return np.where(np.isfinite(high), (low + high) / 2, np.inf)


def depth_steps(depth: np.ndarray, kink_m: float = 0.05) -> np.ndarray:
    """Pixels next to a kink or a step of depth (second difference over kink_m): where a crest hides what lies
    behind it, a pixel's footprint spans two surfaces."""
    padded = np.pad(depth, 1, mode="edge")
    across = np.abs(padded[1:-1, :-2] + padded[1:-1, 2:] - 2 * depth)
    down = np.abs(padded[:-2, 1:-1] + padded[2:, 1:-1] - 2 * depth)
    kinked = np.pad((across > kink_m) | (down > kink_m), 1)
    return kinked[1:-1, 1:-1] | kinked[:-2, 1:-1] | kinked[2:, 1:-1] | kinked[1:-1, :-2] | kinked[1:-1, 2:]


@pytest.mark.render
@pytest.mark.parametrize("kind", ["rock", "sand"])
def test_depth_follows_the_relief(render_scene, kind):
    intr = intrinsics()
    poses = still(EYE, TARGET)
    floor = floor_of(kind, 4.0, seed=5)
    desc = SceneDescription(kind, 1, 30.0, intr, poses, water=WATER, floor=floor)
    _, root = render_scene(desc)
    frame = read_frame(root, f"{kind}/seq_0000")
    truth = marched_depth(floor, intr.K, poses, intr.width, intr.height)
    flat = marched_depth(floor_of("flat", 4.0, 0), intr.K, poses, intr.width, intr.height)
    smooth = ~depth_steps(truth)
    assert np.all(np.isfinite(truth)) and smooth.mean() > 0.4
    close = np.abs(frame["depth"] - truth) <= 0.01 + 0.01 * truth
    assert np.all(close[smooth])
    assert np.mean(np.abs(frame["depth"] - flat) > 0.01 + 0.01 * flat) > 0.3  # a flat floor would fail this test
    assert np.all(frame["labels"] == 0) and np.all(frame["mask"] == 0)  # the floor stays scenery: real


@pytest.mark.render
def test_seagrass_blades_stand_on_the_floor(render_scene):
    intr = intrinsics()
    poses = still((0.0, 0.0, -3.2), (0.0, 3.0, -4.0))  # low over the meadow, looking along it
    floor = floor_of("seagrass", 4.0, seed=2)
    desc = SceneDescription("grass", 1, 30.0, intr, poses, water=WATER, floor=floor)
    _, root = render_scene(desc)
    frame = read_frame(root, "grass/seq_0000")
    bare = marched_depth(floor, intr.K, poses, intr.width, intr.height)
    seen = np.isfinite(bare)
    in_front = frame["depth"][seen] < bare[seen] - 0.05  # blades hide the floor behind them
    assert 0.05 < in_front.mean() < 0.9
    smooth = seen & ~depth_steps(np.where(seen, bare, 100.0))
    assert np.all(frame["depth"][smooth] <= 1.01 * bare[smooth] + 0.01)  # and nothing lies below the floor
    assert np.all(frame["labels"] == 0) and np.all(frame["mask"] == 0)


def _scene_file(tmp_path, water_lines: str):
    (tmp_path / "bed.toml").write_text(f'name = "bed"\n[water]\nfloor_depth_m = 5.0\n{water_lines}\n')
    return load_scene("bed", tmp_path)


def test_scene_file_chooses_the_floor_kind(tmp_path):
    default = sample_scene(_scene_file(tmp_path, ""), 3, 1, 32, 18)
    assert default.floor.kind == "flat"
    sand = sample_scene(_scene_file(tmp_path, 'floor = "sand"'), 3, 1, 32, 18)
    assert (sand.floor.kind, sand.floor.seed, sand.floor.depth_m) == ("sand", 3, 5.0)
    assert sand.floor.colour == RELIEFS["sand"].colour
    # The relief is drawn from no stream of the scene: everything else is sampled as for the flat floor.
    np.testing.assert_array_equal(default.cam_poses, sand.cam_poses)
    drawn = [sample_scene(_scene_file(tmp_path, 'floor = ["rock", "mud"]'), s, 1, 32, 18).floor.kind for s in range(8)]
    assert set(drawn) == {"rock", "mud"}


def test_unknown_floor_kind_is_one_line_naming_the_key(tmp_path):
    with pytest.raises(AquaSimError) as error:
        _scene_file(tmp_path, 'floor = "gravel"')
    message = str(error.value)
    assert "water.floor" in message and "sand" in message and "seagrass" in message and "\n" not in message


def test_objects_on_a_relief_floor_stand_on_it_not_at_the_mean_depth():
    """rock_cove's anchors and crab traps: each stands at the relief's height under its centre (the relief the
    render builds about these cameras); the mean depth would bury or float them by up to the relief's height."""
    offsets = []
    for seed in range(6):
        desc = sample_scene(load_scene("rock_cove"), seed, 2, 64, 36)
        detail = detail_region(desc.cam_poses[:, :, :2, 3].reshape(-1, 2))
        for obj in (o for o in desc.objects if o.medium == "floor"):
            x, y, z = obj.poses[0, :3, 3]
            assert z == pytest.approx(float(floor_height(desc.floor, x, y, detail)), abs=1e-9)
            offsets.append(abs(z + desc.floor.depth_m))
    assert len(offsets) >= 6 and max(offsets) > 0.05  # the relief moved them, not the mean depth
