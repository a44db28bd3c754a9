"""The object catalogue (assets/ built by aquasim.scene.catalogue) and loading a user's own mesh files."""

from __future__ import annotations

import io

import cv2
import numpy as np
import pytest
import trimesh
import trimesh.creation as tc
from PIL import Image
from trimesh.visual.material import PBRMaterial

from aquasim.errors import AquaSimError
from aquasim.scene.catalogue import build as catalogue
from aquasim.scene.catalogue.sheet import BACKGROUND
from aquasim.scene.objects import (
    ASSETS_DIR,
    CATALOGUE,
    CATEGORIES,
    MESH_SUFFIXES,
    MeshLimits,
    load_index,
    load_mesh,
    load_mesh_object,
    make_object,
)

POSE = np.eye(4)[None]
REQUIRED = (
    "kayak canoe rowboat paddleboard raft surfboard jet_ski sailboat fishing_boat beach_ball dock buoy"
    " water_skier seaplane diver lifebuoy water_bike windsurfer floating_platform floating_restaurant"
    " speedboat submarine yacht pedal_boat anchor lighthouse crab_trap oyster_bed coral_reef seagull"
    " motorboat sphere box"
).split()

# Sensible real-world sizes: (axis, low, high) in metres; x = length, y = beam or span, z = height.
SIZES = {
    "kayak": [("x", 3.0, 5.5), ("y", 0.5, 0.9)],
    "canoe": [("x", 4.0, 6.0), ("y", 0.7, 1.1)],
    "rowboat": [("x", 2.5, 4.5), ("y", 1.0, 1.8)],
    "paddleboard": [("x", 2.7, 3.8), ("y", 0.6, 0.95)],
    "raft": [("x", 3.0, 5.0), ("y", 1.4, 2.2)],
    "surfboard": [("x", 1.5, 2.8), ("y", 0.4, 0.65)],
    "jet_ski": [("x", 2.5, 3.8), ("z", 0.9, 1.5)],
    "sailboat": [("x", 6.0, 12.0), ("z", 8.0, 18.0)],
    "fishing_boat": [("x", 7.0, 15.0), ("y", 2.5, 5.0)],
    "beach_ball": [("x", 0.3, 0.8), ("z", 0.3, 0.8)],
    "dock": [("x", 5.0, 15.0), ("y", 1.5, 4.0)],
    "buoy": [("x", 0.5, 1.5), ("z", 1.0, 3.0)],
    "water_skier": [("z", 1.4, 1.9), ("x", 1.5, 3.0)],
    "seaplane": [("x", 7.0, 10.0), ("y", 9.0, 14.0)],
    "diver": [("x", 1.6, 2.6), ("z", 0.3, 0.8)],
    "lifebuoy": [("x", 0.6, 1.0), ("z", 0.1, 0.3)],
    "water_bike": [("x", 2.0, 3.5), ("z", 1.0, 1.6)],
    "windsurfer": [("x", 2.2, 3.5), ("z", 4.0, 5.5)],
    "floating_platform": [("x", 2.5, 6.0), ("y", 2.5, 6.0)],
    "floating_restaurant": [("x", 12.0, 19.9)],
    "speedboat": [("x", 5.0, 9.0), ("y", 1.8, 2.8)],
    "motorboat": [("x", 4.5, 8.0), ("y", 1.8, 2.8)],
    "submarine": [("x", 6.0, 15.0), ("y", 1.2, 3.0)],
    "yacht": [("x", 10.0, 19.9), ("y", 3.5, 6.0)],
    "pedal_boat": [("x", 2.0, 3.5), ("y", 1.2, 2.2)],
    "anchor": [("x", 1.0, 4.0), ("z", 0.05, 0.5)],
    "lighthouse": [("z", 8.0, 30.0)],
    "crab_trap": [("x", 0.4, 1.2), ("z", 0.3, 1.0)],
    "oyster_bed": [("x", 0.5, 3.0), ("z", 0.03, 0.3)],
    "coral_reef": [("x", 1.0, 5.0), ("z", 0.4, 2.0)],
    "seagull": [("y", 0.9, 1.5), ("x", 0.3, 0.8)],
    "pile": [("z", 15.0, 20.0), ("x", 0.4, 1.2)],
    "mooring": [("z", 3.5, 5.0), ("x", 0.4, 1.5)],
    "boulders": [("x", 1.0, 4.0), ("z", 0.3, 1.5)],
    "kelp": [("z", 2.5, 5.0), ("x", 0.3, 1.5)],
    "fish_school": [("x", 1.5, 5.0), ("z", 0.5, 2.5)],
}


def test_the_catalogue_has_the_papers_categories_and_the_test_primitives():
    assert set(REQUIRED) <= set(CATEGORIES)
    assert len(CATALOGUE) >= 30 and set(SIZES) == set(CATALOGUE)


@pytest.mark.parametrize("category", sorted(CATALOGUE))
def test_every_category_loads_at_a_sensible_size_with_its_origin_where_its_medium_says(category):
    entry = CATALOGUE[category]
    obj = make_object(category, 2, entry.medium, POSE, np.random.default_rng(0))
    assert 0 < len(obj.faces) <= 5000 and obj.faces.max() < len(obj.vertices)
    assert len(obj.face_materials) == len(obj.faces) and obj.face_materials.max() < len(obj.materials)
    assert len(obj.materials) >= 2  # parts keep their own materials
    low, high = obj.vertices.min(axis=0), obj.vertices.max(axis=0)
    np.testing.assert_allclose(high - low, entry.size_m, atol=0.006)  # the index tells the truth
    for axis, lo, hi in SIZES[category]:
        assert lo <= entry.size_m["xyz".index(axis)] <= hi, (category, axis, entry.size_m)
    if entry.medium in ("floating", "above"):
        assert low[2] < -0.01 and high[2] > 0.05  # draft below the waterline, freeboard above
    elif entry.medium == "floor":
        assert low[2] == pytest.approx(0.0, abs=1e-4)
    else:  # swimming or flying: the origin is the centre
        np.testing.assert_allclose((low + high) / 2, 0.0, atol=1e-3)
    assert set(entry.paint) <= {m.name for m in obj.materials}


def _same_meshes(built: bytes, committed: bytes) -> bool:
    """Whether two GLB files hold the same parts, faces and materials, with vertices and UVs equal to 1e-9: the
    builder's trigonometry rounds the last bit differently on other CPUs (an AMD EPYC moved 9 of the committed
    files by at most 4.4e-16 m), which is not a stale asset."""
    scenes = [trimesh.load(io.BytesIO(data), file_type="glb", force="scene") for data in (built, committed)]
    if list(scenes[0].geometry) != list(scenes[1].geometry):
        return False
    for name, mesh in scenes[0].geometry.items():
        other = scenes[1].geometry[name]
        uvs = [getattr(m.visual, "uv", None) for m in (mesh, other)]
        if (
            mesh.vertices.shape != other.vertices.shape
            or not np.array_equal(mesh.faces, other.faces)
            or not np.allclose(mesh.vertices, other.vertices, rtol=0, atol=1e-9)
            or (uvs[0] is None) != (uvs[1] is None)
            or (uvs[0] is not None and not np.allclose(uvs[0], uvs[1], rtol=0, atol=1e-9))
            or mesh.visual.material.name != other.visual.material.name
            or not np.array_equal(mesh.visual.material.baseColorFactor, other.visual.material.baseColorFactor)
        ):
            return False
    return True


def test_the_catalogue_on_disk_is_what_the_builder_makes_now(tmp_path):
    catalogue.main(["build", "--out", str(tmp_path)])
    built = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    committed = {p.name: p.read_bytes() for p in ASSETS_DIR.iterdir()}
    assert sorted(built) == sorted(committed)
    stale = [
        name for name in built
        if built[name] != committed[name] and not (name.endswith(".glb") and _same_meshes(built[name], committed[name]))
    ]  # fmt: skip
    assert not stale, (
        f"assets/ differs from aquasim/scene/catalogue/ for {stale}: run python -m aquasim.scene.catalogue"
    )
    assert sum(len(b) for b in built.values()) < 2 * 2**20


def test_paint_varies_per_instance_deterministically_and_only_where_flagged():
    entry = CATALOGUE["kayak"]
    a, b, c = (make_object("kayak", 2, "floating", POSE, np.random.default_rng(seed)) for seed in (1, 1, 2))
    assert a.materials == b.materials
    by_name_a, by_name_c = ({m.name: m for m in o.materials} for o in (a, c))
    for name in by_name_a:
        assert (by_name_a[name] != by_name_c[name]) == (name in entry.paint), name
    unpainted = make_object("lighthouse", 2, "above", POSE, np.random.default_rng(1))
    assert unpainted.materials == make_object("lighthouse", 2, "above", POSE, np.random.default_rng(2)).materials


def test_scale_applies_per_axis_and_unknown_categories_are_refused():
    plain = make_object("buoy", 2, "floating", POSE, np.random.default_rng(0))
    scaled = make_object("buoy", 2, "floating", POSE, np.random.default_rng(0), scale=(2.0, 1.0, 0.5))
    np.testing.assert_allclose(scaled.vertices, plain.vertices * (2.0, 1.0, 0.5))
    with pytest.raises(AquaSimError, match="'kraken'.*allowed are.*kayak"):
        make_object("kraken", 2, "floating", POSE, np.random.default_rng(0))


def _user_object(path, **kwargs):
    return load_mesh_object(path, 5, "mine", "floating", POSE, np.random.default_rng(0), **kwargs)


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".glb", ".gltf"])
def test_a_users_mesh_loads_with_every_triangle(tmp_path, suffix):
    path = tmp_path / f"sphere{suffix}"
    tc.icosphere(subdivisions=2, radius=0.5).export(path)
    obj = _user_object(path, scale=(2.0, 2.0, 2.0))
    assert len(obj.faces) == 320 and obj.category == "mine" and obj.instance_id == 5
    np.testing.assert_allclose(np.ptp(obj.vertices, axis=0), 2.0, atol=0.01)


def test_obj_polygons_are_triangulated(tmp_path):
    path = tmp_path / "quad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nf 1 2 3 4\nf 1 2 5\n")
    assert len(_user_object(path).faces) == 3


@pytest.mark.parametrize(
    "suffix, up, tall_axis",
    [
        (".glb", None, 2),
        (".gltf", None, 2),
        (".obj", None, 2),
        (".stl", None, 1),
        (".ply", None, 1),
        (".glb", "z", 1),
        (".stl", "y", 2),
    ],
)
def test_files_are_read_with_their_formats_up_axis_unless_told(tmp_path, suffix, up, tall_axis):
    path = tmp_path / f"mast{suffix}"
    tc.box(extents=(0.2, 3.0, 0.2)).export(path)  # tall along y, as a y-up format stores an upright mast
    extent = np.ptp(_user_object(path, up=up).vertices, axis=0)
    assert np.argmax(extent) == tall_axis and extent.max() == pytest.approx(3.0)


def test_glb_parts_keep_their_materials_and_the_scene_graph_transforms(tmp_path):
    scene = trimesh.Scene()  # in glTF's frame: y up
    parts = (
        ("hull", tc.box(extents=(4, 1, 1)), (0.8, 0.1, 0.1), (10, 0, 0)),
        ("mast", tc.box(extents=(0.2, 5, 0.2)), (0.5, 0.5, 0.5), (10, 3, 0)),
    )
    for name, mesh, colour, shift in parts:
        mesh.visual = trimesh.visual.TextureVisuals(
            material=PBRMaterial(name=name, baseColorFactor=(*colour, 1.0), roughnessFactor=0.25, metallicFactor=0.75)
        )
        scene.add_geometry(
            mesh, geom_name=name, node_name=name, transform=trimesh.transformations.translation_matrix(shift)
        )
    path = tmp_path / "boat.glb"
    path.write_bytes(scene.export(file_type="glb"))
    obj = _user_object(path, paint=("hull",))
    names = [obj.materials[i].name for i in obj.face_materials]
    assert names.count("hull") == 12 and names.count("mast") == 12
    mast = obj.materials[[m.name for m in obj.materials].index("mast")]
    assert mast.base_color == pytest.approx((0.5, 0.5, 0.5), abs=1 / 255) and mast.roughness == 0.25
    assert mast.metallic == 0.75
    hull = obj.materials[[m.name for m in obj.materials].index("hull")]
    assert hull.base_color != pytest.approx((0.8, 0.1, 0.1), abs=1 / 255)  # painted over
    np.testing.assert_allclose(obj.vertices.min(axis=0), (8.0, -0.5, -0.5))  # both transforms applied, z up
    np.testing.assert_allclose(obj.vertices.max(axis=0), (12.0, 0.5, 5.5))


def test_obj_materials_come_from_the_mtl_file(tmp_path):
    (tmp_path / "boat.mtl").write_text("newmtl hull\nKd 0.8 0.2 0.1\nNs 98\n")
    path = tmp_path / "boat.obj"
    path.write_text("mtllib boat.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nusemtl hull\nf 1 2 3\nf 1 3 4\n")
    (material,) = _user_object(path).materials
    assert material.name == "hull" and material.base_color == pytest.approx((0.8, 0.2, 0.1), abs=1 / 255)
    assert material.roughness == pytest.approx((2 / 100) ** 0.25, abs=1e-3) and material.metallic == 0.0


def test_a_textured_part_takes_its_textures_mean_colour(tmp_path):
    mesh = tc.box()
    texture = Image.new("RGB", (2, 2), (255, 0, 0))
    mesh.visual = trimesh.visual.TextureVisuals(
        uv=np.zeros((len(mesh.vertices), 2)),
        material=PBRMaterial(name="painted", baseColorFactor=(1.0, 1.0, 1.0, 1.0), baseColorTexture=texture),
    )
    path = tmp_path / "textured.glb"
    mesh.export(path)
    (material,) = _user_object(path).materials
    assert material.base_color == pytest.approx((1.0, 0.0, 0.0), abs=1e-3)
    assert (material.roughness, material.metallic) == (1.0, 1.0)  # glTF's defaults for absent factors


def test_ply_face_colours_become_materials_in_linear_rgb(tmp_path):
    mesh = tc.box()
    colours = np.tile([255, 255, 255, 255], (12, 1))
    colours[:4] = (188, 0, 0, 255)  # sRGB 188 is linear 0.5
    mesh.visual.face_colors = colours
    path = tmp_path / "coloured.ply"
    mesh.export(path)
    obj = _user_object(path)
    colour_of_face = [obj.materials[i].base_color for i in obj.face_materials]
    assert sum(c == pytest.approx((0.5, 0.0, 0.0), abs=0.01) for c in colour_of_face) == 4
    assert sum(c == pytest.approx((1.0, 1.0, 1.0)) for c in colour_of_face) == 8


def test_a_scan_with_many_colours_gets_one_material_of_their_mean(tmp_path):
    mesh = tc.icosphere(subdivisions=1)
    red = np.arange(80) * 3  # 80 distinct colours, all with sRGB green 188 = linear 0.5
    mesh.visual.face_colors = np.column_stack([red, np.full(80, 188), np.zeros(80), np.full(80, 255)]).astype(np.uint8)
    path = tmp_path / "scan.ply"
    mesh.export(path)
    (material,) = _user_object(path).materials
    assert material.base_color[1:] == pytest.approx((0.5, 0.0), abs=0.01)


def _write(tmp_path, name: str, content) -> object:
    path = tmp_path / name
    if isinstance(content, trimesh.Trimesh | trimesh.PointCloud):
        content.export(path)
    else:
        path.write_bytes(content)
    return path


@pytest.mark.parametrize(
    "name, content, limits, needle",
    [
        ("nothing.glb", None, MeshLimits(), "no such mesh file"),
        ("model.fbx", b"FBX", MeshLimits(), "unsupported mesh format '.fbx'; allowed: " + ", ".join(MESH_SUFFIXES)),
        ("notes.glb", b"this is a shopping list, not a mesh\n", MeshLimits(), "not a readable GLB mesh"),
        ("notes.ply", b"milk\neggs\n", MeshLimits(), "not a readable PLY mesh"),
        ("empty.obj", b"", MeshLimits(), "no triangles"),
        ("points.ply", trimesh.PointCloud(np.eye(3)), MeshLimits(), "no triangles"),
        ("city.stl", tc.box(extents=(2000.0, 1.0, 1.0)), MeshLimits(), "2000 m across is more than the 1000 m"),
        ("dense.stl", tc.box(), MeshLimits(max_faces=10), "12 triangles is more than the 10"),
        ("heavy.stl", tc.box(), MeshLimits(max_file_bytes=100), "MiB is more than"),
    ],
)
def test_bad_mesh_files_get_one_line_naming_the_file(tmp_path, name, content, limits, needle):
    path = tmp_path / name if content is None else _write(tmp_path, name, content)
    with pytest.raises(AquaSimError) as error:
        load_mesh(path, limits)
    message = str(error.value)
    assert message.startswith(str(path)) and needle in message and "\n" not in message


@pytest.mark.parametrize(
    "index, needle",
    [
        (None, "missing; build the catalogue with: python -m aquasim.scene.catalogue"),
        ("[kayak]\nfile = 'kayak.glb'\n", "[kayak] needs file, size_m"),
        (
            "[kayak]\nfile = 'k.glb'\nsize_m = [1, 1, 1]\nmedium = 'space'\ndescription = ''\n",
            "medium = 'space'; allowed: above, below, floating, floor, flying",
        ),
    ],
)
def test_a_broken_index_is_reported_with_its_path(tmp_path, index, needle):
    if index is not None:
        (tmp_path / "index.toml").write_text(index)
    with pytest.raises(AquaSimError, match="index.toml: ") as error:
        load_index(tmp_path)
    assert needle in str(error.value)


def test_the_contact_sheet_draws_every_category_in_its_own_cell(tmp_path):
    out = tmp_path / "sheet.png"
    catalogue.main(["sheet", str(out)])
    sheet = cv2.imread(str(out))
    cell, columns = 150, 8
    assert sheet.shape == (-(-len(CATALOGUE) // columns) * cell, columns * cell, 3)
    for k in range(len(CATALOGUE)):
        row, column = divmod(k, columns)
        middle = sheet[row * cell + 20 : (row + 1) * cell - 16, column * cell : (column + 1) * cell]  # below the labels
        drawn = np.any(np.abs(middle.astype(int) - BACKGROUND) > 30, axis=2).mean()
        assert drawn > 0.03, list(CATALOGUE)[k]


def test_an_unknown_up_axis_is_refused(tmp_path):
    path = _write(tmp_path, "box.stl", tc.box())
    with pytest.raises(AquaSimError, match="box.stl: up axis 'x'; allowed: y, z"):
        load_mesh(path, up="x")
