"""The manifest reader, the per-sample features and their cache, and the augmentation."""

import fnmatch
import hashlib
import json
import shutil
import tomllib
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import OpenEXR
import pytest
import torch

from marvis.data.features import FeatureSettings
from marvis.data.manifest import SequenceEntry, read_manifest
from marvis.data.samples import Augmentation, MarvisSamples, share_of_sequences
from marvis.errors import MarvisError
from marvis.nn.lme import LocalMotionEntropy
from tests.marvis.synthetic_dataset import write_dataset


def rewrite_manifest(root, change):
    manifest = json.loads((root / "manifest.json").read_text())
    change(manifest)
    (root / "manifest.json").write_text(json.dumps(manifest))


def read_exr_flow(path) -> np.ndarray:
    channels = OpenEXR.File(str(path), separate_channels=True).parts[0].channels
    return np.stack([channels["u"].pixels, channels["v"].pixels], axis=-1).astype(np.float32)


def test_manifest_is_read_with_splits_cameras_and_its_hash(synthetic_dataset):
    dataset = read_manifest(synthetic_dataset)
    assert [s.split for s in dataset.sequences] == ["train", "train", "val", "test"]
    assert [s.camera for s in dataset.sequences] == ["above", "below", "above", "below"]
    # The breakdowns' conditions, as scene.json records them; a map file is named by its stem.
    seeds = [json.loads((synthetic_dataset / "manifest.json").read_text())["sequences"][i]["seed"] for i in range(4)]
    assert [s.wave_height_m for s in dataset.sequences] == pytest.approx([0.01 * (seed + 1) for seed in seeds])
    assert [s.environment for s in dataset.sequences] == [("sky", "forest")[seed % 2] for seed in seeds]
    assert [s.pitch_deg for s in dataset.sequences] == [seed % 40 - 20.0 for seed in seeds]  # the placement's own
    below = [(seed, s.camera == "below") for seed, s in zip(seeds, dataset.sequences)]
    assert [s.mount for s in dataset.sequences] == ["hull" if low and seed % 4 == 1 else "path" for seed, low in below]
    depths = [(0.3 if seed % 4 == 1 else 1.5) if low else None for seed, low in below]
    assert [s.depth_m for s in dataset.sequences] == depths
    assert [s.water_type for s in dataset.sequences] == [
        "Jerlov IB" if seed % 3 == 0 else "free optics" for seed in seeds
    ]
    assert dataset.manifest_sha256 == hashlib.sha256((synthetic_dataset / "manifest.json").read_bytes()).hexdigest()
    # The build: the manifest's bytes, then every sequence's scene.json, in the manifest's order.
    build = hashlib.sha256((synthetic_dataset / "manifest.json").read_bytes())
    for entry in json.loads((synthetic_dataset / "manifest.json").read_text())["sequences"]:
        build.update((synthetic_dataset / entry["files"]["scene"]).read_bytes())
    assert dataset.build_sha256 == build.hexdigest()


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda m: m.update(version=2), "dataset version 2; this marvis reads version 1"),
        (lambda m: m.update(format="something.else"), "format 'something.else'"),
        (lambda m: m["sequences"][0]["frames"][1]["cam0"].update(rgb="../../etc/passwd"), "leaves the dataset root"),
        (lambda m: m["sequences"][0]["frames"][0]["cam1"].update(mask="/tmp/mask.png"), "leaves the dataset root"),
        (lambda m: m["sequences"][1].update(split="holdout"), r"sequences\[1\].split: 'holdout' is not one of"),
        (lambda m: m["sequences"][0].pop("frames"), r"sequences\[0\]: 'frames' is a required property"),
        (lambda m: m["sequences"][1].pop("id"), r"sequences\[1\]: 'id' is a required property"),
        (lambda m: m["sequences"][0]["frames"][0].pop("cam1"), r"frames\[0\]: 'cam1' is a required property"),
        (lambda m: m["sequences"][0].update(resolution="64x36"), r"resolution: '64x36' is not of type 'array'"),
        (lambda m: m.pop("sequences"), "manifest: 'sequences' is a required property"),
    ],
)
def test_bad_manifests_are_refused_with_a_reason(tmp_path, change, message):
    root = write_dataset(tmp_path / "d", splits=("train", "val"), n_frames=2)
    rewrite_manifest(root, change)
    with pytest.raises(MarvisError, match=message):
        read_manifest(root)


def test_marvis_reads_the_same_schema_as_the_one_the_contract_ships():
    # marvis keeps its own copy so that it never imports aquasim; the copy must not drift.
    root = Path(__file__).resolve().parents[3]
    assert (root / "marvis/data/manifest.schema.json").read_bytes() == (
        root / "aquasim/contract/manifest.schema.json"
    ).read_bytes()
    # Both ship in the wheel (setuptools package data), where readers in other languages find them too.
    package_data = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    for package, folder in (("aquasim.contract", "aquasim/contract"), ("marvis.data", "marvis/data")):
        assert any(fnmatch.fnmatch("manifest.schema.json", pattern) for pattern in package_data[package])
        assert (root / folder / "manifest.schema.json").is_file()


def test_a_manifest_with_several_problems_names_the_first_and_counts_the_rest(tmp_path):
    root = write_dataset(tmp_path / "d", splits=("train", "val"), n_frames=2)
    rewrite_manifest(root, lambda m: [s.pop("frames") for s in m["sequences"]])
    with pytest.raises(MarvisError) as raised:
        read_manifest(root)
    assert str(raised.value) == (
        f"{root / 'manifest.json'}: sequences[0]: 'frames' is a required property "
        f"(and 1 more problems); see docs/dataset.md"
    )


def test_a_directory_without_manifest_says_so(tmp_path):
    with pytest.raises(MarvisError, match="manifest.json does not exist"):
        read_manifest(tmp_path)


def test_a_split_without_sequences_is_a_clear_error(tmp_path):
    root = write_dataset(tmp_path / "d", splits=("train", "test"), n_frames=2)
    with pytest.raises(MarvisError, match="no val samples"):
        MarvisSamples([read_manifest(root)], "val", FeatureSettings(), tmp_path / "cache")


def test_sample_is_gray_t_lme_of_the_forward_flow_from_t_minus_1_and_mask_t(synthetic_dataset, tmp_path):
    dataset = read_manifest(synthetic_dataset)
    settings = FeatureSettings(flow="ground_truth", egc=False)
    samples = MarvisSamples([dataset], "val", settings, tmp_path / "cache")
    assert len(samples) == 3  # pairs (0, 1), (1, 2), (2, 3) of the one val sequence of 4 frames
    sample = samples[1]  # the pair (1, 2)
    frames = dataset.sequences[2].frames
    gray = cv2.cvtColor(cv2.imread(str(synthetic_dataset / frames[2]["cam0"]["rgb"])), cv2.COLOR_BGR2GRAY)
    mask = cv2.imread(str(synthetic_dataset / frames[2]["cam0"]["mask"]), cv2.IMREAD_UNCHANGED)
    assert sample["input"].shape == (2, 36, 64) and sample["mask"].shape == sample["egc"].shape == (1, 36, 64)
    np.testing.assert_allclose(sample["input"][0].numpy(), gray / 255, atol=1e-6)
    np.testing.assert_array_equal(sample["mask"][0].numpy(), (mask == 255).astype(np.float32))
    lme = LocalMotionEntropy(windows=(7,))
    # The dataset's flow of frame t-1 is the flow t-1 -> t; frame t's own file belongs to the next pair.
    expected = lme(
        torch.from_numpy(read_exr_flow(synthetic_dataset / frames[1]["cam0"]["flow"])).permute(2, 0, 1)[None]
    )[0]
    wrong = lme(torch.from_numpy(read_exr_flow(synthetic_dataset / frames[2]["cam0"]["flow"])).permute(2, 0, 1)[None])[
        0
    ]
    torch.testing.assert_close(sample["input"][1:], expected, atol=2e-3, rtol=1e-3)  # cached as float16
    assert (sample["input"][1:] - wrong).abs().max() > 0.1


def test_features_are_cached_read_back_and_rebuilt_for_other_settings(synthetic_dataset, tmp_path):
    dataset = read_manifest(synthetic_dataset)
    samples = MarvisSamples([dataset], "val", FeatureSettings(), tmp_path / "cache")
    first = samples[0]
    path = samples.cache_path(0)
    assert path.is_file()
    # What the cache holds is what a sample is made of: change the file, and the sample changes.
    with np.load(path) as arrays:
        cached = {name: arrays[name] for name in arrays.files}
    cached["image"] = np.zeros_like(cached["image"])
    np.savez(path, **cached)
    assert samples[0]["input"][0].abs().max() == 0 and first["input"][0].abs().max() > 0
    # Other settings have another key: a new file, built from the frames, with their shape.
    other = MarvisSamples(
        [dataset], "val", FeatureSettings(lme_windows=(5, 9), resolution=(32, 18)), tmp_path / "cache"
    )
    assert other.cache_path(0) != path
    sample = other[0]
    assert other.cache_path(0).is_file() and sample["input"].shape == (3, 18, 32)
    assert sample["input"][0].abs().max() > 0
    # A rebuild with the same manifest but other renders (scene.json records the camera's settings): new features.
    copy = shutil.copytree(synthetic_dataset, tmp_path / "rebuilt")  # the fixture is shared: change a copy
    scene_json = copy / dataset.sequences[2].frames[0]["cam0"]["rgb"].split("/cam0/")[0] / "scene.json"
    scene_json.write_text(scene_json.read_text().replace("{", '{"auto_exposure": {"exposure_ev": 2.0}, ', 1))
    rebuilt, unchanged = (
        read_manifest(copy),
        MarvisSamples([read_manifest(synthetic_dataset)], "val", FeatureSettings(), tmp_path / "cache"),
    )
    assert rebuilt.manifest_sha256 == dataset.manifest_sha256 and rebuilt.build_sha256 != dataset.build_sha256
    again = MarvisSamples([rebuilt], "val", FeatureSettings(), tmp_path / "cache")
    assert unchanged.cache_path(0) == path and again.cache_path(0) != path
    assert again[0]["input"][0].abs().max() > 0  # computed from the frames, not the zeroed file


def test_epipolar_map_is_larger_in_the_water_where_cam1_is_shifted_off_the_epipolar_line(tmp_path):
    root = write_dataset(tmp_path / "d", splits=("train",), n_frames=2, width=192, height=108)
    samples = MarvisSamples([read_manifest(root)], "train", FeatureSettings(), tmp_path / "cache")
    sample = samples[0]
    egc, mask = sample["egc"][0], sample["mask"][0] > 0
    assert (egc[mask] > 0).sum() >= 3 and (egc[~mask] > 0).sum() >= 3
    assert egc[mask][egc[mask] > 0].median() > 0.5 > egc[~mask][egc[~mask] > 0].median()


def sample_arrays(seed=0, height=12, width=16):
    rng = np.random.default_rng(seed)
    return {
        "image": (rng.random((1, height, width)) * 255).astype(np.uint8),
        "lme": rng.random((1, height, width)).astype(np.float16),
        "mask": (rng.random((height, width)) < 0.5).astype(np.uint8),
        "egc": rng.random((height, width)).astype(np.float16),
    }


def test_augmentation_flips_every_map_together_and_jitters_only_gray():
    arrays = sample_arrays()
    flip_only = Augmentation(
        gain=(1, 1), bias=(0, 0), gamma=(1, 1), noise_std=(0, 0), blur_probability=0, flip_probability=1
    )
    flipped = flip_only(arrays, np.random.default_rng(0))
    for name in ("lme", "mask", "egc"):
        np.testing.assert_array_equal(flipped[name], arrays[name][..., ::-1])
    np.testing.assert_allclose(flipped["image"], arrays["image"][..., ::-1] / 255, atol=1e-6)
    jitter_only = Augmentation(flip_probability=0, blur_probability=1)
    jittered = jitter_only(arrays, np.random.default_rng(1))
    for name in ("lme", "mask", "egc"):
        np.testing.assert_array_equal(jittered[name], arrays[name])
    assert jittered["image"].min() >= 0 and jittered["image"].max() <= 1
    assert np.abs(jittered["image"] - arrays["image"] / 255).mean() > 0.01


def test_the_lme_of_a_mirrored_or_reversed_flow_is_the_mirrored_or_same_lme():
    # Why a flip may be applied to cached LME maps, and why predict may use the flow 1 -> 0 for frame 0.
    flow = torch.randn(1, 2, 30, 40) * 3
    lme = LocalMotionEntropy(windows=(7,))
    mirrored = torch.stack([-flow[:, 0].flip(-1), flow[:, 1].flip(-1)], dim=1)
    torch.testing.assert_close(lme(mirrored), lme(flow).flip(-1), atol=1e-5, rtol=0)
    torch.testing.assert_close(lme(-flow), lme(flow), atol=1e-5, rtol=0)


def test_augmentation_depends_on_seed_epoch_and_index_only(synthetic_dataset, tmp_path):
    dataset = read_manifest(synthetic_dataset)
    samples = MarvisSamples([dataset], "train", FeatureSettings(), tmp_path / "cache", Augmentation(), seed=3)
    samples.epoch = 1
    first = samples[2]["input"]
    samples[0], samples[5]  # other samples in between do not change sample 2
    torch.testing.assert_close(samples[2]["input"], first, atol=0, rtol=0)
    samples.epoch = 2
    assert not torch.equal(samples[2]["input"], first)


def test_samples_without_lme_maps_flip_and_batch(synthetic_dataset, tmp_path):
    # No LME windows: the flipped, empty LME array must still become a tensor (a negative stride would not).
    settings = FeatureSettings(lme_windows=(), egc=False)
    samples = MarvisSamples(
        [read_manifest(synthetic_dataset)], "train", settings, tmp_path / "cache", Augmentation(flip_probability=1)
    )
    sample = samples[0]
    assert sample["input"].shape == (1, 36, 64) and settings.in_channels == 1


def test_the_lme_settings_reach_the_cached_maps(synthetic_dataset, tmp_path):
    # Bins and magnitude scale decide the maps: the cache holds the LME of the dataset's flow with exactly those.
    dataset = read_manifest(synthetic_dataset)
    settings = FeatureSettings(flow="ground_truth", egc=False, lme_bins=4, lme_scale="p90")
    sample = MarvisSamples([dataset], "val", settings, tmp_path / "cache")[0]
    flow = read_exr_flow(synthetic_dataset / dataset.sequences[2].frames[0]["cam0"]["flow"])
    expected = LocalMotionEntropy(windows=(7,), bins=4, magnitude_scale="p90")(
        torch.from_numpy(flow).permute(2, 0, 1)[None]
    )[0]
    torch.testing.assert_close(sample["input"][1:], expected, atol=2e-3, rtol=1e-3)
    default = MarvisSamples([dataset], "val", FeatureSettings(flow="ground_truth", egc=False), tmp_path / "cache")
    assert (default[0]["input"][1:] - expected).abs().max() > 0.1


def test_raft_weights_are_keyed_by_their_bytes_not_their_path(tmp_path):
    from torchvision.models.optical_flow import raft_small

    torch.manual_seed(0)
    first, second = tmp_path / "a.pt", tmp_path / "b" / "raft.pt"
    second.parent.mkdir()
    torch.save(raft_small(weights=None).state_dict(), first)
    second.write_bytes(first.read_bytes())
    keys = [FeatureSettings(flow="raft_small", flow_weights=str(path)).key() for path in (first, second)]
    assert keys[0] == keys[1]
    torch.save(raft_small(weights=None).state_dict(), second)  # other weights, same path
    assert FeatureSettings(flow="raft_small", flow_weights=str(second)).key() != keys[0]


@pytest.mark.parametrize(
    "options, message",
    [
        ({"lme_scale": "median"}, "lme_scale"),
        ({"lme_bins": 1}, "lme_bins"),
        ({"flow": "raft_small"}, "flow_weights"),
        ({"flow": "dis", "flow_weights": "raft.pt"}, "flow_weights"),
        ({"flow": "raft_small", "flow_weights": "missing.pt"}, "does not exist"),
    ],
)
def test_bad_feature_settings_name_the_field(options, message):
    with pytest.raises(MarvisError, match=message):
        FeatureSettings(**options)


def test_the_command_line_offers_every_flow_front_end_the_features_accept():
    from marvis.cli import FLOW_FRONT_ENDS as CLI_FLOW_FRONT_ENDS
    from marvis.data.features import FLOW_FRONT_ENDS

    assert CLI_FLOW_FRONT_ENDS == FLOW_FRONT_ENDS


def _sequence(sequence_id: str, scene: str, camera: str) -> SequenceEntry:
    return SequenceEntry(
        id=sequence_id, scene=scene, split="train", camera=camera, resolution=(64, 36), calibration={}, frames=()
    )


def test_a_share_of_sequences_keeps_every_scene_and_placement_and_nests():
    sequences = [
        _sequence(f"{scene}_{camera}_{k:02d}", scene, camera)
        for scene, count in (("harbor", 8), ("reef", 3))
        for camera in ("above", "below")
        for k in range(count)
    ]
    chosen = {share: share_of_sequences(sequences, share) for share in (0.1, 0.25, 0.5, 1.0)}
    for share, positions in chosen.items():
        for scene, count in (("harbor", 8), ("reef", 3)):
            for camera in ("above", "below"):
                kept = [k for k in positions if (sequences[k].scene, sequences[k].camera) == (scene, camera)]
                assert len(kept) == max(1, int(share * count + 0.5)), (share, scene, camera)
    assert chosen[1.0] == list(range(len(sequences)))
    assert set(chosen[0.1]) <= set(chosen[0.25]) <= set(chosen[0.5]) <= set(chosen[1.0])
    # The choice follows the ids, not their order in the manifest.
    shuffled = sequences[::-1]
    assert {shuffled[k].id for k in share_of_sequences(shuffled, 0.5)} == {sequences[k].id for k in chosen[0.5]}


def test_samples_of_a_share_come_from_its_sequences_only(tmp_path):
    root = write_dataset(tmp_path / "data", splits=("train",) * 6 + ("val",), n_frames=3)
    dataset = read_manifest(root)
    every = MarvisSamples([dataset], "train", FeatureSettings(), tmp_path / "cache")
    half = MarvisSamples([dataset], "train", FeatureSettings(), tmp_path / "cache", share=0.5)
    assert len(every) == 6 * 2
    ids = [half.sequence_of(i).id for i in range(len(half))]
    assert len(set(ids)) == 4 and len(half) == 4 * 2  # 2 of the 3 above and 2 of the 3 below, every pair of each
    assert sorted(Counter(half.sequence_of(i).camera for i in range(len(half))).values()) == [4, 4]
    with pytest.raises(MarvisError, match=r"train_share must be in \(0, 1\]"):
        MarvisSamples([dataset], "train", FeatureSettings(), tmp_path / "cache", share=0.0)
