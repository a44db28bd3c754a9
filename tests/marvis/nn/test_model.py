"""The MARVIS network: the shared model contract plus its own size and configuration checks."""

import dataclasses
import json

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from marvis.nn.model import (
    Marvis,
    MarvisConfig,
    channel_layer_norm,
    count_parameters,
    phase_upsample,
    shift_channel_groups,
)
from tests.marvis.model_contract import ModelContract


class TestMarvis(ModelContract):
    in_channels = 2

    def make_model(self):
        return Marvis(MarvisConfig(in_channels=self.in_channels))


class TestMarvisWithThreeLMEWindows(ModelContract):
    in_channels = 4

    def make_model(self):
        return Marvis(MarvisConfig(in_channels=self.in_channels, conv_widths=(8, 16, 32), token_widths=(48, 64)))


def test_default_has_the_papers_size():
    parameters = count_parameters(Marvis())
    print(f"MARVIS default: {parameters:,} parameters (paper: 1.56M)")
    assert 1_400_000 <= parameters <= 1_700_000


def test_widths_come_from_the_config():
    small = Marvis(MarvisConfig(conv_widths=(8, 16, 32), token_widths=(48, 64)))
    assert count_parameters(small) < count_parameters(Marvis()) / 10
    assert small.stage3[0].out_channels == 32 and small.stage5.embed.out_channels == 64
    saved = json.loads(json.dumps(dataclasses.asdict(small.config)))  # as a checkpoint carries it
    assert MarvisConfig(**saved) == small.config


@pytest.mark.parametrize(
    "options, message",
    [
        ({"conv_widths": (16, 32)}, "conv_widths"),
        ({"token_widths": (0, 8)}, "token_widths"),
        ({"shift_groups": 4}, "shift_groups"),
        ({"in_channels": 0}, "in_channels"),
        ({"token_widths": (3, 8)}, "shift_groups"),
    ],
)
def test_bad_config_is_refused_with_a_clear_message(options, message):
    with pytest.raises(ValueError, match=message):
        MarvisConfig(**options)


def test_shift_moves_each_channel_group_by_its_offset():
    # Five groups of one channel each: group i moves by i - 2 pixels, zeros fill in.
    x = torch.arange(5 * 7, dtype=torch.float32).view(1, 5, 1, 7).expand(1, 5, 3, 7).contiguous()
    shifted = shift_channel_groups(x, dim=3, groups=5)
    for group, offset in enumerate(range(-2, 3)):
        row = x[0, group, 0]
        expected = torch.zeros(7)
        if offset >= 0:
            expected[offset:] = row[: 7 - offset]
        else:
            expected[:offset] = row[-offset:]
        torch.testing.assert_close(shifted[0, group, 0], expected)
    torch.testing.assert_close(shift_channel_groups(x.transpose(2, 3), dim=2, groups=5), shifted.transpose(2, 3))


@pytest.mark.parametrize("height, width", [(1, 1), (2, 3), (17, 30)])
@pytest.mark.parametrize("channels", [1, 3])
def test_phase_upsample_is_torchs_bilinear_resize(height, width, channels):
    # The exported graph's upsampling must give what torch's own bilinear x2 resize gives, edges included.
    x = torch.randn(2, channels, height, width, generator=torch.Generator().manual_seed(height * width))
    expected = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
    torch.testing.assert_close(phase_upsample(x, channels), expected, atol=1e-6, rtol=1e-6)


def test_phase_upsample_matches_opencv_resize():
    # An independent bilinear resize: OpenCV's INTER_LINEAR uses the same half-pixel centres.
    cv2 = pytest.importorskip("cv2")
    image = np.random.default_rng(0).normal(size=(23, 41)).astype(np.float32)
    ours = phase_upsample(torch.from_numpy(image)[None, None], 1)[0, 0].numpy()
    np.testing.assert_allclose(ours, cv2.resize(image, (82, 46), interpolation=cv2.INTER_LINEAR), atol=1e-5)


def test_channel_layer_norm_is_layer_norm_over_each_pixels_channels():
    # The exported graph's norm must give what torch's LayerNorm gives on the channels-last map.
    generator = torch.Generator().manual_seed(3)
    weight, bias = torch.randn(24, generator=generator), torch.randn(24, generator=generator)
    x = 5 + 3 * torch.randn(2, 24, 7, 9, generator=generator)
    expected = F.layer_norm(x.permute(0, 2, 3, 1), (24,), weight, bias, 1e-5).permute(0, 3, 1, 2)
    torch.testing.assert_close(channel_layer_norm(x, weight, bias, 1e-5), expected, atol=1e-5, rtol=1e-5)
