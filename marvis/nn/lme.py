"""Local Motion Entropy (paper Eq. 1): a fixed torch layer that turns optical flow into entropy maps.

Virtual image regions on a moving water surface move chaotically, real ones move smoothly;
the entropy of the flow's magnitude and angle histograms in a small window separates them
without looking at pixel values, which is why the feature transfers across domains.

    H = -alpha * sum_m p(m) log2 p(m) - beta * sum_a p(a) log2 p(a)

Normalisation (the paper only says both variables are mapped to [0, 1]), chosen by `magnitude_scale`:
  "max"      m = |flow| / (largest magnitude in the image): the paper's reading, but one outlier
             rescales every window's histogram;
  "pNN"      m = |flow| / (NN-th percentile of the image's magnitudes), clipped to [0, 1]: robust to outliers;
  "px:V"     m = |flow| / V pixels, clipped: a fixed scale;
  "width:F"  m = |flow| / (F * image width), clipped: fixed, and the same motion at any resolution;
  "log:F"    m = log2(1 + 100 |flow| / S) / log2(101) with S = F * image width, clipped: bins that widen
             with the magnitude (the first of 8 ends at 0.8% of S, the last starts at 56%).
  An image with no motion has m = 0 under every scale.
  a = (atan2(v, u) + pi) / (2 pi), with u right and v down, so a = 0.5 points right.
Each variable is cut into `bins` equal bins, bin = min(floor(x * bins), bins - 1), and the
histograms count only the in-image pixels of a window, so border windows are smaller.
The default of 8 bins (45 degree sectors, as in HOG) leaves about 6 of a 7x7 window's 49 samples
per bin; 16 bins would leave 3 and a noisier, more biased entropy estimate (and cost twice as much).
"""

import math
from collections.abc import Sequence

import cv2
import numpy as np
import torch
from torch import nn

# c log2 c for the counts 0 .. 255 of a window's bin (0 log 0 = 0), float32 as the sums are.
_COUNTS = np.arange(256, dtype=np.float32)
C_LOG2_C_BYTES = _COUNTS * np.log2(np.maximum(_COUNTS, 1))
C_LOG2_C_BYTES.setflags(write=False)


LOG_RANGE = 100.0  # "log:F": magnitudes from S / LOG_RANGE to S span the bins evenly in log2(1 + 100 m / S)


def parse_magnitude_scale(spec: str) -> tuple[str, float]:
    """'max', 'pNN', 'px:V', 'width:F' or 'log:F' -> (kind, value); a one-line ValueError otherwise."""
    allowed = "allowed: max, pNN (percentile, 0 < NN <= 100), px:V, width:F, log:F (V, F > 0)"
    if not isinstance(spec, str):
        raise ValueError(f"magnitude_scale must be a string, got {spec!r}; {allowed}")
    if spec == "max":
        return "max", 0.0
    kind, value = (spec[0], spec[1:]) if spec.startswith("p") and ":" not in spec else spec.partition(":")[::2]
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if kind not in ("p", "px", "width", "log") or not number > 0 or (kind == "p" and number > 100):
        raise ValueError(f"magnitude_scale {spec!r} is not valid; {allowed}")
    return kind, number


def magnitude_scale_px(magnitude: torch.Tensor, spec: str) -> torch.Tensor:
    """The magnitude (pixels) that maps to the top of the range, per image: B x 1 x 1."""
    kind, value = parse_magnitude_scale(spec)
    if kind == "max":
        return magnitude.amax(dim=(1, 2), keepdim=True)
    if kind == "p":
        # Nearest rank: the smallest magnitude with at least NN% of the image at or below it.
        flat = magnitude.flatten(1)
        rank = max(1, math.ceil(value / 100 * flat.shape[1]))
        return flat.kthvalue(rank, dim=1).values.view(-1, 1, 1)
    pixels = value if kind == "px" else value * magnitude.shape[-1]
    return torch.full_like(magnitude[:, :1, :1], pixels)


def flow_bins(flow: torch.Tensor, bins: int, magnitude_scale: str = "max") -> tuple[torch.Tensor, torch.Tensor]:
    """Magnitude and angle bin labels (B x H x W, values 0 .. bins - 1) of a B x 2 x H x W flow in pixels."""
    u, v = flow[:, 0], flow[:, 1]
    magnitude = torch.sqrt(u * u + v * v)
    scale = magnitude_scale_px(magnitude, magnitude_scale)
    if magnitude_scale.startswith("log:"):
        magnitude = magnitude.mul_(LOG_RANGE / scale).log1p_().mul_(bins / math.log1p(LOG_RANGE))
    else:
        # The clamp only keeps bins / scale finite; a motionless image gets factor 0, so m = 0.
        magnitude = magnitude.mul_(torch.where(scale > 0, bins / scale.clamp_min(1e-30), 0.0))
    angle = torch.atan2(v, u).add_(math.pi)
    return _to_bin(magnitude, bins), _to_bin(angle.mul_(bins / (2 * math.pi)), bins)


def _to_bin(scaled: torch.Tensor, bins: int) -> torch.Tensor:
    return scaled.floor_().clamp_(0, bins - 1).to(_label_dtype(bins))


def _label_dtype(bins: int) -> torch.dtype:
    # One byte per label whenever it fits.
    return torch.uint8 if bins <= 256 else torch.int32


def window_entropy(labels: torch.Tensor, bins: int, windows: Sequence[int]) -> torch.Tensor:
    """Shannon entropy in bits of the labels (N x H x W, values in [0, bins)) in every k x k window.

    Returns N x len(windows) x H x W on the labels' device (computed on the CPU).
    H = log2(n) - sum_b c_b log2(c_b) / n with c_b the window's pixels in bin b and n its in-image
    pixel count. OpenCV's unnormalised box filter counts c_b with running sums down the columns and
    along the rows, so the cost does not grow with the window. While a window holds fewer than 256
    pixels (k <= 15) and labels are bytes (bins <= 256), a count fits a byte, so one 32-bit box
    filter counts four bins at once (a table sets byte i of a pixel's word when its label is the
    group's bin i; no byte carries into the next), the words split into one byte plane per bin and a
    256-entry table gives c log2 c. Otherwise each bin is counted in float32. Every intermediate is
    one H x W plane or word plane, small enough to stay in a CPU core's cache.
    """
    planes = np.ascontiguousarray(labels.detach().cpu().numpy())
    byte_labels = bins <= 256
    if byte_labels:
        planes = planes.astype(np.uint8, copy=False)
    count, height, width = planes.shape
    entropy = np.empty((count, len(windows), height, width), dtype=np.float32)
    in_bin = np.empty((height, width), dtype=bool)
    byte_tables = _bin_byte_tables(bins) if byte_labels else []
    for window_index, window in enumerate(windows):
        # n = rows x columns per pixel, so log2(n) and 1 / n come from the two axes' counts.
        rows, columns = (_in_window_count(length, window) for length in (height, width))
        inverse_rows, inverse_columns = np.reciprocal(rows)[:, None], np.reciprocal(columns)[None, :]
        log2_rows, log2_columns = np.log2(rows)[:, None], np.log2(columns)[None, :]
        for plane, plane_entropy in zip(planes, entropy[:, window_index], strict=True):
            sum_c_log2_c = np.zeros((height, width), dtype=np.float32)
            if byte_labels and window * window < 256:
                for table in byte_tables:
                    words = cv2.boxFilter(
                        cv2.LUT(plane, table), -1, (window, window), normalize=False, borderType=cv2.BORDER_CONSTANT
                    )
                    for counts in cv2.split(words.view(np.uint8).reshape(height, width, 4)):  # unused bytes add 0
                        sum_c_log2_c += cv2.LUT(counts, C_LOG2_C_BYTES)
            else:  # whole numbers below 2**24 are exact in float32
                for bin_index in range(bins):
                    np.equal(plane, bin_index, out=in_bin)
                    counts = cv2.boxFilter(
                        in_bin.view(np.uint8), cv2.CV_32F, (window, window), normalize=False,
                        borderType=cv2.BORDER_CONSTANT,
                    )  # fmt: skip
                    sum_c_log2_c += counts * np.log2(np.maximum(counts, 1))
            sum_c_log2_c *= inverse_rows
            sum_c_log2_c *= inverse_columns
            np.subtract(log2_rows, sum_c_log2_c, out=plane_entropy)
            plane_entropy += log2_columns
            np.maximum(plane_entropy, 0, out=plane_entropy)
    return torch.from_numpy(entropy).to(labels.device)


def _bin_byte_tables(bins: int) -> list[np.ndarray]:
    """One label -> int32 table per group of four bins: a label in the group sets its own byte of the word."""
    tables = []
    for first in range(0, bins, 4):
        table = np.zeros(256, dtype=np.uint32)
        lanes = min(4, bins - first)
        table[first : first + lanes] = 1 << (8 * np.arange(lanes, dtype=np.uint32))
        tables.append(table.view(np.int32))
    return tables


def _in_window_count(length: int, window: int) -> np.ndarray:
    """Along one axis of the given length: how many of a centred window's positions are in the image (float32)."""
    half = window // 2
    position = np.arange(length)
    return (np.minimum(position + half, length - 1) - np.maximum(position - half, 0) + 1).astype(np.float32)


class LocalMotionEntropy(nn.Module):
    """Flow (B x 2 x H x W, pixels, u right, v down) -> LME maps (B x len(windows) x H x W, bits).

    Fixed parameters, no learned weights; the binning is not differentiable, so the input is
    detached. One output channel per window size, in the order given.
    """

    def __init__(
        self,
        windows: Sequence[int] = (7,),
        bins: int = 8,
        alpha: float = 0.5,
        beta: float = 0.5,
        magnitude_scale: str = "max",
    ):
        super().__init__()
        windows = tuple(windows)
        if not windows or any(not isinstance(k, int) or k < 3 or k % 2 == 0 for k in windows):
            raise ValueError(f"windows must be a non-empty list of odd window sizes >= 3 (3, 5, 7, ...), got {windows}")
        if not isinstance(bins, int) or bins < 2:
            raise ValueError(f"bins must be an integer >= 2, got {bins!r}")
        if alpha < 0 or beta < 0:
            raise ValueError(f"alpha and beta must be >= 0, got alpha={alpha}, beta={beta}")
        parse_magnitude_scale(magnitude_scale)
        self.windows = windows
        self.bins = bins
        self.alpha = alpha
        self.beta = beta
        self.magnitude_scale = magnitude_scale

    @property
    def out_channels(self) -> int:
        return len(self.windows)

    def forward(self, flow: torch.Tensor) -> torch.Tensor:
        if flow.ndim != 4 or flow.shape[1] != 2 or not flow.is_floating_point():
            raise ValueError(
                f"flow must be a floating-point tensor of shape B x 2 x H x W (u, v in pixels), "
                f"got {tuple(flow.shape)} {flow.dtype}; convert an H x W x 2 array with "
                f"torch.from_numpy(flow).permute(2, 0, 1)[None]"
            )
        if not torch.isfinite(flow.sum()):  # one cheap reduction instead of a per-element test
            raise ValueError("flow holds NaN or infinite values; the LME of such a flow is undefined")
        # Contiguous first: a flow permuted from H x W x 2 makes every read of u and v strided and slow.
        flow = flow.detach().float().contiguous()
        magnitude_labels, angle_labels = flow_bins(flow, self.bins, self.magnitude_scale)
        entropy = window_entropy(torch.cat([magnitude_labels, angle_labels]), self.bins, self.windows)
        magnitude_entropy, angle_entropy = entropy.chunk(2)
        return magnitude_entropy.mul_(self.alpha).add_(angle_entropy, alpha=self.beta)

    def extra_repr(self) -> str:
        return (
            f"windows={self.windows}, bins={self.bins}, alpha={self.alpha}, beta={self.beta}, "
            f"magnitude_scale={self.magnitude_scale!r}"
        )
