"""Contact sheets of a dataset: colour frames, the virtual mask overlaid, labels colour-coded, key parameters."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from aquasim.contract.files import read_png, write_png
from aquasim.contract.layout import read_manifest

TILE_WIDTH = 240
MARGIN = 200


def _label_colours(labels: np.ndarray) -> np.ndarray:
    """A fixed colour per id (golden-ratio hues), black background, pale blue interface."""
    hue = (labels.astype(np.float64) * 0.618034 % 1.0 * 179).astype(np.uint8)
    hsv = np.stack([hue, np.full_like(hue, 200), np.full_like(hue, 230)], axis=-1)
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    rgb[labels == 0] = 0
    rgb[labels == 1] = (170, 210, 255)
    return rgb


def _overlay(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    tinted = rgb.astype(np.float64)
    virtual = mask == 255
    tinted[virtual] = 0.45 * tinted[virtual] + 0.55 * np.array([255.0, 40.0, 160.0])
    return tinted.astype(np.uint8)


def _tile(image: np.ndarray) -> np.ndarray:
    height = int(round(image.shape[0] * TILE_WIDTH / image.shape[1]))
    return cv2.resize(image, (TILE_WIDTH, height), interpolation=cv2.INTER_NEAREST)


def _margin_text(scene: dict, height: int) -> np.ndarray:
    drawn = scene.get("parameters", {}).get("drawn", {})
    water, waves, light, rig = (drawn.get(k, {}) for k in ("water", "waves", "light", "rig"))
    lines = [scene["scene"], f"seed {scene['seed']}", f"camera {rig.get('camera', '?')}"]
    if water.get("jerlov"):  # a Jerlov type replaces the free colour and turbidity
        lines += [f"Jerlov type {water['jerlov']}", f"floor {water.get('floor_depth_m', 0):.1f} m"]
    elif water:
        lines += [
            "water rgb " + " ".join(f"{c:.2f}" for c in water.get("colour", [])),
            f"turbidity {water.get('turbidity_per_m', 0):.3f}/m",
            f"floor {water.get('floor_depth_m', 0):.1f} m",
        ]
    if waves:
        lines += [f"waves {waves.get('height_m', 0):.2f} m", f"spectrum {waves.get('spectrum', '')}"]
    environment = scene.get("environment") or {}
    if environment.get("source", "sky") != "sky":
        lines.append(f"environment {Path(environment['source']).stem}")
    elif light:
        lines += [
            f"sun elevation {light.get('sun_elevation_deg', 0):.0f} deg",
            f"sun {light.get('sun_strength', 0):.1f} W/m2",
            f"clouds {environment.get('cloud_coverage', 0):.0%}",
        ]
    shore = drawn.get("shore", {})
    if shore.get("kind", "none") != "none":
        lines.append(f"shore {shore['kind']} at {shore.get('distance_m', 0):.0f} m")
    lines.append(f"{len(scene.get('objects', []))} objects")
    panel = np.full((height, MARGIN, 3), 255, np.uint8)
    for i, line in enumerate(lines):
        cv2.putText(panel, line, (8, 22 + 20 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (20, 20, 20), 1, cv2.LINE_AA)
    return panel


def contact_sheet(root: Path, sequence: dict, columns: int = 5) -> np.ndarray:
    """Rows: colour, colour with the virtual mask in magenta, labels; columns: frames spread over the sequence."""
    frames = sequence["frames"]
    picks = np.unique(np.linspace(0, len(frames) - 1, min(columns, len(frames))).round().astype(int))
    rows = [[], [], []]
    for index in picks:
        files = frames[index]["cam0"]
        rgb, mask, labels = (read_png(root / files[k]) for k in ("rgb", "mask", "labels"))
        rows[0].append(_tile(rgb))
        rows[1].append(_tile(_overlay(rgb, mask)))
        rows[2].append(_tile(_label_colours(labels)))
    grid = np.concatenate([np.concatenate(r, axis=1) for r in rows], axis=0)
    scene = json.loads((root / sequence["files"]["scene"]).read_text())
    return np.concatenate([_margin_text(scene, grid.shape[0]), grid], axis=1)


def _viewpoint_caption(scene: dict) -> str:
    """'above 2.3 m, 25 deg down, waves 0.04 m': what a randomised sequence drew, in one line."""
    drawn = scene.get("parameters", {}).get("drawn", {})
    rig, waves = drawn.get("rig", {}), drawn.get("waves", {})
    if rig.get("camera") == "above":
        where = f"above {rig.get('above_height_m', 0):.1f} m, {rig.get('above_pitch_deg', 0):.0f} deg down"
    else:
        hull = rig.get("mount") == "hull"  # the cameras' depth under a floating hull's waterline
        pitch = rig.get("hull_pitch_deg" if hull else "below_pitch_deg", 0)
        depth = f"hull {rig.get('hull_depth_m', 0):.2f} m" if hull else f"below {rig.get('below_depth_m', 0):.1f} m"
        where = f"{depth}, {abs(pitch):.0f} deg {'down' if pitch > 0 else 'up'}"
    return f"{where}, waves {waves.get('height_m', 0):.2f} m"


def overview_indices(count: int, limit: int) -> list[int]:
    """min(count, limit) indices from 0 to count - 1 at even steps (a step of count // limit would stop short of
    the last scenes when limit does not divide count)."""
    return sorted({int(i) for i in np.linspace(0, count - 1, min(count, limit)).round()})


def overview_sheet(root: Path, columns: int = 7, limit: int = 28) -> np.ndarray:
    """One tile per sequence (its middle frame, the virtual mask in magenta) captioned with its scene,
    viewpoint and wave height: the spread of a dataset at a glance. At most `limit` sequences, spread evenly
    over the manifest from its first to its last, so that every scene shows."""
    root = Path(root)
    sequences = read_manifest(root)["sequences"]
    tiles = []
    for index in overview_indices(len(sequences), limit):
        sequence = sequences[index]
        files = sequence["frames"][len(sequence["frames"]) // 2]["cam0"]
        tile = _tile(_overlay(read_png(root / files["rgb"]), read_png(root / files["mask"])))
        scene = json.loads((root / sequence["files"]["scene"]).read_text())
        caption = np.full((34, TILE_WIDTH, 3), 255, np.uint8)
        for i, line in enumerate((sequence["id"], _viewpoint_caption(scene))):
            cv2.putText(caption, line, (4, 13 + 15 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.36, (20, 20, 20), 1, cv2.LINE_AA)
        tiles.append(np.concatenate([tile, caption], axis=0))
    tiles += [np.full_like(tiles[0], 255)] * (-len(tiles) % columns)
    return np.concatenate([np.concatenate(tiles[i : i + columns], axis=1) for i in range(0, len(tiles), columns)])


def write_previews(root: Path, out: Path | None = None) -> list[Path]:
    """One contact sheet PNG per sequence, into out (default: ROOT/preview/)."""
    root = Path(root)
    out = Path(out) if out is not None else root / "preview"
    written = []
    for sequence in read_manifest(root)["sequences"]:
        path = out / (sequence["id"].replace("/", "__") + ".png")
        write_png(path, contact_sheet(root, sequence))
        written.append(path)
    return written
