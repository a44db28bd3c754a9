"""Scene files (scenes/*.toml): load, validate, and sample one sequence's SceneDescription from a seed.

A scene file holds fixed values and [low, high] ranges; every sequence draws
its own values from its seed (domain randomisation), and scene.json records
what was drawn.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from aquasim.errors import AquaSimError
from aquasim.scene.camera import PINHOLE, Intrinsics, StereoRig
from aquasim.scene.description import (
    BUNDLED_HDRIS,
    FIRST_OBJECT_ID,
    FLOOR_KINDS,
    MEDIA,
    Environment,
    Floor,
    ImageNoise,
    Light,
    SceneDescription,
    SurfaceTexture,
    Water,
    Waves,
)
from aquasim.scene.jerlov import TYPES as JERLOV_TYPES
from aquasim.scene.jerlov import coefficients_rgb
from aquasim.scene.objects import CATEGORIES, load_mesh_object, make_object, vary_material
from aquasim.scene.ranges import draw_range, is_number, range_ends, range_problem
from aquasim.scene.seabed import detail_region, floor_height, floor_of
from aquasim.scene.shore import GROUNDS, Shore, shore_objects
from aquasim.scene.shore import KINDS as SHORE_KINDS
from aquasim.scene.submerged import fitted_to_depth
from aquasim.sensors.imu import GRADES, imu_grade
from aquasim.sensors.streams import frame_timestamps_ns
from aquasim.sensors.trajectory import (
    HULL_DEPTH_RANGE_M,
    HULL_PITCH_RANGE_RAD,
    HullTrajectory,
    RovParams,
    VesselParams,
    camera_poses,
    default_T_cam0_imu,
    make_trajectory,
)

SCENES_DIR = Path(__file__).resolve().parents[2] / "scenes"
CAMERA_PLACEMENTS = ("above", "below")
SCENE_CAMERA_CHOICES = (*CAMERA_PLACEMENTS, "either")  # either: each sequence draws one from its seed
#: How the rig is carried: on its own path (a vessel's mast above the water, an ROV below), or fixed under a
#: floating hull that rides the waves.
RIG_MOUNTS = ("path", "hull")
ENVIRONMENT_NAMES = ("sky", *BUNDLED_HDRIS)
SPECTRA = ("PHILLIPS", "PIERSON_MOSKOWITZ", "JONSWAP", "TEXEL_MARSEN_ARSLOE")

# key -> kind: "range" (number or [low, high]), "int", "count" (a count or [low, high]), "colour" (3 ranges),
# "environment" (a source or a list of sources to draw from), or a tuple of allowed strings (one of them, or a
# list of them to draw from).
SCHEMA: dict[str, dict[str, object]] = {
    "water": {
        "size_m": "range",
        "grid_step_m": "range",
        "floor_depth_m": "range",
        "colour": "colour",
        "absorption_per_m": "range",
        "turbidity_per_m": "range",
        "roughness": "range",
        "ior": "range",
        "jerlov": JERLOV_TYPES,
        "floor": FLOOR_KINDS,
    },
    "waves": {
        "height_m": "range",
        "direction_deg": "range",
        "choppiness": "range",
        "alignment": "range",
        "spectrum": SPECTRA,
        "spatial_size_m": "int",
        "time_scale": "range",
    },
    "texture": {
        "scale": "range",
        "detail": "range",
        "dimension": "range",
        "lacunarity": "range",
        "strength": "range",
        "metallic": "range",
    },
    "light": {
        "sun_elevation_deg": "range",
        "sun_azimuth_deg": "range",
        "sun_strength": "range",
        "sun_colour": "colour",
        "sky_strength": "range",
    },
    "environment": {
        "source": "environment",
        "rotation_deg": "range",
        "exposure_ev": "range",
        "saturation": "range",
        "cloud_coverage": "range",
        "cloud_height_m": "range",
        "cloud_scale_m": "range",
    },
    "shore": {
        "kind": SHORE_KINDS,
        "distance_m": "range",
        "span_deg": "range",
        "bearing_deg": "range",
        "height_m": "range",
        "slope": "range",
        "width_m": "range",
        "ground": tuple(GROUNDS),
        "trees": "count",
        "buildings": "count",
    },
    "materials": {
        "value_jitter": "range",
        "roughness_jitter": "range",
        "pattern_strength": "range",
        "pattern_scale_m": "range",
    },
    "noise": {
        "gaussian_sigma": "range",
        "uniform_amplitude": "range",
        "full_well_e": "range",
        "read_noise_e": "range",
        "row_noise_e": "range",
        "exposure_ev": "range",
        "auto_exposure_limit_ev": "range",
        "white_balance": "gains",
        "jpeg_quality": "count",
    },
    "imu": {"grade": tuple(GRADES), "rate_hz": "int"},
    "rig": {
        "camera": SCENE_CAMERA_CHOICES,
        "fov_deg": "range",
        "baseline_m": "range",
        "fps": "range",
        "above_height_m": "range",
        "above_pitch_deg": "range",
        "below_depth_m": "range",
        "below_pitch_deg": "range",
        "mount": RIG_MOUNTS,
        "hull_depth_m": "range",
        "hull_pitch_deg": "range",
        "hull_length_m": "range",
        "hull_beam_m": "range",
        "speed_m_s": "range",
        "camera_offset_m": "vector",
        "shutter": "range",
        "k1": "range",
        "k2": "range",
        "p1": "range",
        "p2": "range",
    },
}
# Keys whose values (every end of a range) must lie in [low, high].
BOUNDS = {
    ("environment", "exposure_ev"): (-10.0, 10.0),
    ("environment", "saturation"): (0.0, 4.0),
    ("environment", "cloud_coverage"): (0.0, 1.0),
    ("environment", "cloud_height_m"): (10.0, 20000.0),
    ("environment", "cloud_scale_m"): (1.0, 20000.0),
    ("shore", "distance_m"): (1.0, 10000.0),
    ("shore", "span_deg"): (1.0, 360.0),
    ("shore", "bearing_deg"): (-360.0, 360.0),
    ("shore", "height_m"): (0.1, 100.0),
    ("shore", "slope"): (0.02, 5.0),
    ("shore", "width_m"): (1.0, 1000.0),
    ("materials", "value_jitter"): (0.0, 4.0),
    ("materials", "roughness_jitter"): (-1.0, 1.0),
    ("materials", "pattern_strength"): (0.0, 1.0),
    ("materials", "pattern_scale_m"): (0.001, 100.0),
    ("noise", "full_well_e"): (0.0, 1e7),
    ("noise", "read_noise_e"): (0.0, 1e4),
    ("noise", "row_noise_e"): (0.0, 1e4),
    ("noise", "exposure_ev"): (-10.0, 10.0),
    ("noise", "auto_exposure_limit_ev"): (0.0, 16.0),
    ("noise", "jpeg_quality"): (0, 100),
    ("rig", "shutter"): (0.0, 1.0),
    ("rig", "hull_depth_m"): HULL_DEPTH_RANGE_M,
    ("rig", "hull_pitch_deg"): tuple(math.degrees(v) for v in HULL_PITCH_RANGE_RAD),
    ("rig", "hull_length_m"): (0.3, 100.0),
    ("rig", "hull_beam_m"): (0.2, 50.0),
    ("rig", "k1"): (-1.0, 1.0),
    ("rig", "k2"): (-1.0, 1.0),
    ("rig", "p1"): (-0.05, 0.05),
    ("rig", "p2"): (-0.05, 0.05),
}
#: The [rig] keys of the lens: OpenCV's radial-tangential coefficients, in calib.yaml's order.
LENS_KEYS = ("k1", "k2", "p1", "p2")
OBJECT_SCHEMA = {"category": CATEGORIES, "count": "count", "medium": MEDIA, "distance_m": "range", "mesh": "mesh"}
TOP_LEVEL = {"name", "description", "extends", "objects", *SCHEMA}


@dataclass(frozen=True)
class SceneSpec:
    """A validated scene file: sections of fixed values and ranges, plus the object groups."""

    name: str
    description: str
    path: Path
    sections: dict
    objects: tuple[dict, ...]


def available_scenes(directory: Path = SCENES_DIR) -> list[str]:
    return sorted(p.stem for p in directory.glob("*.toml"))


def load_scene(name: str, directory: Path = SCENES_DIR) -> SceneSpec:
    """The validated scene, with what it `extends` merged in (its own tables override key by key)."""
    raw, path = _load_raw(name, directory, chain=())
    return SceneSpec(
        name=raw.get("name", name),
        description=raw.get("description", ""),
        path=path,
        sections={s: dict(raw.get(s, {})) for s in SCHEMA},
        objects=tuple(raw.get("objects", [])),
    )


def _load_raw(name: str, directory: Path, chain: tuple[str, ...]) -> tuple[dict, Path]:
    path = directory / f"{name}.toml"
    if not path.is_file():
        where = f"{directory / (chain[-1] + '.toml')}: extends" if chain else "--scene"
        raise AquaSimError(f"{where} {name!r}: unknown scene; known scenes: {', '.join(available_scenes(directory))}")
    if name in chain:
        raise AquaSimError(f"{path}: extends forms a cycle ({' -> '.join((*chain, name))})")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise AquaSimError(f"{path}: not valid TOML ({exc})") from None
    _validate(path, raw)
    if "extends" not in raw:
        return raw, path
    parent, _ = _load_raw(raw["extends"], directory, (*chain, name))
    merged = {key: value for key, value in parent.items() if key not in ("extends", "name", "description")}
    for key, value in raw.items():
        merged[key] = {**_without_replaced_optics(parent.get(key, {}), value), **value} if key in SCHEMA else value
    return merged, path


def with_rig_overrides(spec: SceneSpec, overrides: dict) -> SceneSpec:
    """The scene with some [rig] values fixed from the command line (e.g. --baseline), checked like the file's."""
    limits = {"baseline_m": (0.0, 10.0), "fov_deg": (0.0, 180.0), "fps": (0.0, 1000.0)}
    for key, value in overrides.items():
        if key == "camera_offset_m":
            if not (isinstance(value, list) and len(value) == 3 and all(is_number(v) and abs(v) < 100 for v in value)):
                raise AquaSimError(f"--camera-offset {value}: expected X,Y,Z in metres (IMU frame: x forward, y left)")
            continue
        low, high = limits[key]
        if not (is_number(value) and low < value < high):
            raise AquaSimError(f"--{key.split('_')[0]} {value}: allowed is between {low:g} and {high:g} (exclusive)")
    return replace(spec, sections={**spec.sections, "rig": {**spec.sections["rig"], **overrides}})


#: The [water] keys that a Jerlov type replaces: a file gives either these or `jerlov`.
FREE_OPTICS_KEYS = ("colour", "absorption_per_m", "turbidity_per_m")


def _without_replaced_optics(parent: dict, child: dict) -> dict:
    """The parent's table less a Jerlov type that the child's own free water replaces. A child's type keeps
    the parent's free colour, absorption and turbidity: they are still drawn (and then unused), so the child
    samples everything else exactly as its parent does, seed for seed."""
    if any(k in child for k in FREE_OPTICS_KEYS):
        return {k: v for k, v in parent.items() if k != "jerlov"}
    return parent


def _validate(path: Path, raw: dict) -> None:
    check_keys(path, "", raw, TOP_LEVEL)
    water = raw.get("water", {})
    if isinstance(water, dict) and "jerlov" in water and any(k in water for k in FREE_OPTICS_KEYS):
        given = ", ".join(f"water.{k}" for k in FREE_OPTICS_KEYS if k in water)
        raise AquaSimError(
            f"{path}: water.jerlov and {given} are both given; a Jerlov type sets the water's "
            f"absorption and scattering, so give one or the other"
        )
    if "extends" in raw and not isinstance(raw["extends"], str):
        raise AquaSimError(f"{path}: extends = {raw['extends']!r} is not allowed; expected a scene name")
    _validate_sections(path, "", raw)
    for i, group in enumerate(raw.get("objects", [])):
        where = f"objects[{i}]."
        check_keys(path, where, group, OBJECT_SCHEMA)
        for key in ("category", "medium"):
            if key not in group:
                raise AquaSimError(f"{path}: {where}{key} is missing; allowed: {', '.join(OBJECT_SCHEMA[key])}")
        for key, value in group.items():
            if key == "category" and "mesh" in group:
                if not (isinstance(value, str) and value):
                    raise AquaSimError(f"{path}: {where}category = {value!r} is not allowed; expected a name")
                continue  # a user's mesh names its own category
            _check_value(path, where + key, value, OBJECT_SCHEMA[key])


def _validate_sections(path, prefix: str, raw: dict) -> None:
    """The [water], [waves], ... tables of raw, key by key; errors name path and prefix + section.key."""
    for section, schema in SCHEMA.items():
        table = raw.get(section, {})
        check_keys(path, f"{prefix}{section}.", table, schema)
        for key, value in table.items():
            _check_value(path, f"{prefix}{section}.{key}", value, schema[key])
            if (section, key) in BOUNDS:
                low, high = BOUNDS[section, key]
                if not all(low <= v <= high for v in range_ends(value)):
                    raise AquaSimError(
                        f"{path}: {prefix}{section}.{key} = {value!r} is not allowed; expected "
                        f"values in {low:g}..{high:g}"
                    )


def check_scene_overrides(source, prefix: str, overrides: dict) -> None:
    """Overrides of a scene's tables (no objects): the same keys and values a scene file allows."""
    check_keys(source, prefix, overrides, SCHEMA)
    water = overrides.get("water", {})
    if isinstance(water, dict) and "jerlov" in water and any(k in water for k in FREE_OPTICS_KEYS):
        raise AquaSimError(
            f"{source}: {prefix}water gives both jerlov and free optics "
            f"({', '.join(k for k in FREE_OPTICS_KEYS if k in water)}); give one or the other"
        )
    _validate_sections(source, prefix, overrides)


def with_overrides(spec: SceneSpec, overrides: dict) -> SceneSpec:
    """The scene with some tables' keys replaced (checked by check_scene_overrides), as `extends` merges them:
    a dataset config draws dynamics and viewpoint alike for scenes that differ in look."""
    sections = dict(spec.sections)
    for section, table in overrides.items():
        sections[section] = {**_without_replaced_optics(sections[section], table), **table}
    return replace(spec, sections=sections)


def check_keys(path, prefix: str, table: dict, allowed) -> None:
    """Unknown keys of a table are errors naming the file and key, with a did-you-mean when close."""
    if not isinstance(table, dict):
        raise AquaSimError(f"{path}: {prefix.rstrip('.')} must be a table")
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, list(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise AquaSimError(f"{path}: unknown key {prefix}{key}{hint}; allowed: {', '.join(sorted(allowed))}")


def _is_map_file(path: Path) -> bool:
    return path.suffix.lower() in (".exr", ".hdr") and path.is_file()


def _check_value(path: Path, key: str, value, kind) -> None:
    def bad(allowed: str):
        raise AquaSimError(f"{path}: {key} = {value!r} is not allowed; expected {allowed}")

    if isinstance(kind, tuple):
        if not (value in kind or (isinstance(value, list) and value and all(v in kind for v in value))):
            bad("one of " + ", ".join(kind) + ", or a list of them to draw from")
    elif kind == "int":
        if not (isinstance(value, int) and not isinstance(value, bool) and value > 0):
            bad("a positive integer")
    elif kind == "mesh":
        if not isinstance(value, str) or not (path.parent / value).is_file():
            bad(f"a mesh file (GLB/GLTF/OBJ/PLY/STL) relative to {path.parent}")
    elif kind == "environment":
        sources = value if isinstance(value, list) else [value]
        if not sources:
            bad("a source or a non-empty list of sources")
        for source in sources:
            if not isinstance(source, str) or not (source in ENVIRONMENT_NAMES or _is_map_file(path.parent / source)):
                raise AquaSimError(
                    f"{path}: {key} = {source!r} is not allowed; expected one of "
                    f"{', '.join(ENVIRONMENT_NAMES)}, or an .exr/.hdr file relative to {path.parent}"
                )
    elif kind == "count":
        ok = (isinstance(value, int) and not isinstance(value, bool) and value >= 0) or (
            isinstance(value, list)
            and len(value) == 2
            and all(isinstance(v, int) for v in value)
            and 0 <= value[0] <= value[1]
        )
        if not ok:
            bad("a count >= 0 or a range [low, high] of counts")
    elif kind == "range":
        problem = range_problem(value)
        if problem:
            bad(problem)
    elif kind == "vector":
        if not (isinstance(value, list) and len(value) == 3):
            bad("three components (x forward, y left, z up), each a number or [low, high]")
        for component in value:
            _check_value(path, key, component, "range")
    elif kind == "gains":
        if not (isinstance(value, list) and len(value) == 3):
            bad("three channel gains (red, green, blue), each a number or [low, high] in 0.25..4")
        for channel in value:
            _check_value(path, key, channel, "range")
            if not all(0.25 <= v <= 4.0 for v in range_ends(channel)):
                bad("channel gains in 0.25..4")
    elif kind == "colour":
        if not (isinstance(value, list) and len(value) == 3):
            bad("three channels (red, green, blue), each a number or [low, high] in 0..1")
        for channel in value:
            _check_value(path, key, channel, "range")
            if not all(0.0 <= v <= 1.0 for v in range_ends(channel)):
                bad("channel values in 0..1")


class _Sampler:
    """Draws every value from one Generator, recording what it drew for scene.json."""

    def __init__(self, spec: SceneSpec, rng: np.random.Generator):
        self.spec, self.rng, self.drawn = spec, rng, {s: {} for s in SCHEMA}

    def __call__(self, section: str, key: str, default):
        value = self.spec.sections[section].get(key, default)
        kind = SCHEMA[section][key]
        if kind == "environment" or isinstance(kind, tuple):
            drawn = value[int(self.rng.integers(0, len(value)))] if isinstance(value, list) else value
        elif kind == "count":
            drawn = int(self.rng.integers(value[0], value[1] + 1)) if isinstance(value, list) else int(value)
        elif kind in ("colour", "vector", "gains"):
            drawn = [self._range(channel) for channel in value]
        elif kind in ("range", "int"):
            drawn = self._range(value)
        else:
            drawn = value
        self.drawn[section][key] = drawn
        return drawn

    def _range(self, value):
        return draw_range(self.rng, value)


def sample_scene(
    spec: SceneSpec, seed: int, n_frames: int, width: int, height: int, camera: str | None = None
) -> SceneDescription:
    """The SceneDescription of one sequence; the same (spec, seed, ...) always gives the same one.

    Every value comes from one Generator in a fixed order, so each step below draws in its turn."""
    rng = np.random.default_rng(seed)
    draw = _Sampler(spec, rng)
    placement = _placement(draw, rng, camera)
    floor_depth = draw("water", "floor_depth_m", 6.0)
    water = _water(draw, rng, floor_depth)
    light = _light(draw)
    noise = ImageNoise(
        gaussian_sigma=draw("noise", "gaussian_sigma", 0.0), uniform_amplitude=draw("noise", "uniform_amplitude", 0.0)
    )
    fps = draw("rig", "fps", 30.0)
    intrinsics = Intrinsics(width, height, math.radians(draw("rig", "fov_deg", 75.0)))
    baseline = draw("rig", "baseline_m", 0.12)
    heading = float(rng.uniform(0.0, 2.0 * math.pi))
    trajectory = _rig_trajectory(draw, rng, placement, water, floor_depth, heading)
    times = frame_timestamps_ns(n_frames + 1, fps) / 1e9
    offset = draw("rig", "camera_offset_m", [0.05, 0.0, 0.0])
    T_cam0_imu = default_T_cam0_imu(baseline, offset)
    if isinstance(trajectory, HullTrajectory):  # the cameras' midpoint, not the IMU, hangs at the drawn depth
        trajectory = replace(trajectory, rig_offset_m=tuple(float(v) for v in offset))
    T_cam1_imu = StereoRig(intrinsics, baseline).T_cam1_cam0 @ T_cam0_imu
    cam_poses = np.stack([camera_poses(trajectory, T_cam0_imu, times), camera_poses(trajectory, T_cam1_imu, times)])
    objects = _place_objects(spec, rng, cam_poses[0, 0], heading, intrinsics, floor_depth)
    imu = imu_grade(draw("imu", "grade", "mid"), int(draw("imu", "rate_hz", default_imu_rate(fps))))
    # Drawn last, so that a scene without an environment or a shore samples what it sampled before they existed.
    environment = _environment(spec, draw)
    if environment.is_hdri:
        light = replace(light, sun_strength=0.0)  # the map holds its own sun
    shore = _shore(draw, rng, heading)
    objects += shore_objects(shore, FIRST_OBJECT_ID + len(objects), floor_depth)
    noise = _sensor(draw, noise)
    shutter = draw("rig", "shutter", 0.0)
    distortion = _lens(spec, draw)
    if "jerlov" in spec.sections["water"]:  # drawn last, so that a scene without one samples what it did before
        water = _jerlov_water(draw, water)
    floor = floor_of(draw("water", "floor", "flat"), floor_depth, seed)
    return SceneDescription(
        name=spec.name,
        seed=seed,
        fps=fps,
        intrinsics=intrinsics,
        cam_poses=cam_poses,
        light=light,
        environment=environment,
        water=water,
        shutter=shutter,
        floor=floor,
        objects=_on_the_floor(objects, floor, cam_poses),
        noise=noise,
        parameters={"drawn": draw.drawn, "T_cam0_imu": T_cam0_imu.tolist(), "T_cam1_imu": T_cam1_imu.tolist()},
        trajectory=trajectory,
        imu=imu,
        distortion=distortion,
    )


def _on_the_floor(objects: tuple, floor: Floor, cam_poses: np.ndarray) -> tuple:
    """objects with the floor's ones standing on its relief at their centre, where the mean depth would sink them
    into a crest or leave them over a hollow (the relief the render builds: its detail about these cameras)."""
    if floor.kind == "flat":
        return objects
    detail = detail_region(cam_poses[:, :, :2, 3].reshape(-1, 2))
    placed = []
    for obj in objects:
        if obj.medium == "floor":
            poses = obj.poses.copy()
            poses[:, 2, 3] = floor_height(floor, poses[:, 0, 3], poses[:, 1, 3], detail)
            obj = replace(obj, poses=poses)
        placed.append(obj)
    return tuple(placed)


def _placement(draw: _Sampler, rng: np.random.Generator, camera: str | None) -> str:
    """above or below: the --camera given, else the scene's rig.camera ("either" draws one); a hull mount's
    cameras are below (--camera above gives the scene's mast rig). A scene without rig.mount draws none, so it
    samples what it did before mounts existed."""
    if camera is not None and camera not in CAMERA_PLACEMENTS:
        raise AquaSimError(f"--camera {camera!r}: allowed are {', '.join(CAMERA_PLACEMENTS)}")
    if "mount" in draw.spec.sections["rig"] and draw("rig", "mount", "path") == "hull":
        if camera == "above":  # a camera asked for above the water: the scene's mast rig carries it
            draw.drawn["rig"]["mount"] = "path"
        else:
            given = camera or draw.spec.sections["rig"].get("camera", "below")
            if given != "below":
                raise AquaSimError(
                    f'{draw.spec.path}: rig.camera = {given!r} is not allowed with rig.mount = "hull" (its '
                    "cameras hang under the water); allowed: below"
                )
            draw.drawn["rig"]["camera"] = "below"
            return "below"
    placement = camera or draw("rig", "camera", "above")
    if placement == "either":
        placement = CAMERA_PLACEMENTS[int(rng.integers(0, 2))]
    draw.drawn["rig"]["camera"] = placement
    return placement


def _water(draw: _Sampler, rng: np.random.Generator, floor_depth: float) -> Water:
    """The water body, its surface texture and its waves (with the seed of their spectrum)."""
    return Water(
        size_m=draw("water", "size_m", 60.0),
        bottom_m=-floor_depth - 1.0,
        grid_step_m=draw("water", "grid_step_m", 0.2),
        colour=tuple(draw("water", "colour", [0.2, 0.5, 0.45])),
        absorption_per_m=draw("water", "absorption_per_m", 0.08),
        turbidity_per_m=draw("water", "turbidity_per_m", 0.03),
        ior=draw("water", "ior", 1.333),
        roughness=draw("water", "roughness", 0.03),
        texture=SurfaceTexture(
            **{
                k: draw("texture", k, getattr(SurfaceTexture(), k))
                for k in ("scale", "detail", "dimension", "lacunarity", "strength", "metallic")
            }
        ),
        waves=Waves(
            height_m=draw("waves", "height_m", 0.1),
            direction_rad=math.radians(draw("waves", "direction_deg", 0.0)),
            choppiness=draw("waves", "choppiness", 1.0),
            alignment=draw("waves", "alignment", 0.0),
            spectrum=draw("waves", "spectrum", "PHILLIPS"),
            spatial_size_m=int(draw("waves", "spatial_size_m", 20)),
            time_scale=draw("waves", "time_scale", 1.0),
            seed=int(rng.integers(0, 2**31 - 1)),
        ),
    )


def _light(draw: _Sampler) -> Light:
    return Light(
        sun_elevation_rad=math.radians(draw("light", "sun_elevation_deg", 45.0)),
        sun_azimuth_rad=math.radians(draw("light", "sun_azimuth_deg", 0.0)),
        sun_strength=draw("light", "sun_strength", 3.0),
        sun_colour=tuple(draw("light", "sun_colour", [1.0, 1.0, 1.0])),
        sky_strength=draw("light", "sky_strength", 0.8),
    )


def _rig_trajectory(draw: _Sampler, rng, placement: str, water: Water, floor_depth: float, heading: float):
    """A vessel's path above the water or an ROV's below it, from the placement's viewpoint rule, or a hull's."""
    speed = draw("rig", "speed_m_s", 0.2)
    if draw.drawn["rig"].get("mount") == "hull":
        return _hull_trajectory(draw, speed, heading)
    if placement == "above":
        height, pitch = _above_viewpoint(draw, water)
        params = {"height_m": height, "speed_m_s": speed, "heading_rad": heading, "pitch_rad": math.radians(pitch)}
        return make_trajectory("vessel", params, rng)
    depth, pitch = _below_viewpoint(draw, water, floor_depth)
    params = {"depth_m": depth, "speed_m_s": speed, "heading_rad": heading, "pitch_rad": math.radians(pitch)}
    return make_trajectory("rov", params, rng)


#: Free space kept between the rig and the water it must not touch: wave crests, the floor.
CLEARANCE_M = 0.15
#: The steepest mean pitch a viewpoint rule may ask for (the trajectory allows 60 deg with its sway).
STEEPEST_PITCH_DEG = 55.0


def _above_viewpoint(draw, water: Water) -> tuple[float, float]:
    """Height and pitch (deg) of a rig above the water, as drawn and then kept physical: clear of the crests
    (significant wave height plus heave), and low and steep enough that the optical axis meets the water inside
    the simulated patch (at the rig's mean attitude; its sway of a few degrees may carry it further, as it
    always has in the shipped scenes, which these rules leave as they were). Values that had to move are written to
    scene.json as used."""
    height, pitch = draw("rig", "above_height_m", 1.0), draw("rig", "above_pitch_deg", 10.0)
    reach = 0.45 * water.size_m
    lowest = water.waves.height_m + VesselParams.heave_amplitude_m + CLEARANCE_M
    used_height = min(max(height, lowest), reach * math.tan(math.radians(STEEPEST_PITCH_DEG)))
    used_pitch = max(pitch, math.degrees(math.atan2(used_height, reach)))
    return _record_limited(draw, ("above_height_m", "above_pitch_deg"), (height, pitch), (used_height, used_pitch))


def _below_viewpoint(draw, water: Water, floor_depth: float) -> tuple[float, float]:
    """Depth and pitch (deg) of a rig under water, as drawn and then kept between the wave troughs and the floor."""
    depth, pitch = draw("rig", "below_depth_m", 1.5), draw("rig", "below_pitch_deg", -15.0)
    shallowest = water.waves.height_m + RovParams.heave_amplitude_m + CLEARANCE_M
    deepest = floor_depth - 2.0 * CLEARANCE_M
    if shallowest > deepest:
        raise AquaSimError(
            f"water.floor_depth_m {floor_depth:.3g} m is too shallow for waves.height_m "
            f"{water.waves.height_m:.3g} m: an ROV needs {shallowest + 2 * CLEARANCE_M:.3g} m"
        )
    used = (min(max(depth, shallowest), deepest), pitch)
    return _record_limited(draw, ("below_depth_m", "below_pitch_deg"), (depth, pitch), used)


def _hull_trajectory(draw, speed: float, heading: float) -> HullTrajectory:
    """A hull on still water, its cameras hull_depth_m under its waterline looking hull_pitch_deg (- up, + down):
    it rides the waves when the scene is built, on the surface the renderer displaces. The look pitch has a key of
    its own, so that one config can draw ROVs' below_pitch_deg and hulls' side by side."""
    return HullTrajectory(
        heading_rad=heading,
        speed_m_s=speed,
        pitch_rad=math.radians(draw("rig", "hull_pitch_deg", 0.0)),
        depth_m=draw("rig", "hull_depth_m", 0.2),
        length_m=draw("rig", "hull_length_m", 2.0),
        beam_m=draw("rig", "hull_beam_m", 1.0),
    )


def _record_limited(draw, keys: tuple[str, str], drawn: tuple[float, float], used: tuple[float, float]):
    """used, written to scene.json's [rig] under keys in place of what was drawn, when they differ."""
    if used != drawn:
        for key, value in zip(keys, used):
            draw.drawn["rig"][key] = value
        draw.drawn["rig"]["viewpoint_limited_from"] = list(drawn)
    return used


def _jerlov_water(draw, water: Water) -> Water:
    """The water with its Jerlov type's per-channel coefficients in place of the free colour, absorption and
    turbidity, which scene.json's drawn values then leave out."""
    water_type = draw("water", "jerlov", None)
    for key in FREE_OPTICS_KEYS:
        draw.drawn["water"].pop(key, None)
    absorption, scattering = coefficients_rgb(water_type)
    return replace(water, jerlov_type=water_type, absorption_rgb_per_m=absorption, scattering_rgb_per_m=scattering)


def _lens(spec: SceneSpec, draw) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """cam0's and cam1's [k1, k2, p1, p2], each camera drawing its own from the [rig] ranges (a fixed number
    gives both the same); a scene that names no lens key draws nothing and keeps pinholes."""
    if not any(key in spec.sections["rig"] for key in LENS_KEYS):
        return PINHOLE, PINHOLE
    cameras = tuple(tuple(float(draw("rig", key, 0.0)) for key in LENS_KEYS) for _ in range(2))
    for index, key in enumerate(LENS_KEYS):
        draw.drawn["rig"][key] = [cameras[0][index], cameras[1][index]]
    return cameras


def _environment(spec: SceneSpec, draw) -> Environment:
    """The sequence's surroundings; a user's map file is named relative to the scene file."""
    source = draw("environment", "source", "sky")
    if source not in ENVIRONMENT_NAMES:
        source = str((spec.path.parent / source).resolve())
    defaults = Environment()
    return Environment(
        source=source,
        rotation_rad=math.radians(draw("environment", "rotation_deg", 0.0)),
        exposure_ev=draw("environment", "exposure_ev", defaults.exposure_ev),
        saturation=draw("environment", "saturation", defaults.saturation),
        cloud_coverage=draw("environment", "cloud_coverage", defaults.cloud_coverage),
        cloud_height_m=draw("environment", "cloud_height_m", defaults.cloud_height_m),
        cloud_scale_m=draw("environment", "cloud_scale_m", defaults.cloud_scale_m),
    )


def _sensor(draw, noise: ImageNoise) -> ImageNoise:
    """The camera's exposure, white balance, sensor noise and compression on top of the paper's noise."""
    defaults = ImageNoise()
    return replace(
        noise,
        full_well_e=draw("noise", "full_well_e", defaults.full_well_e),
        read_noise_e=draw("noise", "read_noise_e", defaults.read_noise_e),
        row_noise_e=draw("noise", "row_noise_e", defaults.row_noise_e),
        exposure_ev=draw("noise", "exposure_ev", defaults.exposure_ev),
        auto_exposure_limit_ev=draw("noise", "auto_exposure_limit_ev", defaults.auto_exposure_limit_ev),
        white_balance=tuple(draw("noise", "white_balance", list(defaults.white_balance))),
        jpeg_quality=draw("noise", "jpeg_quality", defaults.jpeg_quality),
    )


def _shore(draw, rng, heading: float) -> Shore:
    """The land around the water; its bearing is relative to the rig's heading (0: straight ahead)."""
    defaults = Shore()
    kind = draw("shore", "kind", "none")
    return Shore(
        kind=kind,
        distance_m=draw("shore", "distance_m", defaults.distance_m),
        span_rad=math.radians(draw("shore", "span_deg", 360.0)),
        bearing_rad=heading + math.radians(draw("shore", "bearing_deg", 0.0)),
        height_m=draw("shore", "height_m", defaults.height_m),
        slope=draw("shore", "slope", defaults.slope),
        width_m=draw("shore", "width_m", defaults.width_m),
        ground=draw("shore", "ground", defaults.ground),
        trees=draw("shore", "trees", 0),
        buildings=draw("shore", "buildings", 0),
        seed=int(rng.integers(0, 2**31 - 1)) if kind != "none" else 0,
    )


def default_imu_rate(fps: float) -> int:
    """The smallest whole multiple of the frame rate from 200 Hz up, so every frame has an IMU sample."""
    return int(math.ceil(200.0 / fps) * fps)


def _place_objects(spec: SceneSpec, rng, T_world_cam0, heading: float, intrinsics: Intrinsics, floor_depth: float):
    """Objects ahead of the rig, inside its field of view, with non-overlapping footprints."""
    placed, footprints = [], []
    half_fov = intrinsics.horizontal_fov_rad / 2 * 0.8
    origin = T_world_cam0[:2, 3]
    for group in spec.objects:
        count = group.get("count", 1)
        count = int(rng.integers(count[0], count[1] + 1)) if isinstance(count, list) else int(count)
        distance_range = group.get("distance_m", [3.0, 12.0])
        for _ in range(count):
            object_rng = np.random.default_rng(int(rng.integers(0, 2**63 - 1)))
            yaw = float(rng.uniform(0, 2 * math.pi))
            if "mesh" in group:
                shape = load_mesh_object(
                    spec.path.parent / group["mesh"],
                    FIRST_OBJECT_ID,
                    group["category"],
                    group["medium"],
                    np.eye(4)[None],
                    object_rng,
                )
            else:
                shape = make_object(group["category"], FIRST_OBJECT_ID, group["medium"], np.eye(4)[None], object_rng)
            if spec.sections["materials"]:  # drawn from the object's own generator: the rest is unchanged
                shape = replace(
                    shape,
                    materials=tuple(vary_material(m, object_rng, spec.sections["materials"]) for m in shape.materials),
                )
            radius = 0.5 * float(np.hypot(*np.ptp(shape.vertices[:, :2], axis=0)))
            for _attempt in range(100):
                # a fixed distance still takes a draw, as it always has: the scenes' streams stay as they were
                distance = (
                    draw_range(rng, distance_range)
                    if isinstance(distance_range, dict)
                    else float(rng.uniform(*range_ends(distance_range)))
                )
                bearing = heading + float(rng.uniform(-half_fov, half_fov))
                xy = origin + distance * np.array([math.cos(bearing), math.sin(bearing)])
                if all(np.linalg.norm(xy - c) > radius + r + 0.3 for c, r in footprints):
                    break
            else:
                continue  # no free spot: leave this instance out rather than let objects interpenetrate
            z = {"floating": 0.0, "above": 0.0, "below": -floor_depth / 2, "floor": -floor_depth, "flying": 3.0}[
                group["medium"]
            ]
            pose = np.eye(4)
            pose[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
            pose[:3, 3] = [xy[0], xy[1], z]
            footprints.append((xy, radius))
            shape = replace(shape, instance_id=FIRST_OBJECT_ID + len(placed), poses=pose[None])
            placed.append(fitted_to_depth(shape, floor_depth))
    return tuple(placed)
