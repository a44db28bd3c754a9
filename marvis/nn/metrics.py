"""IoU, F1, precision and recall of the virtual class, micro-averaged over every pixel of a split.

Micro averaging (sum the pixel counts of all images, then divide) weighs each pixel once, so a
frame with a large virtual region counts more than one with a sliver, as in the paper's tables.
A metric whose denominator is 0 (e.g. IoU over frames with no virtual pixel, predicted or true)
is undefined and reported as NaN rather than as a made-up 0 or 1.
"""

from dataclasses import dataclass

import torch


@dataclass
class PixelCounts:
    """Confusion counts of the virtual class (positive = virtual)."""

    true_positive: int = 0
    false_positive: int = 0
    false_negative: int = 0
    true_negative: int = 0

    def update(self, predicted_virtual: torch.Tensor, is_virtual: torch.Tensor) -> "PixelCounts":
        predicted, target = predicted_virtual.bool(), is_virtual.bool()
        if predicted.shape != target.shape:
            raise ValueError(f"prediction {tuple(predicted.shape)} and target {tuple(target.shape)} differ in shape")
        self.true_positive += int((predicted & target).sum())
        self.false_positive += int((predicted & ~target).sum())
        self.false_negative += int((~predicted & target).sum())
        self.true_negative += int((~predicted & ~target).sum())
        return self

    def __add__(self, other: "PixelCounts") -> "PixelCounts":
        return PixelCounts(*(a + b for a, b in zip(self.as_list(), other.as_list(), strict=True)))

    def as_list(self) -> list[int]:
        return [self.true_positive, self.false_positive, self.false_negative, self.true_negative]

    @property
    def pixels(self) -> int:
        return sum(self.as_list())

    def iou(self) -> float:
        return _ratio(self.true_positive, self.true_positive + self.false_positive + self.false_negative)

    def precision(self) -> float:
        return _ratio(self.true_positive, self.true_positive + self.false_positive)

    def recall(self) -> float:
        return _ratio(self.true_positive, self.true_positive + self.false_negative)

    def f1(self) -> float:
        return _ratio(2 * self.true_positive, 2 * self.true_positive + self.false_positive + self.false_negative)

    def summary(self) -> dict[str, float | int]:
        return {
            "iou": self.iou(),
            "f1": self.f1(),
            "precision": self.precision(),
            "recall": self.recall(),
            "pixels": self.pixels,
            "virtual_pixels": self.true_positive + self.false_negative,
        }


def _ratio(numerator: int, denominator: int) -> float:
    return numerator / denominator if denominator else float("nan")
