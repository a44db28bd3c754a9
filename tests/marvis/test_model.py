"""The MARVIS network: the shared model contract plus its own size and configuration checks."""

import dataclasses
import json

import pytest
import torch

from marvis.model import Marvis, MarvisConfig, count_parameters, shift_channel_groups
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
