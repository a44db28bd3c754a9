"""The Blender-free description of one sequence: every choice made, nothing random left.

A SceneDescription is what the Blender layer receives. Scene files and their
sampling (aquasim.scene.spec) produce one; tests build them by hand for
analytic checks. Everything in it but the meshes goes to scene.json.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from aquasim.scene.camera import PINHOLE, Intrinsics
from aquasim.sensors.imu import ImuConfig
from aquasim.sensors.trajectory import WaveTrajectory

#: Instance id of the air-water interface in labels.png; objects start at FIRST_OBJECT_ID.
INTERFACE_ID = 1
FIRST_OBJECT_ID = 2

MEDIA = ("above", "below", "floating", "floor", "flying")


@dataclass(frozen=True)
class Waves:
    """Ocean-spectrum waves (Blender's Ocean modifier); height 0 means a flat, calm surface."""

    height_m: float = 0.0  # significant wave height: 4 x the standard deviation of the elevation
    direction_rad: float = 0.0
    choppiness: float = 1.0
    alignment: float = 0.0
    spectrum: str = "PHILLIPS"
    spatial_size_m: int = 20
    resolution: int = 10
    time_scale: float = 1.0
    seed: int = 0


@dataclass(frozen=True)
class SurfaceTexture:
    """Fine surface ripples as a bump on the interface (the paper's 'water texture')."""

    scale: float = 4.0
    detail: float = 4.0
    dimension: float = 0.5  # noise roughness
    lacunarity: float = 2.0
    strength: float = 0.05  # ripple height in metres: the bump distance of the noise (which spans 0..1)
    metallic: float = 0.0


@dataclass(frozen=True)
class Water:
    """A closed water body: its top is the interface, its sides and bottom only close the volume.

    Its optics are either free (colour, absorption_per_m, turbidity_per_m) or a Jerlov water type, whose
    per-channel coefficients (aquasim.scene.jerlov) replace the free three, which it then leaves unused.
    """

    size_m: float = 40.0
    bottom_m: float = -10.0  # z of the closing bottom face (below the floor)
    grid_step_m: float = 0.25
    colour: tuple[float, float, float] = (0.2, 0.45, 0.4)  # per-metre transmittance tint (linear RGB)
    absorption_per_m: float = 0.08
    turbidity_per_m: float = 0.03  # scattering density
    ior: float = 1.333
    roughness: float = 0.03
    texture: SurfaceTexture = field(default_factory=SurfaceTexture)
    waves: Waves = field(default_factory=Waves)
    jerlov_type: str | None = None  # e.g. "IB" or "3C"; None: the free colour, absorption and turbidity
    absorption_rgb_per_m: tuple[float, float, float] | None = None  # the Jerlov type's a (red, green, blue)
    scattering_rgb_per_m: tuple[float, float, float] | None = None  # the Jerlov type's b (red, green, blue)

    def volume_coefficients(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(absorption, scattering) per channel (1/m) for the volume: the Jerlov type's, or the free
        absorption x (1 - colour) and turbidity x colour (what an Absorption and a Scatter node of that colour
        give)."""
        if self.absorption_rgb_per_m is not None and self.scattering_rgb_per_m is not None:
            return self.absorption_rgb_per_m, self.scattering_rgb_per_m
        colour = np.asarray(self.colour, dtype=float)
        return tuple(self.absorption_per_m * (1.0 - colour)), tuple(self.turbidity_per_m * colour)


#: The floor's kinds: a level plane, or a relief of real geometry (aquasim.scene.seabed) that masks and depth follow.
FLOOR_KINDS = ("flat", "sand", "rock", "mud", "seagrass")


@dataclass(frozen=True)
class Floor:
    """The bottom: its mean depth, colour and kind; the seed fixes a relief's ripple directions and seagrass."""

    depth_m: float = 6.0
    colour: tuple[float, float, float] = (0.45, 0.38, 0.25)
    kind: str = "flat"  # one of FLOOR_KINDS
    seed: int = 0


@dataclass(frozen=True)
class Light:
    sun_elevation_rad: float = 0.8
    sun_azimuth_rad: float = 0.5
    sun_strength: float = 3.0
    sun_colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    sky_strength: float = 0.8


#: The photographed environments that ship inside the bpy wheel (CC0, Poly Haven, 1K equirectangular EXR).
BUNDLED_HDRIS = ("city", "courtyard", "forest", "interior", "night", "studio", "sunrise", "sunset")


@dataclass(frozen=True)
class Environment:
    """What surrounds the scene at infinity: the procedural sky, or a photographed HDRI that lights everything.

    An HDRI holds its own sun, so with one the scene's sun lamp is off (its strength is 0): a lamp on top
    would light the scene twice and cast a second set of shadows.
    """

    source: str = "sky"  # "sky", one of BUNDLED_HDRIS, or the path of an .exr/.hdr equirectangular map
    rotation_rad: float = 0.0  # about z: a feature at azimuth a (from +x towards +y) moves to a + rotation
    exposure_ev: float = 0.0  # the map's brightness is scaled by 2**exposure_ev
    saturation: float = 1.0  # 0 grey, 1 as photographed
    cloud_coverage: float = 0.0  # sky only: the fraction of the sky that clouds cover
    cloud_height_m: float = 1500.0  # sky only: the cloud layer's height above the water
    cloud_scale_m: float = 600.0  # sky only: the size of a cloud

    @property
    def is_hdri(self) -> bool:
        return self.source != "sky"


@dataclass(frozen=True)
class ImageNoise:
    """What the camera does to the rendered image: auto exposure, exposure and white balance, photon shot noise,
    read and row noise (in electrons, for a sensor whose full well is full_well_e), Gaussian and uniform noise (in 8-bit
    levels) and a JPEG round trip. The defaults change nothing."""

    gaussian_sigma: float = 0.0
    uniform_amplitude: float = 0.0
    full_well_e: float = 0.0  # electrons at white; 0 turns the shot, read and row noise off
    read_noise_e: float = 0.0  # per pixel and channel
    row_noise_e: float = 0.0  # one offset per row and channel (a rolling readout's banding)
    exposure_ev: float = 0.0  # the image's linear values x 2**exposure_ev before the sensor
    # > 0: the camera meters frame 0 and sets the render's exposure so that its log-average luminance is middle
    # grey, by at most this many stops either way (the exposure times and gains it has); 0 keeps a fixed exposure
    auto_exposure_limit_ev: float = 0.0
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)  # per-channel gain on the linear values
    jpeg_quality: int = 0  # 1..100 compresses and decodes the colour image (the files stay PNG); 0 does not


#: Procedural surface patterns: none, mottled noise, paint worn through to primer, wood grain, rust patches.
PATTERNS = ("none", "noise", "wear", "grain", "rust")


@dataclass(frozen=True)
class Material:
    name: str
    base_color: tuple[float, float, float]
    roughness: float = 0.5
    metallic: float = 0.0
    pattern: str = "none"  # one of PATTERNS
    pattern_strength: float = 0.0  # 0 plain .. 1 the pattern at full contrast
    pattern_scale_m: float = 0.5  # the pattern's feature size on the object


@dataclass(frozen=True, eq=False)
class SceneObject:
    """A rigid mesh with its per-frame pose; instance_id is its value in labels.png."""

    instance_id: int
    category: str
    medium: str
    vertices: np.ndarray  # (V, 3) in the object's frame
    faces: np.ndarray  # (F, 3) triangles
    face_materials: np.ndarray  # (F,) index into materials
    materials: tuple[Material, ...]
    poses: np.ndarray  # (n_frames + 1, 4, 4) T_world_object, or (1, 4, 4) when static
    smooth: bool = False

    def pose(self, frame: int) -> np.ndarray:
        return self.poses[min(frame, len(self.poses) - 1)]

    def summary(self) -> dict:
        return {
            "id": self.instance_id,
            "category": self.category,
            "medium": self.medium,
            "poses": [np.round(p, 6).tolist() for p in self.poses],
            "extent_m": np.round(np.ptp(self.vertices, axis=0), 4).tolist(),
            "materials": [asdict(m) for m in self.materials],
        }


@dataclass(frozen=True, eq=False)
class SceneDescription:
    """One sequence, fully resolved. cam_poses[c, i] is T_world_cam (OpenCV) of camera c at frame i.

    It holds n_frames + 1 poses per camera: the last one is where the rig is one
    frame after the sequence ends, so the last frame has a forward flow too.
    """

    name: str
    seed: int
    fps: float
    intrinsics: Intrinsics
    cam_poses: np.ndarray  # (2, n_frames + 1, 4, 4)
    light: Light = field(default_factory=Light)
    environment: Environment = field(default_factory=Environment)
    water: Water | None = field(default_factory=Water)
    floor: Floor | None = field(default_factory=Floor)
    objects: tuple[SceneObject, ...] = ()
    parameters: dict = field(default_factory=dict)  # the sampled scene-file values, for scene.json
    noise: ImageNoise = field(default_factory=ImageNoise)
    shutter: float = 0.0  # the fraction of a frame interval the shutter is open, centred on the frame; 0: no blur
    trajectory: WaveTrajectory | None = None  # the rig's motion; with imu, the sensor streams are written
    imu: ImuConfig | None = None
    # cam0's and cam1's lens, radial-tangential [k1, k2, p1, p2] (OpenCV); every layer is in the distorted image
    distortion: tuple[tuple[float, ...], tuple[float, ...]] = (PINHOLE, PINHOLE)

    def __post_init__(self) -> None:
        if self.cam_poses.ndim != 4 or self.cam_poses.shape[0] != 2 or self.cam_poses.shape[2:] != (4, 4):
            raise ValueError(f"cam_poses must be (2, n_frames + 1, 4, 4), got {self.cam_poses.shape}")
        ids = [o.instance_id for o in self.objects]
        if len(set(ids)) != len(ids) or any(i < FIRST_OBJECT_ID for i in ids):
            raise ValueError(f"object instance ids must be unique and >= {FIRST_OBJECT_ID}, got {ids}")

    @property
    def n_frames(self) -> int:
        return self.cam_poses.shape[1] - 1

    def summary(self) -> dict:
        """scene.json's content (without versions, which the writer adds)."""
        return {
            "scene": self.name,
            "seed": self.seed,
            "fps": self.fps,
            "n_frames": self.n_frames,
            "parameters": self.parameters,
            "water": None if self.water is None else asdict(self.water),
            "floor": None if self.floor is None else asdict(self.floor),
            "light": asdict(self.light),
            "environment": asdict(self.environment),
            "noise": asdict(self.noise),
            "shutter": self.shutter,
            "intrinsics": asdict(self.intrinsics),
            "distortion": {f"cam{c}": list(self.distortion[c]) for c in range(2)},
            "camera_poses_T_world_cam": {
                f"cam{c}": [np.round(p, 9).tolist() for p in self.cam_poses[c]] for c in range(2)
            },
            "trajectory": None if self.trajectory is None else asdict(self.trajectory),
            "imu": None if self.imu is None else asdict(self.imu),
            "objects": [o.summary() for o in self.objects],
            "labels": {"0": "background", str(INTERFACE_ID): "interface"}
            | {str(o.instance_id): o.category for o in self.objects},
        }
