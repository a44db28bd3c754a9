"""The Blender-free scene model: intrinsics, the rig, the water mesh, the catalogue, scene files and sampling."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh

from aquasim.errors import AquaSimError
from aquasim.scene.camera import Intrinsics, StereoRig, look_at, parse_resolution, project
from aquasim.scene.objects import CATEGORIES, make_object
from aquasim.scene.spec import SCENES_DIR, available_scenes, load_scene, sample_scene
from aquasim.scene.water import water_body_mesh


def test_intrinsics_follow_the_field_of_view_and_opencv_pixel_centres():
    intr = Intrinsics(960, 540, math.radians(90.0))
    K = intr.K
    assert K[0, 0] == pytest.approx(480.0) and K[1, 1] == K[0, 0]
    assert (K[0, 2], K[1, 2]) == (479.5, 269.5)
    T = look_at((1.0, 2.0, 3.0), (1.0, 12.0, 3.0))
    # A point on the right edge of the field of view lands on the right edge of the image.
    uv, z = project(K, T, np.array([[1.0 + 10.0, 12.0, 3.0]]))
    assert (*uv[0], z[0]) == pytest.approx((959.5, 269.5, 10.0))  # the image edge: pixel 959 centre + 0.5


def test_look_at_is_a_right_handed_opencv_frame():
    T = look_at((0, 0, 1), (3, 4, 0))
    R = T[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert R[2, 1] < 0  # image 'down' (y) points down the world
    np.testing.assert_allclose(R[:, 2], np.array([3, 4, -1]) / np.sqrt(26))


def test_stereo_rig_puts_cam1_to_the_right():
    rig = StereoRig(Intrinsics(64, 36, 1.0), 0.12)
    point_in_cam0 = np.array([0.12, 0.0, 5.0, 1.0])  # straight ahead of cam1
    np.testing.assert_allclose(rig.T_cam1_cam0 @ point_in_cam0, [0.0, 0.0, 5.0, 1.0])
    assert rig.calibration()["baseline_m"] == 0.12


@pytest.mark.parametrize("text", ["64", "64x", "x36", "-64x36", "64x36x2", "4x4", "99999x36", "sixtyfourx36"])
def test_bad_resolutions_are_refused(text):
    with pytest.raises(AquaSimError, match="--resolution"):
        parse_resolution(text)


def test_water_body_is_a_closed_outward_facing_volume_with_two_materials():
    vertices, faces, materials = water_body_mesh(size_m=10.0, step_m=1.0, bottom_m=-4.0)
    triangles = [t for f in faces for t in ([f] if len(f) == 3 else [f[:3], (f[0], f[2], f[3])])]
    mesh = trimesh.Trimesh(vertices, triangles, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(10.0 * 10.0 * 4.0)  # positive: normals point out
    assert materials.count(0) == 100  # the interface is exactly the top grid


def test_every_category_builds_a_closed_mesh_with_a_material_per_face():
    for category in CATEGORIES:
        obj = make_object(category, 2, "floating", np.eye(4)[None], np.random.default_rng(0))
        assert len(obj.face_materials) == len(obj.faces)
        assert obj.face_materials.max() < len(obj.materials)
        assert 0.1 < np.ptp(obj.vertices, axis=0).max() < 20.0, category  # metres, sensible


def test_sampling_is_deterministic_per_seed_and_varies_across_seeds():
    spec = load_scene("harbor")
    a, b = (sample_scene(spec, 3, 4, 64, 36).summary() for _ in range(2))
    assert json.dumps(a) == json.dumps(b)
    c = sample_scene(spec, 4, 4, 64, 36).summary()
    assert c["parameters"]["drawn"] != a["parameters"]["drawn"]
    assert len(a["objects"]) >= 5 and {"dock", "buoy"} <= {o["category"] for o in a["objects"]}


def test_sampled_objects_do_not_overlap():
    desc = sample_scene(load_scene("harbor"), 8, 2, 64, 36)
    footprints = [(o.pose(0)[:2, 3], 0.5 * np.hypot(*np.ptp(o.vertices[:, :2], axis=0))) for o in desc.objects]
    for i, (ci, ri) in enumerate(footprints):
        for cj, rj in footprints[i + 1 :]:
            assert np.linalg.norm(ci - cj) > ri + rj


@pytest.mark.parametrize(
    "body, needles",
    [
        ("[water]\ncolor = [0.1, 0.2, 0.3]\n", ["water.color", "did you mean 'colour'"]),
        ("[waves]\nheight_m = [0.5, 0.1]\n", ["waves.height_m", "low <= high"]),
        ("[waves]\nspectrum = 'TSUNAMI'\n", ["waves.spectrum", "PHILLIPS"]),
        ("[[objects]]\ncategory = 'kraken'\nmedium = 'below'\n", ["objects[0].category", "buoy"]),
        ("[[objects]]\ncategory = 'buoy'\n", ["objects[0].medium is missing"]),
        ("[water]\ncolour = [[0.1, 1.5], 0.2, 0.3]\n", ["water.colour", "0..1"]),
        ("[rig]\ncamera = 'sideways'\n", ["rig.camera", "above"]),
        ('name = "x"\nwaves = [\n', ["not valid TOML"]),
        ("[environment]\nsource = 'mars'\n", ["environment.source", "'mars'", "forest", ".exr/.hdr"]),
        ("[environment]\nsource = []\n", ["environment.source", "non-empty list"]),
        ("[environment]\nsource = ['sky', 'missing.hdr']\n", ["environment.source", "'missing.hdr'"]),
        ("[environment]\ncloud_coverage = [0.2, 1.5]\n", ["environment.cloud_coverage", "0..1"]),
        ("[environment]\nsaturation = -1\n", ["environment.saturation", "0..4"]),
        ("[noise]\nwhite_balance = [1.0, 9.0, 1.0]\n", ["noise.white_balance", "0.25..4"]),
        ("[noise]\njpeg_quality = 120\n", ["noise.jpeg_quality", "0..100"]),
        ("[rig]\nshutter = [0.0, 2.0]\n", ["rig.shutter", "0..1"]),
        ("[shore]\nkind = ['beach', 'bank']\n", ["shore.kind", "quay", "a list of them"]),
        ("[materials]\npattern_strength = 3\n", ["materials.pattern_strength", "0..1"]),
        ('[water]\njerlov = "IV"\n', ["water.jerlov", "'IV'", "I, IA, IB, II, III, 1C, 3C, 5C, 7C, 9C"]),
        ('[water]\njerlov = ["I", "2C"]\n', ["water.jerlov", "9C"]),
        ("[water]\njerlov = []\n", ["water.jerlov", "a list of them"]),
        ("[water]\njerlov = 3\n", ["water.jerlov", "one of I"]),
        ('[water]\njerlov = "II"\ncolour = [0.1, 0.2, 0.3]\n', ["water.jerlov and water.colour", "one or the other"]),
        ('[water]\njerlov = "II"\nturbidity_per_m = 0.1\n', ["water.turbidity_per_m", "both given"]),
    ],
)
def test_bad_scene_files_name_the_file_key_and_what_is_allowed(tmp_path, body, needles):
    (tmp_path / "bad.toml").write_text(body)
    with pytest.raises(AquaSimError) as info:
        load_scene("bad", tmp_path)
    message = str(info.value)
    assert "bad.toml" in message and "\n" not in message
    for needle in needles:
        assert needle in message


def test_unknown_scene_lists_the_known_ones():
    with pytest.raises(AquaSimError, match="harbor"):
        load_scene("atlantis")
    assert "harbor" in available_scenes()


def test_a_scene_can_extend_another_and_name_a_users_mesh(tmp_path):
    import trimesh.creation

    trimesh.creation.box(extents=(2.0, 1.0, 0.5)).export(tmp_path / "crate.stl")
    (tmp_path / "base.toml").write_text('description = "base"\n[waves]\nheight_m = 0.3\nchoppiness = 0.5\n')
    (tmp_path / "child.toml").write_text(
        'extends = "base"\ndescription = "child"\n[waves]\nheight_m = 0.1\n'
        '[[objects]]\ncategory = "crate"\nmesh = "crate.stl"\nmedium = "floating"\ncount = 2\n'
    )
    spec = load_scene("child", tmp_path)
    assert spec.sections["waves"] == {"height_m": 0.1, "choppiness": 0.5} and spec.description == "child"
    desc = sample_scene(spec, 1, 2, 32, 18)
    assert [o.category for o in desc.objects] == ["crate", "crate"]
    np.testing.assert_allclose(np.ptp(desc.objects[0].vertices, axis=0), (2.0, 1.0, 0.5))
    (tmp_path / "loop.toml").write_text('extends = "loop"\n')
    with pytest.raises(AquaSimError, match="cycle"):
        load_scene("loop", tmp_path)
    (tmp_path / "missing.toml").write_text('[[objects]]\ncategory = "x"\nmesh = "nope.glb"\nmedium = "floating"\n')
    with pytest.raises(AquaSimError, match="objects\\[0\\].mesh"):
        load_scene("missing", tmp_path)


def test_an_environment_is_drawn_last_and_an_hdri_turns_the_sun_lamp_off(tmp_path):
    """Adding an [environment] to a scene changes nothing else it samples; a map of the user's is found beside it."""
    (tmp_path / "own.hdr").write_bytes(b"#?RADIANCE\n")
    (tmp_path / "plain.toml").write_text('extends = "harbor"\n')
    (tmp_path / "dressed.toml").write_text(
        'extends = "harbor"\n[environment]\nsource = ["sky", "forest", "own.hdr"]\nrotation_deg = [0.0, 90.0]\n'
    )
    harbor = (SCENES_DIR / "harbor.toml").read_text()
    for section in ("[environment]", "[shore]"):  # harbor without its own (the shore is drawn after the environment)
        start = harbor.index(section)
        harbor = harbor[:start] + harbor[harbor.index("\n[", start) + 1 :]
    (tmp_path / "harbor.toml").write_text(harbor)
    sources = set()
    for seed in range(12):
        plain = sample_scene(load_scene("plain", tmp_path), seed, 3, 32, 18)
        dressed = sample_scene(load_scene("dressed", tmp_path), seed, 3, 32, 18)
        np.testing.assert_array_equal(plain.cam_poses, dressed.cam_poses)
        assert plain.objects and [o.summary() for o in plain.objects] == [o.summary() for o in dressed.objects]
        env = dressed.environment
        sources.add(env.source)
        assert 0.0 <= env.rotation_rad <= math.radians(90.0)
        assert (dressed.light.sun_strength == 0.0) == env.is_hdri
        assert dressed.light.sun_strength in (0.0, plain.light.sun_strength)
        assert json.loads(json.dumps(dressed.summary()))["environment"]["source"] == env.source
    assert sources == {"sky", "forest", str((tmp_path / "own.hdr").resolve())}
