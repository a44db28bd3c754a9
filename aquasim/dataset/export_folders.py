"""`aquasim export folders DATASET OUT`: cam0's frames and masks as the image and mask folders per split that
segmentation_models.pytorch's and mmsegmentation's examples read.

    OUT/images/<split>/<sequence>__<frame>.png    the frames, linked (copied across file systems)
    OUT/masks/<split>/<sequence>__<frame>.png     the masks, the same name: class indices 0 real, 1 virtual
                                                  (mmsegmentation ignores 255), or with mask_values 255 the
                                                  dataset's own 0/255 files, byte for byte

A sequence id's "/" becomes "__" in the names. Only what a frame needs is read (cam0's rgb and mask, the core and
labelled levels of docs/dataset.md), and the output is written beside OUT and renamed when complete.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from aquasim.contract.files import read_png, write_bytes
from aquasim.contract.layout import SPLITS, manifest_schema_problems, read_manifest
from aquasim.errors import AquaSimError
from aquasim.progress import Progress

MASK_VALUES = (1, 255)  # what a virtual pixel is in the written masks


def read_dataset(dataset: Path) -> tuple[Path, dict]:
    """The dataset root and its manifest, refused in one line when it breaks the core schema."""
    root = Path(dataset)
    if not root.is_dir():
        raise AquaSimError(f"DATASET {root}: not a directory (expected a dataset root holding manifest.json)")
    manifest = read_manifest(root)
    problems = manifest_schema_problems(manifest)
    if problems:
        raise AquaSimError(f"{root / 'manifest.json'}: {problems[0][1]} (`aquasim validate {root}` lists all)")
    return root, manifest


def frames_by_split(manifest: dict) -> dict[str, list[tuple[dict, dict]]]:
    """(sequence, frame) pairs per split that has any, in split and manifest order."""
    splits = {split: [] for split in SPLITS}
    for sequence in manifest["sequences"]:
        splits[sequence["split"]] += [(sequence, frame) for frame in sequence["frames"]]
    return {split: frames for split, frames in splits.items() if frames}


def frame_name(sequence: dict, frame: dict, suffix: str = ".png") -> str:
    return f"{sequence['id'].replace('/', '__')}__{frame['index']:06d}{suffix}"


def link(source: Path, target: Path) -> None:
    """target as a hard link to source, or a copy where links cannot be made."""
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(source, target)
    except OSError:
        shutil.copyfile(source, target)


@contextlib.contextmanager
def staged_directory(out: Path, overwrite: bool, marker: str) -> Iterator[Path]:
    """A new directory beside out to write into, renamed to out when the block ends cleanly. An existing out is
    replaced only with `overwrite`, and only when it holds `marker` (it is an earlier export of this kind)."""
    if out.exists() and not overwrite:
        raise AquaSimError(f"OUT {out}: exists; pass --overwrite to replace it")
    if out.exists() and not (out / marker).exists():
        raise AquaSimError(f"OUT {out}: exists and holds no {marker} (not an export of this kind); choose another OUT")
    if not out.parent.is_dir():
        raise AquaSimError(f"OUT {out}: folder {out.parent} does not exist")
    staging = out.with_name(f".{out.name}.tmp{os.getpid()}")
    shutil.rmtree(staging, ignore_errors=True)  # a killed run's leftovers
    staging.mkdir()
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    old = out.with_name(f".{out.name}.old{os.getpid()}")
    if out.exists():
        os.replace(out, old)
    os.replace(staging, out)
    shutil.rmtree(old, ignore_errors=True)


def export_folders(dataset: Path, out: Path, mask_values: int = 1, overwrite: bool = False) -> Path:
    """Write OUT/images/<split>/ and OUT/masks/<split>/ for the dataset's cam0 frames and return OUT."""
    if mask_values not in MASK_VALUES:
        raise AquaSimError(f"--mask-values {mask_values}: allowed {', '.join(map(str, MASK_VALUES))}")
    root, manifest = read_dataset(dataset)
    splits = frames_by_split(manifest)
    progress = Progress(total=sum(len(frames) for frames in splits.values()), label="frames")
    with staged_directory(Path(out), overwrite, "masks") as staging:
        for split, frames in splits.items():
            for sequence, frame in frames:
                view = frame["cam0"]
                if not view.get("mask"):
                    raise AquaSimError(
                        f"{root / 'manifest.json'}: sequence {sequence['id']} frame {frame['index']} has no cam0 "
                        f"mask, which the mask folders need (the labelled level, docs/dataset.md)"
                    )
                rgb = root / view["rgb"]
                link(rgb, staging / "images" / split / frame_name(sequence, frame, rgb.suffix))
                target = staging / "masks" / split / frame_name(sequence, frame)
                if mask_values == 255:
                    link(root / view["mask"], target)
                else:
                    mask = read_png(root / view["mask"])
                    write_bytes(target, cv2.imencode(".png", (mask == 255).astype(np.uint8))[1].tobytes())
                progress.advance(note=f"folders {split} ")
    return Path(out)
