"""The water mesh chosen on the command line and in dataset configs reaches the render, and bad values are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aquasim.contract.files import read_exr
from aquasim.dataset.config import CONFIGS_DIR, config_from_dict, load_dataset_config
from aquasim.errors import AquaSimError
from tests.aquasim.dataset_helpers import aquasim, aquasim_here, one_line_error

BASE = {"scenes": ["harbor"], "sequences_per_scene": 1, "frames_per_sequence": 2}
SMALL = ["--scene", "harbor", "--n", "1", "--preset", "tiny", "--resolution", "48x27", "--samples", "1", "--seed", "3"]


def test_config_key_sets_the_water_mesh_and_is_recorded_only_when_it_differs_from_the_preset():
    grid = config_from_dict(BASE | {"render": {"preset": "tiny", "water_mesh": "grid"}}, "test")
    assert grid.settings.water_mesh == "grid"
    assert grid.record()["render"]["water_mesh"] == "grid"
    default = config_from_dict(BASE | {"render": {"preset": "tiny"}}, "test")
    explicit = config_from_dict(BASE | {"render": {"preset": "tiny", "water_mesh": "adaptive"}}, "test")
    assert default.settings.water_mesh == explicit.settings.water_mesh == "adaptive"
    # The same output bytes, the same record: outputs made before the key existed still resume.
    assert "water_mesh" not in default.record()["render"] and default.record() == explicit.record()
    assert load_dataset_config(CONFIGS_DIR / "default.toml").settings.water_mesh == "adaptive"


def test_bad_config_value_names_the_key_and_the_allowed_values():
    with pytest.raises(AquaSimError) as raised:
        config_from_dict(BASE | {"render": {"water_mesh": "voxels"}}, "my.toml")
    message = str(raised.value)
    assert "\n" not in message
    for needle in ("my.toml", "render.water_mesh", "voxels", "adaptive", "grid"):
        assert needle in message, message


@pytest.mark.render
def test_render_flag_selects_the_surface_that_is_rendered(tmp_path):
    depth = {}
    for mesh in ("adaptive", "grid"):
        out = tmp_path / mesh
        aquasim("render", *SMALL, "--water-mesh", mesh, "--out", out)
        assert json.loads((out / "job.json").read_text())["settings"]["water_mesh"] == mesh
        (path,) = sorted(out.rglob("depth/*cam0*.exr")) or sorted(out.rglob("*cam0*/depth/*.exr"))
        depth[mesh] = read_exr(path)["Z"]
    # At 48 pixels across the adaptive cells span several grid steps far off: the water's depth differs there.
    assert not np.array_equal(depth["adaptive"], depth["grid"])
    one_line_error(aquasim_here("render", *SMALL, "--water-mesh", "voxels", "--out", tmp_path / "bad"), "--water-mesh")
    assert not (tmp_path / "bad").exists()
