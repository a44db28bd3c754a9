"""eval, predict, export and bench prepare a checkpoint's input alike: frames twice its training size are resized."""

import json
from dataclasses import asdict

import cv2
import pytest
import torch

from marvis.data.manifest import read_manifest
from marvis.data.synthetic import synthetic_sequence
from marvis.deploy.bench import bench, time_pipeline
from marvis.deploy.export import export_onnx
from marvis.deploy.predict import MaskPredictor, predict
from marvis.nn.metrics import PixelCounts
from marvis.training.checkpoint import load_model, read_checkpoint
from marvis.training.evaluate import evaluate, report_json
from tests.marvis.synthetic_dataset import write_dataset

TRAINED = (64, 36)  # the `trained_run` fixture's renders, which it trains on as they are
LARGE = (128, 72)
# predict's masks are its logits bilinearly enlarged to the frames' size, eval counts at the network's on masks taken
# nearest: their IoUs differ only along the region's edges (0.0053 on these frames;
# 2-core Intel Xeon @ 2.60GHz, 2026-12-22).
EDGE_EFFECTS = 0.02


@pytest.fixture(scope="module")
def large_dataset(tmp_path_factory):
    """Two 4-frame test sequences rendered at twice the trained run's resolution."""
    return write_dataset(tmp_path_factory.mktemp("large"), splits=("test", "test"), width=LARGE[0], height=LARGE[1])


def test_eval_scores_at_the_checkpoints_training_resolution_by_default(trained_run, large_dataset, tmp_path):
    _, result = trained_run
    checkpoint = result.best_checkpoint
    assert tuple(read_checkpoint(checkpoint)["trained_resolution"]) == TRAINED
    common = {"cache_dir": str(tmp_path / "cache"), "workers": 0}
    default = evaluate(checkpoint, [str(large_dataset)], "test", **common)
    assert default["resolution"] == list(TRAINED)
    assert default["overall"]["pixels"] == TRAINED[0] * TRAINED[1] * default["samples"] == 64 * 36 * 6
    explicit = evaluate(checkpoint, [str(large_dataset)], "test", resolution=TRAINED, **common)
    assert report_json(default) == report_json(explicit)


def test_eval_and_predict_give_the_same_masks_and_iou_on_frames_of_another_size(trained_run, large_dataset, tmp_path):
    _, result = trained_run
    checkpoint = result.best_checkpoint
    report = evaluate(checkpoint, [str(large_dataset)], "test", cache_dir=str(tmp_path / "cache"), workers=0)
    predictor = MaskPredictor(checkpoint)
    assert report["resolution"] == list(predictor.settings.resolution) == list(TRAINED)
    # The export's sidecar tells other pipelines the same size.
    assert json.loads(export_onnx(checkpoint, tmp_path / "model.onnx")[1].read_text())["resolution"] == list(TRAINED)
    # Independent count: predict's network-resolution masks of every pair (t-1, t), against the true masks taken
    # nearest to that resolution, tallied per sequence here.
    dataset = read_manifest(large_dataset)
    expected, overall = {}, PixelCounts()
    for sequence in dataset.sequences:
        frames = [cv2.imread(str(dataset.path(frame["cam0"]["rgb"]))) for frame in sequence.frames]
        counts = PixelCounts()
        for t in range(1, len(frames)):
            predicted = predictor.network_logits(frames[t - 1], frames[t])[0, 0] > 0
            truth = cv2.imread(str(dataset.path(sequence.frames[t]["cam0"]["mask"])), cv2.IMREAD_GRAYSCALE)
            truth = torch.from_numpy(cv2.resize(truth, TRAINED, interpolation=cv2.INTER_NEAREST) > 127)
            assert predicted.shape == truth.shape == TRAINED[::-1]
            counts.update(predicted, truth)
            overall.update(predicted, truth)
        expected[sequence.id] = asdict(counts)
    for row in report["per_sequence"]:
        assert {key: row[key] for key in expected[row["id"]]} == expected[row["id"]]
    assert sorted(row["id"] for row in report["per_sequence"]) == sorted(expected)
    assert report["overall"]["iou"] == overall.iou()
    # predict's masks at the frames' own size, on the frames eval scores (frame 0, from the flow 1 -> 0, is not one):
    # the same IoU up to the region's edge.
    summary = predict(checkpoint, large_dataset, tmp_path / "out", progress=False)
    assert summary.frames == 8
    written = PixelCounts()
    for sequence in dataset.sequences:
        for t, frame in enumerate(sequence.frames[1:], start=1):
            mask = cv2.imread(str(tmp_path / "out" / sequence.id / "masks" / f"{t:06d}.png"), cv2.IMREAD_GRAYSCALE)
            truth = cv2.imread(str(dataset.path(frame["cam0"]["mask"])), cv2.IMREAD_GRAYSCALE)
            assert mask.shape == truth.shape == LARGE[::-1]
            written.update(torch.from_numpy(mask > 127), torch.from_numpy(truth > 127))
    assert abs(written.iou() - report["overall"]["iou"]) <= EDGE_EFFECTS, (written.iou(), report["overall"]["iou"])


def test_bench_times_the_network_at_the_resolution_predict_runs_it_at(trained_run):
    _, result = trained_run
    predictor, shapes = MaskPredictor(result.best_checkpoint), []

    def network(x):
        shapes.append(tuple(x.shape))
        return predictor.network(x)

    extractor = predictor.extractor
    frames = synthetic_sequence(3, *LARGE)
    time_pipeline(extractor.flow_front_end, extractor.lme, network, frames, resize=extractor.resize)
    assert shapes == [(1, predictor.settings.in_channels, TRAINED[1], TRAINED[0])] * 2
    model, _, _ = load_model(result.best_checkpoint)
    lines = bench(model, predictor.settings, *LARGE, frames=3, compile_network=False, runtimes=["torch"])
    assert "median ms per 128x72 frame, network at 64x36 over 2 pairs" in lines[0]
