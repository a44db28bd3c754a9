"""The sun caustic map against geometric optics: a sinusoidal surface focuses sunlight on the floor below its
crests as the thin-lens law of small slopes says, under an oblique sun as an independent dense 2-D ray trace does,
flat water gives 1 everywhere, and no light is made or lost."""

from __future__ import annotations

import numpy as np
import pytest

from aquasim.render.caustics import MAP_CELLS_PER_GRID_CELL, caustic_map

SIZE_M, CELLS = 20.0, 400  # 5 cm cells: the grid resolves the 1 m waves below to 1.6 % in slope
IOR, DEPTH_M = 1.333, 2.0


def _grid(z_of_xy) -> np.ndarray:
    coords = np.linspace(-SIZE_M / 2, SIZE_M / 2, CELLS + 1)
    x, y = np.meshgrid(coords, coords, indexing="xy")
    return np.stack([x, y, z_of_xy(x, y)], axis=-1)


def _map_coords() -> np.ndarray:
    return np.linspace(-SIZE_M / 2, SIZE_M / 2, CELLS * MAP_CELLS_PER_GRID_CELL + 1)


@pytest.mark.parametrize("focus", [0.3, -0.3])
def test_a_sinusoid_focuses_as_small_slope_optics_says(focus):
    """z = A sin(kx) under an overhead sun: a ray through x lands at x + d (1 - 1/n) z'(x), so the floor's
    irradiance is 1 / |1 + d (1 - 1/n) z''(x)|; focus = d (1 - 1/n) A k^2 sets the crests' strength.
    Measured at focus 0.3: correlation 0.989, crests 1.384 against 1.414, troughs 0.778 against 0.774 (the
    map's blur of 0.7 cells rounds the peaks)."""
    k = 2 * np.pi / 1.0  # slopes under 0.1 rad, where the small-slope law holds
    amplitude = focus / (DEPTH_M * (1 - 1 / IOR) * k**2)
    factor = caustic_map(_grid(lambda x, y: amplitude * np.sin(k * x)), np.array([0.0, 0.0, 1.0]), IOR, DEPTH_M, SIZE_M)
    x = _map_coords()
    truth = 1 / np.abs(1 - focus * np.sin(k * x))
    inner = slice(len(x) // 10, -len(x) // 10)
    measured = factor[len(x) // 2, inner]
    assert np.corrcoef(measured, truth[inner])[0, 1] > 0.98
    crest, trough = np.sin(k * x[inner]) > 0.95, np.sin(k * x[inner]) < -0.95
    for where in (crest, trough):
        assert abs(measured[where].mean() - truth[inner][where].mean()) < 0.04
    assert (measured[crest].mean() > 1.3) == (focus > 0)


def _traced_row(amplitude: float, k: float, to_sun: np.ndarray, rays: int = 2_000_000) -> np.ndarray:
    """An independent trace of z = A cos(kx) (invariant in y): dense rays, Snell's law in 2-D, each weighted by
    the flux its slice of surface intercepts, binned where the floor point's straight shadow ray meets still
    water, over still water's flux; on the map's x coordinates, blurred as the map is."""
    x = np.linspace(-SIZE_M / 2, SIZE_M / 2, rays)
    slope = -amplitude * k * np.sin(k * x)
    normal = np.stack([-slope, np.ones_like(x)]) / np.hypot(slope, 1.0)
    incident = -to_sun[[0, 2]]
    cos_in = -(incident @ normal)
    sin_out2 = (1 - cos_in**2) / IOR**2
    refracted = incident[:, None] / IOR + (cos_in / IOR - np.sqrt(1 - sin_out2)) * normal
    z = amplitude * np.cos(k * x)
    landed = x + (-DEPTH_M - z) / refracted[1] * refracted[0]
    at_surface = landed + DEPTH_M * to_sun[0] / to_sun[2]
    flux = -slope * to_sun[0] + to_sun[2]  # the surface's (-z', 1) per unit x, against the sun
    coords = _map_coords()
    step = coords[1] - coords[0]
    binned, _ = np.histogram(
        at_surface, bins=len(coords), range=(coords[0] - step / 2, coords[-1] + step / 2), weights=flux
    )
    factor = binned / (to_sun[2] * rays / len(coords) * (SIZE_M + step) / SIZE_M)
    kernel = np.exp(-0.5 * (np.arange(-3, 4) / 0.7) ** 2)
    return np.convolve(factor, kernel / kernel.sum(), mode="same")


def test_an_oblique_sun_gives_the_pattern_an_independent_trace_gives():
    """Sun 60 deg up in +x over z = A cos(kx): the map's row equals a dense 2-D ray trace written apart from it
    (Snell's law, flux per slice of surface, the shadow ray's shift), in shape and in where its peaks sit.
    Measured: correlation 0.9991, mean difference 0.007, peaks 0.4949 against 0.4952 m."""
    k = 2 * np.pi / 5.0
    amplitude = 0.2 / (DEPTH_M * (1 - 1 / IOR) * k**2)
    elevation = np.radians(60.0)
    to_sun = np.array([np.cos(elevation), 0.0, np.sin(elevation)])
    factor = caustic_map(_grid(lambda x, y: amplitude * np.cos(k * x)), to_sun, IOR, DEPTH_M, SIZE_M)
    x = _map_coords()
    inner = np.abs(x) < 7.5  # three wavelengths, away from the map's borders
    row, truth = factor[len(x) // 2, inner], _traced_row(amplitude, k, to_sun)[inner]
    assert np.corrcoef(row, truth)[0, 1] > 0.995
    assert np.abs(row - truth).mean() < 0.015

    def peak(values):  # where the pattern's fundamental puts its peaks
        return -np.angle(np.sum(values * np.exp(-1j * k * x[inner]))) / k

    assert abs(peak(row) - peak(truth)) < 0.01
    # The crest's light lands downsun of it and is stored upsun, where its shadow ray leaves the water: at the
    # thin-lens spot of the crest (0.35 m) but for the sun-facing slopes' larger share of the flux (0.15 m more).
    refracted = np.arcsin(np.cos(elevation) / IOR)
    assert abs(peak(row) - (-DEPTH_M * np.tan(refracted) + DEPTH_M / np.tan(elevation))) < 0.2


def test_flat_water_and_an_energy_balance():
    flat = caustic_map(_grid(lambda x, y: 0 * x), np.array([0.3, -0.2, 0.93]), IOR, DEPTH_M, SIZE_M)
    np.testing.assert_allclose(flat, 1.0, atol=1e-4)
    rng = np.random.default_rng(0)
    waves = [
        (rng.uniform(0.02, 0.05), rng.uniform(1.0, 4.0), rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi))
        for _ in range(6)
    ]
    surface = _grid(lambda x, y: sum(a * np.sin(k * (np.cos(t) * x + np.sin(t) * y) + p) for a, k, t, p in waves))
    wavy = caustic_map(surface, np.array([0.2, 0.1, 0.97]) / np.linalg.norm([0.2, 0.1, 0.97]), IOR, DEPTH_M, SIZE_M)
    inner = slice(len(wavy) // 5, -len(wavy) // 5)
    assert wavy[inner, inner].std() > 0.1  # a pattern
    assert abs(wavy[inner, inner].mean() - 1.0) < 0.01  # the waves move light around, they do not make it


@pytest.mark.parametrize(
    "points, to_sun, ior, depth",
    [
        (np.zeros((3, 4, 3)), [0, 0, 1], IOR, DEPTH_M),
        (np.zeros((5, 5, 3)), [0, 0, -1], IOR, DEPTH_M),
        (np.zeros((5, 5, 3)), [0, 0, 1], 0.9, DEPTH_M),
        (np.zeros((5, 5, 3)), [0, 0, 1], IOR, 0.0),
    ],
)
def test_bad_inputs_are_refused(points, to_sun, ior, depth):
    with pytest.raises(ValueError):
        caustic_map(points, np.array(to_sun, float), ior, depth, SIZE_M)
