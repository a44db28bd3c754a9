"""The pixel metrics against scikit-learn's, which computes them independently from the label arrays."""

import math

import numpy as np
import pytest
import torch
from sklearn.metrics import f1_score, jaccard_score, precision_score, recall_score

from marvis.nn.metrics import PixelCounts


def sklearn_metrics(predicted: np.ndarray, target: np.ndarray) -> dict:
    y_pred, y_true = predicted.ravel().astype(int), target.ravel().astype(int)
    return {
        # jaccard_score has no NaN option; the other three do.
        "iou": jaccard_score(y_true, y_pred, zero_division=0.0),
        "f1": f1_score(y_true, y_pred, zero_division=np.nan),
        "precision": precision_score(y_true, y_pred, zero_division=np.nan),
        "recall": recall_score(y_true, y_pred, zero_division=np.nan),
    }


def test_counts_accumulated_over_batches_of_any_size_match_sklearn_on_all_pixels():
    rng = np.random.default_rng(0)
    counts, predictions, targets = PixelCounts(), [], []
    for batch, height, width in ((2, 9, 13), (1, 9, 13), (3, 9, 13)):
        target = rng.random((batch, 1, height, width)) < 0.3
        # Predictions correlated with the target, so that all four counts are large.
        predicted = np.where(rng.random(target.shape) < 0.8, target, ~target)
        counts.update(torch.from_numpy(predicted), torch.from_numpy(target))
        predictions.append(predicted.ravel())
        targets.append(target.ravel())
    reference = sklearn_metrics(np.concatenate(predictions), np.concatenate(targets))
    summary = counts.summary()
    for name, value in reference.items():
        assert summary[name] == pytest.approx(value, abs=1e-12), name
    assert summary["pixels"] == sum(len(t) for t in targets)
    assert summary["virtual_pixels"] == sum(int(t.sum()) for t in targets)


def test_micro_average_is_not_the_mean_of_per_image_scores():
    # A large well-segmented image and a tiny badly segmented one: micro weighs pixels, not images.
    big_target = np.zeros((1, 1, 20, 20), bool)
    big_target[..., :10, :] = True
    small_target = np.zeros((1, 1, 20, 20), bool)
    small_target[..., 0, 0] = True
    small_predicted = np.zeros_like(small_target)
    small_predicted[..., 1, 1] = True
    counts = PixelCounts()
    counts.update(torch.from_numpy(big_target), torch.from_numpy(big_target))
    counts.update(torch.from_numpy(small_predicted), torch.from_numpy(small_target))
    micro = sklearn_metrics(np.concatenate([big_target, small_predicted]), np.concatenate([big_target, small_target]))
    assert counts.iou() == pytest.approx(micro["iou"]) == pytest.approx(200 / 202)
    assert counts.iou() != pytest.approx((1.0 + 0.0) / 2)


def test_undefined_metrics_are_nan_like_sklearn_with_zero_division_nan():
    nothing = torch.zeros(1, 1, 4, 4, dtype=torch.bool)
    counts = PixelCounts().update(nothing, nothing)
    reference = sklearn_metrics(nothing.numpy(), nothing.numpy())
    for name in ("f1", "precision", "recall"):
        assert math.isnan(getattr(counts, name)()) and math.isnan(reference[name])
    # sklearn's IoU here is whatever zero_division says, i.e. undefined.
    y = nothing.numpy().ravel().astype(int)
    assert jaccard_score(y, y, zero_division=0.0) != jaccard_score(y, y, zero_division=1.0)
    assert math.isnan(counts.iou())


def test_shape_mismatch_is_refused():
    with pytest.raises(ValueError, match="shape"):
        PixelCounts().update(torch.zeros(1, 1, 4, 4), torch.zeros(1, 1, 4, 5))
