"""Render settings and the named presets: how a frame is rendered, not what it shows."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from aquasim.errors import AquaSimError

ENGINES = ("cycles", "eevee")
DEVICES = ("auto", "cpu", "gpu")
DENOISE_QUALITIES = ("high", "balanced", "fast")  # OpenImageDenoise's quality: its network's size
DENOISE_PREFILTERS = ("accurate", "fast", "none")  # how the albedo and normal guides are cleaned first
WATER_MESHES = ("adaptive", "grid")  # the water's top: cells sized to what the cameras see, or the uniform grid


@dataclass(frozen=True)
class RenderSettings:
    engine: str = "cycles"
    width: int = 960
    height: int = 540
    samples: int = 32
    adaptive_threshold: float = 0.05  # 0 turns adaptive sampling off
    denoise: bool = True
    denoise_quality: str = "high"
    denoise_prefilter: str = "accurate"
    max_bounces: int = 8  # each limit below is capped by this one
    glossy_bounces: int = 8
    transmission_bounces: int = 8
    volume_bounces: int = 4  # multiple scattering: the haze of turbid water (docs/rendering.md, Under the surface)
    transparent_bounces: int = 16  # the water's closing faces are transparent: never let them end a path
    caustics_reflective: bool = False
    caustics_refractive: bool = False
    persistent_data: bool = True
    # Cycles' light tree picks a light per shading point by its estimated contribution. Off, lights are picked by
    # power alone: at make dataset's settings a stereo frame renders in 0.86 to 0.88 of the CPU time, its colour
    # 53 dB (median) from the tree's, where two seeds of the tree's are 31.5 dB apart (docs/benchmarks.md, Throughput).
    light_tree: bool = False
    sun_caustics: bool = False  # the floor's sunlit caustic pattern, traced through the waves (render/caustics.py)
    device: str = "auto"
    water_mesh: str = "adaptive"
    # The adaptive top's cells keep the grid's step near the cameras and grow with distance, never spanning more
    # than this many pixels (at the image centre) seen from any camera position of the sequence.
    water_cell_pixels: float = 4.0

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise AquaSimError(f"--engine {self.engine!r}: allowed are {', '.join(ENGINES)}")
        if self.device not in DEVICES:
            raise AquaSimError(f"--device {self.device!r}: allowed are {', '.join(DEVICES)}")
        if self.denoise_quality not in DENOISE_QUALITIES:
            raise AquaSimError(f"denoise_quality {self.denoise_quality!r}: allowed are {', '.join(DENOISE_QUALITIES)}")
        if self.denoise_prefilter not in DENOISE_PREFILTERS:
            raise AquaSimError(
                f"denoise_prefilter {self.denoise_prefilter!r}: allowed are {', '.join(DENOISE_PREFILTERS)}"
            )
        if self.water_mesh not in WATER_MESHES:
            raise AquaSimError(f"water_mesh {self.water_mesh!r}: allowed are {', '.join(WATER_MESHES)}")
        if not self.water_cell_pixels > 0:
            raise AquaSimError(f"water_cell_pixels {self.water_cell_pixels}: must be more than 0")
        if self.samples < 1:
            raise AquaSimError(f"--samples {self.samples}: must be at least 1")
        if self.adaptive_threshold < 0:
            raise AquaSimError(f"adaptive_threshold {self.adaptive_threshold}: must be at least 0 (0 is off)")
        for field in ("max_bounces", "glossy_bounces", "transmission_bounces", "volume_bounces", "transparent_bounces"):
            if getattr(self, field) < 0:
                raise AquaSimError(f"{field} {getattr(self, field)}: must be at least 0")


PRESETS = {
    # A balanced denoiser with fast guide prefiltering: at make dataset's 192x108 and 4 samples it costs no
    # more CPU than none (the accurate prefilter cost 0.7 s per stereo pair, a quarter of its colour time)
    # and loses 0.5 dB PSNR against Blender's best denoising (31.0 against 31.5; bench/denoise.py).
    "tiny": RenderSettings(
        width=128,
        height=72,
        samples=4,
        max_bounces=4,
        transmission_bounces=4,
        denoise_quality="balanced",
        denoise_prefilter="fast",
    ),
    # Caustic paths on, as at final: underwater views get the light that passes the surface (19 to 26 levels
    # brighter) for 0.8 to 1.1x the CPU time on two views from below (a loaded 2-core Xeon; docs/benchmarks.md).
    "preview": RenderSettings(
        width=480, height=270, samples=16, caustics_reflective=True, caustics_refractive=True, sun_caustics=True
    ),
    # Caustics on: without them no indirect ray passes the water (its reflections and refractions light
    # nothing), which darkened the image and cost 5 dB PSNR against a converged one (bench/render_quality.py).
    "final": RenderSettings(
        width=960,
        height=540,
        samples=64,
        adaptive_threshold=0.02,
        caustics_reflective=True,
        caustics_refractive=True,
        sun_caustics=True,
    ),
    # The knee of the sample sweep (docs/benchmarks.md): 1024 samples gain 6.9 dB over final (unbiased PSNR) for
    # 8x its time; 2048 add 0.5 dB more, and the defaults' 4096 another 3.8 dB for 3.7x the time again.
    "high": RenderSettings(
        width=960,
        height=540,
        samples=1024,
        adaptive_threshold=0.02,
        caustics_reflective=True,
        caustics_refractive=True,
        sun_caustics=True,
    ),
}


#: Added fields whose default renders other than the versions before them did: what those rendered.
BEFORE_THE_FIELD = {"water_mesh": "grid", "light_tree": True}


def with_added_fields(recorded: dict) -> dict:
    """A RenderSettings dict written by an older aquasim, completed with the fields added since.

    Each added field gets what the older version rendered (its default, or BEFORE_THE_FIELD's value),
    so a job recorded before a field existed still resumes as it was.
    """
    added = {k: BEFORE_THE_FIELD.get(k, v) for k, v in asdict(RenderSettings()).items() if k not in recorded}
    return {**added, **recorded}


def preset(name: str, **overrides) -> RenderSettings:
    """A named preset with some fields replaced (None leaves the preset's value)."""
    if name not in PRESETS:
        raise AquaSimError(f"--preset {name!r}: allowed are {', '.join(PRESETS)}")
    return replace(PRESETS[name], **{k: v for k, v in overrides.items() if v is not None})
