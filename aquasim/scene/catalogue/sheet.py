"""A contact sheet of the object catalogue: every category drawn flat-shaded with OpenCV, for people to check.

Orthographic three-quarter view from the port bow, slightly above (from
higher up for what lies on the bottom); faces below the waterline (z < 0) are
tinted blue so draft and freeboard show.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from aquasim.errors import AquaSimError
from aquasim.scene.objects import ASSETS_DIR, Mesh, load_index, load_mesh

BACKGROUND = (246, 243, 238)  # BGR
WATER_BGR = np.array([150.0, 110.0, 40.0])
LIGHT = np.array([0.45, 0.35, 0.82]) / np.linalg.norm([0.45, 0.35, 0.82])


def _view(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Rows: screen right, screen up, towards the viewer (world z stays up on screen)."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    towards = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.cross([0.0, 0.0, 1.0], towards)
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(towards, right), towards])


def _rasterise(
    image: np.ndarray,
    pixels: np.ndarray,
    depth: np.ndarray,
    height_m: np.ndarray,
    faces: np.ndarray,
    colours: np.ndarray,
) -> None:
    """Fill triangles into image with a depth buffer (larger depth = nearer), tinted where below z = 0."""
    rows, width = image.shape[:2]
    nearest = np.full((rows, width), -np.inf)
    for (a, b, c), colour in zip(faces, colours):
        (x0, y0), (x1, y1), (x2, y2) = pixels[a], pixels[b], pixels[c]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        left, right = max(int(min(x0, x1, x2)), 0), min(int(max(x0, x1, x2)) + 1, width)
        top, bottom = max(int(min(y0, y1, y2)), 0), min(int(max(y0, y1, y2)) + 1, rows)
        if abs(area) < 1e-9 or left >= right or top >= bottom:
            continue
        xs, ys = np.meshgrid(np.arange(left, right) + 0.5, np.arange(top, bottom) + 0.5)
        w1 = ((xs - x0) * (y2 - y0) - (x2 - x0) * (ys - y0)) / area
        w2 = ((x1 - x0) * (ys - y0) - (xs - x0) * (y1 - y0)) / area
        w0 = 1.0 - w1 - w2
        z = w0 * depth[a] + w1 * depth[b] + w2 * depth[c]
        window = nearest[top:bottom, left:right]
        visible = (w0 >= 0) & (w1 >= 0) & (w2 >= 0) & (z > window)
        window[visible] = z[visible]
        wet = (w0 * height_m[a] + w1 * height_m[b] + w2 * height_m[c]) < 0.0
        image[top:bottom, left:right][visible] = colour
        image[top:bottom, left:right][visible & wet] = 0.55 * colour + 0.45 * WATER_BGR


def draw_mesh(
    mesh: Mesh, size: int, azimuth_deg: float = 35.0, elevation_deg: float = 22.0, supersample: int = 2
) -> np.ndarray:
    """A size x size BGR image of the mesh, scaled to fit, depth-buffered, Lambert-shaded, back faces culled."""
    full = size * supersample
    image = np.full((full, full, 3), BACKGROUND, np.uint8)
    view = _view(azimuth_deg, elevation_deg)
    camera = mesh.vertices @ view.T
    low, high = camera.min(axis=0), camera.max(axis=0)
    scale = 0.76 * full / max(high[0] - low[0], high[1] - low[1])
    centre = (low + high) / 2
    pixels = np.column_stack(
        [(camera[:, 0] - centre[0]) * scale + full / 2, 0.51 * full - (camera[:, 1] - centre[1]) * scale]
    )  # room for the labels
    triangles = mesh.vertices[mesh.faces]
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    facing = normals @ view[2] > 0
    shade = 0.35 + 0.65 * np.clip(normals @ LIGHT, 0, None)
    base = np.array([m.base_color for m in mesh.materials])[mesh.face_materials]
    colour = 255.0 * np.clip(base, 0, 1) ** (1 / 2.2) * shade[:, None]  # linear -> roughly sRGB for display
    colour = colour[:, ::-1]  # RGB -> BGR
    _rasterise(image, pixels, camera[:, 2], mesh.vertices[:, 2], mesh.faces[facing], colour[facing])
    return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)


def contact_sheet(directory: Path = ASSETS_DIR, cell: int = 150, columns: int = 8) -> np.ndarray:
    """Every category of the catalogue in directory, one labelled cell each, in index order."""
    entries = list(load_index(directory).values())
    rows = -(-len(entries) // columns)
    sheet = np.full((rows * cell, columns * cell, 3), BACKGROUND, np.uint8)
    for k, entry in enumerate(entries):
        elevation = 50.0 if entry.medium == "floor" else 22.0  # what lies on the bottom is seen from above
        tile = draw_mesh(load_mesh(entry.file), cell, elevation_deg=elevation)
        size = " x ".join(f"{v:.1f}" for v in entry.size_m) + " m"
        for text, y, font_scale in ((entry.category, 13, 0.42), (size, cell - 6, 0.36)):
            cv2.putText(tile, text, (4, y), cv2.FONT_HERSHEY_SIMPLEX, font_scale, (40, 40, 40), 1, cv2.LINE_AA)
        row, column = divmod(k, columns)
        sheet[row * cell : (row + 1) * cell, column * cell : (column + 1) * cell] = tile
    return sheet


def write_contact_sheet(directory: Path, out: Path) -> None:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), contact_sheet(directory), [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise AquaSimError(f"{out}: could not write the image (is the suffix one OpenCV knows, e.g. .png?)")
