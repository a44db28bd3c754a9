"""The training objective (paper Eqs. 2, 4, 5, 6): BCE, Dice, EGC and their weighted sum.

All losses take logits (positive = virtual), never probabilities, so no log(0) can occur:
BCE uses the log-sum-exp form and 1 - sigmoid(x) is computed as sigmoid(-x).
"""

from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F


def _check_same_shape(logits: torch.Tensor, other: torch.Tensor, name: str) -> None:
    if logits.shape != other.shape:
        raise ValueError(f"{name} must have the logits' shape {tuple(logits.shape)}, got {tuple(other.shape)}")


def bce_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 4: binary cross-entropy averaged over all pixels; target 1 = virtual."""
    _check_same_shape(logits, target, "target")
    return F.binary_cross_entropy_with_logits(logits, target.to(logits.dtype))


def dice_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Eq. 5 per image, 1 - 2 sum(y p) / (sum y^2 + sum p^2), averaged over the batch.

    Per image so that an image with a small virtual region weighs as much as one with a large one;
    an image with neither target nor prediction mass scores 0 (perfect) rather than 0 / 0.
    """
    _check_same_shape(logits, target, "target")
    probability = torch.sigmoid(logits).flatten(1)
    target = target.to(logits.dtype).flatten(1)
    overlap = (probability * target).sum(dim=1)
    mass = (probability * probability).sum(dim=1) + (target * target).sum(dim=1)
    return torch.where(mass > 0, 1 - 2 * overlap / mass.clamp_min(torch.finfo(mass.dtype).tiny), 0.0).mean()


def egc_loss(logits: torch.Tensor, epipolar_error: torch.Tensor) -> torch.Tensor:
    """Eq. 2: sum((1 - y_hat) E) / count((1 - y_hat) E != 0), and 0 where no such pixel exists.

    y_hat is the predicted virtual probability, so the loss grows where the network calls a
    keypoint real although its stereo match breaks the epipolar constraint.
    """
    _check_same_shape(logits, epipolar_error, "epipolar_error")
    weighted = torch.sigmoid(-logits) * epipolar_error.to(logits.dtype)
    count = torch.count_nonzero(weighted.detach())
    return weighted.sum() / count.clamp_min(1)


class LossTerms(NamedTuple):
    total: torch.Tensor
    bce: torch.Tensor
    dice: torch.Tensor
    egc: torch.Tensor


@dataclass(frozen=True)
class MarvisLoss:
    """Eq. 6: lambda_B BCE + lambda_D Dice + lambda_E EGC (EGC only where a stereo error map exists)."""

    bce_weight: float = 0.8
    dice_weight: float = 0.1
    egc_weight: float = 0.1

    def __post_init__(self):
        if min(self.bce_weight, self.dice_weight, self.egc_weight) < 0:
            raise ValueError(f"loss weights must be >= 0, got {self}")

    def __call__(
        self, logits: torch.Tensor, target: torch.Tensor, epipolar_error: torch.Tensor | None = None
    ) -> LossTerms:
        bce = bce_loss(logits, target)
        dice = dice_loss(logits, target)
        egc = logits.new_zeros(()) if epipolar_error is None else egc_loss(logits, epipolar_error)
        total = self.bce_weight * bce + self.dice_weight * dice + self.egc_weight * egc
        return LossTerms(total, bce, dice, egc)
