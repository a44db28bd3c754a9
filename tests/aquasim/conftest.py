"""Fixtures that render hand-built scenes through the real pipeline."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from aquasim.render.jobs import render_sequence
from aquasim.render.settings import RenderSettings
from aquasim.scene.description import SceneDescription
from tests.aquasim.dataset_helpers import HARBOR, aquasim, write_tiny_config
from tests.aquasim.helpers import FAST


def _renderer(root: Path):
    def render(
        desc: SceneDescription,
        settings: RenderSettings = FAST,
        virtual_labels: bool = False,
        frames: range | None = None,
    ):
        seq_id = f"{desc.name}/seq_0000"
        entry = render_sequence(desc, settings, root, seq_id, "test", frames=frames, virtual_labels=virtual_labels)
        return entry, root

    return render


@pytest.fixture
def render_scene(tmp_path):
    """Render a SceneDescription (or the frames asked for) through the real pipeline and return (entry, root)."""
    return _renderer(tmp_path)


@pytest.fixture(scope="module")
def render_shared(tmp_path_factory):
    """render_scene into one folder per module, for renders that several of its tests read (names must differ)."""
    return _renderer(tmp_path_factory.mktemp("shared_renders"))


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """(config path, root, build result) of one serial `aquasim dataset build` of the tiny config, shared read-only."""
    config = write_tiny_config(tmp_path_factory.mktemp("configs"))
    root = tmp_path_factory.mktemp("tiny_dataset") / "out"
    return config, root, aquasim("dataset", "build", "--config", config, "--out", root)


@pytest.fixture(scope="session")
def harbor_render(tmp_path_factory):
    """(root, manifest entry) of one `aquasim render` of HARBOR with virtual_labels, shared read-only by the tests of
    show, preview, export euroc, rosbag and blend."""
    root = tmp_path_factory.mktemp("harbor_render") / "data"
    aquasim("render", *HARBOR, "--virtual-labels", "--out", root)
    return root, json.loads((root / "manifest.json").read_text())["sequences"][0]
