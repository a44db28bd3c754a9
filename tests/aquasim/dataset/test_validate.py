"""`aquasim validate`: a real tiny dataset passes; each check of the validator is broken on purpose and named."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import OpenEXR
import pytest
import yaml

from aquasim.contract.files import read_exr, read_png, write_exr, write_png
from aquasim.dataset.validate import validate_dataset
from tests.aquasim.dataset_helpers import aquasim, aquasim_here

pytestmark = pytest.mark.render  # the fixture renders the dataset once per session

FRAME0 = "harbor/seq_0000/cam0/{layer}/000000.{ext}"
SEQ0 = "harbor/seq_0000"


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
    return [
        (p.path.relative_to(root) if p.path.is_relative_to(root) else p.path, p.message)
        for p in validate_dataset(root).problems
    ]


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
    assert _problems(dataset) == [
        (path.relative_to(dataset), ("holds [128]; a mask holds only 0 (real) and 255 (virtual)"))
    ]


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
    assert _problems(dataset) == [
        (
            Path("manifest.json"),
            ("sequences[0] (harbor/seq_0000).split: 'holdout' is not one of ['train', 'val', 'test']"),
        )
    ]


def test_malformed_entries_are_named_by_the_schema_and_the_other_sequences_still_checked(dataset):
    _edit_manifest(dataset, lambda m: m["sequences"][1]["frames"][1].pop("timestamp_ns"))
    assert _problems(dataset) == [
        (Path("manifest.json"), ("sequences[1] (harbor/seq_0001).frames[1]: 'timestamp_ns' is a required property"))
    ]
    _edit_manifest(dataset, lambda m: m["sequences"][1].update(frames=5))
    _truncate(dataset / FRAME0.format(layer="rgb", ext="png"))
    assert _problems(dataset) == [
        (Path("manifest.json"), "sequences[1] (harbor/seq_0001).frames: 5 is not of type 'array'"),
        (Path(FRAME0.format(layer="rgb", ext="png")), "missing or not a readable PNG"),
    ]
    report = validate_dataset(dataset)
    assert (report.sequences, report.frames) == (2, 4)  # the malformed sequence is skipped, not guessed at


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda m: m["sequences"][2].pop("id"), "sequences[2]: 'id' is a required property"),
        (lambda m: m.pop("sequences"), "manifest: 'sequences' is a required property"),
        (
            lambda m: m["sequences"][0].update(resolution=[32]),
            "sequences[0] (harbor/seq_0000).resolution: [32] is too short",
        ),
        (
            lambda m: m["sequences"][0]["calibration"].update(baseline_m=0),
            ("calibration.baseline_m: 0 is less than or equal to the minimum of 0"),
        ),
        (
            lambda m: m["sequences"][0]["frames"][0]["cam1"].pop("rgb"),
            "frames[0].cam1: 'rgb' is a required property",
        ),
        (
            lambda m: m["sequences"][0]["frames"][0].update(index=-1),
            "frames[0].index: -1 is less than the minimum of 0",
        ),
        (
            lambda m: m.update(classes={"0": "virtual", "1": "real"}),
            "classes: {'0': 'real', '1': 'virtual'} was expected",
        ),
    ],
)
def test_every_structural_break_is_named_by_the_schema(dataset, edit, message):
    _edit_manifest(dataset, edit)
    ((where, found),) = _problems(dataset)
    assert str(where) == "manifest.json" and found.endswith(message), found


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
    valid = aquasim_here("validate", tiny_dataset[1])
    assert valid.returncode == 0 and valid.stdout.strip().endswith("files checked)")
    missing = aquasim_here("validate", dataset / "nowhere")
    assert missing.returncode == 2 and "not a directory" in missing.stderr


def _edit_yaml(path, edit):
    content = yaml.safe_load(path.read_text())
    edit(content)
    path.write_text(yaml.safe_dump(content))


def _edit_csv(path, row, column, value):
    lines = path.read_text().splitlines()
    cells = lines[1 + row].split(",")
    cells[column] = value
    lines[1 + row] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")


def _edit_exr(path, layer, edit):
    channels = read_exr(path)
    edit(channels)
    write_exr(path, channels)


def _set_pixel(name, value):
    return lambda channels: channels[name].__setitem__((0, 0), value)


def _set_key(key, value):
    return lambda content: content.update({key: value})


def _scene_json(edit):
    def damage(root):
        path = root / SEQ0 / "scene.json"
        scene = json.loads(path.read_text())
        edit(scene)
        path.write_text(json.dumps(scene))

    return damage


def _unknown_label(root):
    path = root / FRAME0.format(layer="labels", ext="png")
    labels = read_png(path)
    labels[labels == 0] = 999  # not the interface, so the mask still agrees
    write_png(path, labels)


def _virtual_labels(value_at_real, value_at_virtual):
    """Add a virtual_labels layer to cam0 frame 0, with the given ids at real and virtual pixels."""

    def damage(root):
        rel = FRAME0.format(layer="virtual_labels", ext="png")
        labels = read_png(root / FRAME0.format(layer="labels", ext="png"))
        write_png(root / rel, np.where(labels == 1, value_at_virtual, value_at_real).astype(np.uint16))
        _edit_manifest(root, lambda m: m["sequences"][0]["frames"][0]["cam0"].update(virtual_labels=rel))

    return damage


def _one_frame_fewer(root):
    _edit_manifest(root, lambda m: m["sequences"][0]["frames"].pop())


def _file_named_twice(root):
    _edit_manifest(
        root, lambda m: m["sequences"][0]["frames"][1]["cam1"].update(rgb=m["sequences"][0]["frames"][0]["cam1"]["rgb"])
    )


def _rate(root):
    _edit_yaml(root / SEQ0 / "imu.yaml", _set_key("update_rate", 200.0))


#: name: (damage(root), the file named, a needle of its message)
CHECKS = {
    "depth NaN": (
        lambda r: _edit_exr(r / FRAME0.format(layer="depth", ext="exr"), "depth", _set_pixel("Z", np.nan)),
        FRAME0.format(layer="depth", ext="exr"),
        "channel Z holds NaN",
    ),
    "negative depth": (
        lambda r: _edit_exr(r / FRAME0.format(layer="depth", ext="exr"), "depth", _set_pixel("Z", -1.0)),
        FRAME0.format(layer="depth", ext="exr"),
        "depth <= 0",
    ),
    "depth -inf": (
        lambda r: _edit_exr(r / FRAME0.format(layer="depth", ext="exr"), "depth", _set_pixel("Z", -np.inf)),
        FRAME0.format(layer="depth", ext="exr"),
        "depth <= 0",
    ),
    "flow NaN": (
        lambda r: _edit_exr(r / FRAME0.format(layer="flow", ext="exr"), "flow", _set_pixel("v", np.nan)),
        FRAME0.format(layer="flow", ext="exr"),
        "channel v holds NaN",
    ),
    "flow inf": (
        lambda r: _edit_exr(r / FRAME0.format(layer="flow", ext="exr"), "flow", _set_pixel("u", np.inf)),
        FRAME0.format(layer="flow", ext="exr"),
        "channel u holds inf",
    ),
    "flow without v": (
        lambda r: _edit_exr(r / FRAME0.format(layer="flow", ext="exr"), "flow", lambda c: c.pop("v")),
        FRAME0.format(layer="flow", ext="exr"),
        "channels ['u'], expected ['u', 'v']",
    ),
    "unknown label id": (
        _unknown_label,
        FRAME0.format(layer="labels", ext="png"),
        "instance ids [999] are not objects",
    ),
    "virtual_labels at a real pixel": (
        _virtual_labels(2, 0),
        FRAME0.format(layer="virtual_labels", ext="png"),
        "non-zero at",
    ),
    "virtual_labels of an unknown object": (
        _virtual_labels(0, 777),
        FRAME0.format(layer="virtual_labels", ext="png"),
        "instance ids [777] are not objects",
    ),
    "a file named twice": (
        _file_named_twice,
        f"{SEQ0}/cam1/rgb/000000.png",
        f"named by both {SEQ0} frame 0 cam1 rgb and {SEQ0} frame 1 cam1 rgb",
    ),
    "frame counts disagree": (_one_frame_fewer, f"{SEQ0}/scene.json", "n_frames 2 differs from the manifest's 1"),
    "fps disagrees": (_scene_json(_set_key("fps", 25.0)), f"{SEQ0}/scene.json", "fps 25.0 differs"),
    "objects without ids": (
        _scene_json(lambda s: s["objects"][0].pop("id")),
        f"{SEQ0}/scene.json",
        "objects is not a list",
    ),
    "scene.json not JSON": (
        lambda r: (r / SEQ0 / "scene.json").write_text("{"),
        f"{SEQ0}/scene.json",
        "cannot be parsed",
    ),
    "calib intrinsics": (
        lambda r: _edit_yaml(r / SEQ0 / "calib.yaml", lambda c: c["cam1"]["intrinsics"].__setitem__(0, 30.0)),
        f"{SEQ0}/calib.yaml",
        "cam1 intrinsics [30.0,",
    ),
    "calib distortion": (
        lambda r: _edit_yaml(r / SEQ0 / "calib.yaml", lambda c: c["cam0"].update(distortion_coeffs=[0.1, 0, 0, 0])),
        f"{SEQ0}/calib.yaml",
        "cam0 distortion_coeffs [0.1, 0, 0, 0] differs",
    ),
    "calib resolution": (
        lambda r: _edit_yaml(r / SEQ0 / "calib.yaml", lambda c: c["cam0"].update(resolution=[64, 36])),
        f"{SEQ0}/calib.yaml",
        "cam0 resolution [64, 36] differs from the manifest's [32, 18]",
    ),
    "calib camera model": (
        lambda r: _edit_yaml(r / SEQ0 / "calib.yaml", lambda c: c["cam0"].update(camera_model="omni")),
        f"{SEQ0}/calib.yaml",
        "cam0 is 'omni'/'radtan'",
    ),
    "calib T_cam_imu": (
        lambda r: _edit_yaml(r / SEQ0 / "calib.yaml", lambda c: c["cam0"]["T_cam_imu"][0].__setitem__(0, float("nan"))),
        f"{SEQ0}/calib.yaml",
        "cam0 T_cam_imu is not a finite 4x4 rigid transform",
    ),
    "calib baseline": (
        lambda r: _edit_yaml(r / SEQ0 / "calib.yaml", lambda c: c["cam1"]["T_cn_cnm1"][0].__setitem__(3, -0.2)),
        f"{SEQ0}/calib.yaml",
        "cam1 T_cn_cnm1 differs from the manifest's T_cam1_cam0",
    ),
    "calib cam1 pose": (
        lambda r: _edit_yaml(r / SEQ0 / "calib.yaml", lambda c: c["cam1"]["T_cam_imu"][0].__setitem__(3, 0.5)),
        f"{SEQ0}/calib.yaml",
        "cam1 T_cam_imu is not T_cn_cnm1 times cam0 T_cam_imu",
    ),
    "calib without cam1": (
        lambda r: _edit_yaml(r / SEQ0 / "calib.yaml", lambda c: c.pop("cam1")),
        f"{SEQ0}/calib.yaml",
        "no cam1 camera",
    ),
    "imu.yaml key missing": (
        lambda r: _edit_yaml(r / SEQ0 / "imu.yaml", lambda c: c.pop("gyroscope_random_walk")),
        f"{SEQ0}/imu.yaml",
        "missing gyroscope_random_walk",
    ),
    "imu.yaml negative density": (
        lambda r: _edit_yaml(r / SEQ0 / "imu.yaml", _set_key("accelerometer_noise_density", -1.0)),
        f"{SEQ0}/imu.yaml",
        "accelerometer_noise_density must be finite and non-negative",
    ),
    "imu.yaml rate disagrees with imu0.csv": (
        _rate,
        f"{SEQ0}/imu0.csv",
        ("samples every 4761905 ns, but imu.yaml's update_rate 200 Hz means 5000000 ns"),
    ),
    "imu0.csv non-finite": (
        lambda r: _edit_csv(r / SEQ0 / "imu0.csv", 3, 5, "nan"),
        f"{SEQ0}/imu0.csv",
        "non-finite value at data row 4, column 6",
    ),
    "imu0_gt.csv row of 8 columns": (
        lambda r: _edit_csv(r / SEQ0 / "imu0_gt.csv", 0, 6, "1,2"),
        f"{SEQ0}/imu0_gt.csv",
        "cannot be parsed",
    ),
    "imu0.csv time goes back": (
        lambda r: _edit_csv(r / SEQ0 / "imu0.csv", 2, 0, "1"),
        f"{SEQ0}/imu0.csv",
        "timestamps do not increase strictly",
    ),
    "imu0_gt.csv other timestamps": (
        lambda r: _edit_csv(r / SEQ0 / "imu0_gt.csv", 2, 0, "9523811"),
        f"{SEQ0}/imu0_gt.csv",
        "timestamps differ from imu0.csv's",
    ),
    "groundtruth quaternion": (
        lambda r: _edit_csv(r / SEQ0 / "groundtruth.csv", 1, 4, "0.5"),
        f"{SEQ0}/groundtruth.csv",
        "quaternion q_RS of data row 2 has norm",
    ),
    "groundtruth infinite": (
        lambda r: _edit_csv(r / SEQ0 / "groundtruth.csv", 0, 9, "inf"),
        f"{SEQ0}/groundtruth.csv",
        "non-finite value at data row 1, column 10",
    ),
}


@pytest.mark.parametrize("name", list(CHECKS))
def test_each_check_catches_its_breakage_and_names_the_file(dataset, name):
    damage, where, needle = CHECKS[name]
    damage(dataset)
    problems = _problems(dataset)
    assert len(problems) == 1 and str(problems[0][0]) == where and needle in problems[0][1], problems


def test_a_sequence_id_outside_its_scene_is_named(dataset):
    _edit_manifest(dataset, lambda m: m["sequences"][0].update(scene="pond"))
    assert _problems(dataset) == [
        (Path("manifest.json"), ("sequence harbor/seq_0000: id does not start with its scene 'pond'/"))
    ]
