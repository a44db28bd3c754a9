"""The baselines (segmentation_models_pytorch behind marvis/nn/baselines.py) pass the shared model contract,
have the paper's sizes where the paper names them, and go through training and checkpoints like MARVIS."""

import pytest
import torch

from marvis.cli import MODELS as CLI_MODELS
from marvis.errors import MarvisError
from marvis.nn.baselines import ARCHITECTURES, Baseline, BaselineConfig
from marvis.nn.model import count_parameters
from marvis.nn.networks import MODELS, build_network
from marvis.training.checkpoint import load_model
from marvis.training.train import train
from tests.marvis.helpers import tiny_train_config
from tests.marvis.model_contract import ModelContract


class BaselineContract(ModelContract):
    # Each step costs the same at any input size (optimising 1 to 25M weights), so each baseline takes the steps it
    # needs with a margin. Pixel accuracy measured after 10/20/30/40/50 steps (2-core Intel Xeon, 2026-12-22):
    # UNet .978/.994/.999, PSPNet .893/.921/.926, DeepLabV3 .901/.913/.923, PAN .867/.928/.946, FPN .809/.874/.854/
    # .924/.902.
    fit_learning_rate = 1e-3
    fit_steps = 50


class TestUnetRGB(BaselineContract):
    in_channels = 3
    fit_steps = 15

    def make_model(self):
        return Baseline(BaselineConfig("unet", in_channels=3))


class TestFPNGray(BaselineContract):
    in_channels = 1

    def make_model(self):
        return Baseline(BaselineConfig("fpn", in_channels=1))


class TestPSPNetRGB(BaselineContract):
    in_channels = 3
    fit_steps = 20

    def make_model(self):
        return Baseline(BaselineConfig("pspnet", in_channels=3))


class TestDeepLabV3RGB(BaselineContract):
    in_channels = 3
    fit_steps = 30

    def make_model(self):
        return Baseline(BaselineConfig("deeplabv3", in_channels=3))


class TestPANGray(BaselineContract):
    in_channels = 1
    fit_steps = 30

    def make_model(self):
        return Baseline(BaselineConfig("pan", in_channels=1))


def test_every_baseline_has_a_contract_test():
    tested = {cls().make_model().config.architecture for cls in BaselineContract.__subclasses__()}
    assert tested == set(ARCHITECTURES)


def test_fpn_has_the_papers_size_and_pspnet_keeps_only_the_stages_it_runs():
    # Table III: FPN 13.05M, which a ResNet-18 encoder gives (RGB input, one class). The paper's
    # PSPNet 11.32M is smp's count with the two ResNet stages PSPNet never runs; without them, 0.84M.
    assert round(count_parameters(Baseline(BaselineConfig("fpn"))) / 1e6, 2) == 13.05
    pspnet = Baseline(BaselineConfig("pspnet"))
    assert 0.8e6 < count_parameters(pspnet) < 0.9e6 and not hasattr(pspnet.network.encoder, "layer3")


def test_names_agree_and_unknown_ones_are_refused():
    assert CLI_MODELS == MODELS
    with pytest.raises(MarvisError, match="allowed are marvis, marvis-s, .*, unet"):
        build_network("segformer", 1)
    with pytest.raises(MarvisError, match="unknown encoder 'resnet9'"):
        build_network("unet", 1, encoder="resnet9")
    with pytest.raises(ValueError, match="architecture must be one of"):
        BaselineConfig("wasr")


@pytest.mark.parametrize("model, image, batch_size", [("pspnet", "rgb", 5), ("unet", "gray", 2)])
def test_a_baseline_trains_and_its_checkpoint_rebuilds_it(synthetic_dataset, tmp_path, model, image, batch_size):
    # RGB or gray with no LME and no EGC: the paper's baselines through MARVIS's loop. Six train
    # samples in batches of five would leave a batch of one, which PSPNet's pooling branch cannot
    # normalise: the loop drops it.
    config = tiny_train_config(
        synthetic_dataset,
        tmp_path / "run",
        model=model,
        image=image,
        lme_windows=(),
        egc_weight=0.0,
        epochs=1,
        batch_size=batch_size,
    )
    result = train(config)
    network, settings, payload = load_model(result.last_checkpoint)
    assert payload["architecture"] == f"smp-{model}" and isinstance(network, Baseline)
    assert settings.in_channels == (3 if image == "rgb" else 1) and settings.lme_windows == ()
    x = torch.rand(1, settings.in_channels, 36, 64)
    torch.testing.assert_close(network(x), result.model.eval()(x))
