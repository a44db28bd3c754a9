"""`marvis import`: a folder of a user's frames (and masks, a right camera) as a core-level dataset.

Frames are matched to masks (and right frames) by file stem and ordered by name: one folder is one sequence.
Masks may be 0/255 or 0/1 (1 or 255 = virtual), or a class-index map whose virtual classes `virtual` names;
they are written as the contract's 0/255 PNGs. Frames that are 8-bit colour files already are linked (copied
across file systems), others written as 8-bit PNGs. The manifest records the SHA-256 of every source file, so
that the feature cache, keyed by the manifest, never serves the features of other frames under the same names.
"""

import hashlib
import json
import os
import shlex
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from marvis import __version__
from marvis.data.manifest import MANIFEST_FORMAT, SPLITS
from marvis.errors import MarvisError
from marvis.files import write_bytes, write_text

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
CALIBRATION_KEYS = ("K0", "K1", "T_cam1_cam0", "baseline_m")


@dataclass(frozen=True)
class FolderImport:
    """What `marvis import` turns into a dataset: one sequence of frames, and what else the user has of it."""

    frames: Path
    masks: Path | None = None
    right: Path | None = None  # cam1's frames, with the same stems
    calibration: Path | None = None  # JSON: K0, K1, T_cam1_cam0, baseline_m (and D0, D1), as the manifest holds
    virtual: tuple[int, ...] | None = None  # class indices that are virtual; None: masks are 0/255 or 0/1
    fps: float | None = None
    sequence_id: str | None = None  # default: the frames folder's name
    split: str = "test"


def _images(folder: Path, what: str) -> dict[str, Path]:
    """stem -> image file of a folder, refused in one line when it holds none or two files share a stem."""
    if not folder.is_dir():
        raise MarvisError(f"{what} {folder}: not a directory (a folder of images)")
    found: dict[str, Path] = {}
    for path in sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
        if path.stem in found:
            raise MarvisError(f"{what} {folder}: {found[path.stem].name} and {path.name} share the name {path.stem}")
        found[path.stem] = path
    if not found:
        raise MarvisError(f"{what} {folder}: holds no images ({', '.join(IMAGE_SUFFIXES)})")
    return found


def _matched(frames: dict[str, Path], other: dict[str, Path], what: str, folder: Path) -> None:
    missing = sorted(set(frames) - set(other))
    if missing:
        raise MarvisError(f"{what} {folder}: no file for frame {frames[missing[0]].name} (matched by name)")


def _read(path: Path, flags: int) -> np.ndarray:
    image = cv2.imread(str(path), flags)
    if image is None:
        raise MarvisError(f"cannot read image {path}")
    return image


def binary_mask(mask: np.ndarray, virtual: tuple[int, ...] | None, path: Path) -> np.ndarray:
    """The contract's mask (uint8, 255 virtual, 0 real) of a 0/255, 0/1 or class-index mask."""
    if mask.ndim == 3:
        if not (mask == mask[..., :1]).all():
            raise MarvisError(f"mask {path}: a colour image; allowed: one channel (or equal channels)")
        mask = mask[..., 0]
    values = set(np.unique(mask).tolist())
    if virtual is not None:
        return np.where(np.isin(mask, virtual), 255, 0).astype(np.uint8)
    if values <= {0, 255}:
        return np.where(mask == 255, 255, 0).astype(np.uint8)
    if values <= {0, 1}:
        return np.where(mask == 1, 255, 0).astype(np.uint8)
    shown = sorted(values)[:8]
    raise MarvisError(
        f"mask {path} holds {shown}: allowed 0/255 or 0/1 (virtual = 255 or 1), or a class-index map with "
        f"--virtual VALUES naming its virtual classes"
    )


def _place_frame(source: Path, out: Path, name: str, shape: tuple[int, ...] | None) -> tuple[str, tuple[int, ...]]:
    """source in the dataset at out as `name` plus a suffix: linked when it is an 8-bit colour image (its own suffix),
    else written as an 8-bit colour PNG. Returns the relative path and the image's shape, refused when it differs
    from `shape` (the sequence's)."""
    image = _read(source, cv2.IMREAD_UNCHANGED)
    if shape is not None and image.shape[:2] != shape[:2]:
        raise MarvisError(f"frame {source} is {image.shape[1]}x{image.shape[0]}, unlike {shape[1]}x{shape[0]} before")
    linked = image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    relative = name + (source.suffix.lower() if linked else ".png")
    target = out / relative
    target.parent.mkdir(parents=True, exist_ok=True)
    target.unlink(missing_ok=True)
    if linked:
        try:
            os.link(source, target)
        except OSError:  # another file system, or links not allowed
            shutil.copyfile(source, target)
    else:
        ok, encoded = cv2.imencode(".png", _read(source, cv2.IMREAD_COLOR))
        if not ok:
            raise MarvisError(f"cannot encode frame {source} as PNG")
        write_bytes(target, encoded.tobytes())
    return relative, image.shape


def _calibration(path: Path) -> dict:
    try:
        calibration = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise MarvisError(f"--calibration {path}: not a readable JSON file ({exc})") from None
    absent = [key for key in CALIBRATION_KEYS if not isinstance(calibration, dict) or key not in calibration]
    if absent:
        raise MarvisError(f"--calibration {path}: no {', '.join(absent)}; allowed: {', '.join(CALIBRATION_KEYS)}")
    return calibration


def _check(job: FolderImport) -> None:
    if job.split not in SPLITS:
        raise MarvisError(f"--split {job.split!r}: allowed {', '.join(SPLITS)}")
    if job.fps is not None and not job.fps > 0:
        raise MarvisError(f"--fps {job.fps}: must be > 0")
    if job.calibration is not None and job.right is None:
        raise MarvisError("--calibration is the stereo rig's: it goes with --right DIR (cam1's frames)")


def import_folders(job: FolderImport, out: Path, command: str | None = None) -> Path:
    """Write the dataset of `job` at out (OUT/manifest.json last, over any earlier import) and return its root."""
    _check(job)
    frames = _images(job.frames, "--frames")
    masks = _images(job.masks, "--masks") if job.masks else {}
    right = _images(job.right, "--right") if job.right else {}
    for other, what, folder in ((masks, "--masks", job.masks), (right, "--right", job.right)):
        if folder is not None:
            _matched(frames, other, what, folder)
    sequence_id = job.sequence_id or job.frames.resolve().name
    out = Path(out)
    sources, entries, shape = hashlib.sha256(), [], None
    for index, stem in enumerate(frames):
        rgb, shape = _place_frame(frames[stem], out, f"{sequence_id}/cam0/rgb/{index:06d}", shape)
        views = {"cam0": {"rgb": rgb}}
        sources.update(frames[stem].read_bytes())
        if masks:
            mask = binary_mask(_read(masks[stem], cv2.IMREAD_UNCHANGED), job.virtual, masks[stem])
            if mask.shape != shape[:2]:
                raise MarvisError(f"mask {masks[stem]} is {mask.shape[1]}x{mask.shape[0]}, unlike its frame")
            views["cam0"]["mask"] = f"{sequence_id}/cam0/mask/{index:06d}.png"
            write_bytes(out / views["cam0"]["mask"], cv2.imencode(".png", mask)[1].tobytes())
            sources.update(masks[stem].read_bytes())
        if right:
            views["cam1"] = {"rgb": _place_frame(right[stem], out, f"{sequence_id}/cam1/rgb/{index:06d}", shape)[0]}
            sources.update(right[stem].read_bytes())
        timing = {} if job.fps is None else {"timestamp_ns": round(index * 1e9 / job.fps)}
        entries.append({"index": index, **timing, **views})
    sequence = {"id": sequence_id, "split": job.split, "resolution": [shape[1], shape[0]], "frames": entries}
    if job.calibration is not None:
        sequence["calibration"] = _calibration(job.calibration)
    if job.fps is not None:
        sequence["fps"] = job.fps
    manifest = {
        "format": MANIFEST_FORMAT,
        "version": 1,
        "generator": {
            "marvis": __version__,
            "command": command if command is not None else "marvis " + shlex.join(sys.argv[1:]),
            "sources_sha256": sources.hexdigest(),
        },
        "classes": {"0": "real", "1": "virtual"},
        "sequences": [sequence],
    }
    write_text(out / "manifest.json", json.dumps(manifest, indent=1) + "\n")
    return out
