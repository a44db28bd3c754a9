"""The paper's baseline segmenters (Table III) from segmentation_models_pytorch, behind MARVIS's forward contract.

UNet, FPN, PSPNet, DeepLabV3 and PAN, each on a ResNet-18 encoder: the paper's PSPNet and FPN
parameter counts (11.32M, 13.05M) are exactly those of ResNet-18 encoders (PSPNet's counting the
two stages it never runs, which are dropped here). They are trained from
scratch (encoder_weights=None): this project installs from package registries only, and ImageNet
weights would be a download at run time.
"""

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

# Our name -> the segmentation_models_pytorch class.
ARCHITECTURES = {"unet": "Unet", "fpn": "FPN", "pspnet": "PSPNet", "deeplabv3": "DeepLabV3", "pan": "PAN"}
DOWNSAMPLING = 32  # the deepest encoder stage's stride: inputs are padded to a multiple of it
# PAN's feature pyramid attention halves its 1/16 map three more times, so it needs 128 pixels.
MINIMUM_SIZE = {"pan": 128}


@dataclass(frozen=True)
class BaselineConfig:
    architecture: str = "unet"
    encoder: str = "resnet18"
    in_channels: int = 3  # RGB as in the paper; 1 for the grayscale variants
    out_channels: int = 1

    def __post_init__(self):
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"architecture must be one of {', '.join(ARCHITECTURES)}, got {self.architecture!r}")
        if self.in_channels < 1 or self.out_channels < 1:
            raise ValueError(f"in_channels and out_channels must be >= 1, got {self.in_channels}, {self.out_channels}")


class Baseline(nn.Module):
    """Image channels (B x in_channels x H x W) -> virtual-region logits (B x out_channels x H x W), any H and W."""

    def __init__(self, config: BaselineConfig = BaselineConfig()):
        super().__init__()
        # Imported here: it pulls in timm and huggingface_hub, which only the baselines need.
        import segmentation_models_pytorch as smp

        self.config = config
        try:
            self.network = getattr(smp, ARCHITECTURES[config.architecture])(
                encoder_name=config.encoder,
                encoder_weights=None,
                in_channels=config.in_channels,
                classes=config.out_channels,
            )
        except KeyError:
            raise ValueError(
                f"unknown encoder {config.encoder!r}; see segmentation_models_pytorch's encoders"
            ) from None
        # PSPNet runs only the first 3 of a ResNet's 5 stages; smp keeps the other two, which would be
        # saved in every checkpoint and counted as parameters without ever being used or trained.
        encoder = self.network.encoder
        for stage in range(getattr(encoder, "_depth", 5), 5):
            if hasattr(encoder, f"layer{stage}"):
                delattr(encoder, f"layer{stage}")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != self.config.in_channels:
            raise ValueError(
                f"expected input B x {self.config.in_channels} x H x W, got {tuple(x.shape)}; "
                f"build the baseline with BaselineConfig(in_channels=...) to match the image channels"
            )
        height, width = x.shape[-2:]
        minimum = MINIMUM_SIZE.get(self.config.architecture, DOWNSAMPLING)
        padded_height, padded_width = (max(minimum, size + -size % DOWNSAMPLING) for size in (height, width))
        x = F.pad(x, (0, padded_width - width, 0, padded_height - height), mode="replicate")
        return self.network(x)[..., :height, :width]
