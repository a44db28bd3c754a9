"""Motion cues beside the LME (`marvis train --cues`): the maps on a pair of known motion, and a cue model through
training, eval, predict, bench and the export's sidecar, all building its four-channel input alike."""

import json

import cv2
import numpy as np
import pytest

from marvis.data.features import CUES, FeatureExtractor, FeatureSettings, features_input
from marvis.deploy.bench import bench
from marvis.deploy.export import export_onnx
from marvis.deploy.predict import predict
from marvis.errors import MarvisError
from marvis.training.checkpoint import load_model
from marvis.training.evaluate import evaluate
from marvis.training.train import train
from tests.marvis.helpers import tiny_train_config

SHIFT_PX = 2


def shifted_pair(width: int = 96, height: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """A smooth texture and the same texture moved SHIFT_PX to the right: one translation, a homography."""
    texture = cv2.GaussianBlur((np.random.default_rng(0).random((height, width + 8)) * 255).astype(np.uint8), (0, 0), 2)
    previous, current = texture[:, 8:], texture[:, 8 - SHIFT_PX : width + 8 - SHIFT_PX]
    return tuple(cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_GRAY2BGR) for frame in (previous, current))


def test_a_translation_has_its_length_as_flow_magnitude_and_nothing_left_by_the_homography():
    settings = FeatureSettings(cues=CUES, egc=False)
    assert settings.in_channels == 1 + 1 + 2
    features = FeatureExtractor(settings).pair_features(*shifted_pair())
    magnitude, residual = features["cues"].astype(np.float32)
    inner = (slice(12, -12), slice(12, -12))  # DIS is unreliable at the borders
    assert np.median(magnitude[inner]) == pytest.approx(np.tanh(SHIFT_PX), abs=0.05)
    assert np.median(residual[inner]) < 0.1  # the homography explains a translation
    assert features_input(features).shape == (4, 64, 96)


def test_cues_change_the_cache_key_and_an_unknown_cue_is_refused():
    assert FeatureSettings(cues=("flow_magnitude",)).key() != FeatureSettings().key()
    assert FeatureSettings(cues=()).key() == FeatureSettings().key()
    with pytest.raises(MarvisError, match="cues must be distinct names among flow_magnitude, homography_residual"):
        FeatureSettings(cues=("optical_surprise",))


@pytest.fixture(scope="module")
def cue_run(synthetic_dataset, tmp_path_factory):
    config = tiny_train_config(synthetic_dataset, tmp_path_factory.mktemp("cues") / "run", epochs=1, cues=CUES)
    return config, train(config)


def test_a_cue_model_trains_and_eval_predict_bench_and_export_build_its_input_alike(
    cue_run, synthetic_dataset, tmp_path
):
    config, result = cue_run
    model, settings, _ = load_model(result.best_checkpoint)
    assert settings.cues == CUES and settings.in_channels == 4
    report = evaluate(result.best_checkpoint, [str(synthetic_dataset)], "test", cache_dir=config.cache_dir, workers=0)
    summary = predict(result.best_checkpoint, synthetic_dataset, tmp_path / "pred", split="test", progress=False)
    assert summary.iou == pytest.approx(report["overall"]["iou"], abs=0.02)  # predict counts at the frames' size
    lines = bench(model, settings, 64, 36, frames=3, threads=1, compile_network=False, runtimes=["torch"])
    assert any("cues ['flow_magnitude', 'homography_residual']" in line for line in lines)
    _, sidecar = export_onnx(result.best_checkpoint, tmp_path / "cues.onnx")
    described = json.loads(sidecar.read_text())
    assert described["input"]["channels"] == ["gray", "lme_k7", "flow_magnitude", "homography_residual"]
    assert described["cues"]["names"] == list(CUES)
