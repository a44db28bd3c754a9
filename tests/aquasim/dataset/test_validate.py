"""`aquasim validate`: a real tiny dataset passes; each way of breaking it on purpose is caught and named."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import OpenEXR
import pytest

from aquasim.contract.files import read_png
from aquasim.dataset.validate import validate_dataset
from tests.aquasim.dataset_helpers import aquasim

pytestmark = pytest.mark.render  # the fixture renders the dataset once per session

FRAME0 = "harbor/seq_0000/cam0/{layer}/000000.{ext}"


@pytest.fixture
def dataset(tiny_dataset, tmp_path):
    """A private copy of the tiny dataset, to break."""
    root = tmp_path / "dataset"
    shutil.copytree(tiny_dataset[1], root)
    return root


def _edit_manifest(root, edit):
    manifest = json.loads((root / "manifest.json").read_text())
    edit(manifest)
    (root / "manifest.json").write_text(json.dumps(manifest))


def _problems(root):
    return [(p.path.relative_to(root) if p.path.is_relative_to(root) else p.path, p.message)
            for p in validate_dataset(root).problems]


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_a_freshly_built_dataset_is_valid(dataset):
    report = validate_dataset(dataset)
    assert report.ok, report.problems
    assert (report.sequences, report.frames) == (3, 6)
    assert report.files == 3 * 6 + 6 * 2 * 5  # per sequence: scene, calib, imu, imu_gt, groundtruth, imu.yaml


def _write_png(path, image):
    assert cv2.imwrite(str(path), image)


def _half_float_depth(path):
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"Z": np.ones((18, 32), np.float16)}) as exr:
        exr.write(str(path))


def _symlink_outside(path):
    outside = path.parents[5] / "outside.png"  # beside the dataset root
    shutil.copy(path, outside)
    path.unlink()
    os.symlink(outside, path)


BREAKAGES = {
    "truncated PNG": ("rgb", "png", _truncate, "not a readable PNG"),
    "truncated EXR": ("depth", "exr", _truncate, "EXR"),
    "wrong size": ("mask", "png", lambda p: _write_png(p, np.zeros((9, 16), np.uint8)), "expected uint8 (18, 32)"),
    "wrong dtype": ("labels", "png", lambda p: _write_png(p, read_png(p).astype(np.uint8)), "expected uint16"),
    "half-float EXR": ("depth", "exr", _half_float_depth, "float16"),
    "missing file": ("flow", "exr", lambda p: p.unlink(), "missing"),
    "symlink out of the root": ("rgb", "png", _symlink_outside, "outside the dataset root"),
}


@pytest.mark.parametrize("name", list(BREAKAGES))
def test_a_broken_file_is_named(dataset, name):
    layer, ext, damage, needle = BREAKAGES[name]
    damage(dataset / FRAME0.format(layer=layer, ext=ext))
    problems = _problems(dataset)
    assert [str(path) for path, _ in problems] == [FRAME0.format(layer=layer, ext=ext)], problems
    assert needle in problems[0][1], problems


def test_a_mask_with_other_values_than_0_and_255_is_named(dataset):
    path = dataset / FRAME0.format(layer="mask", ext="png")
    mask = read_png(path)
    real = np.argwhere(mask == 0)[0]
    mask[tuple(real)] = 128  # not virtual either: labels == 1 still matches mask == 255
    _write_png(path, mask)
    assert _problems(dataset) == [(path.relative_to(dataset), "holds [128]; a mask holds only 0 (real) and 255 "
                                                             "(virtual)")]


def test_a_mask_that_disagrees_with_the_labels_is_named(dataset):
    path = dataset / FRAME0.format(layer="mask", ext="png")
    mask = read_png(path)
    mask[tuple(np.argwhere(mask == 0)[0])] = 255
    mask[tuple(np.argwhere(mask == 0)[0])] = 255
    _write_png(path, mask)
    ((where, message),) = _problems(dataset)
    assert where == path.relative_to(dataset) and "differs from labels == 1 at 2 pixels" in message


@pytest.mark.parametrize("bad_path", ["../outside.png", "/etc/passwd", "harbor/../../x.png"])
def test_a_path_that_leaves_the_root_is_named(dataset, bad_path):
    _edit_manifest(dataset, lambda m: m["sequences"][1]["frames"][0]["cam1"].update(rgb=bad_path))
    ((where, message),) = _problems(dataset)
    assert str(where) == "manifest.json" and repr(bad_path) in message and "leaves the dataset root" in message


def test_a_manifest_of_unknown_version_is_refused(dataset):
    _edit_manifest(dataset, lambda m: m.update(version=2))
    assert _problems(dataset) == [(Path("manifest.json"), "version 2 is unknown; this reader knows 1")]


def test_frames_out_of_order_are_named(dataset):
    def swap(manifest):
        frames = manifest["sequences"][2]["frames"]
        frames[0], frames[1] = frames[1], frames[0]

    _edit_manifest(dataset, swap)
    messages = [m for _, m in _problems(dataset)]
    assert any("harbor/seq_0002: frames are not consecutive (indices [1, 0])" in m for m in messages), messages
    assert any("harbor/seq_0002: timestamps are not increasing" in m for m in messages), messages


def test_a_sequence_in_two_splits_is_named(dataset):
    def duplicate(manifest):
        copy = json.loads(json.dumps(manifest["sequences"][0]))
        copy["split"] = "train" if copy["split"] != "train" else "test"
        manifest["sequences"].append(copy)

    _edit_manifest(dataset, duplicate)
    messages = [m for _, m in _problems(dataset)]
    assert "sequence harbor/seq_0000 is listed twice (a sequence belongs to one split)" in messages
    assert any(m.startswith("named by both harbor/seq_0000") for m in messages)


def test_an_unknown_split_is_named(dataset):
    _edit_manifest(dataset, lambda m: m["sequences"][0].update(split="holdout"))
    assert _problems(dataset) == [(Path("manifest.json"),
                                   "sequence harbor/seq_0000: split 'holdout' is not one of train, val, test")]


def test_malformed_entries_are_named_not_raised(dataset):
    _edit_manifest(dataset, lambda m: m["sequences"][1]["frames"][1].pop("timestamp_ns"))
    assert _problems(dataset) == [(Path("manifest.json"), "harbor/seq_0001: malformed entry (KeyError "
                                                          "'timestamp_ns')")]
    _edit_manifest(dataset, lambda m: m["sequences"][1].update(frames=5))
    ((where, message),) = _problems(dataset)
    assert str(where) == "manifest.json" and message.startswith("malformed, TypeError")


def test_the_cli_prints_every_problem_with_its_file_and_exits_non_zero(dataset, tiny_dataset):
    _truncate(dataset / FRAME0.format(layer="rgb", ext="png"))
    (dataset / "harbor/seq_0001/cam1/flow/000001.exr").unlink()
    _edit_manifest(dataset, lambda m: m["sequences"][2].update(seed=1))
    scene_seed = json.loads((dataset / "harbor/seq_0002/scene.json").read_text())["seed"]
    result = aquasim("validate", dataset, check=False)
    assert result.returncode == 1
    lines = result.stdout.strip().splitlines()
    assert lines[:-1] == [
        f"{dataset}/{FRAME0.format(layer='rgb', ext='png')}: missing or not a readable PNG",
        f"{dataset}/harbor/seq_0001/cam1/flow/000001.exr: missing (named by harbor/seq_0001 frame 1 cam1 flow)",
        f"{dataset}/harbor/seq_0002/scene.json: seed {scene_seed} differs from the manifest's 1",
    ], lines
    assert lines[-1].startswith(f"{dataset}: 3 problems")
    assert aquasim("validate", tiny_dataset[1]).stdout.strip().endswith("files checked)")
    missing = aquasim("validate", dataset / "nowhere", check=False)
    assert missing.returncode == 2 and "not a directory" in missing.stderr
