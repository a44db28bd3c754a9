"""`aquasim export coco` read back by pycocotools, and `aquasim export folders` read back as files: both give the
dataset's masks exactly. The dataset is tests/core_dataset.py's, with ragged virtual regions (runs of every length,
frames that start virtual) and a labels layer of three objects, two of them named by a scene.json."""

from __future__ import annotations

import contextlib
import io
import json

import cv2
import numpy as np
import pytest
from pycocotools import mask as coco_mask
from pycocotools.coco import COCO

from aquasim.cli import main
from aquasim.dataset.export_coco import rle_counts, rle_string
from tests.core_dataset import write_core_dataset

CATEGORIES = {2: "buoy", 3: "boat"}  # instance 5 is in no scene.json: category "object"


def _labelled(root):
    """Give every frame of the core dataset a ragged mask, labels with objects 2, 3 and 5, and scene.json."""
    manifest = json.loads((root / "manifest.json").read_text())
    rng = np.random.default_rng(7)
    for sequence in manifest["sequences"]:
        scene = f"{sequence['id']}/scene.json"
        (root / scene).write_text(json.dumps({"objects": [{"id": i, "category": c} for i, c in CATEGORIES.items()]}))
        sequence["files"] = {"scene": scene}
        for frame in sequence["frames"]:
            height, width = sequence["resolution"][::-1]
            virtual = cv2.GaussianBlur(rng.random((height, width)), (0, 0), 2) > 0.5
            virtual[0, 0] = True  # the first column-major run is virtual
            labels = np.where(virtual, 1, 0).astype(np.uint16)
            for instance, (row, column) in zip((2, 3, 5), ((4, 5), (10, 30), (20, 50))):
                box = np.zeros_like(virtual)
                box[row : row + 8, column : column + 11] = True
                labels[box & ~virtual] = instance
            names = {layer: f"{sequence['id']}/{layer}/{frame['index']:06d}.png" for layer in ("masks", "labels")}
            (root / names["labels"]).parent.mkdir(parents=True, exist_ok=True)
            assert cv2.imwrite(str(root / names["masks"]), np.where(virtual, 255, 0).astype(np.uint8))
            assert cv2.imwrite(str(root / names["labels"]), labels)
            frame["cam0"]["labels"] = names["labels"]
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root, manifest


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return _labelled(write_core_dataset(tmp_path_factory.mktemp("export") / "dataset"))


def run(*args) -> tuple[int, str, str]:
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main([str(a) for a in args])
    return code, stdout.getvalue(), stderr.getvalue()


def _read(path):
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def test_rle_strings_are_pycocotools_own():
    rng = np.random.default_rng(3)
    for shape in ((1, 1), (5, 3), (36, 64), (17, 200)):
        for density in (0.0, 0.02, 0.5, 0.97, 1.0):
            mask = rng.random(shape) < density
            expected = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))
            assert rle_string(rle_counts(mask)) == expected["counts"].decode(), (shape, density)


def test_coco_annotations_decode_to_the_datasets_masks_and_labels(dataset, tmp_path):
    root, manifest = dataset
    code, _, stderr = run("export", "coco", root, tmp_path / "coco")
    assert code == 0, stderr
    for split, (sequence,) in (("train", [manifest["sequences"][0]]), ("test", [manifest["sequences"][2]])):
        coco = COCO(str(tmp_path / "coco" / "annotations" / f"instances_{split}.json"))
        names = {c["id"]: c["name"] for c in coco.loadCats(coco.getCatIds())}
        assert sorted(names.values()) == ["boat", "buoy", "object", "virtual"]
        images = coco.loadImgs(coco.getImgIds())
        assert [(image["sequence"], image["frame"]) for image in images] == [
            (sequence["id"], frame["index"]) for frame in sequence["frames"]
        ]
        for image, frame in zip(images, sequence["frames"]):
            assert (tmp_path / "coco" / split / image["file_name"]).read_bytes() == (
                root / frame["cam0"]["rgb"]
            ).read_bytes()
            mask, labels = _read(root / frame["cam0"]["mask"]), _read(root / frame["cam0"]["labels"])
            decoded = {}
            for annotation in coco.loadAnns(coco.getAnnIds(imgIds=image["id"])):
                pixels = coco.annToMask(annotation).astype(bool)
                decoded[names[annotation["category_id"]]] = pixels
                assert annotation["area"] == coco_mask.area(annotation["segmentation"]) == pixels.sum()
                assert annotation["bbox"] == coco_mask.toBbox(annotation["segmentation"]).tolist()
            expected = {"virtual": mask == 255} | {CATEGORIES.get(i, "object"): labels == i for i in (2, 3, 5)}
            assert decoded.keys() == expected.keys()
            for name, pixels in expected.items():
                np.testing.assert_array_equal(decoded[name], pixels, err_msg=name)


@pytest.mark.parametrize("values", [1, 255])
def test_folders_hold_every_frame_and_its_mask(dataset, tmp_path, values):
    root, manifest = dataset
    code, _, stderr = run("export", "folders", root, tmp_path / "folders", "--mask-values", values)
    assert code == 0, stderr
    written = sorted(str(p.relative_to(tmp_path / "folders")) for p in (tmp_path / "folders").rglob("*.png"))
    expected = []
    for sequence in manifest["sequences"]:
        for frame in sequence["frames"]:
            name = f"{sequence['id']}__{frame['index']:06d}.png"
            image = tmp_path / "folders" / "images" / sequence["split"] / name
            mask = tmp_path / "folders" / "masks" / sequence["split"] / name
            expected += [str(image.relative_to(tmp_path / "folders")), str(mask.relative_to(tmp_path / "folders"))]
            assert image.read_bytes() == (root / frame["cam0"]["rgb"]).read_bytes()
            if values == 255:
                assert mask.read_bytes() == (root / frame["cam0"]["mask"]).read_bytes()
            else:
                np.testing.assert_array_equal(_read(mask), _read(root / frame["cam0"]["mask"]) // 255)
    assert written == sorted(expected)


def test_bad_exports_are_one_line_and_leave_nothing(dataset, tmp_path):
    root, manifest = dataset
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    unlabelled = write_core_dataset(tmp_path / "unlabelled", splits=("test",))
    edited = json.loads((unlabelled / "manifest.json").read_text())
    edited["sequences"][0]["frames"][1]["cam0"].pop("mask")
    (unlabelled / "manifest.json").write_text(json.dumps(edited))
    for args, needle in (
        (["coco", root, tmp_path / "mine"], "exists; pass --overwrite"),
        (["folders", root, tmp_path / "mine", "--overwrite"], "holds no masks"),
        (["coco", tmp_path / "nowhere", tmp_path / "out"], "not a directory"),
        (["folders", unlabelled, tmp_path / "out"], "sequence clip_0 frame 1 has no cam0 mask"),
        (["coco", unlabelled, tmp_path / "out"], "sequence clip_0 frame 1 has no cam0 mask"),
    ):
        code, _, stderr = run("export", *args)
        assert code == 2 and len(stderr.strip().splitlines()) == 1 and needle in stderr, (args, stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine", "unlabelled"]
    assert (tmp_path / "mine" / "notes.txt").read_text() == "mine"
