"""The CLI verbs a new user tries after `render`, on one real rendered sequence: scenes, show, preview,
export euroc, and --virtual-labels through the CLI and through a dataset config."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from aquasim.contract.files import read_png
from aquasim.dataset.preview import overview_indices
from aquasim.dataset.validate import validate_dataset
from tests.aquasim.dataset_helpers import TINY_CONFIG, aquasim, aquasim_here

pytestmark = pytest.mark.render

ROOT = Path(__file__).resolve().parents[2]
FRAMES = 3


@pytest.fixture
def rendered(harbor_render):
    """One harbor sequence of 3 frames at 32x18, one sample, with virtual_labels, rendered through the CLI."""
    root, sequence = harbor_render
    assert len(sequence["frames"]) == FRAMES
    return root, sequence


def test_scenes_lists_every_scene_file_with_its_description():
    listed = aquasim("scenes").stdout.strip().splitlines()
    names = [line.split()[0] for line in listed]
    assert names == sorted(p.stem for p in (ROOT / "scenes").glob("*.toml"))
    assert all(len(line.split(maxsplit=1)) == 2 for line in listed)  # every name has its description


def test_show_prints_the_parameters_the_render_drew_for_that_seed(rendered):
    root, sequence = rendered
    scene = json.loads((root / sequence["files"]["scene"]).read_text())
    camera = scene["parameters"]["drawn"]["rig"]["camera"]
    shown = json.loads(aquasim("show", "--scene", "harbor", "--seed", scene["seed"], "--camera", camera).stdout)
    drawn = scene["parameters"]["drawn"]
    assert shown["seed"] == scene["seed"] and set(shown["parameters"]) == set(drawn)
    # The tiny preset renders without sensor noise and motion blur; everything else is what `show` drew.
    assert {k: v for k, v in shown["parameters"].items() if k != "noise"} == {
        k: v for k, v in drawn.items() if k != "noise"
    } | {"rig": drawn["rig"] | {"shutter": shown["parameters"]["rig"]["shutter"]}}
    assert [(o["id"], o["category"], o["medium"]) for o in shown["objects"]] == [
        (o["id"], o["category"], o["medium"]) for o in scene["objects"]
    ]
    other = json.loads(aquasim_here("show", "--scene", "harbor", "--seed", scene["seed"] + 1).stdout)
    assert other["parameters"]["water"] != drawn["water"]


def test_preview_draws_each_frame_its_mask_and_labels(rendered, tmp_path):
    root, sequence = rendered
    aquasim("preview", root, "--out", tmp_path)
    (sheet_path,) = tmp_path.iterdir()
    assert sheet_path.name == "harbor__seq_0000.png"
    sheet = read_png(sheet_path)
    tile_w, tile_h = 240, 135  # 32x18 scaled to the 240-pixel tiles
    margin = sheet.shape[1] - FRAMES * tile_w
    assert sheet.shape == (3 * tile_h, margin + FRAMES * tile_w, 3) and margin > 0
    for column, frame in enumerate(sequence["frames"]):
        rgb, mask = (read_png(root / frame["cam0"][layer]) for layer in ("rgb", "mask"))
        x = margin + column * tile_w
        colour, overlay = sheet[:tile_h, x : x + tile_w], sheet[tile_h : 2 * tile_h, x : x + tile_w]
        np.testing.assert_allclose(colour.reshape(-1, 3).mean(axis=0), rgb.reshape(-1, 3).mean(axis=0), atol=2.0)
        tinted = np.any(colour != overlay, axis=-1).mean()  # the magenta tint marks the virtual pixels
        assert tinted == pytest.approx((mask == 255).mean(), abs=0.03), (tinted, (mask == 255).mean())


@pytest.mark.parametrize("count", [1, 5, 28, 84, 98, 300])
def test_the_overview_spreads_its_tiles_from_the_first_sequence_to_the_last(count):
    indices = overview_indices(count, 28)
    assert len(indices) == min(count, 28) and indices[0] == 0 and indices[-1] == count - 1
    steps = np.diff(indices)
    assert steps.size == 0 or steps.max() - steps.min() <= 1  # even steps
    if count == 98:  # seven scenes of 14 sequences: four tiles each
        assert [sum(14 * s <= i < 14 * (s + 1) for i in indices) for s in range(7)] == [4] * 7


def test_preview_overview_is_one_tile_per_sequence_with_its_middle_frame(rendered, tmp_path):
    root, sequence = rendered
    assert aquasim_here("preview", root, "--overview", tmp_path / "overview.png").returncode == 0
    sheet = read_png(tmp_path / "overview.png")
    tile_w, tile_h = 240, 135
    assert sheet.shape == (tile_h + 34, 7 * tile_w, 3)  # one sequence, padded to a row of seven with white
    rgb = read_png(root / sequence["frames"][FRAMES // 2]["cam0"]["rgb"])
    mask = read_png(root / sequence["frames"][FRAMES // 2]["cam0"]["mask"])
    tile = sheet[:tile_h, :tile_w].astype(float)
    real = cv2.resize((mask == 0).astype(np.uint8), (tile_w, tile_h), interpolation=cv2.INTER_NEAREST) == 1
    expected = cv2.resize(rgb, (tile_w, tile_h), interpolation=cv2.INTER_NEAREST)
    np.testing.assert_array_equal(tile[real], expected[real])  # real pixels untinted
    assert np.all(sheet[:, tile_w:] == 255)


def _rows(path):
    with open(path, newline="") as file:
        return [row for row in csv.reader(file) if not row[0].startswith("#")]


def test_export_euroc_of_a_rendered_sequence(rendered, tmp_path):
    root, sequence = rendered
    sequence_dir = root / sequence["id"]
    aquasim("export", "euroc", sequence_dir, tmp_path)
    mav0 = tmp_path / "mav0"
    stamps = [frame["timestamp_ns"] for frame in sequence["frames"]]
    calib = yaml.safe_load((sequence_dir / "calib.yaml").read_text())
    for cam in ("cam0", "cam1"):
        assert _rows(mav0 / cam / "data.csv") == [[str(t), f"{t}.png"] for t in stamps]
        for frame, t in zip(sequence["frames"], stamps, strict=True):
            gray = cv2.cvtColor(cv2.imread(str(root / frame[cam]["rgb"])), cv2.COLOR_BGR2GRAY)
            np.testing.assert_array_equal(cv2.imread(str(mav0 / cam / "data" / f"{t}.png"), cv2.IMREAD_UNCHANGED), gray)
        sensor = yaml.safe_load((mav0 / cam / "sensor.yaml").read_text())
        T_BS = np.reshape(sensor["T_BS"]["data"], (4, 4))
        np.testing.assert_allclose(T_BS @ np.asarray(calib[cam]["T_cam_imu"]), np.eye(4), atol=1e-9)
        assert sensor["intrinsics"] == calib[cam]["intrinsics"] and sensor["resolution"] == [32, 18]
    for ours, theirs in (("imu0.csv", "imu0/data.csv"), ("groundtruth.csv", "state_groundtruth_estimate0/data.csv")):
        np.testing.assert_allclose(
            np.array(_rows(mav0 / theirs), float), np.array(_rows(sequence_dir / ours), float), rtol=1e-9
        )
    assert (
        yaml.safe_load((mav0 / "imu0" / "sensor.yaml").read_text())["rate_hz"]
        == yaml.safe_load((sequence_dir / "imu.yaml").read_text())["update_rate"]
    )


def _virtual_labels_hold_objects_at_virtual_pixels_only(root, sequence):
    scene = json.loads((root / sequence["files"]["scene"]).read_text())
    objects = {o["id"] for o in scene["objects"]}
    for frame in sequence["frames"]:
        for cam in ("cam0", "cam1"):
            sources, labels = (read_png(root / frame[cam][layer]) for layer in ("virtual_labels", "labels"))
            assert sources.dtype == np.uint16 and sources.shape == labels.shape
            assert not sources[labels != 1].any()
            assert set(np.unique(sources).tolist()) <= objects | {0}


def test_virtual_labels_through_the_cli(rendered):
    root, sequence = rendered
    _virtual_labels_hold_objects_at_virtual_pixels_only(root, sequence)
    assert validate_dataset(root).ok


def test_virtual_labels_through_a_dataset_config(tmp_path):
    with_labels = tmp_path / "with.toml"
    config = TINY_CONFIG.format(seed=3).replace("sequences_per_scene = 3", "sequences_per_scene = 1")
    config = config.replace("frames_per_sequence = 2", "frames_per_sequence = 1")
    with_labels.write_text(config.replace("samples = 1\n", "samples = 1\nvirtual_labels = true\n"))
    root = tmp_path / "data"
    assert aquasim_here("dataset", "build", "--config", with_labels, "--out", root).returncode == 0
    sequences = json.loads((root / "manifest.json").read_text())["sequences"]
    assert len(sequences) == 1
    for sequence in sequences:
        assert all(frame[cam]["virtual_labels"] for frame in sequence["frames"] for cam in ("cam0", "cam1"))
        _virtual_labels_hold_objects_at_virtual_pixels_only(root, sequence)
    assert validate_dataset(root).ok
