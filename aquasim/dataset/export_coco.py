"""`aquasim export coco DATASET OUT`: cam0's frames and COCO instance annotations, one file per split.

    OUT/annotations/instances_<split>.json    images, annotations (compressed RLE), categories
    OUT/<split>/<sequence>__<frame>.png       the frames, linked (copied across file systems); "/" -> "__"

Category 1 is `virtual`: one annotation per frame covers its virtual region (mask 255). Where the dataset has the
labels layer, every object seen directly (instance id >= 2) is an annotation of its scene.json category, or of
`object` where no scene.json names it. The RLE is COCO's own (column-major runs, LEB128-like strings) written here,
so the export needs no pycocotools; a test decodes it with pycocotools.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from aquasim.contract.files import read_png, write_json
from aquasim.dataset.export_folders import frame_name, frames_by_split, link, read_dataset, staged_directory
from aquasim.errors import AquaSimError
from aquasim.progress import Progress
from aquasim.scene.description import INTERFACE_ID

VIRTUAL_CATEGORY = {"id": 1, "name": "virtual", "supercategory": "virtual"}
UNNAMED_OBJECT = "object"


def rle_counts(mask: np.ndarray) -> list[int]:
    """Run lengths of a boolean H x W mask in column-major order, starting with a run of False (maybe empty)."""
    flat = np.asarray(mask, dtype=bool).flatten(order="F")
    changes = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    bounds = np.concatenate([[0], changes, [flat.size]])
    runs = np.diff(bounds).tolist()
    return [0, *runs] if flat.size and flat[0] else runs


def rle_string(counts: list[int]) -> str:
    """COCO's compressed form of run lengths: each one (from the third on, less the run two before it) as 5-bit
    groups, low first, with 0x20 marking a group that more follow, each group plus 48 as a character."""
    text = []
    for i, value in enumerate(counts):
        x = value - counts[i - 2] if i > 2 else value
        more = True
        while more:
            group = x & 0x1F
            x >>= 5  # arithmetic: a negative difference ends with x == -1 and the sign bit 0x10 set
            more = x != -1 if group & 0x10 else x != 0
            text.append(chr((group | 0x20 if more else group) + 48))
    return "".join(text)


def annotation(mask: np.ndarray, image_id: int, category_id: int, annotation_id: int) -> dict:
    """A COCO annotation of a boolean mask: compressed RLE, area and [x, y, width, height] box."""
    rows, columns = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    box = [int(columns[0]), int(rows[0]), int(columns[-1] - columns[0] + 1), int(rows[-1] - rows[0] + 1)]
    return {
        "id": annotation_id,
        "image_id": image_id,
        "category_id": category_id,
        "segmentation": {"size": list(mask.shape), "counts": rle_string(rle_counts(mask))},
        "area": int(mask.sum()),
        "bbox": box,
        "iscrowd": 0,
    }


def _object_categories(root: Path, sequence: dict) -> dict[int, str]:
    """Instance id -> category of the objects scene.json lists (empty without one)."""
    scene_file = sequence.get("files", {}).get("scene")
    if not scene_file or not (root / scene_file).is_file():
        return {}
    objects = json.loads((root / scene_file).read_text()).get("objects", [])
    return {int(o["id"]): str(o.get("category", UNNAMED_OBJECT)) for o in objects if isinstance(o, dict)}


def _frame_annotations(root: Path, sequence: dict, frame: dict, image_id: int, ids: dict, first_id: int) -> list:
    """The virtual region and each directly seen object of one frame; `ids` maps category names to ids, grown
    as new ones appear."""
    view = frame["cam0"]
    if not view.get("mask"):
        raise AquaSimError(f"sequence {sequence['id']} frame {frame['index']} has no cam0 mask, which COCO needs")
    found = []
    virtual = read_png(root / view["mask"]) == 255
    if virtual.any():
        found.append(annotation(virtual, image_id, VIRTUAL_CATEGORY["id"], first_id))
    if view.get("labels"):
        labels = read_png(root / view["labels"])
        names = _object_categories(root, sequence)
        for instance in sorted(set(np.unique(labels).tolist()) - {0, INTERFACE_ID}):
            category = ids.setdefault(names.get(instance, UNNAMED_OBJECT), len(ids) + 1)
            found.append(annotation(labels == instance, image_id, category, first_id + len(found)))
    return found


def export_coco(dataset: Path, out: Path, overwrite: bool = False) -> Path:
    """Write OUT (annotations/instances_<split>.json and the frames) for the dataset and return OUT."""
    root, manifest = read_dataset(dataset)
    splits = frames_by_split(manifest)
    ids = {VIRTUAL_CATEGORY["name"]: VIRTUAL_CATEGORY["id"]}  # category name -> id, shared by every split
    progress = Progress(total=sum(len(frames) for frames in splits.values()), label="frames")
    documents = {}
    with staged_directory(Path(out), overwrite, "annotations") as staging:
        for split, frames in splits.items():
            images, annotations = [], []
            for image_id, (sequence, frame) in enumerate(frames, start=1):
                rgb = root / frame["cam0"]["rgb"]
                name = frame_name(sequence, frame, rgb.suffix)
                link(rgb, staging / split / name)
                height, width = read_png(rgb).shape[:2]
                images.append({"id": image_id, "file_name": name, "width": width, "height": height,
                               "sequence": sequence["id"], "frame": frame["index"]})  # fmt: skip
                annotations += _frame_annotations(root, sequence, frame, image_id, ids, len(annotations) + 1)
                progress.advance(note=f"coco {split} ")
            documents[split] = {"images": images, "annotations": annotations}
        categories = [VIRTUAL_CATEGORY] + [
            {"id": i, "name": name, "supercategory": "real"} for name, i in ids.items() if i != VIRTUAL_CATEGORY["id"]
        ]
        for split, document in documents.items():
            info = {"description": f"{root.name}: {split} split, cam0 (aquasim export coco)", "version": "1"}
            write_json(staging / "annotations" / f"instances_{split}.json", {"info": info, **document,
                                                                             "categories": categories})  # fmt: skip
    return Path(out)
