"""The dataset contract read by marvis: the manifest, its JSON Schema, and each sequence's conditions.

marvis reads the contract (docs/dataset.md) from disk itself and never imports aquasim.
"""

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import jsonschema

from marvis.errors import MarvisError

MANIFEST_FORMAT = "aquasim.dataset"
KNOWN_MANIFEST_VERSIONS = (1,)
SPLITS = ("train", "val", "test")
#: The contract's levels beyond the core (docs/dataset.md#levels), each a schema under $defs/levels.
LEVELS = ("stereo", "timing", "labelled", "complete")
#: The manifest's structure. marvis keeps its own copy of aquasim/contract/manifest.schema.json (a test holds the
#: two equal) rather than finding aquasim's: marvis never imports aquasim and needs only the dataset on disk.
MANIFEST_SCHEMA = Path(__file__).with_name("manifest.schema.json")


@dataclass(frozen=True)
class SequenceEntry:
    id: str
    scene: str
    split: str
    camera: str  # "above", "below" or "unknown": where the rig is relative to the water
    resolution: tuple[int, int]  # width, height as rendered
    calibration: dict | None  # None: a mono sequence (no stereo level)
    frames: tuple[dict, ...]
    wave_height_m: float | None = None  # significant wave height drawn for the sequence, when scene.json says
    environment: str = "unknown"  # what surrounds the scene: "sky" or a photographed map's name
    pitch_deg: float | None = None  # the rig's mean pitch: above, 0 at the horizon, + down; below, - up, + down
    mount: str = "unknown"  # "path" (a vessel's mast, an ROV) or "hull" (fixed under a floating hull)
    depth_m: float | None = None  # below the water: the cameras' mean depth under the mean surface
    water_type: str = "unknown"  # "Jerlov 3C" and the like, or "free optics" (colour, absorption, turbidity)
    fps: float | None = None  # None: an untimed sequence (no timing level)


@dataclass(frozen=True)
class DatasetIndex:
    root: Path
    manifest_sha256: str
    sequences: tuple[SequenceEntry, ...]
    command: str = ""  # the command that wrote the dataset, as its manifest records it
    # sha256 of the manifest and every sequence's scene.json: the manifest lists files, not what they hold, so two
    # builds of one config with other render or camera settings share a manifest; scene.json records those
    build_sha256: str = ""

    def path(self, relative: str) -> Path:
        return self.root / relative

    def split_size(self, split: str, scenes: tuple[str, ...]) -> tuple[int, int]:
        """(t-1, t) frame pairs and sequences of a split ("all" for every one) of these scenes, as MarvisSamples
        counts them."""
        chosen = [s for s in self.sequences if split in ("all", s.split) and s.scene in scenes]
        return sum(len(s.frames) - 1 for s in chosen), len(chosen)

    def require(self, sequences, layers: tuple[tuple[str, str, str], ...]) -> None:
        """Refuse, in one line, the first of `sequences` lacking on some frame a (camera, layer, what needs it) of
        `layers` ("calibration" as the layer: the rig's); each reader calls it with what it reads."""
        for sequence in sequences:
            for camera, layer, purpose in layers:
                if layer == "calibration":
                    if sequence.calibration is None:
                        raise MarvisError(
                            f"{self.root}: sequence {sequence.id} has no calibration, which {purpose} needs "
                            f"(the stereo level, docs/dataset.md#levels)"
                        )
                    continue
                lacking = next((f for f in sequence.frames if not (f.get(camera) or {}).get(layer)), None)
                if lacking is not None:
                    raise MarvisError(
                        f"{self.root}: sequence {sequence.id} frame {lacking['index']} has no {camera} {layer}, "
                        f"which {purpose} needs (docs/dataset.md#levels)"
                    )


def schema_problems(manifest: object, level: str | None = None) -> list[str]:
    """Every way the manifest breaks MANIFEST_SCHEMA (the core; with `level`, that level of LEVELS too), one line
    each, located like sequences[0].frames[1].cam0.rgb."""
    schema = json.loads(MANIFEST_SCHEMA.read_text())
    if level is not None:
        schema["$ref"] = f"#/$defs/levels/{level}"  # the core and the level, both
    validator = jsonschema.Draft202012Validator(schema)
    problems = []
    for error in validator.iter_errors(manifest):
        location = "".join(f"[{step}]" if isinstance(step, int) else f".{step}" for step in error.absolute_path)
        if error.context:  # a path or null: say what was wrong with it as a path
            error = min(error.context, key=lambda e: (e.validator == "type", len(e.schema_path)))
        if error.validator == "pattern" and "description" in error.schema:
            message = f"{error.instance!r} is not {error.schema['description']}"
        else:
            message = error.message if len(error.message) <= 160 else error.message[:157] + "..."
        problems.append(f"{location.removeprefix('.') or 'manifest'}: {message}")
    return problems


def _conditions(root: Path, scene_file: str | None) -> dict:
    """Camera placement, mount, pitch and depth, wave height, water type and environment of a sequence, from
    scene.json's drawn parameters (the writer's record of them, as used), for breakdowns; "unknown" or None where
    there is no such file or it does not say."""
    path = root / scene_file if scene_file else None
    drawn = json.loads(path.read_text()).get("parameters", {}).get("drawn", {}) if path and path.is_file() else {}
    rig, water = drawn.get("rig", {}), drawn.get("water", {})
    camera = rig.get("camera")
    height = drawn.get("waves", {}).get("height_m")
    source = drawn.get("environment", {}).get("source")
    mount = rig.get("mount", "path" if rig else "unknown")  # rigs drawn before mounts existed all rode a path
    pitch = rig.get("hull_pitch_deg" if mount == "hull" else f"{camera}_pitch_deg")
    depth = rig.get("hull_depth_m") if mount == "hull" else rig.get("below_depth_m") if camera == "below" else None
    return {
        "camera": camera if camera in ("above", "below") else "unknown",
        "wave_height_m": _number(height),
        "pitch_deg": _number(pitch),
        "mount": mount if mount in ("path", "hull") else "unknown",
        "depth_m": _number(depth),
        "water_type": f"Jerlov {water['jerlov']}" if water.get("jerlov") else "free optics" if water else "unknown",
        # a user's map file is named by its stem, so a breakdown groups it with itself across machines
        "environment": Path(source).stem if isinstance(source, str) and source else "unknown",
    }


def _number(value) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def read_manifest(root: str | Path) -> DatasetIndex:
    """The dataset's manifest, checked: known format and version, then manifest.schema.json (splits, every
    field a reader uses, paths inside the root), so a malformed manifest is one line, never a KeyError."""
    root = Path(root)
    manifest_path = root / "manifest.json"
    if not manifest_path.is_file():
        raise MarvisError(f"{root} is not a dataset: {manifest_path} does not exist (render one with `aquasim render`)")
    raw = manifest_path.read_bytes()
    try:
        manifest = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise MarvisError(f"{manifest_path} is not valid JSON: {exc}") from None
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        found = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise MarvisError(f"{manifest_path} has format {found!r}; marvis reads {MANIFEST_FORMAT!r} manifests")
    if manifest.get("version") not in KNOWN_MANIFEST_VERSIONS:
        raise MarvisError(
            f"{manifest_path} has dataset version {manifest.get('version')!r}; "
            f"this marvis reads version {', '.join(map(str, KNOWN_MANIFEST_VERSIONS))}"
        )
    problems = schema_problems(manifest)
    if problems:
        more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
        raise MarvisError(f"{manifest_path}: {problems[0]}{more}; see docs/dataset.md")
    sequences = []
    manifest_sha256 = hashlib.sha256(raw).hexdigest()
    build = hashlib.sha256(raw)
    for entry in manifest["sequences"]:
        scene_name = entry.get("files", {}).get("scene")
        scene_file = root / scene_name if scene_name else None
        build.update(scene_file.read_bytes() if scene_file and scene_file.is_file() else f"no {scene_name}".encode())
        sequences.append(
            SequenceEntry(
                id=entry["id"],
                # a writer that names no scene groups by the id's first part, as aquasim's SCENE/seq_NNNN
                scene=entry.get("scene") or entry["id"].split("/")[0],
                split=entry["split"],
                resolution=tuple(entry["resolution"]),
                calibration=entry.get("calibration"),
                frames=tuple(entry["frames"]),
                fps=entry.get("fps"),
                **_conditions(root, scene_name),
            )
        )
    return DatasetIndex(
        root=root,
        manifest_sha256=manifest_sha256,
        sequences=tuple(sequences),
        command=str(manifest.get("generator", {}).get("command", "")),
        build_sha256=build.hexdigest(),
    )


def parse_resolution(text: str, what: str = "resolution") -> tuple[int, int]:
    """'WIDTHxHEIGHT' -> (width, height); `what` names the value in errors (resolution, crop, ...)."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise MarvisError(f"{what} must be WIDTHxHEIGHT, e.g. 480x270, got {text!r}") from None
    if width < 1 or height < 1:
        raise MarvisError(f"{what} must be positive, got {text!r}")
    return width, height
