"""The LME layer against a numpy double loop, scikit-image's rank entropy, its previous implementation, and
closed-form cases."""

import math

import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from skimage.filters.rank import entropy as rank_entropy

from marvis.nn.lme import LocalMotionEntropy, flow_bins, window_entropy
from tests.marvis.lme_reference import reference_labels, reference_lme, reference_window_entropy


def random_flow(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    # A smooth field plus noise, so windows hold anything from one bin to many.
    yy, xx = np.mgrid[0:height, 0:width]
    smooth = np.stack([np.sin(xx / 5.0) * 3, np.cos(yy / 4.0) * 2], axis=-1)
    return (smooth + rng.normal(0, 1.5, (height, width, 2))).astype(np.float32)


def as_tensor(flow: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(flow).permute(2, 0, 1)[None]


@pytest.mark.parametrize(
    "height, width, bins, magnitude_scale",
    [
        (23, 37, 16, "max"), (31, 20, 8, "max"), (17, 29, 12, "px:4"), (5, 3, 16, "max"), (24, 30, 8, "p95"),
        (19, 40, 8, "width:0.05"), (21, 33, 8, "log:0.1"),
    ],
)  # fmt: skip
def test_matches_numpy_double_loop_reference(height, width, bins, magnitude_scale):
    flow = random_flow(np.random.default_rng(height * width), height, width)
    layer = LocalMotionEntropy(windows=(3, 7), bins=bins, magnitude_scale=magnitude_scale)
    maps = layer(as_tensor(flow))[0].numpy()
    assert maps.shape == (2, height, width)
    for channel, window in enumerate((3, 7)):
        expected = reference_lme(flow, window, bins, magnitude_scale=magnitude_scale)
        np.testing.assert_allclose(maps[channel], expected, atol=1e-5, rtol=0)


def test_binning_matches_reference_rule():
    flow = random_flow(np.random.default_rng(1), 40, 50)
    for magnitude_scale in ("max", "px:2.5", "p90", "p100", "width:0.04", "log:0.2"):
        magnitude, angle = flow_bins(as_tensor(flow), 16, magnitude_scale)
        expected_magnitude, expected_angle = reference_labels(flow, 16, magnitude_scale)
        np.testing.assert_array_equal(magnitude[0].numpy(), expected_magnitude)
        np.testing.assert_array_equal(angle[0].numpy(), expected_angle)


@pytest.mark.parametrize("window", [3, 7, 9])
def test_each_term_matches_skimage_rank_entropy(window):
    flow = random_flow(np.random.default_rng(window), 45, 60)
    magnitude_labels, angle_labels = flow_bins(as_tensor(flow), 16)
    for labels in (magnitude_labels, angle_labels):
        ours = window_entropy(labels, 16, (window,))[0, 0].numpy()
        theirs = rank_entropy(labels[0].numpy().astype(np.uint8), np.ones((window, window), dtype=np.uint8))
        np.testing.assert_allclose(ours, theirs, atol=1e-5, rtol=0)


def previous_window_entropy(labels: torch.Tensor, bins: int, windows) -> torch.Tensor:
    """The layer's entropy as computed before the packed running sums (commit 9aea93f), condensed.

    Per plane and bin: a 0/1 map of the labels in that bin, box-summed by two separable torch
    sliding sums over labels padded with the never-counted label `bins`.
    """
    planes, height, width = labels.shape
    entropy = torch.empty(planes, len(windows), height, width)
    for window_index, window in enumerate(windows):
        half = window // 2
        per_axis = [
            (torch.arange(n) + half).clamp_max(n - 1) - (torch.arange(n) - half).clamp_min(0) + 1
            for n in (height, width)
        ]
        area = (per_axis[0][:, None] * per_axis[1][None, :]).float()
        for plane in range(planes):
            padded = F.pad(labels[plane].to(torch.int32), (half, half, half, half), value=bins)
            sum_c_log_c = torch.zeros_like(area)
            for bin_index in range(bins):
                in_bin = (padded == bin_index).float()
                counts = in_bin.unfold(0, window, 1).unfold(1, window, 1).sum(dim=(-1, -2))
                sum_c_log_c.addcmul_(counts, counts.clamp_min(1).log2())
            entropy[plane, window_index] = torch.addcmul(area.log2(), sum_c_log_c, area.reciprocal().neg()).clamp_min(0)
    return entropy


@pytest.mark.parametrize("seed", range(6))
def test_packed_running_sums_equal_the_previous_implementation_on_random_flows(seed):
    # Sizes, bin counts and windows span byte lanes in 32-bit words (k <= 15), float counts (k >= 17),
    # groups of fewer than four bins (bins 2, 5, 9, 49) and many words (bins 16, 256), with windows wider
    # than the image.
    rng = np.random.default_rng(seed)
    height, width = (int(n) for n in rng.integers(3, 70, 2))
    bins = int(rng.choice([2, 5, 8, 9, 16, 49, 256]))
    windows = tuple(int(k) for k in rng.choice([3, 5, 7, 11, 15, 17, 21], size=2, replace=False))
    flow = torch.from_numpy(rng.normal(0, 3, (2, 2, height, width)).astype(np.float32))
    magnitude_labels, angle_labels = flow_bins(flow, bins)
    labels = torch.cat([magnitude_labels, angle_labels])
    ours = window_entropy(labels, bins, windows)
    torch.testing.assert_close(ours, previous_window_entropy(labels, bins, windows), atol=2e-6, rtol=0)


@pytest.mark.parametrize("magnitude_scale", ["max", "px:10", "p95", "width:0.05", "log:0.05"])
@pytest.mark.parametrize("u, v", [(2.0, -1.0), (0.0, 0.0), (-0.3, 5.0)])
def test_constant_flow_has_zero_entropy(u, v, magnitude_scale):
    flow = torch.tensor([u, v]).view(1, 2, 1, 1).expand(1, 2, 30, 41).contiguous()
    maps = LocalMotionEntropy(windows=(3, 7, 11), magnitude_scale=magnitude_scale)(flow)
    assert maps.shape == (1, 3, 30, 41)
    assert maps.abs().max().item() < 1e-6


@pytest.mark.parametrize("window, bins", [(7, 49), (5, 25), (3, 9)])
def test_flow_uniform_over_all_bins_gives_log2_bins(window, bins):
    # Labels tile the image with period `window` in both directions, so every full window
    # holds each of window * window = bins labels exactly once, for magnitude and for angle.
    height, width = 4 * window, 5 * window
    yy, xx = np.mgrid[0:height, 0:width]
    magnitude_label = (yy % window) * window + xx % window
    angle_label = (xx % window) * window + yy % window
    max_magnitude = 8.0
    magnitude = (magnitude_label + 0.5) / bins * max_magnitude
    angle = (angle_label + 0.5) / bins * 2 * math.pi - math.pi
    flow = np.stack([magnitude * np.cos(angle), magnitude * np.sin(angle)], axis=-1).astype(np.float32)
    magnitude_bins, angle_bins = flow_bins(as_tensor(flow), bins, f"px:{max_magnitude}")
    assert sorted(np.unique(magnitude_bins)) == sorted(np.unique(angle_bins)) == list(range(bins))
    maps = LocalMotionEntropy(windows=(window,), bins=bins, magnitude_scale=f"px:{max_magnitude}")(as_tensor(flow))
    maps = maps[0, 0]
    half = window // 2
    interior = maps[half : height - half, half : width - half]
    np.testing.assert_allclose(interior.numpy(), math.log2(bins), atol=1e-5)


def test_batch_items_are_normalised_independently():
    rng = np.random.default_rng(7)
    flows = [random_flow(rng, 20, 26), 10 * random_flow(rng, 20, 26)]
    layer = LocalMotionEntropy(windows=(5,))
    batched = layer(torch.cat([as_tensor(f) for f in flows]))
    for index, flow in enumerate(flows):
        torch.testing.assert_close(batched[index], layer(as_tensor(flow))[0], atol=1e-6, rtol=0)


def test_output_carries_no_gradient_and_keeps_parameters_fixed():
    layer = LocalMotionEntropy()
    flow = torch.randn(1, 2, 16, 16, requires_grad=True)
    assert not layer(flow).requires_grad
    assert list(layer.parameters()) == []


@pytest.mark.parametrize(
    "options, message",
    [
        ({"windows": (6,)}, "odd"),
        ({"windows": ()}, "odd"),
        ({"windows": (1,)}, "odd"),
        ({"bins": 1}, "bins"),
        ({"magnitude_scale": "px:0"}, "magnitude_scale"),
        ({"magnitude_scale": "p0"}, "magnitude_scale"),
        ({"magnitude_scale": "p101"}, "magnitude_scale"),
        ({"magnitude_scale": "median"}, "magnitude_scale"),
        ({"magnitude_scale": "width:x"}, "magnitude_scale"),
        ({"alpha": -1}, "alpha"),
    ],
)
def test_bad_settings_are_refused_with_a_clear_message(options, message):
    with pytest.raises(ValueError, match=message):
        LocalMotionEntropy(**options)


def test_bad_flow_says_what_is_expected():
    with pytest.raises(ValueError, match="B x 2 x H x W"):
        LocalMotionEntropy()(torch.zeros(1, 20, 20, 2))
    flow = torch.zeros(1, 2, 20, 20)
    flow[0, 1, 3, 4] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        LocalMotionEntropy()(flow)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_gpu_matches_cpu():
    flow = as_tensor(random_flow(np.random.default_rng(3), 64, 80))
    layer = LocalMotionEntropy(windows=(3, 7))
    torch.testing.assert_close(layer(flow.cuda()).cpu(), layer(flow), atol=1e-5, rtol=0)


def test_a_percentile_scale_ignores_one_outlier_that_the_maximum_follows():
    # One wild vector (a DIS mismatch, say) far from a window rescales that window under "max" only.
    flow = random_flow(np.random.default_rng(3), 40, 60)
    spiked = flow.copy()
    spiked[35, 55] = (400.0, 0.0)
    window = (slice(0, 20), slice(0, 30))  # far from the spike
    for magnitude_scale, should_change in (("max", True), ("p95", False)):
        layer = LocalMotionEntropy(windows=(5,), magnitude_scale=magnitude_scale)
        before, after = (layer(as_tensor(f))[0, 0][window] for f in (flow, spiked))
        assert bool((before != after).any()) is should_change, magnitude_scale


def test_a_width_scale_bins_the_same_motion_alike_at_any_resolution():
    # The same scene at twice the resolution moves twice as many pixels: "width" bins it identically, "px" does not.
    flow = random_flow(np.random.default_rng(4), 30, 40)
    double = cv2.resize(flow, (80, 60), interpolation=cv2.INTER_NEAREST) * 2
    small, large = (flow_bins(as_tensor(f), 8, "width:0.1")[0][0].numpy() for f in (flow, double))
    np.testing.assert_array_equal(large[::2, ::2], small)
    small_px, large_px = (flow_bins(as_tensor(f), 8, "px:4")[0][0].numpy() for f in (flow, double))
    assert (large_px[::2, ::2] != small_px).mean() > 0.3


@pytest.mark.parametrize("bins", [8, 16])
@pytest.mark.parametrize("window", [3, 7, 15, 17])
@pytest.mark.parametrize("height, width", [(9, 13), (40, 52)])
def test_byte_and_float_counts_and_windows_larger_than_the_image_match_the_double_loop(bins, window, height, width):
    # k <= 15 counts in bytes, k = 17 in float32; the 9 x 13 image is smaller than the 15 and 17 windows.
    labels = np.random.default_rng(bins * window + height).integers(0, bins, (height, width))
    ours = window_entropy(torch.from_numpy(labels.astype(np.uint8))[None], bins, (window,))[0, 0].numpy()
    np.testing.assert_allclose(ours, reference_window_entropy(labels, bins, window), atol=2e-6, rtol=0)


@pytest.mark.parametrize("window", [3, 7, 17])
def test_labels_wider_than_a_byte_are_counted_per_bin(window):
    # More than 256 bins: int32 labels, one float count per bin whatever the window.
    labels = np.random.default_rng(window).integers(0, 300, (21, 34))
    ours = window_entropy(torch.from_numpy(labels.astype(np.int32))[None], 300, (window,))[0, 0].numpy()
    np.testing.assert_allclose(ours, reference_window_entropy(labels, 300, window), atol=2e-6, rtol=0)


@pytest.mark.parametrize("label", [0, 7, 15])
def test_labels_all_in_one_bin_give_zero_entropy(label):
    labels = torch.full((2, 20, 33), label, dtype=torch.uint8)
    assert window_entropy(labels, 16, (3, 7, 15, 17)).abs().max().item() < 2e-6  # float32 rounding of log2(n)
