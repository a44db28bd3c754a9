"""Fixtures that render hand-built scenes through the real pipeline."""

from __future__ import annotations

import pytest

from aquasim.render.jobs import render_sequence
from aquasim.render.settings import RenderSettings
from aquasim.scene.description import SceneDescription
from tests.aquasim.dataset_helpers import aquasim, write_tiny_config
from tests.aquasim.helpers import FAST


@pytest.fixture
def render_scene(tmp_path):
    """Render a SceneDescription through the real pipeline and return (entry, root)."""

    def render(desc: SceneDescription, settings: RenderSettings = FAST, virtual_labels: bool = False):
        entry = render_sequence(
            desc, settings, tmp_path, f"{desc.name}/seq_0000", "test", virtual_labels=virtual_labels
        )
        return entry, tmp_path

    return render


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """(config path, root, build result) of one serial `aquasim dataset build` of the tiny config, shared read-only."""
    config = write_tiny_config(tmp_path_factory.mktemp("configs"))
    root = tmp_path_factory.mktemp("tiny_dataset") / "out"
    return config, root, aquasim("dataset", "build", "--config", config, "--out", root)
