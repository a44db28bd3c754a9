"""Every segmenter marvis trains, by name, and how a checkpoint names and rebuilds one.

All of them keep one forward contract (tests/marvis/model_contract.py): B x C x H x W floats in,
B x 1 x H x W logits out, positive = virtual.
"""

from dataclasses import asdict

from torch import nn

from marvis.errors import MarvisError
from marvis.nn.baselines import ARCHITECTURES as BASELINES
from marvis.nn.baselines import Baseline, BaselineConfig
from marvis.nn.model import Marvis, MarvisConfig

#: The MARVIS network (the paper's) and its faster variants for one CPU thread, shaped by bench/marvis_layers.py's
#: profile at 960x540 (docs/benchmarks.md): the MarvisConfig fields each changes. All record one architecture.
MARVIS_NETWORKS = {
    "marvis": {},
    "marvis-s": {"downsampling": "stride"},
    "marvis-xs": {"downsampling": "stride", "separable": True},
    "marvis-xxs": {
        "downsampling": "stride", "separable": True, "head_scale": 4, "conv_widths": (16, 32, 64),
        "stage2_attention": False,
    },
    "marvis-t": {
        "downsampling": "stride", "separable": True, "head_scale": 4, "conv_widths": (16, 32, 48),
        "token_widths": (96, 160), "stage2_attention": False,
    },
}  # fmt: skip
MODELS = (*MARVIS_NETWORKS, *BASELINES)
MARVIS_ARCHITECTURE = "marvis-unext-lme"


def build_network(model: str, in_channels: int, encoder: str = "resnet18") -> nn.Module:
    """A freshly initialised network: `model` is one of MODELS (encoder applies to the baselines)."""
    if model in MARVIS_NETWORKS:
        return Marvis(marvis_config(model, in_channels))
    if model in BASELINES:
        try:
            return Baseline(BaselineConfig(architecture=model, encoder=encoder, in_channels=in_channels))
        except ValueError as exc:
            raise MarvisError(str(exc)) from None
    raise MarvisError(f"model {model!r}: allowed are {', '.join(MODELS)}")


def marvis_config(model: str, in_channels: int) -> MarvisConfig:
    """The configuration of the named MARVIS network (one of MARVIS_NETWORKS) for `in_channels` input channels."""
    return MarvisConfig(in_channels=in_channels, **MARVIS_NETWORKS[model])


def architecture_of(network: nn.Module) -> tuple[str, dict]:
    """The name a checkpoint records for the network, and its config as a plain dict."""
    if isinstance(network, Marvis):
        return MARVIS_ARCHITECTURE, asdict(network.config)
    if isinstance(network, Baseline):
        return f"smp-{network.config.architecture}", asdict(network.config)
    raise TypeError(f"not a marvis network: {type(network).__name__}")


def known_architectures() -> tuple[str, ...]:
    return (MARVIS_ARCHITECTURE, *(f"smp-{name}" for name in BASELINES))


def rebuild_network(architecture: str, config: dict) -> nn.Module:
    """The network a checkpoint describes, with fresh weights (load its state dict next)."""
    if architecture == MARVIS_ARCHITECTURE:
        return Marvis(MarvisConfig(**config))
    if architecture in known_architectures():
        return Baseline(BaselineConfig(**config))
    raise MarvisError(f"architecture {architecture!r}: this marvis builds {', '.join(known_architectures())}")
