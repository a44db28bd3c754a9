"""The object catalogue: every category's design, built into assets/<category>.glb and assets/index.toml.

    python -m aquasim.scene.catalogue                # writes assets/<category>.glb and assets/index.toml
    python -m aquasim.scene.catalogue sheet OUT.png  # draws every category into one preview image

Nothing can be downloaded where AquaSim is built, so every category is a few
dozen boxes, cylinders, capsules, lofted hulls, swept tubes and convex plates
(shapes.py), at the real thing's size in metres, designed by family in boats,
buoys, structures, life and seafloor. Frames: z up, x forward (the bow); the
origin is at the waterline for what floats or stands in the water, at the base
for what lies on the bottom, at the bounding box centre for what swims or flies.
Every random-looking choice comes from a fixed seed, so a rebuild writes the
same bytes and a test can hold the committed files to this code.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
import trimesh
from trimesh.visual.material import PBRMaterial

from aquasim.scene.catalogue import boats, buoys, life, seafloor, structures, submerged
from aquasim.scene.catalogue.shapes import Parts
from aquasim.scene.description import Material

ASSETS_DIR = Path(__file__).resolve().parents[3] / "assets"
INDEX_NAME = "index.toml"


# ----------------------------------------------------------------------------- the catalogue


@dataclass(frozen=True)
class Design:
    """How to build one category, and what the index says about it."""

    build: Callable[[], Parts]
    medium: str
    description: str
    paint: tuple[str, ...] = ()  # materials recoloured per instance
    smooth: bool = True  # curved parts dominate: shade smooth (sharp edges kept by angle)


DESIGNS = MappingProxyType(
    {
        "kayak": Design(boats.kayak, "floating", "sit-in sea kayak with cockpit, deck lines and a paddle", ("hull",)),
        "canoe": Design(boats.canoe, "floating", "open canoe with raised stems and three thwarts", ("hull",)),
        "rowboat": Design(boats.rowboat, "floating", "wooden-seated dinghy with a transom and two oars", ("hull",)),
        "paddleboard": Design(
            boats.paddleboard, "floating", "stand-up paddleboard with deck pad and paddle", ("board",)
        ),
        "raft": Design(
            boats.raft, "floating", "inflatable raft: tube ring, floor, two thwart tubes, lifeline", ("tube",)
        ),
        "surfboard": Design(
            boats.surfboard, "floating", "pointed shortboard with stringer and three fins", ("board", "stripe")
        ),
        "jet_ski": Design(boats.jet_ski, "floating", "sit-down personal watercraft with seat and handlebar", ("body",)),
        "sailboat": Design(boats.sailboat, "floating", "7.5 m sloop: fin keel, cabin, mast, mainsail and jib"),
        "fishing_boat": Design(
            boats.fishing_boat, "floating", "small trawler with wheelhouse, mast, net drum, gantry", ("hull", "gear")
        ),
        "beach_ball": Design(
            buoys.beach_ball, "floating", "inflatable ball of six coloured gores", ("red", "blue", "yellow", "green")
        ),
        "dock": Design(
            structures.dock, "above", "wooden pier on piles reaching to the bottom, with a ladder", smooth=False
        ),
        "buoy": Design(buoys.buoy, "floating", "red lateral buoy: float, tripod tower, can topmark, lamp"),
        "water_skier": Design(
            life.water_skier, "floating", "skier on two skis leaning back on a tow handle", ("life_vest", "ski")
        ),
        "seaplane": Design(boats.seaplane, "floating", "high-wing floatplane on two floats", ("accent",)),
        "diver": Design(life.diver, "below", "scuba diver swimming level, tank on the back, fins", ("tank", "fins")),
        "lifebuoy": Design(buoys.lifebuoy, "floating", "red and white ring buoy with a grab line"),
        "water_bike": Design(
            boats.water_bike, "floating", "pedal water bike: a bicycle frame on two pontoons", ("pontoons",)
        ),
        "windsurfer": Design(
            life.windsurfer, "floating", "sailor on a board holding the boom of a raked sail", ("sail", "harness")
        ),
        "floating_platform": Design(
            structures.floating_platform,
            "floating",
            "4 m swim platform on four drums, with a ladder",
            ("drums",),
            smooth=False,
        ),
        "floating_restaurant": Design(
            structures.floating_restaurant,
            "floating",
            "barge with a glazed dining house, pitched roof, rails and terrace",
            ("walls", "umbrella"),
            smooth=False,
        ),
        "speedboat": Design(
            boats.speedboat, "floating", "deep-V open speedboat with windscreen, stripe and outboard", ("stripe",)
        ),
        "motorboat": Design(
            boats.motorboat, "floating", "small cuddy-cabin motorboat with canopy and outboard", ("cabin", "canopy")
        ),
        "submarine": Design(
            boats.submarine, "below", "small tourist submarine with sail, viewports, cross fins", ("hull",)
        ),
        "yacht": Design(
            boats.yacht, "floating", "16 m motor yacht with deckhouse, flybridge and bow rail", ("boot_stripe",)
        ),
        "pedal_boat": Design(boats.pedal_boat, "floating", "swan pedal boat with a bench seat", ("seat",)),
        "anchor": Design(seafloor.anchor, "floor", "stocked anchor with folded stock and chain, lying on the bottom"),
        "lighthouse": Design(structures.lighthouse, "above", "banded lighthouse with gallery and lantern on a rock"),
        "crab_trap": Design(
            seafloor.crab_trap, "floor", "wire crab pot with bait box and bridle", ("wire_mesh",), smooth=False
        ),
        "oyster_bed": Design(seafloor.oyster_bed, "floor", "clumps of oysters on a low bed of shell hash"),
        "coral_reef": Design(
            seafloor.coral_reef,
            "floor",
            "reef patch: brain, staghorn, table and fan corals, sponges",
            ("staghorn", "sea_fan", "tube_sponge"),
        ),
        "seagull": Design(life.seagull, "flying", "gliding gull, grey wings with black tips"),
        "pile": Design(
            submerged.pile, "above", "0.6 m timber pile from the waterline to 16 m down, mussels and weed on it"
        ),
        "mooring": Design(
            submerged.mooring,
            "above",
            "mooring buoy on a rope and chain to a sinker, stretched to the floor",
            ("mooring_float",),
        ),
        "boulders": Design(submerged.boulders, "floor", "three weathered boulders with coralline crust"),
        "kelp": Design(submerged.kelp, "floor", "kelp plant: holdfast, five stipes with blades and gas floats"),
        "fish_school": Design(submerged.fish_school, "below", "loose school of twenty-four 25 cm fish heading one way"),
    }
)


def build_parts(category: str) -> list[tuple[trimesh.Trimesh, Material]]:
    """The category's meshes merged per material (in order of first use), its origin set by its medium."""
    design = DESIGNS[category]
    by_material: dict[Material, list[trimesh.Trimesh]] = {}
    for mesh, material in design.build():
        by_material.setdefault(material, []).append(mesh)
    merged = [(trimesh.util.concatenate(meshes), material) for material, meshes in by_material.items()]
    vertices = np.concatenate([mesh.vertices for mesh, _ in merged])
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    shift = {"floor": (0.0, 0.0, -low[2]), "below": -(low + high) / 2, "flying": -(low + high) / 2}
    offset = np.asarray(shift.get(design.medium, (0.0, 0.0, 0.0)), float)
    return [(trimesh.Trimesh(mesh.vertices + offset, mesh.faces, process=False), material) for mesh, material in merged]


Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # glTF is y up: (x, y, z) -> (x, z, -y)


def glb_bytes(parts: list[tuple[trimesh.Trimesh, Material]]) -> bytes:
    """A GLB (y up, as glTF says) with one node and mesh per material, each with its glTF PBR material."""
    scene = trimesh.Scene()
    for index, (part, material) in enumerate(parts):
        mesh = trimesh.Trimesh(part.vertices @ Z_UP_TO_Y_UP.T, part.faces, process=False)
        mesh.visual = trimesh.visual.TextureVisuals(
            material=PBRMaterial(
                name=material.name,
                baseColorFactor=(*material.base_color, 1.0),
                roughnessFactor=material.roughness,
                metallicFactor=material.metallic,
            )
        )
        name = f"{index:02d}_{material.name}"  # the loader reads nodes sorted by name: build order
        scene.add_geometry(mesh, geom_name=name, node_name=name)
    return scene.export(file_type="glb")


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(round(float(value), 2))


def index_text(sizes: dict[str, tuple[float, float, float]]) -> str:
    """assets/index.toml: per category its file, size, typical medium, description, paint and shading."""
    lines = [
        "# The object catalogue, written by `python -m aquasim.scene.catalogue`"
        " (edit aquasim/scene/catalogue/, not this file).",
        "# size_m: extent along x (length, bow forward), y (beam) and z (height) in metres.",
        "# medium: where it typically is; paint: materials recoloured per instance; smooth: shade smooth.",
        "",
    ]
    for category, design in DESIGNS.items():
        fields = {
            "file": category + ".glb",
            "size_m": sizes[category],
            "medium": design.medium,
            "description": design.description,
            "paint": design.paint,
            "smooth": design.smooth,
        }
        lines += [f"[{category}]"] + [f"{key} = {_toml_value(value)}" for key, value in fields.items()] + [""]
    return "\n".join(lines)


def write_assets(directory: Path = ASSETS_DIR) -> list[Path]:
    """Build every category into directory/<category>.glb and write directory/index.toml."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written, sizes = [], {}
    for category in DESIGNS:
        parts = build_parts(category)
        vertices = np.concatenate([mesh.vertices for mesh, _ in parts]).astype(np.float32)  # as the GLB stores them
        sizes[category] = tuple(float(v) for v in np.ptp(vertices, axis=0))
        path = directory / f"{category}.glb"
        path.write_bytes(glb_bytes(parts))
        written.append(path)
    index = directory / INDEX_NAME
    index.write_text(index_text(sizes))
    return written + [index]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m aquasim.scene.catalogue", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command")
    build = commands.add_parser("build", help="write <category>.glb and index.toml (the default command)")
    build.add_argument("--out", type=Path, default=ASSETS_DIR, help="directory (default: assets/)")
    sheet = commands.add_parser("sheet", help="draw every category of the catalogue into one image")
    sheet.add_argument("out", type=Path, help="image file to write, e.g. docs/images/objects.png")
    sheet.add_argument("--assets", type=Path, default=ASSETS_DIR, help="catalogue directory (default: assets/)")
    args = parser.parse_args(argv)
    if args.command == "sheet":
        # Imported here: the loader reads the index at import, which a first build has yet to write.
        from aquasim.scene.catalogue.sheet import write_contact_sheet

        write_contact_sheet(args.assets, args.out)
        print(f"wrote {args.out}")
        return
    paths = write_assets(getattr(args, "out", ASSETS_DIR))
    total = sum(p.stat().st_size for p in paths)
    print(f"wrote {len(paths)} files to {paths[0].parent} ({total / 1024:.0f} KiB)")
