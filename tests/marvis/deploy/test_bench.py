"""`marvis bench`: every installed runtime timed per stage in one run; the compiled bfloat16 path agrees with
float32."""

import cv2
import numpy as np
import pytest
import torch

from marvis.cli import main
from marvis.data.features import FeatureExtractor, FeatureSettings, network_input
from marvis.data.manifest import read_manifest
from marvis.data.synthetic import synthetic_sequence
from marvis.deploy.bench import STAGES, bench, logits_to_mask, time_pipeline
from marvis.deploy.runtimes import TorchRuntime, installed_runtimes
from marvis.nn.flow import DISFlow
from marvis.nn.lme import LocalMotionEntropy
from marvis.nn.metrics import PixelCounts
from marvis.nn.model import Marvis, MarvisConfig
from marvis.training.checkpoint import load_model

BF16_PROBABILITY_DIFFERENCE = 0.0007  # docs/marvis.md, Speed: bfloat16 vs float32 probabilities (measured 0.00065)


def fps_of(line: str) -> float:
    return float(line.split(" FPS")[0].split("=")[-1])


def test_bench_times_each_stage_in_every_installed_runtime(trained_run, capsys):
    _, result = trained_run
    argv = ["bench", "--checkpoint", str(result.last_checkpoint), "--resolution", "64x36", "--frames", "3"]
    assert main([*argv, "--no-compile"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "1,492,074 parameters" in lines[0]
    rows = [line for line in lines if " FPS" in line and " ms CPU" in line]
    names = [row.split("  flow")[0].strip() for row in rows]
    assert names[0] == "torch eager, float32"
    assert set(installed_runtimes()) == {"torch", "onnxruntime", "openvino"}  # the marvis extra pins both
    # OpenVINO's float32 line is its default on CPUs without bfloat16 units (this AMD EPYC), a second line elsewhere.
    assert "onnxruntime, float32" in names and any(name.startswith("openvino, float32") for name in names)
    for row in rows:
        stages = {name: float(row.split(f"{name} ")[1].split()[0]) for name in ("flow", "LME", "network", "post")}
        total = float(row.split("total ")[1].split()[0])
        assert all(value >= 0 for value in stages.values()) and stages["network"] > 0
        assert 1000 / fps_of(row) == pytest.approx(total, abs=0.06)  # total is printed to 0.1 ms
    fastest = lines[-1]
    best_row = max(rows, key=fps_of)
    assert fastest.startswith("fastest here: ") and best_row.split("  flow")[0].strip() in fastest


def test_one_runtime_can_be_chosen(trained_run, capsys):
    _, result = trained_run
    argv = ["bench", "--checkpoint", str(result.last_checkpoint), "--resolution", "64x36", "--frames", "2"]
    assert main([*argv, "--runtime", "onnxruntime"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if " FPS" in line and " ms CPU" in line]
    assert [row.split("  flow")[0].strip() for row in rows] == ["onnxruntime, float32"]


def test_stage_times_add_up_and_post_processing_yields_masks_at_the_frame_size():
    frames = synthetic_sequence(4, 80, 48)
    network = TorchRuntime(Marvis(MarvisConfig(in_channels=2)))
    times = time_pipeline(DISFlow(), LocalMotionEntropy(), network, frames)
    assert set(times) == {*STAGES, "total", "wall", "best"}
    assert all(times[name] >= 0 for name in STAGES) and times["total"] >= times["best"] > 0
    # logits at half the size come back as a 0/255 mask at the frame's size, virtual where logit > 0
    logits = torch.tensor([[[[-1.0, 2.0], [3.0, -4.0]]]])
    np.testing.assert_array_equal(logits_to_mask(logits, (2, 2)), [[[0, 255], [255, 0]]])
    assert logits_to_mask(logits, (4, 4)).shape == (1, 4, 4)


def test_bench_lines_cover_flow_lme_network_and_post():
    lines = bench(
        Marvis(MarvisConfig(in_channels=2)),
        FeatureSettings(),
        64,
        36,
        frames=3,
        compile_network=False,
        runtimes=["torch"],
    )
    row = lines[1]
    for stage in ("flow", "LME", "network", "post", "total"):
        assert f"{stage} " in row
    assert lines[-1].startswith("fastest here: torch eager, float32")


@pytest.mark.slow  # two torch.compile runs: about a minute and a half on one busy core
def test_compiled_bfloat16_path_agrees_with_float32(trained_run, synthetic_dataset):
    # The documented claim, as bench/marvis_speed.py measures it: an untrained network, a 960x540 input.
    torch.manual_seed(0)
    untrained = Marvis(MarvisConfig(in_channels=2)).eval()
    x = torch.rand(1, 2, 540, 960)
    eager = torch.sigmoid(TorchRuntime(untrained)(x))
    compiled = torch.sigmoid(TorchRuntime(untrained, compiled=True, autocast_dtype=torch.bfloat16)(x))
    assert (compiled - eager).abs().max().item() <= BF16_PROBABILITY_DIFFERENCE
    # The trained tiny model on the synthetic test split: the same masks' IoU, within the same margin.
    _, result = trained_run
    model, settings, _ = load_model(result.last_checkpoint)
    extractor = FeatureExtractor(settings)
    dataset = read_manifest(synthetic_dataset)
    inputs, truths = [], []
    for sequence in (s for s in dataset.sequences if s.split == "test"):
        for previous, current in zip(sequence.frames, sequence.frames[1:], strict=False):
            _, gray_prev = extractor.read_frame(dataset.path(previous["cam0"]["rgb"]))
            bgr, gray = extractor.read_frame(dataset.path(current["cam0"]["rgb"]))
            inputs.append(network_input(extractor.network_image(bgr), extractor.lme_of(gray_prev, gray)))
            mask = cv2.imread(str(dataset.path(current["cam0"]["mask"])), cv2.IMREAD_GRAYSCALE)
            truths.append(torch.from_numpy(extractor.resize(mask, cv2.INTER_NEAREST) > 127))
    x, truth = torch.stack(inputs), torch.stack(truths)
    ious = {}
    for name, runtime in (
        ("float32", TorchRuntime(model)),
        ("bfloat16", TorchRuntime(model, compiled=True, autocast_dtype=torch.bfloat16)),
    ):
        ious[name] = PixelCounts().update(runtime(x)[:, 0] > 0, truth).iou()
    assert abs(ious["bfloat16"] - ious["float32"]) <= BF16_PROBABILITY_DIFFERENCE, ious
