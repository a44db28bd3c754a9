"""Reading and writing the dataset's files, each written under a temporary name and renamed when complete.

A reader never sees a partial file under its final name, so a killed run leaves
only complete frames behind and a rerun can trust what exists.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np
import OpenEXR

from aquasim.errors import AquaSimError


def _temporary_name(path: Path) -> Path:
    # Same directory (so os.replace is atomic), same suffix (so encoders pick the right format).
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


def _commit(tmp: Path, path: Path) -> None:
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_png(path: Path, image: np.ndarray) -> None:
    """8-bit RGB (H,W,3, RGB order), 8-bit gray or 16-bit gray PNG.

    Encoded in memory and written by write_bytes: cv2.imwrite reports success
    for a file it could not finish on a full disk (it never checks fclose).
    """
    data = image[..., ::-1] if image.ndim == 3 else image  # OpenCV encodes BGR
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(data))
    if not ok:
        raise AquaSimError(f"{path}: could not encode a {image.dtype} {image.shape} image as PNG")
    write_bytes(path, encoded.tobytes())


def read_png(path: Path) -> np.ndarray:
    """The PNG as written by write_png: RGB for colour, unchanged bit depth for gray."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise AquaSimError(f"{path}: missing or not a readable PNG")
    return image[..., ::-1].copy() if image.ndim == 3 else image


def write_exr(path: Path, channels: dict[str, np.ndarray]) -> None:
    """A single-part float32 EXR with the named channels (all H x W), ZIP-compressed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary_name(path)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    data = {name: np.ascontiguousarray(array, dtype=np.float32) for name, array in channels.items()}
    try:
        with OpenEXR.File(header, data) as exr:
            exr.write(str(tmp))
    except Exception as exc:  # OpenEXR raises plain RuntimeError/OSError with no file name
        tmp.unlink(missing_ok=True)
        raise AquaSimError(f"{path}: could not write EXR ({exc})") from None
    _commit(tmp, path)


def read_exr(path: Path) -> dict[str, np.ndarray]:
    """Every channel of every part of an EXR, by full channel name, as float32."""
    return {name: pixels.astype(np.float32, copy=False) for name, pixels in read_exr_stored(path).items()}


def read_exr_stored(path: Path) -> dict[str, np.ndarray]:
    """Every channel of an EXR in the type it is stored in (float32, float16 or uint32), for checking files."""
    try:
        with OpenEXR.File(str(path), separate_channels=True) as exr:
            channels = {
                name: np.array(channel.pixels)
                for part in exr.parts
                for name, channel in part.channels.items()
            }
    except Exception as exc:
        raise AquaSimError(f"{path}: missing or not a readable EXR ({exc})") from None
    if not channels:  # OpenEXR reads a truncated file's header, warns, and returns no channels instead of failing
        raise AquaSimError(f"{path}: truncated or corrupt EXR (its pixel data cannot be read)")
    return channels


def write_json(path: Path, obj) -> None:
    write_text(path, json.dumps(obj, indent=1) + "\n")


def write_text(path: Path, text: str) -> None:
    write_bytes(path, text.encode())


def write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary_name(path)
    try:
        tmp.write_bytes(data)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise AquaSimError(f"{path}: could not write ({exc.strerror})") from None
    _commit(tmp, path)
