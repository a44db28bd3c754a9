"""A change of resolution: LME windows that scale with the width, and scoring a checkpoint at a resolution other
than its training one, against masks that follow from the synthetic scene's geometry."""

import hashlib
import json
from dataclasses import asdict

import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from marvis.cli import main
from marvis.data.features import FEATURE_CODE_VERSION, FeatureExtractor, FeatureSettings
from marvis.deploy.export import export_onnx
from marvis.deploy.predict import MaskPredictor
from marvis.errors import MarvisError
from marvis.training.checkpoint import read_checkpoint, save_checkpoint
from marvis.training.evaluate import evaluate
from tests.marvis.lme_reference import reference_lme
from tests.marvis.synthetic_dataset import WATER_ROW_FRACTION


@pytest.mark.parametrize(
    "width, expected", [(192, (7, 3)), (384, (15, 7)), (96, (3, 1)), (960, (35, 15)), (250, (9, 3))]
)
def test_scaled_windows_are_the_nearest_odd_size_to_the_window_times_the_change_of_width(width, expected):
    settings = FeatureSettings(lme_windows=(7, 3), lme_window_width=192)
    assert settings.windows_at(width) == expected
    for window, scaled in zip(settings.lme_windows, expected, strict=True):
        assert scaled % 2 == 1 and abs(scaled - window * width / 192) <= 1
    # Without a reference width the windows are fixed in pixels at every width.
    assert FeatureSettings(lme_windows=(7, 3)).windows_at(width) == (7, 3)


def test_the_extractor_computes_the_lme_with_the_windows_of_the_flows_width():
    rng = np.random.default_rng(0)
    flow = rng.normal(0, 2, (24, 48, 2)).astype(np.float32)
    extractor = FeatureExtractor(FeatureSettings(lme_windows=(3,), lme_window_width=16, egc=False))
    maps = extractor.motion_entropy(flow)  # 48 px wide: 3 * 48 / 16 = 9
    np.testing.assert_allclose(maps[0], reference_lme(flow, window=9, bins=8), atol=1e-4)


def test_a_reference_width_gives_its_own_feature_cache_and_none_keeps_the_old_key():
    fixed, scaled = FeatureSettings(), FeatureSettings(lme_window_width=192)
    assert fixed.key() != scaled.key()
    # The key of settings without the field (nor cues) is the hash of what they were before those existed.
    before = {name: value for name, value in asdict(fixed).items() if name not in ("lme_window_width", "cues")}
    text = json.dumps({"features": before, "code": FEATURE_CODE_VERSION}, sort_keys=True)
    assert fixed.key() == hashlib.sha256(text.encode()).hexdigest()[:16]
    with pytest.raises(MarvisError, match="lme_window_width must be a width in pixels"):
        FeatureSettings(lme_window_width=0)


def test_a_checkpoint_scored_at_twice_its_training_resolution_is_scored_against_the_exact_masks_there(
    trained_run, synthetic_dataset, tmp_path
):
    _, result = trained_run
    payload = read_checkpoint(result.best_checkpoint)
    assert payload["trained_resolution"] == [64, 36]  # as rendered: the run sets no resolution
    common = {"cache_dir": str(tmp_path / "cache"), "workers": 0}
    native = evaluate(result.best_checkpoint, [str(synthetic_dataset)], "test", **common)
    for scale in (False, True):
        report = evaluate(result.best_checkpoint, [str(synthetic_dataset)], "test", resolution=(128, 72),
                          scale_lme_windows=scale, **common)  # fmt: skip
        assert report["resolution"] == [128, 72] and report["lme_windows"] == ([15] if scale else [7])
        # The water fills the lower half of every frame at any resolution: 128 x 72 pixels, half of them virtual.
        overall = report["overall"]
        assert overall["pixels"] == 128 * 72 * report["samples"] == 4 * native["overall"]["pixels"]
        assert overall["virtual_pixels"] == round(72 * (1 - WATER_ROW_FRACTION)) * 128 * report["samples"]
    assert native["lme_windows"] == [7]


def test_scaling_windows_of_a_checkpoint_that_does_not_record_its_resolution_is_refused(
    trained_run, synthetic_dataset, tmp_path, capsys
):
    _, result = trained_run
    older = read_checkpoint(result.best_checkpoint)
    del older["trained_resolution"]
    save_checkpoint(older, tmp_path / "older.pt")
    argv = ["eval", "--checkpoint", str(tmp_path / "older.pt"), "--data", str(synthetic_dataset), "--resolution",
            "128x72", "--scale-lme-windows", "--workers", "0", "--cache-dir", str(tmp_path / "cache")]  # fmt: skip
    assert main(argv) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "does not record the resolution it was trained at" in line
    # Without scaling it is scored at the asked resolution all the same.
    report = evaluate(tmp_path / "older.pt", [str(synthetic_dataset)], "test", resolution=(128, 72),
                      cache_dir=str(tmp_path / "cache"), workers=0)  # fmt: skip
    assert report["resolution"] == [128, 72]


def test_predict_runs_a_model_trained_on_frames_as_rendered_at_their_size_and_older_ones_at_the_frames_own(
    trained_run, synthetic_dataset, tmp_path, capsys
):
    _, result = trained_run
    predictor = MaskPredictor(result.best_checkpoint)
    assert predictor.settings.resolution == (64, 36)
    sequence = sorted(next(synthetic_dataset.rglob("cam0/rgb")).glob("*.png"))[:2]
    assert len(sequence) == 2
    small = [cv2.imread(str(path)) for path in sequence]
    large = [cv2.resize(frame, (128, 72), interpolation=cv2.INTER_LINEAR) for frame in small]
    # The network sees the 128x72 frames area-averaged to 64x36; its logits come back bilinearly enlarged.
    at_training_size = predictor.logits(*(cv2.resize(f, (64, 36), interpolation=cv2.INTER_AREA) for f in large))
    expected = F.interpolate(at_training_size[None, None], size=(72, 128), mode="bilinear", align_corners=False)
    torch.testing.assert_close(predictor.logits(*large), expected[0, 0])
    sidecar = json.loads(export_onnx(result.best_checkpoint, tmp_path / "m.onnx")[1].read_text())
    assert sidecar["resolution"] == [64, 36]
    older = read_checkpoint(result.best_checkpoint)
    del older["trained_resolution"]
    save_checkpoint(older, tmp_path / "older.pt")
    assert MaskPredictor(tmp_path / "older.pt").settings.resolution is None
    # --resolution sets the network's size for any checkpoint.
    assert MaskPredictor(tmp_path / "older.pt", resolution=(32, 18)).settings.resolution == (32, 18)
    argv = ["predict", "--checkpoint", str(tmp_path / "older.pt"), "--input", str(synthetic_dataset),
            "--out", str(tmp_path / "masks"), "--resolution", "32by18"]  # fmt: skip
    assert main(argv) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "resolution must be WIDTHxHEIGHT" in line
