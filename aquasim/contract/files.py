"""Reading and writing the dataset's files, each written under a temporary name and renamed when complete.

A reader never sees a partial file under its final name, so a killed run leaves
only complete frames behind and a rerun can trust what exists.
"""

from __future__ import annotations

import contextlib
import json
import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import OpenEXR

from aquasim.errors import AquaSimError


def _new_temporary(path: Path) -> Path:
    """Create a new, empty, hidden file beside path: O_EXCL makes it this writer's alone, and mode 0o666 lets
    the umask decide permissions as for any other file (mkstemp's 0o600 would hide datasets from other users)."""
    while True:
        temporary = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}")
        try:
            os.close(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return temporary
        except FileExistsError:
            continue


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A unique temporary path beside `path` to write to; fsynced and renamed over `path` on a clean exit.

    Same directory, so os.replace is atomic; same suffix, so encoders pick the format by name; a unique
    name, so two writers of one file never share a temporary; removed on any failure.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = _new_temporary(path)
    try:
        yield temporary
        with open(temporary, "rb") as written:
            os.fsync(written.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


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
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    data = {name: np.ascontiguousarray(array, dtype=np.float32) for name, array in channels.items()}
    shapes = {name: array.shape for name, array in data.items()}  # OpenEXR.File turns data's arrays into Channels
    try:
        with atomic_path(path) as tmp:
            with OpenEXR.File(header, data) as exr:
                exr.write(str(tmp))
            if not _reads_back(tmp, shapes):  # OpenEXR reports no error for a file a full disk cut short
                raise OSError("the written file reads back incomplete; is the disk full?")
    except Exception as exc:  # OpenEXR raises plain RuntimeError/OSError with no file name
        raise AquaSimError(f"{path}: could not write EXR ({exc})") from None


def _reads_back(path: Path, shapes: dict[str, tuple[int, ...]]) -> bool:
    try:
        written = read_exr_stored(path)
    except AquaSimError:
        return False
    return {name: array.shape for name, array in written.items()} == shapes


def read_exr(path: Path) -> dict[str, np.ndarray]:
    """Every channel of every part of an EXR, by full channel name, as float32."""
    return {name: pixels.astype(np.float32, copy=False) for name, pixels in read_exr_stored(path).items()}


def read_exr_stored(path: Path) -> dict[str, np.ndarray]:
    """Every channel of an EXR in the type it is stored in (float32, float16 or uint32), for checking files."""
    try:
        with OpenEXR.File(str(path), separate_channels=True) as exr:
            channels = {name: np.array(channel.pixels) for part in exr.parts for name, channel in part.channels.items()}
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
    try:
        with atomic_path(path) as tmp:
            tmp.write_bytes(data)
    except OSError as exc:
        raise AquaSimError(f"{path}: could not write ({exc.strerror})") from None
