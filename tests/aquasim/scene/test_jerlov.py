"""Jerlov water types in scene files: parsed, checked, drawn last, recorded, and absent scenes untouched."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from aquasim.scene import jerlov
from aquasim.scene.spec import SCENES_DIR, load_scene, sample_scene


def _scene(tmp_path, name: str, body: str):
    (tmp_path / f"{name}.toml").write_text(body)
    return load_scene(name, tmp_path)


def test_a_type_sets_the_papers_band_means_per_channel(tmp_path):
    """Solonenko & Mobley (2015) print, for IB, a = 0.2278, 0.296, 0.334 at 600, 625, 650 nm and
    b = 0.068, 0.0635 at 450, 475 nm; for 3C b = 1.15, 1.06 at 525, 550 nm (Table 7)."""
    desc = sample_scene(_scene(tmp_path, "clear", '[water]\njerlov = "IB"\n'), 0, 1, 32, 18)
    absorption, scattering = desc.water.volume_coefficients()
    assert desc.water.jerlov_type == "IB"
    assert absorption[0] == pytest.approx((0.2278 + 0.296 + 0.334) / 3)
    assert scattering[2] == pytest.approx((0.068 + 0.0635) / 2)
    assert jerlov.coefficients_rgb("3C")[1][1] == pytest.approx((1.15 + 1.06) / 2)


def test_clear_ocean_absorbs_red_most_and_turbid_coast_blue():
    """Jerlov's classes as their definition has them: oceanic water absorbs least in the blue and most in the
    red, the most turbid coastal water least in the green and most in the blue (dissolved matter), and within
    each series a type absorbs and scatters at least as much as the one before it (to the table's printed
    precision: the oceanic types' green absorption differs only in its fourth decimal)."""
    for t in jerlov.OCEANIC_TYPES:
        absorption = jerlov.coefficients_rgb(t)[0]
        assert np.argmax(absorption) == 0 and np.argmin(absorption) == 2, t
    absorption = jerlov.coefficients_rgb("9C")[0]
    assert np.argmax(absorption) == 2 and np.argmin(absorption) == 1
    for series in (jerlov.OCEANIC_TYPES, jerlov.COASTAL_TYPES):
        for clearer, murkier in itertools.pairwise(series):
            for quantity in (0, 1):
                assert np.all(
                    np.array(jerlov.coefficients_rgb(murkier)[quantity])
                    >= np.array(jerlov.coefficients_rgb(clearer)[quantity]) - 1e-4
                ), (clearer, murkier)


def test_5c_red_lies_between_its_neighbours():
    """5C's red band is the one filled in (the paper's rows are a misprint): it must fall between 3C's and 7C's."""
    for quantity in (0, 1):
        low, mid, high = (jerlov.coefficients_rgb(t)[quantity][0] for t in ("3C", "5C", "7C"))
        assert low < mid < high


def test_a_list_draws_one_type_per_sequence_and_scene_json_records_it(tmp_path):
    spec = _scene(tmp_path, "mixed", '[water]\njerlov = ["I", "III", "3C"]\n')
    drawn = set()
    for seed in range(30):
        desc = sample_scene(spec, seed, 1, 32, 18)
        summary = json.loads(json.dumps(desc.summary()))
        water_type = summary["water"]["jerlov_type"]
        drawn.add(water_type)
        assert summary["parameters"]["drawn"]["water"]["jerlov"] == water_type
        absorption, scattering = jerlov.coefficients_rgb(water_type)
        assert summary["water"]["absorption_rgb_per_m"] == pytest.approx(absorption)
        assert summary["water"]["scattering_rgb_per_m"] == pytest.approx(scattering)
        assert not {"colour", "absorption_per_m", "turbidity_per_m"} & set(summary["parameters"]["drawn"]["water"])
    assert drawn == {"I", "III", "3C"}


def test_a_type_changes_nothing_else_that_a_scene_draws(tmp_path):
    """harbor with a Jerlov type draws every other value exactly as harbor does (the type is drawn last)."""
    (tmp_path / "harbor.toml").write_text((SCENES_DIR / "harbor.toml").read_text())
    (tmp_path / "typed.toml").write_text('extends = "harbor"\n[water]\njerlov = ["1C", "9C"]\n')
    for seed in range(6):
        plain = sample_scene(load_scene("harbor", tmp_path), seed, 3, 32, 18)
        typed = sample_scene(load_scene("typed", tmp_path), seed, 3, 32, 18)
        assert plain.water.jerlov_type is None and typed.water.jerlov_type in ("1C", "9C")
        plain_drawn, typed_drawn = plain.parameters["drawn"], typed.parameters["drawn"]
        assert {k: v for k, v in plain_drawn.items() if k != "water"} == {
            k: v for k, v in typed_drawn.items() if k != "water"
        }
        free = ("colour", "absorption_per_m", "turbidity_per_m")
        assert {k: v for k, v in plain_drawn["water"].items() if k not in free} == {
            k: v for k, v in typed_drawn["water"].items() if k != "jerlov"
        }
        np.testing.assert_array_equal(plain.cam_poses, typed.cam_poses)
        assert [o.summary() for o in plain.objects] == [o.summary() for o in typed.objects]
        assert plain.water.waves == typed.water.waves and plain.light == typed.light


def test_a_scene_without_a_type_keeps_its_free_water(tmp_path):
    """No jerlov key: nothing drawn for it, and the volume gets absorption x (1 - colour), turbidity x colour."""
    desc = sample_scene(load_scene("harbor"), 4, 1, 32, 18)
    water = desc.water
    assert water.jerlov_type is None and "jerlov" not in desc.parameters["drawn"]["water"]
    absorption, scattering = water.volume_coefficients()
    for channel in range(3):
        assert absorption[channel] == pytest.approx(water.absorption_per_m * (1 - water.colour[channel]))
        assert scattering[channel] == pytest.approx(water.turbidity_per_m * water.colour[channel])


def test_a_child_scenes_type_replaces_its_parents_free_water_and_back(tmp_path):
    """A child's type wins over the parent's free water (drawn, unused), and a child's free water drops the
    parent's type."""
    (tmp_path / "base.toml").write_text("[water]\ncolour = [0.1, 0.2, 0.3]\nabsorption_per_m = 0.2\n")
    (tmp_path / "typed.toml").write_text('extends = "base"\n[water]\njerlov = "7C"\n')
    (tmp_path / "free.toml").write_text('extends = "typed"\n[water]\ncolour = [0.5, 0.5, 0.5]\n')
    typed, free = load_scene("typed", tmp_path), load_scene("free", tmp_path)
    assert free.sections["water"] == {"colour": [0.5, 0.5, 0.5], "absorption_per_m": 0.2}
    assert sample_scene(typed, 0, 1, 32, 18).water.jerlov_type == "7C"
    assert sample_scene(free, 0, 1, 32, 18).water.jerlov_type is None


@pytest.mark.parametrize(
    "scene, types", [("open_sea_jerlov", jerlov.OCEANIC_TYPES), ("harbor_jerlov", jerlov.COASTAL_TYPES)]
)
def test_the_shipped_jerlov_scenes_draw_their_class(scene, types):
    drawn = {sample_scene(load_scene(scene), seed, 1, 32, 18).water.jerlov_type for seed in range(40)}
    assert drawn == set(types)
