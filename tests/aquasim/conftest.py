"""Fixtures that render hand-built scenes through the real pipeline."""

from __future__ import annotations

import pytest

from aquasim.render import render_sequence
from aquasim.scene import SceneDescription
from aquasim.settings import RenderSettings
from tests.aquasim.helpers import FAST


@pytest.fixture
def render_scene(tmp_path):
    """Render a SceneDescription through the real pipeline and return (entry, root)."""

    def render(desc: SceneDescription, settings: RenderSettings = FAST, virtual_labels: bool = False):
        entry = render_sequence(desc, settings, tmp_path, f"{desc.name}/seq_0000", "test",
                                virtual_labels=virtual_labels)
        return entry, tmp_path

    return render
