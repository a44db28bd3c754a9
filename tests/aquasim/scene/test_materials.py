"""Per-sequence materials: brightness, roughness and a pattern that fits the thing, drawn from the scene file."""

from __future__ import annotations

import numpy as np

from aquasim.scene.description import PATTERNS, Material
from aquasim.scene.objects import default_pattern, vary_material
from aquasim.scene.spec import load_scene, sample_scene


def test_each_material_gets_the_pattern_that_looks_like_it():
    names = {
        "wood": "grain",
        "wet_wood": "grain",
        "steel": "rust",
        "anchor_chain": "rust",
        "hull_white": "wear",
        "stripe": "wear",
        "buoy_red": "noise",
        "dark_glass": "noise",
    }
    for name, pattern in names.items():
        assert default_pattern(Material(name, (0.5, 0.5, 0.5))) == pattern
    assert set(names.values()) < set(PATTERNS)


def test_variation_stays_inside_the_scene_files_ranges_and_absent_keys_change_nothing():
    base = Material("hull", (0.8, 0.4, 0.2), roughness=0.3)
    ranges = {
        "value_jitter": [0.5, 1.0],
        "roughness_jitter": [0.1, 0.2],
        "pattern_strength": [0.2, 0.4],
        "pattern_scale_m": 0.3,
    }
    rng = np.random.default_rng(0)
    for _ in range(50):
        m = vary_material(base, rng, ranges)
        scale = m.base_color[0] / 0.8
        assert 0.5 - 1e-3 <= scale <= 1.0 + 1e-3
        np.testing.assert_allclose(np.array(m.base_color) / scale, base.base_color, atol=2e-3)  # hue kept
        assert 0.4 - 1e-9 <= m.roughness <= 0.5 + 1e-9 and 0.2 <= m.pattern_strength <= 0.4
        assert (m.pattern, m.pattern_scale_m) == ("wear", 0.3)
    plain = vary_material(base, rng, {})
    assert (plain.base_color, plain.roughness, plain.pattern_strength) == (base.base_color, base.roughness, 0.0)


def test_two_sequences_of_a_scene_never_show_identical_objects():
    def looks(seed):
        desc = sample_scene(load_scene("harbor"), seed, 2, 32, 18)
        return {o.category: o.materials for o in desc.objects if o.category == "dock"}

    docks = [looks(seed).get("dock") for seed in range(6)]
    docks = [d for d in docks if d is not None]
    assert len(docks) >= 3
    assert len({d for d in docks}) == len(docks)  # every sequence's dock is its own
    low, high = load_scene("harbor").sections["materials"]["pattern_strength"]  # the file's range, read back
    strengths = [m.pattern_strength for d in docks for m in d]
    assert all(low <= s <= high for s in strengths) and len(set(strengths)) > 1
