"""The MARVIS network and its named faster variants: the shared model contract plus their own size, configuration
and export checks, and (slow) a short training of each on the synthetic dataset."""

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
    shift_by_convolution,
    shift_channel_groups,
)
from marvis.nn.networks import MARVIS_NETWORKS, architecture_of, build_network, rebuild_network
from tests.marvis.model_contract import ModelContract

CANDIDATES = [name for name in MARVIS_NETWORKS if name != "marvis"]


class TestMarvis(ModelContract):
    in_channels = 2

    def make_model(self):
        return Marvis(MarvisConfig(in_channels=self.in_channels))


class TestMarvisWithThreeLMEWindows(ModelContract):
    in_channels = 4

    def make_model(self):
        return Marvis(MarvisConfig(in_channels=self.in_channels, conv_widths=(8, 16, 32), token_widths=(48, 64)))


class TestMarvisS(ModelContract):
    in_channels = 2

    def make_model(self):
        return build_network("marvis-s", self.in_channels)


class TestMarvisXS(ModelContract):
    in_channels = 2

    def make_model(self):
        return build_network("marvis-xs", self.in_channels)


class TestMarvisXXS(ModelContract):
    in_channels = 2

    def make_model(self):
        return build_network("marvis-xxs", self.in_channels)


class TestMarvisT(ModelContract):
    in_channels = 4  # three LME windows

    def make_model(self):
        return build_network("marvis-t", self.in_channels)


def test_every_named_network_has_its_contract_class():
    tested = {TestMarvisS: "marvis-s", TestMarvisXS: "marvis-xs", TestMarvisXXS: "marvis-xxs", TestMarvisT: "marvis-t"}
    assert sorted(tested.values()) == sorted(CANDIDATES)


def test_the_named_marvis_is_the_papers_network():
    # The shipped checkpoint's config is the default one: its state dict must load into build_network("marvis").
    default, named = Marvis(MarvisConfig(in_channels=2)), build_network("marvis", 2)
    assert named.config == default.config
    assert {k: v.shape for k, v in named.state_dict().items()} == {k: v.shape for k, v in default.state_dict().items()}


@pytest.mark.parametrize("name", CANDIDATES)
def test_a_candidate_is_smaller_and_rebuilds_from_its_checkpoint_record(name):
    network = build_network(name, 2)
    assert count_parameters(network) <= count_parameters(build_network("marvis", 2))
    architecture, config = architecture_of(network)
    rebuilt = rebuild_network(architecture, json.loads(json.dumps(config)))  # as a checkpoint carries it
    assert rebuilt.config == network.config
    assert rebuilt.load_state_dict(network.state_dict()) is not None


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
        ({"downsampling": "average"}, "downsampling"),
        ({"head_scale": 8}, "head_scale"),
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


@pytest.mark.parametrize("channels, groups", [(5, 5), (7, 5), (13, 5), (16, 3), (4, 1)])
@pytest.mark.parametrize("dim", [2, 3])
def test_shift_by_convolution_is_the_shift(channels, groups, dim):
    # The exported graph's shift must give the same values, also where torch.chunk makes fewer or uneven groups.
    x = torch.randn(2, channels, 6, 9, generator=torch.Generator().manual_seed(channels))
    expected = shift_channel_groups(x, dim, groups)
    torch.testing.assert_close(shift_by_convolution(x, dim, groups, channels), expected, atol=0, rtol=0)


@pytest.mark.parametrize("name", list(MARVIS_NETWORKS))
def test_the_onnx_export_gives_eagers_logits(name):
    # ONNX Runtime runs the graph the export writes (phase upsampling, shifts as convolutions) at a size the export
    # did not see, odd in both directions.
    onnxruntime = pytest.importorskip("onnxruntime")
    from marvis.deploy.export import INPUT_NAME, onnx_bytes

    torch.manual_seed(0)
    network = build_network(name, 2).eval()
    x = torch.rand(1, 2, 45, 77, generator=torch.Generator().manual_seed(4))
    session = onnxruntime.InferenceSession(onnx_bytes(network, 2), providers=["CPUExecutionProvider"])
    exported = session.run(None, {INPUT_NAME: x.numpy()})[0]
    with torch.no_grad():
        np.testing.assert_allclose(exported, network(x).numpy(), atol=1e-4, rtol=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("name", CANDIDATES)
def test_a_candidate_learns_the_synthetic_scene_and_keeps_its_masks_in_int8(name, synthetic_dataset, tmp_path):
    # test_train's MARVIS check with the candidate's network, over 10 epochs rather than 4: the separable ones start
    # later. Measured val IoU after 10 epochs: marvis 0.93, -s 0.93, -xs 0.83, -xxs 0.87, -t 0.89 (MARVIS 0.79 after
    # 4, the separable ones 0.0 to 0.78; 2-core Intel Xeon, 2026-12-22).
    from marvis.training.train import train
    from tests.marvis.helpers import tiny_train_config
    from tests.marvis.training.test_train import _trivial_val_ious

    trivial = _trivial_val_ious(synthetic_dataset)
    result = train(tiny_train_config(synthetic_dataset, tmp_path / "run", epochs=10, model=name))
    assert result.history[-1]["train_loss"] < result.history[0]["train_loss"]
    assert result.history[-1]["val_iou"] > max(trivial.values()) + 0.15, (result.history[-1], trivial)
    flipped, mean_difference, spread = int8_against_float32(result.last_checkpoint, synthetic_dataset, tmp_path)
    # As tests/marvis/deploy/test_quantize.py asks of MARVIS: INT8 keeps the signal and flips few mask pixels.
    # Measured: 0.12 to 0.45 % of the pixels flipped, mean differences 0.006 to 0.014 of the spread (marvis 0.19 %).
    assert mean_difference < 0.1 * spread and flipped < 0.02, (mean_difference, spread, flipped)


def int8_against_float32(checkpoint, dataset, tmp_path) -> tuple[float, float, float]:
    """OpenVINO INT8 (calibrated on 6 train samples) against float32 on the test split: the share of mask pixels
    flipped, the mean probability difference and the spread of float32's probabilities."""
    pytest.importorskip("nncf")
    from marvis.data.manifest import read_manifest
    from marvis.data.samples import MarvisSamples
    from marvis.deploy.quantize import dataset_calibration
    from marvis.deploy.runtimes import make_runtime
    from marvis.training.checkpoint import load_model

    model, settings, _ = load_model(checkpoint)
    model = model.float()
    calibration = dataset_calibration([dataset], settings, tmp_path / "features", "train", count=6)
    int8 = make_runtime("openvino", model, settings.in_channels, precision="int8", calibration=calibration,
                        cache_dir=tmp_path / "int8")  # fmt: skip
    float32 = make_runtime("openvino", model, settings.in_channels, precision="f32")
    test = MarvisSamples([read_manifest(dataset)], "test", settings, tmp_path / "features")
    pairs = [
        tuple(torch.sigmoid(runtime(test[index]["input"][None])).flatten() for runtime in (int8, float32))
        for index in range(len(test))
    ]
    p_int8, p_float = (torch.cat(side) for side in zip(*pairs, strict=True))
    flipped = ((p_int8 > 0.5) != (p_float > 0.5)).float().mean().item()
    return flipped, (p_int8 - p_float).abs().mean().item(), p_float.std().item()
