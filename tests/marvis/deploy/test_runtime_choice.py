"""`--runtime auto` (marvis/deploy/auto.py): the measured order on given CPUs, never an emulated bfloat16, what this
CPU reports against /proc/cpuinfo, and every runtime's masks against eager float32's within the parity tolerance of
the README and docs/marvis.md (Prediction): the float32 runtimes write the same masks, bfloat16 and INT8 flip at
most 2 % of the pixels."""

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from marvis.cli import main
from marvis.data.features import FeatureExtractor, network_input
from marvis.data.manifest import read_manifest
from marvis.deploy.auto import CpuFeatures, choose_runtime, cpu_features, installed_packages, refuse_emulated
from marvis.deploy.export import onnx_bytes
from marvis.deploy.predict import predict
from marvis.deploy.quantize import int8_model, synthetic_calibration
from marvis.errors import MarvisError
from marvis.training.checkpoint import load_model, read_checkpoint, save_checkpoint

LOW_PRECISION_FLIPS = 0.02  # README and docs/marvis.md, Prediction: the share of pixels bfloat16 or INT8 may flip
EVERYTHING = {"torch", "onnxruntime", "openvino", "nncf"}
SAPPHIRE_RAPIDS = CpuFeatures("Sapphire Rapids Xeon", amx=True, avx512_bf16=True, vnni=True, openvino=("BF16", "INT8"))
EPYC_ZEN4 = CpuFeatures("AMD EPYC with AVX512-BF16", amx=False, avx512_bf16=True, vnni=True, openvino=("BF16", "INT8"))
XEON_VNNI = CpuFeatures("Xeon with VNNI, no BF16", amx=False, avx512_bf16=False, vnni=True, openvino=("FP32", "INT8"))
EPYC_AVX2 = CpuFeatures("AMD EPYC without AVX-512", amx=False, avx512_bf16=False, vnni=False, openvino=("FP32", "INT8"))


def test_the_measured_order_on_cpus_with_and_without_bfloat16_units():
    choice = choose_runtime(SAPPHIRE_RAPIDS, EVERYTHING, "frames")  # bfloat16 on AMX, INT8 0.91x its speed
    assert (choice.runtime, choice.precision) == ("openvino", "bf16")
    for cpu in (EPYC_ZEN4, XEON_VNNI, EPYC_AVX2):  # INT8 ran fastest on each CPU without AMX that was measured
        choice = choose_runtime(cpu, EVERYTHING, "frames")
        assert (choice.runtime, choice.precision) == ("openvino", "int8") and "calibrated on frames" in choice.reason
    # No calibration inputs or no NNCF: OpenVINO in its own precision, which is float32 without bfloat16 units.
    for installed, calibration in ((EVERYTHING, None), (EVERYTHING - {"nncf"}, "frames")):
        choice = choose_runtime(XEON_VNNI, installed, calibration)
        assert (choice.runtime, choice.precision) == ("openvino", "default") and "float32" in choice.reason
    assert "bfloat16" in choose_runtime(EPYC_ZEN4, EVERYTHING, None).reason
    assert choose_runtime(XEON_VNNI, {"torch", "onnxruntime"}, "frames").runtime == "onnxruntime"
    assert choose_runtime(XEON_VNNI, {"torch"}, "frames").runtime == "torch"
    assert choose_runtime(SAPPHIRE_RAPIDS, EVERYTHING, "frames", device="cuda").runtime == "torch"
    line = choose_runtime(XEON_VNNI, EVERYTHING, "frames").line()
    assert line.startswith("runtime auto: openvino int8 (") and "\n" not in line


@pytest.mark.parametrize("cpu", [XEON_VNNI, EPYC_AVX2], ids=lambda cpu: cpu.name)
def test_auto_never_chooses_bfloat16_where_the_cpu_would_emulate_it(cpu):
    for installed in (EVERYTHING, EVERYTHING - {"nncf"}, {"torch", "openvino"}, {"torch", "onnxruntime"}, {"torch"}):
        for calibration in ("frames", None):
            choice = choose_runtime(cpu, installed, calibration)
            assert choice.precision != "bf16" and "bfloat16" not in choice.reason, (installed, choice)
    figure = r"bfloat16 would be emulated: OpenVINO's bfloat16 network took [\d.]+x float32's time \(\d+ against"
    with pytest.raises(MarvisError, match=figure):
        refuse_emulated(cpu, "openvino", "bf16")
    refuse_emulated(cpu, "openvino", "f32")
    refuse_emulated(EPYC_ZEN4, "openvino", "bf16")  # AVX512-BF16 units: native, allowed


def test_this_cpu_is_reported_as_proc_cpuinfo_says_and_auto_follows_it():
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.is_file():
        pytest.skip("needs /proc/cpuinfo to check the CPU's flags against")
    flags = set(next(line for line in cpuinfo.read_text().splitlines() if line.startswith("flags")).split())
    features = cpu_features()
    assert (features.amx, features.avx512_bf16, features.vnni) == (
        "amx_tile" in flags, "avx512_bf16" in flags, "avx512_vnni" in flags,
    )  # fmt: skip
    installed = installed_packages()
    assert "openvino" in installed and "nncf" in installed  # the marvis extra pins both
    choice = choose_runtime(features, installed, "frames")
    if not features.native_bfloat16:
        assert choice.precision != "bf16" and "BF16" not in features.openvino
    expected = ("openvino", "bf16") if features.amx else ("openvino", "int8")
    assert (choice.runtime, choice.precision) == expected


@pytest.fixture(scope="module")
def eager_masks(trained_run, synthetic_dataset):
    """The trained network's masks of the test sequence, from its plain float32 forward pass: 0/255 per frame."""
    checkpoint = trained_run[1].last_checkpoint
    model, settings, _ = load_model(checkpoint)
    extractor = FeatureExtractor(settings)
    dataset = read_manifest(synthetic_dataset)
    sequence = next(s for s in dataset.sequences if s.split == "test")
    frames = [cv2.imread(str(dataset.path(f["cam0"]["rgb"]))) for f in sequence.frames]
    masks = []
    for previous, frame in [(frames[1], frames[0]), *zip(frames, frames[1:], strict=False)]:  # frame 0: flow 1 -> 0
        features = extractor.pair_features(previous, frame)
        with torch.no_grad():
            logits = model(network_input(features["image"], features["lme"])[None])
        masks.append((logits[0, 0] > 0).numpy().astype(np.uint8) * 255)
    return checkpoint, sequence.id, np.stack(masks)


def written(out: Path, sequence_id: str) -> np.ndarray:
    return np.stack([cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted((out / sequence_id / "masks").glob("*"))])


@pytest.fixture(scope="module")
def int8_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("int8_cache")


@pytest.mark.parametrize(
    "runtime, precision",
    [("torch", "default"), ("onnxruntime", "default"), ("openvino", "f32"), ("openvino", "int8"), ("auto", "default")],
)
def test_each_runtime_writes_the_eager_float32_masks_within_the_parity_tolerance(
    eager_masks, synthetic_dataset, int8_cache, tmp_path, runtime, precision
):
    checkpoint, sequence_id, expected = eager_masks
    lines = []
    summary = predict(
        checkpoint, synthetic_dataset, tmp_path, runtime=runtime, split="test", progress=False, precision=precision,
        log=lines.append, int8_cache=int8_cache,
    )  # fmt: skip
    masks = written(tmp_path, sequence_id)
    assert masks.shape == expected.shape
    flipped = np.mean(masks != expected)
    low_precision = summary.runtime.endswith(("int8", "bfloat16"))
    assert flipped <= (LOW_PRECISION_FLIPS if low_precision else 0.0), (summary.runtime, flipped)
    assert len(lines) == (runtime == "auto")
    if runtime == "auto":  # the one line says what ran, and the checkpoint's own training data calibrated INT8
        assert lines[0].startswith(f"runtime auto: {summary.runtime} (")
        if summary.runtime == "openvino int8":
            assert f"the train split of {synthetic_dataset}" in lines[0]


def test_without_its_training_data_int8_reuses_a_model_calibrated_before_and_never_synthetic_frames(
    eager_masks, synthetic_dataset, tmp_path
):
    checkpoint, sequence_id, expected = eager_masks
    moved = read_checkpoint(checkpoint)
    moved["train_config"] = {**moved["train_config"], "data": (str(tmp_path / "elsewhere"),)}
    save_checkpoint(moved, tmp_path / "moved.pt")
    model, settings, _ = load_model(tmp_path / "moved.pt")
    cache = tmp_path / "int8_cache"
    # A model calibrated on synthetic frames (as the bench times INT8) is never reused for masks.
    int8_model(onnx_bytes(model, settings.in_channels), synthetic_calibration(settings, 2), cache)

    def run(name, **options):
        lines = []
        summary = predict(tmp_path / "moved.pt", synthetic_dataset, tmp_path / name, split="test", progress=False,
                          log=lines.append, int8_cache=cache, **options)  # fmt: skip
        return summary, lines[0], written(tmp_path / name, sequence_id)

    summary, line, masks = run("none", runtime="auto")
    assert summary.runtime != "openvino int8" and "no INT8: its training data" in line and "--calibration-data" in line
    assert np.mean(masks != expected) <= (LOW_PRECISION_FLIPS if summary.runtime.endswith("bfloat16") else 0.0)
    with pytest.raises(MarvisError, match="int8 calibrates on a dataset's train split: its training data .* not on"):
        run("refused", runtime="openvino", precision="int8")
    if cpu_features().amx:
        pytest.skip("auto chooses bfloat16 on AMX, not INT8")
    summary, line, calibrated = run("once", runtime="auto", calibration_data=[synthetic_dataset])
    assert summary.runtime == "openvino int8" and f"the train split of {synthetic_dataset}" in line
    summary, line, reused = run("again", runtime="auto")
    assert (
        summary.runtime == "openvino int8"
        and "earlier (cached as marvis-int8-" in line
        and str(synthetic_dataset) in line
    )
    np.testing.assert_array_equal(reused, calibrated)  # the same quantised model
    assert np.mean(reused != expected) <= LOW_PRECISION_FLIPS


def test_frames_kept_beside_a_checkpoint_calibrate_int8_where_its_training_data_is_gone(
    eager_masks, synthetic_dataset, tmp_path, capsys
):
    """As a fresh install of the shipped model finds it: no dataset on disk, no INT8 cache, the frame pairs that
    `marvis calibrate` (or `marvis pack`) kept beside the checkpoint."""
    checkpoint, sequence_id, expected = eager_masks
    moved = read_checkpoint(checkpoint)
    moved["train_config"] = {**moved["train_config"], "data": (str(tmp_path / "elsewhere"),)}
    save_checkpoint(moved, tmp_path / "moved.pt")
    cache = tmp_path / "int8_cache"
    argv = ["calibrate", "--checkpoint", tmp_path / "moved.pt", "--data", synthetic_dataset, "--pairs", "4"]
    assert main([*map(str, argv), "--int8-cache", str(cache)]) == 0
    frames_file = tmp_path / "moved.calibration.npz"
    assert f"wrote {frames_file} (4 pairs of the train split of {synthetic_dataset}" in capsys.readouterr().out
    # The kept pairs are the dataset's own train frames, (t-1, t), at the network's resolution (64x36 here).
    dataset = read_manifest(synthetic_dataset)
    train_pairs = [
        tuple(cv2.imread(str(dataset.path(s.frames[t + k]["cam0"]["rgb"]))) for k in (-1, 0))
        for s in dataset.sequences
        if s.split == "train"
        for t in range(1, len(s.frames))
    ]
    with np.load(frames_file) as arrays:
        kept = arrays["frames"]
    assert kept.shape == (4, 2, 36, 64, 3)
    assert all(any(np.array_equal(pair[0], a) and np.array_equal(pair[1], b) for a, b in train_pairs) for pair in kept)
    shutil.rmtree(cache)  # nothing calibrated before: predict calibrates on the kept frames itself
    lines = []
    summary = predict(tmp_path / "moved.pt", synthetic_dataset, tmp_path / "out", runtime="auto", split="test",
                      progress=False, log=lines.append, int8_cache=cache)  # fmt: skip
    if cpu_features().amx:
        pytest.skip("auto chooses bfloat16 on AMX, not INT8")
    assert summary.runtime == "openvino int8" and f"kept in {frames_file}" in lines[0], lines
    assert np.mean(written(tmp_path / "out", sequence_id) != expected) <= LOW_PRECISION_FLIPS
    frames_file.write_bytes(b"not an npz")
    with pytest.raises(MarvisError, match="not calibration frames"):
        predict(tmp_path / "moved.pt", synthetic_dataset, tmp_path / "bad", runtime="auto", split="test")


def test_the_command_line_prints_its_choice_in_one_line_and_refuses_emulated_bfloat16(
    eager_masks, synthetic_dataset, tmp_path, capsys
):
    checkpoint = eager_masks[0]
    argv = ["predict", "--checkpoint", checkpoint, "--input", synthetic_dataset, "--split", "test", "--out", tmp_path]
    assert main([str(a) for a in argv]) == 0
    printed = [line for line in capsys.readouterr().out.splitlines() if not line.startswith(("Statistics", "Applying"))]
    assert printed[0].startswith("runtime auto: ") and printed[-1].startswith("wrote ")
    if cpu_features().native_bfloat16:
        pytest.skip("this CPU has bfloat16 units: OpenVINO bfloat16 is native here")
    argv = [str(a) for a in [*argv[:-1], tmp_path / "bf16", "--runtime", "openvino", "--precision", "bf16"]]
    assert main(argv) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "bfloat16 would be emulated" in error[0] and "ms" in error[0], error
    assert not (tmp_path / "bf16").exists()
