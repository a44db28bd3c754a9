"""A change of resolution: LME windows that scale with the width, and scoring a checkpoint at a resolution other
than its training one, against masks that follow from the synthetic scene's geometry."""

import hashlib
import json
import subprocess
import sys
from dataclasses import asdict

import numpy as np
import pytest

from marvis.checkpoint import read_checkpoint, save_checkpoint
from marvis.data import FEATURE_CODE_VERSION, FeatureExtractor, FeatureSettings
from marvis.errors import MarvisError
from marvis.evaluate import evaluate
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
    # The key of settings without the field is the hash of what they were before it existed.
    before = {name: value for name, value in asdict(fixed).items() if name != "lme_window_width"}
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
    trained_run, synthetic_dataset, tmp_path
):
    _, result = trained_run
    older = read_checkpoint(result.best_checkpoint)
    del older["trained_resolution"]
    save_checkpoint(older, tmp_path / "older.pt")
    done = subprocess.run(
        [sys.executable, "-m", "marvis.cli", "eval", "--checkpoint", str(tmp_path / "older.pt"), "--data",
         str(synthetic_dataset), "--resolution", "128x72", "--scale-lme-windows", "--workers", "0",
         "--cache-dir", str(tmp_path / "cache")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert "does not record the resolution it was trained at" in done.stderr
    # Without scaling it is scored at the asked resolution all the same.
    report = evaluate(tmp_path / "older.pt", [str(synthetic_dataset)], "test", resolution=(128, 72),
                      cache_dir=str(tmp_path / "cache"), workers=0)  # fmt: skip
    assert report["resolution"] == [128, 72]
