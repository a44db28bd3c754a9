"""A dataset another tool wrote at the core level (tests/core_dataset.py) goes through every reader of the contract:
`aquasim validate` names its level, marvis scores, predicts and fine-tunes on it, `aquasim view` and `aquasim export
rosbag` read what it has; a reader that needs a layer it lacks says so in one line."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys

import cv2
import numpy as np
import pyarrow as pa
import pytest
import rerun.dataframe as rrd
import torch
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from aquasim.cli import main as aquasim_main
from marvis.cli import main as marvis_main
from marvis.training.checkpoint import SHIPPED_WEIGHTS, read_checkpoint
from tests.core_dataset import write_core_dataset


@pytest.fixture(scope="module")
def core(tmp_path_factory):
    """Three 64x36 stereo, timed, labelled sequences of 4 frames: train, val, test."""
    return write_core_dataset(tmp_path_factory.mktemp("core") / "dataset")


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def run(main, *args) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of a command line through its main() in this process."""
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main([str(a) for a in args])
    return code, stdout.getvalue(), stderr.getvalue()


def refused(main, *args) -> str:
    """The one line a refused command prints (exit 2, no traceback)."""
    code, _, stderr = run(main, *args)
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in stderr, (code, stderr)
    return lines[0]


def manifest(root) -> dict:
    return json.loads((root / "manifest.json").read_text())


def test_validate_names_the_level_a_dataset_meets(core, tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "aquasim.cli", "validate", str(core)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stdout + result.stderr
    *notes, last = result.stdout.strip().splitlines()
    assert last == f"{core}: valid at level core+stereo+timing, labelled (3 sequences, 12 frames, 36 files checked)"
    assert notes[0].startswith("not complete (") and "'scene' is a required property" in notes[0]
    code, stdout, _ = run(aquasim_main, "validate", core, "--complete")
    assert code == 1 and "frames[0].cam0: 'depth' is a required property" in stdout
    mono = write_core_dataset(tmp_path / "mono", stereo=False, timed=False)
    code, stdout, _ = run(aquasim_main, "validate", mono)
    assert code == 0 and stdout.strip().endswith(
        f"{mono}: valid at level core, labelled (3 sequences, 12 frames, 24 files checked)"
    )


def test_validate_still_checks_every_file_a_core_manifest_names(core, tmp_path):
    broken = write_core_dataset(tmp_path / "broken")
    mask = broken / manifest(broken)["sequences"][1]["frames"][2]["cam0"]["mask"]
    cv2.imwrite(str(mask), (cv2.imread(str(mask), cv2.IMREAD_GRAYSCALE) > 0).astype(np.uint8))  # 0/1, not 0/255
    (broken / manifest(broken)["sequences"][0]["frames"][3]["cam1"]["rgb"]).unlink()
    code, stdout, _ = run(aquasim_main, "validate", broken)
    assert code == 1
    assert f"{mask}: holds [1]; a mask holds only 0 (real) and 255 (virtual)" in stdout
    assert "clip_0/right/000003.png: missing (named by clip_0 frame 3 cam1 rgb)" in stdout


def test_marvis_eval_scores_every_frame_against_the_datasets_masks(core, tmp_path):
    report = tmp_path / "report.json"
    code, stdout, _ = run(
        marvis_main, "eval", "--checkpoint", SHIPPED_WEIGHTS, "--data", core, "--split", "all", "--json", report,
        "--workers", "0", "--cache-dir", tmp_path / "cache",
    )  # fmt: skip
    assert code == 0, stdout
    scored = json.loads(report.read_text())
    width, height = scored["resolution"]  # the shipped model's own: frames and masks are resized to it
    truth = [
        cv2.resize(cv2.imread(str(core / frame["cam0"]["mask"]), cv2.IMREAD_GRAYSCALE), (width, height),
                   interpolation=cv2.INTER_NEAREST) > 127
        for sequence in manifest(core)["sequences"] for frame in sequence["frames"][1:]
    ]  # fmt: skip
    assert scored["samples"] == len(truth) == 9
    assert scored["overall"]["pixels"] == len(truth) * width * height
    assert scored["overall"]["virtual_pixels"] == sum(int(t.sum()) for t in truth)
    assert [row["id"] for row in scored["per_sequence"]] == ["clip_0", "clip_1", "clip_2"]


def test_marvis_predict_writes_a_mask_per_frame_and_scores_them(core, tmp_path):
    code, stdout, _ = run(marvis_main, "predict", "--input", core, "--out", tmp_path / "out", "--runtime", "torch")
    assert code == 0, stdout
    hits = union = 0
    for sequence in manifest(core)["sequences"]:
        for frame in sequence["frames"]:
            predicted = cv2.imread(str(tmp_path / "out" / sequence["id"] / "masks" / f"{frame['index']:06d}.png"), 0)
            truth = cv2.imread(str(core / frame["cam0"]["mask"]), 0)
            assert predicted.shape == truth.shape and set(np.unique(predicted)) <= {0, 255}
            hits += int(((predicted > 0) & (truth > 0)).sum())
            union += int(((predicted > 0) | (truth > 0)).sum())
    assert f"wrote 12 masks under {tmp_path / 'out'}" in stdout
    assert f"IoU {hits / union:.4f} against the dataset's masks" in stdout


def _parameters(state: dict) -> dict:
    """The learned tensors of a state_dict (BatchNorm's running statistics move with every forward in training)."""
    return {k: v.float() for k, v in state.items() if v.is_floating_point() and "running_" not in k}


def test_train_init_fine_tunes_the_shipped_model(core, tmp_path):
    shipped = _parameters(read_checkpoint(SHIPPED_WEIGHTS)["model"])
    common = ["--data", core, "--epochs", "1", "--batch-size", "2", "--workers", "0", "--threads", "1",
              "--cache-dir", tmp_path / "cache"]  # fmt: skip
    code, _, stderr = run(marvis_main, "train", *common, "--init", "--lr", "0", "--out", tmp_path / "still")
    assert code == 0, stderr
    still = read_checkpoint(tmp_path / "still" / "last.pt")
    assert still["train_config"]["init"] == "shipped"
    trained_on = read_checkpoint(SHIPPED_WEIGHTS)["feature_settings"]
    assert [still["train_config"][k] for k in ("image", "lme_windows")] == [
        trained_on["image"],
        trained_on["lme_windows"],
    ]
    kept = _parameters(still["model"])
    assert kept.keys() == shipped.keys() and all(torch.equal(kept[k], shipped[k]) for k in kept)  # lr 0: no step
    code, _, stderr = run(marvis_main, "train", *common, "--init", SHIPPED_WEIGHTS, "--out", tmp_path / "tuned")
    assert code == 0, stderr
    tuned = _parameters(read_checkpoint(tmp_path / "tuned" / "last.pt")["model"])
    assert any(not torch.equal(tuned[k], shipped[k]) for k in tuned)
    line = refused(marvis_main, "train", *common, "--init", "--lme-windows", "3", "--out", tmp_path / "other")
    assert "was trained with lme_windows (7,)" in line


def test_readers_name_the_layer_a_dataset_lacks(tmp_path):
    mono = write_core_dataset(tmp_path / "mono", stereo=False, timed=False)
    line = refused(marvis_main, "train", "--data", mono, "--epochs", "1", "--out", tmp_path / "run")
    assert "sequence clip_0 frame 0 has no cam1 rgb, which the EGC term of training" in line
    assert "--egc-weight 0" in line
    rewritten = manifest(mono)
    rewritten["sequences"][2]["frames"][1]["cam0"]["mask"] = None
    (mono / "manifest.json").write_text(json.dumps(rewritten))
    line = refused(marvis_main, "eval", "--checkpoint", SHIPPED_WEIGHTS, "--data", mono, "--workers", "0")
    assert "sequence clip_2 frame 1 has no cam0 mask, which scoring and training needs" in line
    for verb, *more in (("train-flow", "--out", tmp_path / "flow"), ("flow-eval", "--split", "train")):
        line = refused(marvis_main, verb, "--data", mono, *more)
        assert f"sequence clip_0 frame 0 has no cam0 flow, which marvis {verb} needs" in line
    line = refused(aquasim_main, "export", "rosbag", mono / "clip_0", tmp_path / "bag")
    assert "sequence clip_0 has no fps, which a bag's timestamps need" in line


def test_the_rerun_view_logs_what_the_manifest_names(core, tmp_path):
    code, _, stderr = run(aquasim_main, "view", core, "--sequence", "clip_1", "--out", tmp_path / "core.rrd")
    assert code == 0, stderr
    recording = rrd.load_recording(str(tmp_path / "core.rrd"))
    frames = recording.view(index="frame", contents="/world/**").select().read_all()
    (entry,) = [s for s in manifest(core)["sequences"] if s["id"] == "clip_1"]
    assert frames.column("time").cast(pa.int64()).to_pylist() == [f["timestamp_ns"] for f in entry["frames"]]
    images = {name.split(":")[0] for name in frames.column_names if name.endswith(":ImageBuffer")}
    assert images == {"/world/cam0/rgb", "/world/cam0/mask", "/world/cam1/rgb"}
    for i, frame in enumerate(entry["frames"]):
        mask = cv2.imread(str(core / frame["cam0"]["mask"]), cv2.IMREAD_UNCHANGED)
        (buffer,) = frames.column("/world/cam0/mask:ImageBuffer")[i].as_py()
        np.testing.assert_array_equal(np.frombuffer(bytes(buffer), np.uint8).reshape(mask.shape), mask)
    (projection,) = frames.column("/world/cam1:PinholeProjection")[0].as_py()
    np.testing.assert_allclose(np.reshape(projection, (3, 3)).T, entry["calibration"]["K1"], rtol=1e-7)  # float32


def test_the_rosbag_export_reads_frames_stamps_and_calibration_from_the_manifest(core, tmp_path):
    code, _, stderr = run(aquasim_main, "export", "rosbag", core / "clip_2", tmp_path / "bag", "--mask")
    assert code == 0, stderr
    (entry,) = [s for s in manifest(core)["sequences"] if s["id"] == "clip_2"]
    typestore = get_typestore(Stores.ROS2_JAZZY)
    messages = {}
    with Reader(tmp_path / "bag") as reader:
        for connection, stamp, raw in reader.messages():
            messages.setdefault(connection.topic, []).append(
                (stamp, typestore.deserialize_cdr(raw, connection.msgtype))
            )
    assert set(messages) == {
        "/cam0/image_raw",
        "/cam1/image_raw",
        "/cam0/camera_info",
        "/cam1/camera_info",
        "/cam0/mask",
    }
    stamps = [frame["timestamp_ns"] for frame in entry["frames"]]
    for topic, sent in messages.items():
        assert [t for t, _ in sent] == stamps, topic
    for (_, image), frame in zip(messages["/cam1/image_raw"], entry["frames"]):
        png = cv2.imread(str(core / frame["cam1"]["rgb"]))[..., ::-1]
        assert image.encoding == "rgb8" and bytes(image.data) == np.ascontiguousarray(png).tobytes()
    K, baseline = np.asarray(entry["calibration"]["K1"]), entry["calibration"]["baseline_m"]
    _, info = messages["/cam1/camera_info"][0]
    np.testing.assert_array_equal(info.k.reshape(3, 3), K)
    assert info.p[3] == pytest.approx(-K[0, 0] * baseline, rel=1e-12)
