"""The dataset layout of docs/dataset.md (version 1): paths, splits, the manifest, and its reader."""

from __future__ import annotations

import json
from pathlib import Path, PurePosixPath

import jsonschema
import numpy as np

from aquasim.contract.files import write_json
from aquasim.errors import AquaSimError

FORMAT = "aquasim.dataset"
VERSION = 1
CAMERAS = ("cam0", "cam1")
LAYERS = {"rgb": "png", "mask": "png", "labels": "png", "depth": "exr", "flow": "exr"}
OPTIONAL_LAYERS = {"virtual_labels": "png"}  # listed per frame, null when not written
SPLITS = ("train", "val", "test")
#: The manifest's structure as JSON Schema (draft 2020-12), shipped for readers in any language.
MANIFEST_SCHEMA = Path(__file__).with_name("manifest.schema.json")


def sequence_id(scene: str, index: int) -> str:
    return f"{scene}/seq_{index:04d}"


def frame_files(sequence: str, frame: int, optional: tuple[str, ...] = ()) -> dict[str, dict[str, str | None]]:
    """Relative POSIX paths of every file of one frame, per camera and layer (None: optional layer not written)."""
    layers = LAYERS | {name: ext if name in optional else None for name, ext in OPTIONAL_LAYERS.items()}
    return {
        cam: {
            layer: None if ext is None else f"{sequence}/{cam}/{layer}/{frame:06d}.{ext}"
            for layer, ext in layers.items()
        }
        for cam in CAMERAS
    }


def timestamp_ns(frame: int, fps: float) -> int:
    return int(round(frame * 1e9 / fps))


def assign_splits(n_sequences: int, seed: int | list[int], ratios=(0.8, 0.05, 0.15)) -> list[str]:
    """A split per sequence, train:val:test by ratios, shuffled by seed.

    Counts are floored and the remainder goes to train; from 3 sequences on, every split with a ratio above 0
    gets at least one sequence.
    """
    counts = np.floor(np.asarray(ratios) * n_sequences + 1e-9).astype(int)
    if n_sequences >= 3:
        counts = np.where(np.asarray(ratios) > 0, np.maximum(counts, 1), counts)
    while counts.sum() > n_sequences:
        counts[np.argmax(counts)] -= 1
    counts[0] += n_sequences - counts.sum()  # remainders go to train
    splits = np.repeat(np.array(SPLITS), counts)
    return np.random.default_rng(seed).permutation(splits).tolist()


def write_manifest(root: Path, sequences: list[dict], command: str, blender: str, aquasim: str) -> Path:
    """manifest.json, written last and atomically, after every file it names is complete on disk."""
    for entry in sequences:
        for frame in entry["frames"]:
            for cam in CAMERAS:
                for rel in frame[cam].values():
                    if rel is not None and not (root / rel).is_file():
                        raise AquaSimError(f"{root / rel}: missing, so the manifest cannot name it")
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "generator": {"aquasim": aquasim, "blender": blender, "command": command},
        "classes": {"0": "real", "1": "virtual"},
        "sequences": sequences,
    }
    path = root / "manifest.json"
    write_json(path, manifest)
    return path


def _safe_relative(root: Path, rel: str, where: str) -> Path:
    pure = PurePosixPath(rel)
    if pure.is_absolute() or ".." in pure.parts or "\\" in rel:
        raise AquaSimError(f"{root / 'manifest.json'}: {where} path {rel!r} leaves the dataset root")
    return root / pure


def load_manifest(root: Path) -> dict:
    """manifest.json as a JSON object of the known format and version; its structure is not checked yet."""
    path = Path(root) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise AquaSimError(f"{path}: missing; is {root} an aquasim dataset?") from None
    except json.JSONDecodeError as exc:
        raise AquaSimError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise AquaSimError(f"{path}: malformed, a JSON object was expected (see docs/dataset.md)")
    if manifest.get("format") != FORMAT:
        raise AquaSimError(f"{path}: format {manifest.get('format')!r} is not {FORMAT!r}")
    if manifest.get("version") != VERSION:
        raise AquaSimError(f"{path}: version {manifest.get('version')!r} is unknown; this reader knows {VERSION}")
    return manifest


def read_manifest(root: Path) -> dict:
    """The manifest, with its format and version checked and every path proven to stay inside root."""
    path = Path(root) / "manifest.json"
    manifest = load_manifest(root)
    try:
        for seq in manifest["sequences"]:
            for key, rel in seq.get("files", {}).items():
                if rel is not None:
                    _safe_relative(Path(root), rel, f"{seq['id']} {key}")
            for frame in seq["frames"]:
                for cam in CAMERAS:
                    for layer, rel in (frame.get(cam) or {}).items():  # cam1 only where the sequence is stereo
                        if rel is not None:
                            _safe_relative(Path(root), rel, f"{seq['id']} frame {frame['index']} {cam} {layer}")
    except (KeyError, TypeError, AttributeError) as exc:  # a hand-edited or foreign manifest: say so, no traceback
        raise AquaSimError(f"{path}: malformed, {type(exc).__name__} {exc} (see docs/dataset.md)") from None
    return manifest


def manifest_schema_problems(manifest: object, level: str | None = None) -> list[tuple[int | None, str]]:
    """Every way the manifest breaks MANIFEST_SCHEMA, the core (with `level`, also that level of its
    $defs/levels), as (sequence position or None, one-line message)."""
    schema = json.loads(MANIFEST_SCHEMA.read_text())
    if level is not None:
        schema["$ref"] = f"#/$defs/levels/{level}"  # the core and the level, both
    validator = jsonschema.Draft202012Validator(schema)
    problems = []
    for error in sorted(validator.iter_errors(manifest), key=_json_path_order):
        where = list(error.absolute_path)
        position = where[1] if len(where) > 1 and where[0] == "sequences" and isinstance(where[1], int) else None
        problems.append((position, f"{_location(manifest, where)}: {_message(error)}"))
    return problems


def _json_path_order(error: jsonschema.ValidationError) -> list[tuple]:
    return [(0, step, "") if isinstance(step, int) else (1, 0, step) for step in error.absolute_path]


def _location(manifest, where: list) -> str:
    """sequences[0] (harbor/seq_0000).frames[1].cam0.rgb, from a JSON path."""
    text, node = "manifest", manifest
    for step in where:
        text += f"[{step}]" if isinstance(step, int) else f".{step}"
        node = node[step]
        if isinstance(step, int) and isinstance(node, dict) and isinstance(node.get("id"), str):
            text += f" ({node['id']})"
    return text.removeprefix("manifest.")


def _message(error: jsonschema.ValidationError) -> str:
    if error.context:  # anyOf: a path or null; say what was wrong with it as a path
        error = min(error.context, key=lambda e: (e.validator == "type", len(e.schema_path)))
    if error.validator == "pattern" and "description" in error.schema:
        return f"{error.instance!r} is not {error.schema['description']}"
    return error.message if len(error.message) <= 160 else error.message[:157] + "..."
