"""Material patterns on real renders: each one changes an object's image by more than the render noise."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from aquasim.render.settings import RenderSettings
from aquasim.scene.description import PATTERNS, Material, SceneDescription
from aquasim.scene.objects import make_object
from tests.aquasim.helpers import intrinsics, read_frame, render_colour, still

pytestmark = pytest.mark.render

SETTINGS = RenderSettings(width=64, height=36, samples=8, denoise=False, max_bounces=2, transmission_bounces=2)


def _box(name: str, material: Material, seed: int = 7) -> SceneDescription:
    """A box of the material filling the view."""
    pose = np.eye(4)[None]
    pose[0, :3, 3] = (3.0, 0.0, 1.0)
    box = make_object("box", 2, "above", pose, np.random.default_rng(0), scale=(2.0, 2.0, 2.0))
    box = replace(box, materials=(material,))
    return SceneDescription(
        name,
        seed,
        30.0,
        intrinsics(SETTINGS.width, SETTINGS.height, 40.0),
        still((0.0, 0.0, 1.0), (3.0, 0.0, 1.0)),
        water=None,
        floor=None,
        objects=(box,),
    )


def _render(material: Material, seed: int = 7) -> np.ndarray:
    return render_colour(_box("box", material, seed), SETTINGS).astype(float)


def _blocks(rgb: np.ndarray, size: int = 6) -> np.ndarray:
    """6x6 block means: path-tracing noise averages out, a pattern of larger features does not."""
    h, w = rgb.shape[0] // size * size, rgb.shape[1] // size * size
    return rgb[:h, :w].reshape(h // size, size, w // size, size, 3).mean(axis=(1, 3))


PLAIN = Material("paint", (0.7, 0.12, 0.08), roughness=0.4)  # red paint


@pytest.fixture(scope="module")
def plain_reference(render_shared):
    """The plain box as a dataset render writes it, and its block noise (another render seed's difference):
    rendered once for every pattern."""
    _, root = render_shared(_box("plain", PLAIN), SETTINGS)
    frame = read_frame(root, "plain/seq_0000")
    assert np.all(frame["labels"] == 2)  # the box fills the view
    reference = frame["rgb"].astype(float)
    noise = np.mean(np.abs(_blocks(reference) - _blocks(_render(PLAIN, seed=8))))
    return reference, noise


@pytest.mark.parametrize("pattern", [p for p in PATTERNS if p != "none"])
def test_a_pattern_changes_the_image_by_more_than_the_render_noise(plain_reference, pattern):
    reference, noise = plain_reference
    patterned = replace(PLAIN, pattern=pattern, pattern_strength=0.9, pattern_scale_m=0.6)
    change = np.mean(np.abs(_blocks(reference) - _blocks(_render(patterned))))
    assert change > 3 * noise + 1.0, (pattern, change, noise)
    unchanged = np.mean(np.abs(reference - _render(replace(patterned, pattern_strength=0.0))))
    assert unchanged == 0.0  # strength 0 renders the plain material, byte for byte
