"""`marvis predict` on a video, a frame folder and a dataset, in every runtime; one-line errors for bad inputs."""

import cv2
import numpy as np
import pytest
import torch
from sklearn.metrics import jaccard_score

from marvis.cli import main
from marvis.data.features import FeatureExtractor, network_input
from marvis.data.manifest import read_manifest
from marvis.deploy.predict import WARM_UP_FRAMES, Progress, predict
from marvis.training.checkpoint import load_model


def write_video(path, frames: int, width: int, height: int, seed: int = 0):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (width, height))
    rng = np.random.default_rng(seed)
    for _ in range(frames):
        writer.write((rng.random((height, width, 3)) * 255).astype(np.uint8))
    writer.release()
    return path


def read_masks(folder) -> list[np.ndarray]:
    return [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted(folder.glob("*.png"))]


def one_line_error(capsys, argv) -> str:
    assert main([str(a) for a in argv]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_a_video_of_any_size_gives_a_mask_per_frame_and_the_overlay_video(trained_run, tmp_path):
    _, result = trained_run
    width, height, frames = 70, 42, 5  # not the training size (mp4v needs even sizes)
    video = write_video(tmp_path / "clip.mp4", frames, width, height)
    out, overlay = tmp_path / "out", tmp_path / "tinted.mp4"
    argv = ["predict", "--checkpoint", result.last_checkpoint, "--input", video, "--out", out, "--overlay", overlay]
    assert main([str(a) for a in argv]) == 0
    masks = sorted((out / "masks").glob("*.png"))
    assert [m.name for m in masks] == [f"{i:06d}.png" for i in range(frames)]
    for mask in read_masks(out / "masks"):
        assert mask.shape == (height, width) and set(np.unique(mask)) <= {0, 255}
    capture = cv2.VideoCapture(str(overlay))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == frames
    assert (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))) == (width, height)
    assert not list(tmp_path.glob(".*tmp*"))  # the overlay was renamed into place, no temporary is left


def test_every_runtime_writes_the_masks_of_the_pytorch_network(trained_run, synthetic_dataset, tmp_path):
    _, result = trained_run
    checkpoint = result.last_checkpoint
    model, settings, _ = load_model(checkpoint)
    extractor = FeatureExtractor(settings)
    dataset = read_manifest(synthetic_dataset)
    sequence = next(s for s in dataset.sequences if s.split == "test")
    frames = [cv2.imread(str(dataset.path(f["cam0"]["rgb"]))) for f in sequence.frames]
    # Frame 0 pairs with frame 1 (the flow 1 -> 0), every later frame with its predecessor.
    pairs = [(frames[1], frames[0])] + list(zip(frames, frames[1:], strict=False))
    expected = []
    for previous, frame in pairs:
        grays = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in (previous, frame)]
        # The LME in float16, as the feature cache keeps it for training and eval.
        x = network_input(extractor.network_image(frame), extractor.lme_of(*grays).astype(np.float16))[None]
        with torch.no_grad():
            expected.append((model(x)[0, 0] > 0).numpy().astype(np.uint8) * 255)
    for runtime in ("torch", "onnxruntime", "openvino"):
        out = tmp_path / runtime
        predict(checkpoint, synthetic_dataset, out, runtime=runtime, split="test", progress=False)
        written = read_masks(out / sequence.id / "masks")
        assert len(written) == len(expected)
        agreement = np.mean([np.mean(w == e) for w, e in zip(written, expected, strict=True)])
        # ONNX Runtime is float32 like PyTorch; OpenVINO runs bfloat16 on AMX CPUs and may flip a few pixels.
        assert agreement == 1.0 if runtime != "openvino" else agreement > 0.98, (runtime, agreement)


def test_a_dataset_is_predicted_per_sequence_and_scored_against_its_masks(
    trained_run, synthetic_dataset, tmp_path, capsys
):
    _, result = trained_run
    out = tmp_path / "out"
    argv = ["predict", "--checkpoint", result.last_checkpoint, "--input", synthetic_dataset, "--out", out]
    assert main([str(a) for a in argv]) == 0
    printed = capsys.readouterr().out
    dataset = read_manifest(synthetic_dataset)
    predicted, truth = [], []
    for sequence in dataset.sequences:
        masks = read_masks(out / sequence.id / "masks")
        assert len(masks) == len(sequence.frames)
        predicted += [m.ravel() > 127 for m in masks]
        truth += [cv2.imread(str(dataset.path(f["cam0"]["mask"])), 0).ravel() > 127 for f in sequence.frames]
    iou = jaccard_score(np.concatenate(truth), np.concatenate(predicted))
    assert f"wrote {sum(len(s.frames) for s in dataset.sequences)} masks" in printed
    assert f"IoU {iou:.4f}" in printed


def test_a_frame_folder_gives_masks_at_the_frames_size(trained_run, tmp_path):
    _, result = trained_run
    frames_dir = tmp_path / "frames"
    frames_dir.mkdir()
    rng = np.random.default_rng(1)
    for index in range(3):
        cv2.imwrite(str(frames_dir / f"f{index:03d}.png"), (rng.random((41, 71, 3)) * 255).astype(np.uint8))
    summary = predict(result.last_checkpoint, frames_dir, tmp_path / "out", progress=False)
    assert summary.frames == 3 and summary.iou is None and summary.fps > 0
    assert summary.steady_fps is None  # too short to leave a warm-up out
    masks = read_masks(tmp_path / "out" / "masks")
    assert len(masks) == 3 and all(m.shape == (41, 71) for m in masks)


def test_the_progress_line_shows_frames_and_frames_per_second(capsys):
    progress = Progress(total=4, enabled=True)
    for _ in range(4):
        progress.advance()
    progress.close()
    last = capsys.readouterr().err.split("\r")[-1]
    assert "[" + "#" * 20 + "] 4/4 frames" in last and last.strip().endswith("FPS")
    assert float(last.split(",")[-1].split()[0]) > 0


def test_unreadable_or_too_short_inputs_get_one_line_errors(trained_run, tmp_path, capsys):
    _, result = trained_run
    base = ["predict", "--checkpoint", result.last_checkpoint, "--out", tmp_path / "out"]
    broken = tmp_path / "broken.mp4"
    broken.write_bytes(b"\x00" * 1000)
    assert "cannot read video" in one_line_error(capsys, [*base, "--input", broken])
    one_frame = write_video(tmp_path / "one.mp4", 1, 64, 36)
    assert "fewer than two frames" in one_line_error(capsys, [*base, "--input", one_frame])
    single = tmp_path / "single"
    single.mkdir()
    cv2.imwrite(str(single / "000.png"), np.zeros((36, 64, 3), np.uint8))
    assert "fewer than two frames" in one_line_error(capsys, [*base, "--input", single])
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "holds no images" in one_line_error(capsys, [*base, "--input", empty])
    assert "does not exist" in one_line_error(capsys, [*base, "--input", tmp_path / "nowhere.mp4"])
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "000.png").write_bytes(b"not a png")
    (corrupt / "001.png").write_bytes(b"not a png")
    assert "cannot read image" in one_line_error(capsys, [*base, "--input", corrupt])
    video = write_video(tmp_path / "ok.mp4", 3, 64, 36)
    assert "must end in" in one_line_error(capsys, [*base, "--input", video, "--overlay", tmp_path / "o.gif"])
    assert not (tmp_path / "out").exists()  # no error left a mask behind


@pytest.mark.parametrize("runtime", ["onnxruntime", "openvino"])
def test_exported_runtimes_refuse_cuda(trained_run, tmp_path, capsys, runtime):
    if not torch.cuda.is_available():
        pytest.skip("needs a CUDA device to ask for one")
    _, result = trained_run
    video = write_video(tmp_path / "ok.mp4", 3, 64, 36)
    argv = ["predict", "--checkpoint", result.last_checkpoint, "--input", video, "--out", tmp_path / "o"]
    assert "CPU only" in one_line_error(capsys, [*argv, "--runtime", runtime, "--device", "cuda"])


def test_int8_predicts_through_the_cli_calibrated_on_the_checkpoints_train_split(
    trained_run, synthetic_dataset, tmp_path, capsys
):
    _, result, dataset = *trained_run, synthetic_dataset
    base = [
        "predict",
        "--checkpoint",
        result.last_checkpoint,
        "--input",
        dataset,
        "--split",
        "test",
        "--runtime",
        "openvino",
    ]
    assert main([str(a) for a in [*base, "--out", tmp_path / "default"]]) == 0
    assert main([str(a) for a in [*base, "--out", tmp_path / "int8", "--precision", "int8"]]) == 0
    printed = capsys.readouterr().out
    assert sum("IoU" in line for line in printed.splitlines()) == 2
    # INT8 moves logits by its quantisation steps: the masks of OpenVINO's default precision (bfloat16 on CPUs with
    # AMX, float32 elsewhere) and of INT8 agree but for pixels whose logit lies near 0, which this two-epoch
    # model has many of. Measured: 1.0% of the pixels flip on an AMD EPYC (float32 default), whose IoUs differ by
    # 0.015 (a test of IoUs within 0.01 passed on a Sapphire Rapids core and failed there).
    masks = {
        kind: np.stack(
            [cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) for path in sorted((tmp_path / kind).rglob("*.png"))]
        )
        for kind in ("default", "int8")
    }
    assert masks["int8"].shape == masks["default"].shape and masks["int8"].shape[0] > 0
    changed = np.mean(masks["int8"] != masks["default"])
    assert changed < 0.05, changed
    assert "--runtime openvino" in one_line_error(
        capsys,
        [
            str(a)
            for a in [
                "predict",
                "--checkpoint",
                result.last_checkpoint,
                "--input",
                dataset,
                "--out",
                tmp_path / "x",
                "--runtime",
                "torch",
                "--precision",
                "int8",
            ]
        ],
    )
    assert "give --calibration-data" in one_line_error(
        capsys,
        [
            str(a)
            for a in [*base, "--out", tmp_path / "y", "--precision", "int8", "--calibration-data", tmp_path / "nowhere"]
        ],
    )


def test_the_command_line_offers_every_openvino_precision():
    from marvis.cli import OPENVINO_PRECISIONS as CLI_PRECISIONS
    from marvis.deploy.runtimes import OPENVINO_PRECISIONS

    assert CLI_PRECISIONS == OPENVINO_PRECISIONS


def test_the_steady_frame_rate_leaves_the_warm_up_frames_out():
    bar = Progress(None, enabled=False)
    for _ in range(2 * WARM_UP_FRAMES - 1):
        bar.advance()
    assert bar.steady_fps is None
    bar.warm -= 1.0  # as if the frames after the warm-up had taken a second more
    bar.advance()
    assert bar.steady_fps == pytest.approx(WARM_UP_FRAMES / 1.0, rel=0.05)
