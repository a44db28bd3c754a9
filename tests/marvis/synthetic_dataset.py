"""Tiny datasets in the AquaSim contract layout, written with numpy, OpenCV and OpenEXR (no renderer).

A textured 'shore' in the upper part of each frame pans right by 1 px a frame (smooth, real
motion); the lower part is 'water' whose texture is redrawn every frame (chaotic, virtual).
cam1 sees the shore shifted 4 px left (a rectified pair with 4 px disparity).
"""

import json
from pathlib import Path

import cv2
import numpy as np
import OpenEXR

WATER_ROW_FRACTION = 0.5
DISPARITY_PX = 4


def write_exr(path: Path, channels: dict[str, np.ndarray]) -> None:
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {name: np.ascontiguousarray(v, dtype=np.float32) for name, v in channels.items()}) as exr:
        exr.write(str(path))


def write_sequence(
    root: Path, sequence_id: str, split: str, n_frames: int, width: int, height: int, seed: int, camera: str = "above"
) -> dict:
    rng = np.random.default_rng(seed)
    shore = cv2.GaussianBlur(
        (rng.random((height, width + n_frames + 2 * DISPARITY_PX)) * 255).astype(np.uint8), (0, 0), 1.5
    )
    water_row = int(height * WATER_ROW_FRACTION)
    fx = float(width)
    K = [[fx, 0.0, (width - 1) / 2], [0.0, fx, (height - 1) / 2], [0.0, 0.0, 1.0]]
    baseline = 0.12
    T = [[1.0, 0, 0, -baseline], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
    sequence_dir = root / sequence_id
    frames = []
    for index in range(n_frames):
        entry = {"index": index, "timestamp_ns": index * 33_333_333}
        water = cv2.GaussianBlur((rng.random((height - water_row, width)) * 255).astype(np.uint8), (0, 0), 1.0)
        for camera_name, offset in (("cam0", DISPARITY_PX), ("cam1", 2 * DISPARITY_PX)):
            image = shore[:, index + offset : index + offset + width].copy()
            image[water_row:] = water if camera_name == "cam0" else np.roll(water, 3, axis=0)
            mask = np.zeros((height, width), np.uint8)
            mask[water_row:] = 255
            labels = np.where(mask > 0, 1, 0).astype(np.uint16)
            flow_u = np.full((height, width), -1.0, np.float32)
            flow_v = np.zeros((height, width), np.float32)
            flow_v[water_row:] = rng.normal(0, 2, (height - water_row, width))
            names = {
                layer: f"{sequence_id}/{camera_name}/{layer}/{index:06d}.{ext}"
                for layer, ext in (
                    ("rgb", "png"),
                    ("mask", "png"),
                    ("labels", "png"),
                    ("depth", "exr"),
                    ("flow", "exr"),
                )
            }
            for name in names.values():
                (root / name).parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / names["rgb"]), cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
            cv2.imwrite(str(root / names["mask"]), mask)
            cv2.imwrite(str(root / names["labels"]), labels)
            write_exr(root / names["depth"], {"Z": np.full((height, width), 10.0)})
            write_exr(root / names["flow"], {"u": flow_u, "v": flow_v})
            entry[camera_name] = names
        frames.append(entry)
    sequence_dir.mkdir(parents=True, exist_ok=True)
    drawn = {
        "rig": {"camera": camera, f"{camera}_pitch_deg": seed % 40 - 20.0},
        "waves": {"height_m": 0.01 * (seed + 1)},
        "water": {"jerlov": "IB"} if seed % 3 == 0 else {"colour": [0.1, 0.3, 0.3]},
        "environment": {"source": ("sky", "maps/forest.exr")[seed % 2]},
    }
    if camera == "below":  # every other one under a hull, as aquasim's rig.mount = "hull" writes it
        if seed % 4 == 1:
            pitch = drawn["rig"].pop("below_pitch_deg")
            drawn["rig"] |= {"mount": "hull", "hull_depth_m": 0.3, "hull_pitch_deg": pitch}
        else:
            drawn["rig"]["below_depth_m"] = 1.5
    (sequence_dir / "scene.json").write_text(json.dumps({"parameters": {"drawn": drawn}}))
    return {
        "id": sequence_id,
        "scene": sequence_id.split("/")[0],
        "split": split,
        "seed": seed,
        "fps": 30,
        "resolution": [width, height],
        "calibration": {"K0": K, "K1": K, "T_cam1_cam0": T, "baseline_m": baseline},
        "files": {"scene": f"{sequence_id}/scene.json"},
        "frames": frames,
    }


def write_dataset(
    root: Path,
    splits=("train", "train", "val", "test"),
    n_frames: int = 4,
    width: int = 64,
    height: int = 36,
    version: int = 1,
    scenes: tuple[str, ...] | None = None,
) -> Path:
    """One sequence per entry of `splits` (of scene `scenes[k]`, default "synthetic"); sequence k is
    seed k, cameras alternate above and below."""
    root.mkdir(parents=True, exist_ok=True)
    sequences = [
        write_sequence(
            root,
            f"{scenes[k] if scenes else 'synthetic'}/seq_{k:04d}",
            split,
            n_frames,
            width,
            height,
            seed=k,
            camera="above" if k % 2 == 0 else "below",
        )
        for k, split in enumerate(splits)
    ]
    manifest = {
        "format": "aquasim.dataset",
        "version": version,
        "generator": {"aquasim": "test"},
        "classes": {"0": "real", "1": "virtual"},
        "sequences": sequences,
    }
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root
