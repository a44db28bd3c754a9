"""`marvis import` and `marvis eval --frames --masks`: a user's folders of frames and masks as a core-level dataset,
scored exactly as the same frames are through a manifest another tool wrote (tests/core_dataset.py)."""

from __future__ import annotations

import contextlib
import io
import json

import cv2
import numpy as np
import pytest

from marvis.cli import main
from marvis.data.manifest import read_manifest, schema_problems
from marvis.training.checkpoint import SHIPPED_WEIGHTS
from tests.core_dataset import write_core_dataset

SEQUENCE = "clip_2"  # the test split's sequence


@pytest.fixture(scope="module")
def core(tmp_path_factory):
    return write_core_dataset(tmp_path_factory.mktemp("core") / "dataset")


def run(*args) -> tuple[int, str, str]:
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main([str(a) for a in args])
    return code, stdout.getvalue(), stderr.getvalue()


def refused(*args) -> str:
    code, _, stderr = run(*args)
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in stderr, (code, stderr)
    return lines[0]


def counts(report_path) -> list[dict]:
    """Each scored sequence's raw pixel counts, without its name."""
    rows = json.loads(report_path.read_text())["per_sequence"]
    return [{k: row[k] for k in ("true_positive", "false_positive", "false_negative", "true_negative")} for row in rows]


def truth_masks(core) -> list[np.ndarray]:
    """The 0/255 masks of SEQUENCE in frame order, as the writer wrote them."""
    (entry,) = [s for s in json.loads((core / "manifest.json").read_text())["sequences"] if s["id"] == SEQUENCE]
    return [cv2.imread(str(core / frame["cam0"]["mask"]), cv2.IMREAD_UNCHANGED) for frame in entry["frames"]]


def test_eval_on_folders_agrees_with_the_manifest_route(core, tmp_path):
    common = ["--checkpoint", SHIPPED_WEIGHTS, "--workers", "0", "--cache-dir", tmp_path / "cache"]
    code, _, stderr = run("eval", *common, "--data", core, "--scenes", SEQUENCE, "--json", tmp_path / "manifest.json")
    assert code == 0, stderr
    folders = ["--frames", core / SEQUENCE / "left", "--masks", core / SEQUENCE / "masks"]
    code, _, stderr = run("eval", *common, *folders, "--json", tmp_path / "folders.json")
    assert code == 0, stderr
    scored = counts(tmp_path / "folders.json")
    assert scored == counts(tmp_path / "manifest.json") and len(scored) == 1
    assert sum(scored[0].values()) == json.loads((tmp_path / "folders.json").read_text())["overall"]["pixels"] > 0


@pytest.mark.parametrize(
    "convention, encode, extra",
    [
        ("0/255", lambda virtual: np.where(virtual, 255, 0), []),
        ("0/1", lambda virtual: np.where(virtual, 1, 0), []),
        # a class map: 0 sky, 2 shore above row 9, 7 water; only the water is virtual
        (
            "classes",
            lambda virtual: np.where(virtual, 7, np.where(np.arange(36)[:, None] < 9, 0, 2)),
            ["--virtual", "7"],
        ),
    ],
)
def test_every_mask_convention_imports_to_the_contracts_masks(core, tmp_path, convention, encode, extra):
    truth = truth_masks(core)
    masks = tmp_path / "masks"
    masks.mkdir()
    for index, mask in enumerate(truth):
        assert cv2.imwrite(str(masks / f"{index:06d}.png"), encode(mask == 255).astype(np.uint8))
    code, _, stderr = run(
        "import", "--frames", core / SEQUENCE / "left", "--masks", masks, *extra, "--out", tmp_path / "d"
    )
    assert code == 0, stderr
    (sequence,) = read_manifest(tmp_path / "d").sequences
    written = [
        cv2.imread(str(tmp_path / "d" / frame["cam0"]["mask"]), cv2.IMREAD_UNCHANGED) for frame in sequence.frames
    ]
    assert len(written) == len(truth)
    for mine, theirs in zip(written, truth):
        np.testing.assert_array_equal(mine, theirs)
    for frame, source in zip(sequence.frames, sorted((core / SEQUENCE / "left").iterdir())):
        assert (tmp_path / "d" / frame["cam0"]["rgb"]).read_bytes() == source.read_bytes()


def test_a_stereo_timed_import_meets_those_levels(core, tmp_path):
    manifest = json.loads((core / "manifest.json").read_text())
    (tmp_path / "rig.json").write_text(json.dumps(manifest["sequences"][2]["calibration"]))
    code, _, stderr = run(
        "import", "--frames", core / SEQUENCE / "left", "--masks", core / SEQUENCE / "masks", "--right",
        core / SEQUENCE / "right", "--calibration", tmp_path / "rig.json", "--fps", "15", "--id", "harbour/take_1",
        "--split", "train", "--out", tmp_path / "d",
    )  # fmt: skip
    assert code == 0, stderr
    imported = json.loads((tmp_path / "d" / "manifest.json").read_text())
    assert all(not schema_problems(imported, level) for level in ("stereo", "timing", "labelled"))
    assert schema_problems(imported, "complete")  # no depth, flow, labels, scene.json or IMU
    (sequence,) = read_manifest(tmp_path / "d").sequences
    assert (sequence.id, sequence.scene, sequence.split, sequence.fps) == ("harbour/take_1", "harbour", "train", 15.0)
    assert [f["timestamp_ns"] for f in sequence.frames] == [
        f["timestamp_ns"] for f in manifest["sequences"][2]["frames"]
    ]


def test_bad_folders_are_one_line_errors(core, tmp_path):
    frames, masks = core / SEQUENCE / "left", tmp_path / "masks"
    masks.mkdir()
    for index in range(4):
        cv2.imwrite(str(masks / f"{index:06d}.png"), np.full((36, 64), 3 * index, np.uint8))
    assert "000001.png holds [3]: allowed 0/255 or 0/1" in refused(
        "import", "--frames", frames, "--masks", masks, "--out", tmp_path / "d"
    )
    (masks / "000002.png").unlink()
    line = refused("import", "--frames", frames, "--masks", masks, "--virtual", "3", "--out", tmp_path / "d")
    assert "no file for frame 000002.png" in line
    line = refused("import", "--frames", frames, "--calibration", tmp_path / "rig.json", "--out", tmp_path / "d")
    assert "--right" in line
    assert "not a directory" in refused("import", "--frames", tmp_path / "nowhere", "--out", tmp_path / "d")
    assert "--masks" in refused("eval", "--checkpoint", SHIPPED_WEIGHTS, "--frames", frames)
    assert "one of the two" in refused("eval", "--checkpoint", SHIPPED_WEIGHTS)
    assert not (tmp_path / "d" / "manifest.json").exists()
