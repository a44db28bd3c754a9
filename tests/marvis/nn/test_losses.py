"""The losses against values worked out by hand, at extreme logits, and with nothing to average."""

import math

import pytest
import torch

from marvis.nn.losses import MarvisLoss, bce_loss, dice_loss, egc_loss

# Logits 0, ln 3, -ln 3, 0 give probabilities 1/2, 3/4, 1/4, 1/2.
LOGITS = torch.tensor([0.0, math.log(3), -math.log(3), 0.0]).view(1, 1, 2, 2)
TARGET = torch.tensor([1.0, 1.0, 0.0, 0.0]).view(1, 1, 2, 2)
ERROR = torch.tensor([0.5, 0.0, 1.0, 0.25]).view(1, 1, 2, 2)

# BCE: -ln(1/2), -ln(3/4), -ln(3/4), -ln(1/2), averaged.
EXPECTED_BCE = (2 * math.log(2) + 2 * math.log(4 / 3)) / 4
# Dice: sum y p = 1/2 + 3/4; sum y^2 = 2; sum p^2 = 1/4 + 9/16 + 1/16 + 1/4 = 9/8; 1 - 2.5 / 3.125.
EXPECTED_DICE = 0.2
# EGC: (1 - p) E = 1/4, 0, 3/4, 1/8; three non-zero pixels; 9/8 / 3.
EXPECTED_EGC = 0.375


def test_bce_matches_hand_computed_value():
    assert bce_loss(LOGITS, TARGET).item() == pytest.approx(EXPECTED_BCE, abs=1e-6)


def test_dice_matches_hand_computed_value():
    assert dice_loss(LOGITS, TARGET).item() == pytest.approx(EXPECTED_DICE, abs=1e-6)


def test_dice_is_averaged_per_image():
    # The second image is predicted perfectly (p = 1 on an all-virtual target): Dice 0.
    logits = torch.cat([LOGITS, torch.full((1, 1, 2, 2), 50.0)])
    target = torch.cat([TARGET, torch.ones(1, 1, 2, 2)])
    assert dice_loss(logits, target).item() == pytest.approx(EXPECTED_DICE / 2, abs=1e-6)


def test_egc_matches_hand_computed_value():
    assert egc_loss(LOGITS, ERROR).item() == pytest.approx(EXPECTED_EGC, abs=1e-6)


def test_egc_is_zero_without_keypoints_and_still_differentiable():
    logits = LOGITS.clone().requires_grad_()
    loss = egc_loss(logits, torch.zeros_like(ERROR))
    loss.backward()
    assert loss.item() == 0.0 and torch.isfinite(logits.grad).all()


def test_egc_pushes_predictions_at_inconsistent_keypoints_towards_virtual():
    logits = LOGITS.clone().requires_grad_()
    egc_loss(logits, ERROR).backward()
    assert (logits.grad[ERROR > 0] < 0).all() and (logits.grad[ERROR == 0] == 0).all()


def test_weighted_sum_uses_the_papers_weights():
    terms = MarvisLoss()(LOGITS, TARGET, ERROR)
    expected = 0.8 * EXPECTED_BCE + 0.1 * EXPECTED_DICE + 0.1 * EXPECTED_EGC
    assert terms.total.item() == pytest.approx(expected, abs=1e-6)
    assert (terms.bce.item(), terms.dice.item(), terms.egc.item()) == pytest.approx(
        (EXPECTED_BCE, EXPECTED_DICE, EXPECTED_EGC), abs=1e-6
    )


def test_weights_are_configurable_and_egc_is_skipped_without_stereo():
    terms = MarvisLoss(bce_weight=1.0, dice_weight=2.0, egc_weight=5.0)(LOGITS, TARGET)
    assert terms.egc.item() == 0.0
    assert terms.total.item() == pytest.approx(EXPECTED_BCE + 2 * EXPECTED_DICE, abs=1e-6)
    with pytest.raises(ValueError, match=">= 0"):
        MarvisLoss(dice_weight=-0.1)


def test_extreme_logits_stay_finite():
    logits = torch.tensor([1000.0, -1000.0, 1000.0, -1000.0]).view(1, 1, 2, 2).requires_grad_()
    target = torch.tensor([1.0, 0.0, 0.0, 1.0]).view(1, 1, 2, 2)
    terms = MarvisLoss()(logits, target, ERROR)
    terms.total.backward()
    # Two confident right answers cost 0, two confident wrong ones cost |logit| each.
    assert terms.bce.item() == pytest.approx(500.0)
    assert torch.isfinite(terms.total) and torch.isfinite(logits.grad).all()


def test_shape_mismatch_is_refused_with_a_clear_message():
    with pytest.raises(ValueError, match="logits' shape"):
        bce_loss(LOGITS, TARGET.view(1, 4))
    with pytest.raises(ValueError, match="epipolar_error"):
        egc_loss(LOGITS, ERROR[..., :1])
