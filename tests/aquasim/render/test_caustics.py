"""The sun caustic map against geometric optics: a sinusoidal surface focuses sunlight on the floor below its
crests as the thin-lens law of small slopes says, flat water gives 1 everywhere, and no light is made or lost."""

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
    Measured at focus 0.3: correlation 0.989, crests 1.383 against 1.414, troughs 0.780 against 0.774 (the
    map's blur of 0.7 cells rounds the peaks)."""
    k = 2 * np.pi / 1.0  # slopes under 0.1 rad, where the small-slope law holds
    amplitude = focus / (DEPTH_M * (1 - 1 / IOR) * k**2)
    factor = caustic_map(_grid(lambda x, y: amplitude * np.sin(k * x)), np.array([0.0, 0.0, 1.0]), IOR, DEPTH_M,
                         SIZE_M)
    x = _map_coords()
    truth = 1 / np.abs(1 - focus * np.sin(k * x))
    inner = slice(len(x) // 10, -len(x) // 10)
    measured = factor[len(x) // 2, inner]
    assert np.corrcoef(measured, truth[inner])[0, 1] > 0.98
    crest, trough = np.sin(k * x[inner]) > 0.95, np.sin(k * x[inner]) < -0.95
    for where in (crest, trough):
        assert abs(measured[where].mean() - truth[inner][where].mean()) < 0.04
    assert (measured[crest].mean() > 1.3) == (focus > 0)


def test_an_oblique_sun_shifts_the_pattern_to_where_the_shadow_ray_meets_the_water():
    """Sun 60 deg up in +x: a crest's focus lands d tan(refracted angle) downsun of it, and the map stores it a
    further d / tan(60 deg) towards the sun, where the floor point's straight shadow ray leaves the water."""
    k = 2 * np.pi / 5.0
    amplitude = 0.2 / (DEPTH_M * (1 - 1 / IOR) * k**2)
    elevation = np.radians(60.0)
    to_sun = np.array([np.cos(elevation), 0.0, np.sin(elevation)])
    factor = caustic_map(_grid(lambda x, y: amplitude * np.cos(k * x)), to_sun, IOR, DEPTH_M, SIZE_M)
    refracted = np.arcsin(np.cos(elevation) / IOR)  # from the vertical
    shift = -DEPTH_M * np.tan(refracted) + DEPTH_M / np.tan(elevation)
    x = _map_coords()
    row = factor[len(x) // 2]
    near_zero = np.abs(x) < 1.0
    peak = x[near_zero][np.argmax(row[near_zero])]
    # The crest at x = 0 focuses a little ahead of its thin-lens spot on a slope; a few cells of tolerance.
    assert abs(peak - shift) < 0.15


def test_flat_water_and_an_energy_balance():
    flat = caustic_map(_grid(lambda x, y: 0 * x), np.array([0.3, -0.2, 0.93]), IOR, DEPTH_M, SIZE_M)
    np.testing.assert_allclose(flat, 1.0, atol=1e-4)
    rng = np.random.default_rng(0)
    waves = [(rng.uniform(0.02, 0.05), rng.uniform(1.0, 4.0), rng.uniform(0, 2 * np.pi), rng.uniform(0, 2 * np.pi))
             for _ in range(6)]
    surface = _grid(lambda x, y: sum(a * np.sin(k * (np.cos(t) * x + np.sin(t) * y) + p) for a, k, t, p in waves))
    wavy = caustic_map(surface, np.array([0.2, 0.1, 0.97]) / np.linalg.norm([0.2, 0.1, 0.97]), IOR, DEPTH_M, SIZE_M)
    inner = slice(len(wavy) // 5, -len(wavy) // 5)
    assert wavy[inner, inner].std() > 0.1  # a pattern
    assert abs(wavy[inner, inner].mean() - 1.0) < 0.01  # the waves move light around, they do not make it


@pytest.mark.parametrize("points, to_sun, ior, depth", [
    (np.zeros((3, 4, 3)), [0, 0, 1], IOR, DEPTH_M),
    (np.zeros((5, 5, 3)), [0, 0, -1], IOR, DEPTH_M),
    (np.zeros((5, 5, 3)), [0, 0, 1], 0.9, DEPTH_M),
    (np.zeros((5, 5, 3)), [0, 0, 1], IOR, 0.0),
])
def test_bad_inputs_are_refused(points, to_sun, ior, depth):
    with pytest.raises(ValueError):
        caustic_map(points, np.array(to_sun, float), ior, depth, SIZE_M)
