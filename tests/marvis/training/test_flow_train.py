"""RAFT-small training on synthetic flow datasets: the loss by hand, virtual pixels ignored, padding, flips,
a translation learnt, resume, the shipped state_dict, refused settings."""

import csv
from dataclasses import replace

import cv2
import numpy as np
import pytest
import torch

from marvis.data.manifest import parse_resolution, read_manifest
from marvis.errors import MarvisError
from marvis.nn.flow import RAFTSmallFlow, read_flow_exr
from marvis.training.flow_train import (
    METRIC_COLUMNS,
    FlowAugmentation,
    FlowPairs,
    FlowTrainConfig,
    flow_config_with_overrides,
    read_flow_config_file,
    sequence_loss,
    train_flow,
    training_sample,
)
from tests.marvis.synthetic_dataset import write_dataset

N_FRAMES = 4  # synthetic_dataset's default: 3 pairs per camera and sequence


def tiny_flow_config(dataset, out, **changes) -> FlowTrainConfig:
    settings = dict(
        data=(str(dataset),),
        out=str(out),
        iterations=4,
        batch_size=2,
        crop=(128, 128),
        train_updates=2,
        eval_updates=2,
        val_every=2,
        threads=1,
        progress=False,
    )
    return FlowTrainConfig(**{**settings, **changes})


@pytest.fixture(scope="module")
def flow_run(synthetic_dataset, tmp_path_factory):
    """An uninterrupted 4-step run on the 64x36 synthetic dataset: (config, FlowTrainResult)."""
    config = tiny_flow_config(synthetic_dataset, tmp_path_factory.mktemp("flow") / "run")
    return config, train_flow(config)


def test_sequence_loss_is_the_gamma_weighted_mean_l1_over_weighted_pixels():
    target = torch.zeros(1, 2, 1, 2)
    first = torch.tensor([[[[1.0, 5.0]], [[-2.0, 7.0]]]])  # L1 per pixel: 3 and 12
    second = torch.tensor([[[[0.5, 9.0]], [[0.0, 9.0]]]])  # 0.5 and 18
    both = torch.ones(1, 1, 2)
    assert sequence_loss([first, second], target, both, 0.8).item() == pytest.approx(0.8 * 7.5 + 9.25)
    only_first_pixel = torch.tensor([[[1.0, 0.0]]])
    target[0, :, 0, 1] = float("nan")  # an unweighted pixel's target never reaches the loss
    assert sequence_loss([first, second], target, only_first_pixel, 0.8).item() == pytest.approx(0.8 * 3 + 0.5)
    assert sequence_loss([first], target, torch.zeros(1, 1, 2), 0.8).item() == 0


@pytest.mark.parametrize("virtual", ["ignore", "surface"])
def test_virtual_pixels_carry_no_loss_and_no_gradient_when_ignored(synthetic_dataset, tmp_path, virtual):
    config = tiny_flow_config(synthetic_dataset, tmp_path, virtual=virtual, augment=False)
    pairs = FlowPairs([read_manifest(synthetic_dataset)], "train", cameras=("cam0",))
    sample = training_sample(pairs, 0, config, np.random.default_rng(0))
    sequence = read_manifest(synthetic_dataset).sequences[0]
    virtual_mask = cv2.imread(str(synthetic_dataset / sequence.frames[0]["cam0"]["mask"]), cv2.IMREAD_GRAYSCALE) == 255
    truth = torch.from_numpy(sample["flow"])[None]
    wrong = np.zeros((128, 128), bool)
    wrong[:36, :64] = virtual_mask  # the 64x36 frame sits top-left of the padded crop
    prediction = (truth + 3 * torch.from_numpy(wrong)).requires_grad_()
    loss = sequence_loss([prediction], truth, torch.from_numpy(sample["weight"])[None], config.gamma)
    loss.backward()
    if virtual == "ignore":
        assert loss.item() == 0 and not prediction.grad.any()
    else:  # |3| + |3| at every virtual pixel, averaged over all pixels of the frame
        assert loss.item() == pytest.approx(6 * virtual_mask.mean(), rel=1e-6)
        assert prediction.grad[0, :, wrong].abs().min() > 0


def test_a_frame_smaller_than_the_crop_is_padded_with_its_edges_and_zero_weight(synthetic_dataset, tmp_path):
    config = tiny_flow_config(synthetic_dataset, tmp_path, augment=False, crop=(128, 136))
    pairs = FlowPairs([read_manifest(synthetic_dataset)], "train", cameras=("cam1",))
    sample = training_sample(pairs, 1, config, np.random.default_rng(0))
    views = [frame["cam1"] for frame in read_manifest(synthetic_dataset).sequences[0].frames[1:3]]
    grays = [cv2.cvtColor(cv2.imread(str(synthetic_dataset / v["rgb"])), cv2.COLOR_BGR2GRAY) / 255 for v in views]
    flow = read_flow_exr(synthetic_dataset / views[0]["flow"])
    assert sample["frames"].shape == (2, 136, 128) and sample["weight"].shape == (136, 128)
    for frame, gray in zip(sample["frames"], grays, strict=True):
        np.testing.assert_allclose(frame[:36, :64], gray, atol=1e-6)
        np.testing.assert_allclose(frame[36:, :64], np.broadcast_to(gray[35], (100, 64)), atol=1e-6)
        np.testing.assert_allclose(frame[:36, 64:], np.broadcast_to(gray[:, 63:], (36, 64)), atol=1e-6)
    np.testing.assert_array_equal(sample["flow"][:, :36, :64], flow.transpose(2, 0, 1))
    assert sample["weight"][:36, :64].all() and not sample["weight"][36:].any() and not sample["weight"][:, 64:].any()


def test_a_flip_mirrors_frames_flow_and_weights_and_negates_u():
    rng = np.random.default_rng(3)
    frames, flow, weight = rng.random((2, 8, 16), np.float32), rng.normal(size=(8, 16, 2)), rng.random((8, 16)) > 0.5
    plain = FlowAugmentation(gain=(1, 1), bias=(0, 0), gamma=(1, 1), noise_std=(0, 0), flip_probability=1)
    flipped_frames, flipped_flow, flipped_weight = plain(frames, flow, weight, rng)
    np.testing.assert_allclose(flipped_frames, frames[:, :, ::-1], atol=1e-6)
    np.testing.assert_array_equal(flipped_flow[..., 0], -flow[:, ::-1, 0])
    np.testing.assert_array_equal(flipped_flow[..., 1], flow[:, ::-1, 1])
    np.testing.assert_array_equal(flipped_weight, weight[:, ::-1])
    brighter = replace(plain, gain=(2, 2), flip_probability=0)(frames, flow, weight, rng)[0]
    np.testing.assert_allclose(brighter, np.minimum(2 * frames, 1), atol=1e-6)


def test_pairs_cover_the_chosen_split_scenes_and_cameras(tmp_path):
    root = write_dataset(tmp_path / "data", splits=("train", "train", "val", "train"), scenes=("a", "b", "a", "a"))
    datasets = [read_manifest(root)]
    assert len(FlowPairs(datasets, "train")) == 3 * 2 * (N_FRAMES - 1)
    assert len(FlowPairs(datasets, "train", scenes=("a",))) == 2 * 2 * (N_FRAMES - 1)
    assert len(FlowPairs(datasets, "train", scenes=("b",), cameras=("cam0",))) == N_FRAMES - 1
    with pytest.raises(MarvisError, match=r"scenes \['c'\] are not in the datasets"):
        FlowPairs(datasets, "train", scenes=("c",))
    with pytest.raises(MarvisError, match="no val flow pairs"):
        FlowPairs(datasets, "val", scenes=("b",))


def test_training_learns_a_constant_translation(synthetic_dataset, tmp_path):
    """The synthetic shore pans by u = -1 px everywhere real: a zero-flow guess has real EPE exactly 1."""
    config = tiny_flow_config(
        synthetic_dataset, tmp_path / "run", iterations=30, val_every=30, train_updates=4, eval_updates=4,
        virtual="ignore", augment=False,
    )  # fmt: skip
    row = train_flow(config).history[-1]
    assert row["val_epe_real"] < 0.5


def test_a_run_writes_metrics_curves_and_checkpoints(flow_run):
    config, result = flow_run
    rows = list(csv.DictReader((result.last_checkpoint.parent / "metrics.csv").open()))
    assert [int(r["step"]) for r in rows] == [2, 4] and list(rows[0]) == METRIC_COLUMNS
    assert all(float(r["val_epe_real"]) > 0 and float(r["val_epe_virtual"]) > 0 for r in rows)
    curves = cv2.imread(str(result.last_checkpoint.parent / "curves.png"))
    assert curves is not None and curves.shape[0] > 100
    last = torch.load(result.last_checkpoint, map_location="cpu", weights_only=True)
    best = torch.load(result.best_checkpoint, map_location="cpu", weights_only=True)
    assert last["step"] == 4 and last["train_config"]["crop"] == (128, 128)
    best_epe = min(r["val_epe_real"] for r in result.history)
    assert best["best_val_epe_real"] == best_epe == best["history"][-1]["val_epe_real"]


def test_the_weights_file_loads_into_raft_small_flow_and_scores_the_best_val_epe(flow_run, synthetic_dataset):
    config, result = flow_run
    front_end = RAFTSmallFlow(weights=result.weights, flow_updates=config.eval_updates)
    errors = []
    for sequence in read_manifest(synthetic_dataset).sequences:
        if sequence.split != "val":
            continue
        for camera in config.cameras:
            for previous, current in zip(sequence.frames[:-1], sequence.frames[1:], strict=True):
                gray = [
                    cv2.cvtColor(cv2.imread(str(synthetic_dataset / f[camera]["rgb"])), cv2.COLOR_BGR2GRAY)
                    for f in (previous, current)
                ]
                truth = read_flow_exr(synthetic_dataset / previous[camera]["flow"])
                error = np.linalg.norm(front_end(*gray) - truth, axis=-1)
                real = cv2.imread(str(synthetic_dataset / previous[camera]["mask"]), cv2.IMREAD_GRAYSCALE) == 0
                errors.append(error[real])
    best = min(row["val_epe_real"] for row in result.history)
    assert np.concatenate(errors).mean() == pytest.approx(best, rel=1e-4)


def test_a_resumed_run_ends_where_an_uninterrupted_one_does(flow_run, tmp_path):
    config, result = flow_run
    interrupted = replace(config, out=str(tmp_path / "run"), stop_at=2)
    assert [row["step"] for row in train_flow(interrupted).history] == [2]
    resumed = train_flow(replace(interrupted, stop_at=None, resume=True))
    timing = {"step_s", "elapsed_s"}
    assert [{k: v for k, v in row.items() if k not in timing} for row in resumed.history] == [
        {k: v for k, v in row.items() if k not in timing} for row in result.history
    ]
    for name, value in result.network.state_dict().items():
        torch.testing.assert_close(resumed.network.state_dict()[name], value, rtol=0, atol=0)


def test_resume_refuses_a_missing_checkpoint_and_changed_settings(flow_run, tmp_path):
    config, result = flow_run
    with pytest.raises(MarvisError, match="does not exist"):
        train_flow(replace(config, out=str(tmp_path / "none"), resume=True))
    with pytest.raises(MarvisError, match="virtual='surface'"):
        train_flow(replace(config, virtual="ignore", resume=True))


def test_resume_after_the_dataset_changed_is_refused(tmp_path):
    dataset = write_dataset(tmp_path / "data", splits=("train", "val"), n_frames=2)
    config = tiny_flow_config(dataset, tmp_path / "run", iterations=2, stop_at=1, val_every=1)
    train_flow(config)
    # Re-rendered with the same manifest but another scene.json (another camera exposure): refused.
    scene_json = next(dataset.rglob("scene.json"))
    scene_json.write_text(scene_json.read_text() + "\n")
    with pytest.raises(MarvisError, match="manifests or scene.json files differ"):
        train_flow(replace(config, stop_at=None, resume=True))


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"data": ()}, "--data"),
        ({"iterations": 0}, "iterations"),
        ({"batch_size": 0}, "batch_size"),
        ({"train_updates": 0}, "train_updates"),
        ({"crop": (120, 128)}, "crop"),
        ({"crop": (256, 64)}, "crop"),
        ({"lr": 0.0}, "lr"),
        ({"weight_decay": -1.0}, "weight_decay"),
        ({"gamma": 1.5}, "gamma"),
        ({"max_flow": 0.0}, "max_flow"),
        ({"virtual": "reflected"}, "virtual"),
        ({"cameras": ("cam2",)}, "cameras"),
        ({"cameras": ("cam0", "cam0")}, "cameras"),
        ({"threads": 0}, "threads"),
        ({"device": "tpu"}, "--device"),
    ],
)
def test_bad_settings_are_refused_in_one_line(changes, field):
    with pytest.raises(MarvisError, match=field) as refused:
        FlowTrainConfig(**{"data": ("somewhere",), **changes})
    assert "\n" not in str(refused.value)


def test_config_files_and_command_line_values(tmp_path):
    path = tmp_path / "flow.toml"
    path.write_text('data = ["a"]\ncrop = [192, 128]\nvirtual = "ignore"\n')
    config = flow_config_with_overrides(read_flow_config_file(path), crop=parse_resolution("256x128", "crop"), lr=None)
    assert config.crop == (256, 128) and config.virtual == "ignore" and config.data == ("a",)
    path.write_text("epochs = 3\n")
    with pytest.raises(MarvisError, match=r"unknown flow training settings \['epochs'\]"):
        read_flow_config_file(path)
    with pytest.raises(MarvisError, match="WIDTHxHEIGHT"):
        parse_resolution("256", "crop")
