"""The sea floor's relief as an analytic height field, and the mesh and seagrass that render it.

A floor kind is a sum of sines (and ridged sines for rock) about the floor's mean depth: its height at any
point is known in closed form, so a test can ray-cast the same floor that Blender renders as a triangle grid.
Everything here is Blender-free; aquasim/render/blender/build.py turns the arrays into objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aquasim.errors import AquaSimError
from aquasim.scene.description import FLOOR_KINDS, Floor


@dataclass(frozen=True)
class Relief:
    """A kind's height field: ripple components (amplitude m, wavelength m), ridged components, a look."""

    waves: tuple[tuple[float, float], ...]  # sin components: (amplitude, wavelength)
    ridges: tuple[tuple[float, float], ...]  # 1 - |sin| components: sharp crests, round troughs
    colour: tuple[float, float, float]  # linear RGB of the light patches
    dark: float  # the dark patches' colour as a fraction of colour
    texture_scale: float  # patches per metre of the shading noise
    bump_m: float  # height of the shading's fine bump (below the mesh's resolution)


RELIEFS = {
    # Wave ripples 0.7 m apart and 7 cm high, a weaker crossing set, and a long swell of the bed.
    "sand": Relief(((0.035, 0.7), (0.012, 1.1), (0.10, 9.0)), (), (0.55, 0.47, 0.32), 0.55, 3.0, 0.01),
    # Boulders and ledges: crossing ridged components, together up to 0.9 m high; grey-brown, blotchy.
    "rock": Relief(
        ((0.15, 7.0), (0.08, 4.3)), ((0.20, 3.1), (0.15, 1.9), (0.08, 0.9)), (0.30, 0.28, 0.25), 0.35, 1.2, 0.03
    ),
    # Soft, almost level mud with shallow hollows; dark olive.
    "mud": Relief(((0.06, 5.0), (0.03, 2.1)), (), (0.18, 0.16, 0.10), 0.6, 0.8, 0.004),
    # Mud under a meadow of seagrass blades (seagrass_blades).
    "seagrass": Relief(((0.05, 4.0), (0.02, 1.7)), (), (0.22, 0.20, 0.12), 0.6, 1.0, 0.004),
}


def floor_of(kind: str, depth_m: float, seed: int) -> Floor:
    """The Floor of a kind (flat keeps the plain sand plane): its colour is the kind's, its seed the scene's."""
    if kind not in FLOOR_KINDS:
        raise AquaSimError(f"water.floor {kind!r}: allowed are {', '.join(FLOOR_KINDS)}")
    if kind == "flat":
        return Floor(depth_m=depth_m)
    return Floor(depth_m=depth_m, colour=RELIEFS[kind].colour, kind=kind, seed=seed)


def _directions(floor: Floor, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Per component a unit direction in the plane and a phase, fixed by the floor's seed."""
    rng = np.random.default_rng([floor.seed, FLOOR_KINDS.index(floor.kind)])
    main = float(rng.uniform(0.0, math.pi))
    angles = main + np.concatenate([[0.0], rng.uniform(0.6, 2.5, count - 1)]) if count else np.zeros(0)
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1), rng.uniform(0.0, 2 * math.pi, count)


@dataclass(frozen=True)
class Detail:
    """Where the relief has its short components: in full within inner_m (a square's half side) of centre,
    fading out by outer_m; beyond it only the components of LONG_WAVELENGTH_M and more remain."""

    centre: tuple[float, float]
    inner_m: float
    outer_m: float

    def weight(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        r = np.maximum(np.abs(x - self.centre[0]), np.abs(y - self.centre[1]))
        fade = np.clip((r - self.inner_m) / (self.outer_m - self.inner_m), 0.0, 1.0)
        return np.cos(0.5 * math.pi * fade) ** 2


#: Components this long or longer cover the whole floor; shorter ones only the cameras' surroundings.
LONG_WAVELENGTH_M = 4.0
#: The short components' reach beyond the farthest camera position, and the width of their fade.
DETAIL_REACH_M, DETAIL_FADE_M = 8.0, 3.0


def detail_region(camera_xy: np.ndarray) -> Detail:
    """The Detail about the cameras' positions (k, 2) over a sequence: DETAIL_REACH_M past the farthest."""
    low, high = np.min(camera_xy, axis=0), np.max(camera_xy, axis=0)
    inner = DETAIL_REACH_M + float(np.max(high - low)) / 2
    return Detail(tuple(float(c) for c in (low + high) / 2), inner, inner + DETAIL_FADE_M)


def floor_height(floor: Floor, x, y, detail: Detail) -> np.ndarray:
    """z of the floor's surface above x, y (world metres): -depth plus the kind's relief."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    z = np.full(np.broadcast(x, y).shape, -floor.depth_m)
    if floor.kind == "flat":
        return z
    relief = RELIEFS[floor.kind]
    components = [(a, w, False) for a, w in relief.waves] + [(a, w, True) for a, w in relief.ridges]
    directions, phases = _directions(floor, len(components))
    weight = detail.weight(x, y)
    for (amplitude, wavelength, ridged), (dx, dy), phase in zip(components, directions, phases):
        s = np.sin(2 * math.pi * (dx * x + dy * y) / wavelength + phase)
        term = amplitude * (1.0 - 2.0 * np.abs(s)) if ridged else amplitude * s
        z = z + (term if wavelength >= LONG_WAVELENGTH_M else weight * term)
    return z


def _grid_axis(low: float, high: float, fine_low: float, fine_high: float, fine: float, coarse: float):
    """Grid coordinates from low to high: `fine` apart between fine_low and fine_high, `coarse` apart outside."""
    fine_low, fine_high = max(low, fine_low), min(high, fine_high)
    pieces = [np.linspace(fine_low, fine_high, int(math.ceil((fine_high - fine_low) / fine)) + 1)]
    if fine_low > low:
        pieces.append(np.linspace(low, fine_low, int(math.ceil((fine_low - low) / coarse)) + 1))
    if fine_high < high:
        pieces.append(np.linspace(fine_high, high, int(math.ceil((high - fine_high) / coarse)) + 1))
    return np.unique(np.concatenate(pieces))


def floor_mesh(floor: Floor, size_m: float, detail: Detail) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), quads (F, 4)) of the floor over a square of side size_m centred on the origin: an
    tenth of the shortest wavelength apart where the detail is, an eighth of the shortest long one outside it."""
    half = size_m / 2 - 0.01
    if floor.kind == "flat":
        axes = [np.array([-half, half])] * 2
    else:
        relief = RELIEFS[floor.kind]
        wavelengths = [w for _, w in relief.waves + relief.ridges]
        fine = min(wavelengths) / 10.0
        coarse = min([w for w in wavelengths if w >= LONG_WAVELENGTH_M], default=8 * LONG_WAVELENGTH_M) / 8.0
        axes = [_grid_axis(-half, half, c - detail.outer_m, c + detail.outer_m, fine, coarse) for c in detail.centre]
    xx, yy = np.meshgrid(*axes)
    vertices = np.stack([xx, yy, floor_height(floor, xx, yy, detail)], axis=-1).reshape(-1, 3)
    rows, columns = xx.shape
    corner = (np.arange(rows - 1)[:, None] * columns + np.arange(columns - 1)[None, :]).ravel()
    quads = np.stack([corner, corner + 1, corner + columns + 1, corner + columns], axis=-1)
    return vertices, quads


#: Seagrass: blades per square metre in a meadow, the meadow's radius about the cameras, a blade's size.
SEAGRASS_DENSITY = 25.0
SEAGRASS_RADIUS_M = DETAIL_REACH_M
BLADE_LENGTH_M = (0.25, 0.6)
BLADE_WIDTH_M = 0.03


def seagrass_blades(floor: Floor, detail: Detail) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles) of the meadow's blades: thin, bent strips rooted on the floor's surface, in patches
    (a noise of the seed keeps half the area bare) within SEAGRASS_RADIUS_M of the detail's centre."""
    rng = np.random.default_rng([floor.seed, 101])
    count = int(SEAGRASS_DENSITY * math.pi * SEAGRASS_RADIUS_M**2)
    radius = SEAGRASS_RADIUS_M * np.sqrt(rng.uniform(0, 1, count))
    angle = rng.uniform(0, 2 * math.pi, count)
    roots = np.asarray(detail.centre) + np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1)
    patchy = np.sin(roots[:, 0] / 1.3 + 2 * np.sin(roots[:, 1] / 1.9)) + np.sin(roots[:, 1] / 1.1 + floor.seed)
    roots = roots[patchy > 0.0]
    n = len(roots)
    length = rng.uniform(*BLADE_LENGTH_M, n)
    heading = rng.uniform(0, 2 * math.pi, n)
    lean = rng.uniform(0.1, 0.6, n)  # the blade tip's lean from vertical, in radians, in the current
    side = np.stack([-np.sin(heading), np.cos(heading), np.zeros(n)], axis=-1) * BLADE_WIDTH_M / 2
    base = np.concatenate([roots, floor_height(floor, roots[:, 0], roots[:, 1], detail)[:, None] - 0.02], axis=-1)
    levels = np.array([0.0, 0.35, 0.7, 1.0])
    tilt = lean[:, None] * levels[None, :] ** 2  # bends more towards the tip
    along = np.stack([np.cos(heading)[:, None] * np.sin(tilt), np.sin(heading)[:, None] * np.sin(tilt), np.cos(tilt)])
    spine = base[:, None, :] + (length[:, None] * levels[None, :])[..., None] * np.moveaxis(along, 0, -1)
    taper = (1.0 - 0.8 * levels)[None, :, None]
    vertices = np.stack([spine - side[:, None] * taper, spine + side[:, None] * taper], axis=2).reshape(-1, 3)
    k = len(levels)
    first = (np.arange(n)[:, None] * 2 * k + 2 * np.arange(k - 1)[None, :]).ravel()
    triangles = np.concatenate(
        [np.stack([first, first + 1, first + 3], -1), np.stack([first, first + 3, first + 2], -1)]
    )
    return vertices, triangles
