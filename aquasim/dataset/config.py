"""Dataset configs (configs/dataset/*.toml): which scenes, how many sequences and frames, how they are rendered.

A config is data, checked key by key with one-line errors that name the file,
the key and what is allowed. `extends = "other.toml"` (relative to the file) starts from another config and
replaces what the file gives: tables key by key down to a scene key (overrides.<scene>.<section>.<key>), whose
value (a number, a range) is replaced whole, as is every other value; name and description are never inherited,
so a variant states only what it changes. Its normalised form (`DatasetConfig.record`) is
what a dataset's job.json holds, so a config can be rebuilt from a job.json
(aquasim.shards does that to check shards against their plan).
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

from aquasim.contract.layout import SPLITS
from aquasim.errors import AquaSimError
from aquasim.render.settings import (
    DEVICES,
    ENGINES,
    PRESETS,
    WATER_MESHES,
    RenderSettings,
    preset,
    with_added_fields,
)
from aquasim.scene.camera import parse_resolution
from aquasim.scene.spec import check_keys, check_scene_overrides

CONFIGS_DIR = Path(__file__).resolve().parents[2] / "configs" / "dataset"
#: alternate: above, below, above, ... within each scene; scene: the scene file's rig.camera.
CAMERA_MODES = ("alternate", "above", "below", "scene")
TOP_KEYS = {
    "name",
    "description",
    "seed",
    "scenes",
    "sequences_per_scene",
    "frames_per_sequence",
    "total_frames",
    "camera",
    "splits",
    "render",
    "overrides",
}
#: overrides.all applies to every scene of the config, overrides.<scene> to that scene after it.
ALL_SCENES = "all"
REQUIRED = ("scenes", "sequences_per_scene", "frames_per_sequence")
RENDER_KEYS = {"preset", "resolution", "samples", "engine", "device", "virtual_labels", "water_mesh"}
SPLIT_KEYS = {*SPLITS, "stratify"}
#: what [splits].stratify may group sequences by before each group is split on its own.
STRATIFY_FIELDS = ("scene", "camera")
#: 80:5:15 by sequence over the whole job: what every dataset before the [splits] table was split by.
DEFAULT_SPLIT_RATIOS = (0.8, 0.05, 0.15)
_SCENE_NAME = re.compile(r"[a-z0-9_]+")


@dataclass(frozen=True)
class DatasetConfig:
    """A validated dataset config. frames_per_sequence is (low, high); low == high for a fixed length.

    split_ratios are train:val:test; split_stratify names the fields (scene, camera) whose every combination
    is split on its own at them, so that each is in every split (a small val split drawn over the whole job can
    miss a scene, or hold only views from above).
    """

    name: str
    description: str
    seed: int
    scenes: tuple[str, ...]
    sequences_per_scene: int
    frames_per_sequence: tuple[int, int]
    total_frames: int | None
    camera: str | dict  # a mode for every scene, or {scene or "all": mode}
    preset: str
    resolution: tuple[int, int]
    samples: int
    engine: str
    device: str = "auto"
    virtual_labels: bool = False
    water_mesh: str = "adaptive"
    split_ratios: tuple[float, float, float] = DEFAULT_SPLIT_RATIOS
    split_stratify: tuple[str, ...] = ()
    overrides: dict = field(default_factory=dict)  # {"all" or scene: {section: {key: value}}}, as in the file

    @property
    def n_sequences(self) -> int:
        return len(self.scenes) * self.sequences_per_scene

    def scene_overrides(self, scene: str) -> dict:
        return merged_overrides(self.overrides, scene)

    def camera_of(self, scene: str) -> str:
        """The camera mode of `scene`: its own entry of a camera table, else the table's "all", else alternate."""
        if isinstance(self.camera, str):
            return self.camera
        return self.camera.get(scene, self.camera.get(ALL_SCENES, "alternate"))

    @property
    def settings(self) -> RenderSettings:
        width, height = self.resolution
        return preset(
            self.preset,
            engine=self.engine,
            samples=self.samples,
            width=width,
            height=height,
            device=self.device,
            water_mesh=self.water_mesh,
        )

    def record(self) -> dict:
        """Everything that decides the output bytes, in the config file's own schema (name and description aside)."""
        low, high = self.frames_per_sequence
        record = {
            "seed": self.seed,
            "scenes": list(self.scenes),
            "sequences_per_scene": self.sequences_per_scene,
            "frames_per_sequence": low if low == high else [low, high],
            "camera": self.camera,
            "render": {
                "preset": self.preset,
                "resolution": f"{self.resolution[0]}x{self.resolution[1]}",
                "samples": self.samples,
                "engine": self.engine,
                "device": self.device,
                "virtual_labels": self.virtual_labels,
            },
            "render_settings": asdict(self.settings),
        }
        if self.water_mesh != PRESETS[self.preset].water_mesh:  # absent at the preset's, as before the key
            record["render"]["water_mesh"] = self.water_mesh
        if self.total_frames is not None:
            record["total_frames"] = self.total_frames
        if (self.split_ratios, self.split_stratify) != (DEFAULT_SPLIT_RATIOS, ()):  # absent as before the key
            record["splits"] = {**dict(zip(SPLITS, self.split_ratios)), "stratify": list(self.split_stratify)}
        if self.overrides:  # absent when empty, so the job.json of a config without them reads as it always did
            record["overrides"] = self.overrides
        return record


def merged_overrides(overrides: dict, scene: str) -> dict:
    """The scene tables' keys that a config replaces for scene: overrides.all, then overrides.<scene>."""
    merged: dict = {}
    for source in (overrides.get(ALL_SCENES, {}), overrides.get(scene, {})):
        for section, table in source.items():
            merged[section] = {**merged.get(section, {}), **table}
    return merged


def available_configs(directory: Path = CONFIGS_DIR) -> list[str]:
    return sorted(p.stem for p in directory.glob("*.toml"))


def load_dataset_config(path: Path) -> DatasetConfig:
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        known = ", ".join(str(CONFIGS_DIR / f"{name}.toml") for name in available_configs())
        raise AquaSimError(f"--config {path}: no such file; the repository's configs: {known}") from None
    except IsADirectoryError:
        raise AquaSimError(f"--config {path}: is a directory, not a TOML file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise AquaSimError(f"{path}: not valid TOML ({exc})") from None
    return config_from_dict(resolve_extends(raw, path, ()), str(path), default_name=path.stem)


def resolve_extends(raw: dict, path: Path, chain: tuple[Path, ...]) -> dict:
    """raw over the config it extends (and that one over its own), without the extends key."""
    if "extends" not in raw:
        return raw
    parent = raw["extends"]
    if not isinstance(parent, str) or not parent.endswith(".toml"):
        raise AquaSimError(
            f"{path}: extends = {parent!r} is not allowed; expected the path of a dataset config "
            f"(.toml), relative to {path.parent}"
        )
    parent_path = path.parent / parent
    if parent_path.resolve() in (*chain, path.resolve()):
        raise AquaSimError(f"{path}: extends = {parent!r} leads back to itself")
    try:
        base = tomllib.loads(parent_path.read_text())
    except (FileNotFoundError, IsADirectoryError):
        raise AquaSimError(f"{path}: extends = {parent!r}: no such file ({parent_path})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise AquaSimError(f"{parent_path} (extended by {path}): not valid TOML ({exc})") from None
    base = resolve_extends(base, parent_path, (*chain, path.resolve()))
    own = {key: value for key, value in raw.items() if key != "extends"}
    inherited = {key: value for key, value in base.items() if key not in ("name", "description")}
    return merge_tables(inherited, own, depth=3)


def merge_tables(base: dict, top: dict, depth: int) -> dict:
    """base with top's keys replacing its own; tables both hold are merged the same way `depth` levels down (a
    range such as {log = [low, high]} is a table too, and below a scene key it is a value, replaced whole)."""
    merged = dict(base)
    for key, value in top.items():
        both_tables = depth > 0 and isinstance(value, dict) and isinstance(base.get(key), dict)
        merged[key] = merge_tables(base[key], value, depth - 1) if both_tables else value
    return merged


@dataclass(frozen=True)
class _Checks:
    """One-line errors that name the config (source), the key and what is allowed."""

    source: str

    def bad(self, key, value, allowed):
        raise AquaSimError(f"{self.source}: {key} = {value!r} is not allowed; expected {allowed}")

    def whole(self, key, value, low=1):
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= low):
            self.bad(key, value, f"a whole number >= {low}")
        return value


def config_from_dict(raw: dict, source: str, default_name: str = "dataset") -> DatasetConfig:
    """Validate a config's keys and values; every error names source, key and what is allowed."""
    check_keys(source, "", raw, TOP_KEYS)
    for key in REQUIRED:
        if key not in raw:
            raise AquaSimError(f"{source}: {key} is missing (required: {', '.join(REQUIRED)})")
    render = raw.get("render", {})
    check_keys(source, "render.", render, RENDER_KEYS)
    checks = _Checks(source)
    seed = checks.whole("seed", raw.get("seed", 0), low=0)
    scenes = _scene_names(raw["scenes"], checks)
    per_scene = checks.whole("sequences_per_scene", raw["sequences_per_scene"])
    low, high = _frames_per_sequence(raw["frames_per_sequence"], checks)
    total = _total_frames(raw.get("total_frames"), len(scenes) * per_scene, low, high, checks)
    camera = _camera_modes(raw.get("camera", "alternate"), scenes, checks)
    split_ratios, split_stratify = parse_splits(raw.get("splits", {}), checks.bad, source)
    if "camera" in split_stratify and "scene" in (camera.values() if isinstance(camera, dict) else [camera]):
        checks.bad("splits.stratify", list(split_stratify), 'no camera with camera = "scene" (the scene files set it)')
    rendering = _render_values(render, checks)
    overrides = _scene_overrides(raw.get("overrides", {}), scenes, source)
    name = raw.get("name", default_name)
    description = raw.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            checks.bad(key, value, "a string")
    return DatasetConfig(
        name=name,
        description=description,
        seed=seed,
        scenes=tuple(scenes),
        sequences_per_scene=per_scene,
        frames_per_sequence=(low, high),
        total_frames=total,
        camera=camera,
        **rendering,
        split_ratios=split_ratios,
        split_stratify=split_stratify,
        overrides=overrides,
    )


def _camera_modes(value, scenes: list[str], checks: _Checks) -> str | dict:
    """camera: one mode for every scene, or a table of modes by scene name ("all" for the others), so that a scene
    seen only one way (a hull's cameras, under the water) can sit beside scenes that alternate."""
    allowed = "one of " + ", ".join(CAMERA_MODES)
    if not isinstance(value, dict):
        if value not in CAMERA_MODES:
            checks.bad("camera", value, allowed + ", or a table of them by scene")
        return value
    for key, mode in value.items():
        if key != ALL_SCENES and key not in scenes:
            checks.bad(f"camera.{key}", mode, "a table keyed by the config's scenes or all")
        if mode not in CAMERA_MODES:
            checks.bad(f"camera.{key}", mode, allowed)
    return dict(value)


def _scene_names(scenes, checks: _Checks) -> list[str]:
    if not (
        isinstance(scenes, list) and scenes and all(isinstance(s, str) and _SCENE_NAME.fullmatch(s) for s in scenes)
    ):
        checks.bad("scenes", scenes, 'a non-empty list of scene names (lower case, digits, _), e.g. ["harbor"]')
    if len(set(scenes)) != len(scenes):
        checks.bad("scenes", scenes, "each scene once (raise sequences_per_scene for more of one scene)")
    return scenes


def _frames_per_sequence(frames, checks: _Checks) -> tuple[int, int]:
    """(low, high) of a fixed length or a range [low, high]."""
    if isinstance(frames, list):
        if not (
            len(frames) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in frames)
            and frames[0] <= frames[1]
        ):
            checks.bad(
                "frames_per_sequence", frames, "a whole number >= 1 or a range [low, high] with 1 <= low <= high"
            )
        low, high = frames
    else:
        low = high = checks.whole("frames_per_sequence", frames)
    return low, high


def _total_frames(total, n_sequences: int, low: int, high: int, checks: _Checks) -> int | None:
    """total_frames, when given: one that n_sequences of low to high frames each can add up to."""
    if total is not None:
        checks.whole("total_frames", total)
        if not n_sequences * low <= total <= n_sequences * high:
            checks.bad(
                "total_frames",
                total,
                f"a total that {n_sequences} sequences of {low} to {high} frames can reach "
                f"({n_sequences * low} to {n_sequences * high})",
            )
    return total


def _render_values(render: dict, checks: _Checks) -> dict:
    """The [render] table's DatasetConfig fields, each defaulting to its preset's value."""
    preset_name = render.get("preset", "tiny")
    if preset_name not in PRESETS:
        checks.bad("render.preset", preset_name, "one of " + ", ".join(PRESETS))
    base = PRESETS[preset_name]
    resolution_text = render.get("resolution", f"{base.width}x{base.height}")
    try:
        resolution = parse_resolution(resolution_text) if isinstance(resolution_text, str) else None
    except AquaSimError:
        resolution = None
    if resolution is None:
        checks.bad("render.resolution", resolution_text, '"WIDTHxHEIGHT", each 8 to 8192 pixels, e.g. "960x540"')
    samples = checks.whole("render.samples", render.get("samples", base.samples))
    engine = render.get("engine", base.engine)
    if engine not in ENGINES:
        checks.bad("render.engine", engine, "one of " + ", ".join(ENGINES))
    device = render.get("device", base.device)
    if device not in DEVICES:
        checks.bad("render.device", device, "one of " + ", ".join(DEVICES))
    virtual_labels = render.get("virtual_labels", False)
    if not isinstance(virtual_labels, bool):
        checks.bad("render.virtual_labels", virtual_labels, "true or false")
    water_mesh = render.get("water_mesh", base.water_mesh)
    if water_mesh not in WATER_MESHES:
        checks.bad("render.water_mesh", water_mesh, "one of " + ", ".join(WATER_MESHES))
    return {
        "preset": preset_name,
        "resolution": resolution,
        "samples": samples,
        "engine": engine,
        "device": device,
        "virtual_labels": virtual_labels,
        "water_mesh": water_mesh,
    }


def _scene_overrides(overrides: dict, scenes: list[str], source: str) -> dict:
    """[overrides]: tables for all scenes or one of the config's, each checked alone and merged per scene."""
    check_keys(source, "overrides.", overrides, {ALL_SCENES, *scenes})
    for target, tables in overrides.items():
        check_scene_overrides(source, f"overrides.{target}.", tables)
    for scene in scenes:  # overrides.all and overrides.<scene> together must not give conflicting water
        check_scene_overrides(source, f"overrides (all + {scene}).", merged_overrides(overrides, scene))
    return overrides


def parse_splits(table, bad, source: str) -> tuple[tuple[float, float, float], tuple[str, ...]]:
    """[splits]: train, val and test fractions (each 0 to 1, adding up to 1; all three or none) and stratify."""
    if not isinstance(table, dict):
        bad("splits", table, "a table: [splits] with train, val, test fractions and stratify")
    check_keys(source, "splits.", table, SPLIT_KEYS)
    given = [name for name in SPLITS if name in table]
    if given and len(given) != len(SPLITS):
        missing = ", ".join(name for name in SPLITS if name not in table)
        raise AquaSimError(f"{source}: splits.{missing} missing: give train, val and test together (they add up to 1)")
    ratios = DEFAULT_SPLIT_RATIOS
    if given:
        for name in SPLITS:
            value = table[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
                bad(f"splits.{name}", value, "a fraction from 0 to 1")
        ratios = tuple(float(table[name]) for name in SPLITS)
        if abs(sum(ratios) - 1) > 1e-9:
            bad("splits", {name: table[name] for name in SPLITS}, "train + val + test = 1")
    stratify = table.get("stratify", [])
    if not (
        isinstance(stratify, list)
        and all(field in STRATIFY_FIELDS for field in stratify)
        and len(set(stratify)) == len(stratify)
    ):
        bad(
            "splits.stratify",
            stratify,
            "a list of distinct fields from " + ", ".join(STRATIFY_FIELDS) + ', e.g. ["scene", "camera"]',
        )
    return ratios, tuple(f for f in STRATIFY_FIELDS if f in stratify)


def config_from_record(record: dict, source: str) -> DatasetConfig:
    """The config a job.json was made from (its render_settings are derived, so they are checked, not read)."""
    raw = {k: v for k, v in record.items() if k != "render_settings"}
    config = config_from_dict(raw, source)
    if asdict(config.settings) != with_added_fields(record.get("render_settings") or {}):
        raise AquaSimError(
            f"{source}: render_settings differ from what this aquasim makes of the same preset; "
            f"it was written by another aquasim version"
        )
    return config
