"""Render settings and the named presets: how a frame is rendered, not what it shows."""

from __future__ import annotations

from dataclasses import dataclass, replace

from aquasim.errors import AquaSimError

ENGINES = ("cycles", "eevee")
DEVICES = ("auto", "cpu", "gpu")


@dataclass(frozen=True)
class RenderSettings:
    engine: str = "cycles"
    width: int = 960
    height: int = 540
    samples: int = 32
    adaptive_threshold: float = 0.05
    denoise: bool = True
    max_bounces: int = 8
    transmission_bounces: int = 8
    volume_bounces: int = 0
    device: str = "auto"

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise AquaSimError(f"--engine {self.engine!r}: allowed are {', '.join(ENGINES)}")
        if self.device not in DEVICES:
            raise AquaSimError(f"--device {self.device!r}: allowed are {', '.join(DEVICES)}")
        if self.samples < 1:
            raise AquaSimError(f"--samples {self.samples}: must be at least 1")


PRESETS = {
    "tiny": RenderSettings(width=128, height=72, samples=4, max_bounces=4, transmission_bounces=4),
    "preview": RenderSettings(width=480, height=270, samples=16),
    "final": RenderSettings(width=960, height=540, samples=64, adaptive_threshold=0.02),
}


def preset(name: str, **overrides) -> RenderSettings:
    """A named preset with some fields replaced (None leaves the preset's value)."""
    if name not in PRESETS:
        raise AquaSimError(f"--preset {name!r}: allowed are {', '.join(PRESETS)}")
    return replace(PRESETS[name], **{k: v for k, v in overrides.items() if v is not None})
