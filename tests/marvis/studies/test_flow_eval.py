"""marvis flow-eval: EPE against analytic flow, the region split, the oracle, bad names, the report and timing."""

import json
import re

import cv2
import numpy as np
import pytest
import torch
from torchvision.models.optical_flow import raft_small

from marvis.errors import MarvisError
from marvis.nn.flow import read_flow_exr
from marvis.studies.flow_eval import (
    DEFAULT_ESTIMATORS,
    OUTLIER_PX,
    evaluate_flow,
    format_flow_report,
    pair_starts,
    time_estimators,
    write_flow_report,
)
from tests.marvis.synthetic_dataset import WATER_ROW_FRACTION, write_exr

MARGIN = 16
LAYERS = (("rgb", "png"), ("mask", "png"), ("labels", "png"), ("depth", "exr"), ("flow", "exr"))


def write_translation_dataset(root, dx: float, dy: float, width: int = 128, height: int = 96, frames: int = 3):
    """One test sequence whose texture moves by (dx, dy) px a frame in both cameras: the exact flow is (dx, dy)
    at every pixel. Frames are crops of a larger warped texture, so no border is reflected or padded."""
    rng = np.random.default_rng(7)
    texture = cv2.GaussianBlur(rng.random((height + 2 * MARGIN, width + 2 * MARGIN)), (0, 0), 2.0)
    texture = cv2.normalize(texture, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    mask = np.zeros((height, width), np.uint8)
    mask[height // 2 :] = 255
    entries = []
    for index in range(frames):
        shift = np.float32([[1, 0, index * dx], [0, 1, index * dy]])
        moved = cv2.warpAffine(texture, shift, texture.shape[::-1], flags=cv2.INTER_CUBIC)
        image = moved[MARGIN : MARGIN + height, MARGIN : MARGIN + width]  # the moved texture's border stays outside
        entry = {"index": index, "timestamp_ns": index * 33_333_333}
        for camera in ("cam0", "cam1"):
            names = {layer: f"shift/seq_0000/{camera}/{layer}/{index:06d}.{ext}" for layer, ext in LAYERS}
            for name in names.values():
                (root / name).parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / names["rgb"]), cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
            cv2.imwrite(str(root / names["mask"]), mask)
            cv2.imwrite(str(root / names["labels"]), (mask > 0).astype(np.uint16))
            write_exr(root / names["depth"], {"Z": np.full((height, width), 10.0)})
            write_exr(root / names["flow"], {"u": np.full((height, width), dx), "v": np.full((height, width), dy)})
            entry[camera] = names
        entries.append(entry)
    (root / "shift/seq_0000/scene.json").write_text(json.dumps({"parameters": {"drawn": {"rig": {"camera": "above"}}}}))
    K = [[128.0, 0.0, 63.5], [0.0, 128.0, 47.5], [0.0, 0.0, 1.0]]
    sequence = {
        "id": "shift/seq_0000", "scene": "shift", "split": "test", "seed": 7, "fps": 30, "resolution": [width, height],
        "calibration": {"K0": K, "K1": K, "T_cam1_cam0": np.eye(4).tolist(), "baseline_m": 0.12},
        "files": {"scene": "shift/seq_0000/scene.json"}, "frames": entries,
    }  # fmt: skip
    manifest = {"format": "aquasim.dataset", "version": 1, "generator": {"aquasim": "test"},
                "classes": {"0": "real", "1": "virtual"}, "sequences": [sequence]}  # fmt: skip
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


@pytest.mark.parametrize("dx, dy", [(1.5, -0.75), (2.0, 1.0)], ids=["sub-pixel", "integer"])
def test_every_estimator_recovers_a_known_translation(tmp_path, dx, dy):
    root = write_translation_dataset(tmp_path / "shift", dx, dy)
    report = evaluate_flow([root], "test", (), DEFAULT_ESTIMATORS, progress=False)
    # The no-motion reference is off by the translation's length everywhere; every estimator must do far better.
    assert report["estimators"]["zero"]["overall"]["all"]["epe"] == pytest.approx(np.hypot(dx, dy), rel=1e-6)
    for name in (name for name in DEFAULT_ESTIMATORS if name != "zero"):
        overall = report["estimators"][name]["overall"]
        assert overall["all"]["pixels"] == 2 * 2 * 128 * 96, name  # 2 pairs, 2 cameras
        assert overall["real"]["pixels"] == overall["virtual"]["pixels"] == 2 * 2 * 128 * 48, name
        for region in ("all", "real", "virtual"):
            assert overall[region]["epe"] < 0.25, (name, region, overall[region]["epe"])
            assert overall[region]["outliers"] == 0, (name, region)


def real_flow_only(gray_prev, gray_curr, flow_exr=None):
    """The exact flow on the synthetic dataset's real rows (its upper part) and zero on its water."""
    flow = read_flow_exr(flow_exr)
    flow[int(flow.shape[0] * WATER_ROW_FRACTION) :] = 0
    return flow


def test_the_region_split_counts_each_pixel_where_its_mask_says(synthetic_dataset):
    report = evaluate_flow([synthetic_dataset], "all", (), [("real_only", real_flow_only)], progress=False)
    result = report["estimators"]["real_only"]
    # 4 sequences of 4 frames: 3 pairs each, in 2 cameras; 64x36 frames, rows 18 and below are water.
    assert result["pairs"] == 4 * 3 * 2
    overall = result["overall"]
    assert overall["real"]["pixels"] == overall["virtual"]["pixels"] == 24 * 18 * 64
    assert overall["real"]["epe"] == 0 and overall["real"]["outliers"] == 0
    # With zero flow on the water the EPE is the length of the true flow there, read here from the files.
    lengths = []
    for sequence in json.loads((synthetic_dataset / "manifest.json").read_text())["sequences"]:
        for frame in sequence["frames"][:-1]:
            for camera in ("cam0", "cam1"):
                truth = read_flow_exr(synthetic_dataset / frame[camera]["flow"])[18:]
                lengths.append(np.hypot(truth[..., 0], truth[..., 1]))
    lengths = np.concatenate([length.ravel() for length in lengths])
    assert overall["virtual"]["epe"] == pytest.approx(lengths.mean(), rel=1e-6)
    assert overall["virtual"]["outliers"] == pytest.approx(np.mean(lengths > OUTLIER_PX))
    assert overall["all"]["epe"] == pytest.approx(lengths.mean() / 2, rel=1e-6)
    # Cameras alternate above and below; each sequence keeps its own numbers.
    assert {name: summary["real"]["pixels"] for name, summary in result["per_camera"].items()} == {
        "above": 12 * 18 * 64,
        "below": 12 * 18 * 64,
    }
    assert [row["sequence"] for row in result["per_sequence"]] == [f"synthetic/seq_{k:04d}" for k in range(4)]
    assert [row["camera"] for row in result["per_sequence"]] == ["above", "below", "above", "below"]
    assert all(row["pairs"] == 6 and row["real"]["epe"] == 0 for row in result["per_sequence"])
    means = result["sequence_means"]["virtual"]
    assert means["sequences"] == 4
    assert means["epe"] == pytest.approx(np.mean([row["virtual"]["epe"] for row in result["per_sequence"]]))


def test_a_non_finite_estimate_is_counted_and_scored_as_zero_flow(synthetic_dataset):
    def no_estimate_on_real_rows(gray_prev, gray_curr, flow_exr=None):
        flow = read_flow_exr(flow_exr)
        flow[: int(flow.shape[0] * WATER_ROW_FRACTION)] = np.nan
        return flow

    report = evaluate_flow([synthetic_dataset], "val", (), [("holes", no_estimate_on_real_rows)], progress=False)
    result = report["estimators"]["holes"]
    assert result["nonfinite_pixels"] == 3 * 2 * 18 * 64
    # The synthetic shore moves by (-1, 0): zero flow there is 1 px off.
    assert result["overall"]["real"]["epe"] == pytest.approx(1.0) and result["overall"]["virtual"]["epe"] == 0


def test_the_oracle_has_no_error_and_splits_and_scenes_select_sequences(synthetic_dataset):
    report = evaluate_flow([synthetic_dataset], "test", ("synthetic",), ["ground_truth"], progress=False)
    result = report["estimators"]["ground_truth"]
    assert [row["split"] for row in result["per_sequence"]] == ["test"]
    assert result["pairs"] == 3 * 2
    for region in ("all", "real", "virtual"):
        assert result["overall"][region]["epe"] == 0 and result["overall"][region]["outliers"] == 0


def test_pairs_per_sequence_and_cameras_can_be_limited(synthetic_dataset):
    assert pair_starts(10, None) == list(range(9))
    assert pair_starts(10, 3) == [0, 4, 8]
    assert pair_starts(3, 5) == [0, 1]
    report = evaluate_flow(
        [synthetic_dataset], "train", (), ["ground_truth"], cameras=("cam1",), max_pairs_per_sequence=2, progress=False
    )
    assert report["estimators"]["ground_truth"]["pairs"] == 2 * 2  # 2 train sequences, 2 pairs, one camera


@pytest.mark.parametrize(
    "estimators, options, message",
    [
        (["dis_fast", "lucas_kanade"], {}, "unknown flow estimator 'lucas_kanade'; choose from zero, dis_ultrafast"),
        (["dis_fast", "dis_fast"], {}, "dis_fast are listed more than once"),
        (["raft_small"], {}, "raft_small needs its weights"),
        (["raft_small"], {"raft_weights": "missing.pt"}, "raft_small: RAFT-small weights file missing.pt does not"),
        ([], {}, "no flow estimators given"),
        (["dis_fast"], {"split": "tset"}, "split must be one of train, val, test or all, got 'tset'"),
        (["dis_fast"], {"scenes": ("harbour",)}, "scenes ['harbour'] are not in the datasets"),
        (["dis_fast"], {"max_pairs_per_sequence": 0}, "max_pairs_per_sequence must be >= 1"),
    ],
)
def test_bad_requests_fail_at_once_in_one_line(synthetic_dataset, estimators, options, message):
    arguments = {"split": "test", "scenes": (), **options}
    with pytest.raises(MarvisError, match=re.escape(message)) as caught:
        evaluate_flow([synthetic_dataset], arguments.pop("split"), arguments.pop("scenes"), estimators, **arguments)
    assert "\n" not in str(caught.value)


def test_the_report_is_json_and_markdown(synthetic_dataset, tmp_path):
    report = evaluate_flow([synthetic_dataset], "val", (), ["dis_fast", "ground_truth"], progress=False)
    report["timing"] = time_estimators(["dis_fast"], width=96, height=64, frames=3)
    write_flow_report(report, tmp_path / "flow.json", tmp_path / "flow.md")
    assert json.loads((tmp_path / "flow.json").read_text()) == json.loads(json.dumps(report))
    markdown = (tmp_path / "flow.md").read_text()
    assert markdown == format_flow_report(report)
    oracle_row = next(line for line in markdown.splitlines() if line.startswith("| ground_truth | 6 |"))
    assert oracle_row.split(" | ")[2:5] == ["0.000", "0.000", "0.000"]
    assert "not of the reflected or refracted image" in markdown
    assert "| dis_fast | above |" in markdown and "Time per frame pair at 96x64" in markdown


def test_timing_reports_each_estimator_and_restores_the_thread_settings():
    threads = cv2.getNumThreads(), torch.get_num_threads()
    timing = time_estimators(["dis_ultrafast", "pcaflow", "ground_truth"], width=96, height=64, frames=3, threads=1)
    assert (cv2.getNumThreads(), torch.get_num_threads()) == threads
    assert timing["pairs"] == 2 and timing["cpu_clock"] == "thread"
    assert set(timing["estimators"]) == {"dis_ultrafast", "pcaflow"} and "ground_truth" in timing["skipped"]
    for result in timing["estimators"].values():
        assert len(result["cpu_ms_per_pair"]) == 2 and result["cpu_ms"] > 0 and result["wall_ms"] > 0
    frames = [np.zeros((64, 80), np.uint8)] * 2
    assert time_estimators(["dis_fast"], gray_frames=frames)["width"] == 80
    with pytest.raises(MarvisError, match="frames >= 2"):
        time_estimators(["dis_fast"], frames=1)


def test_raft_small_is_scored_from_a_weights_file(synthetic_dataset, tmp_path):
    torch.manual_seed(0)
    weights = tmp_path / "raft_small.pt"
    torch.save(raft_small(weights=None).state_dict(), weights)
    report = evaluate_flow(
        [synthetic_dataset], "test", (), ["raft_small"], raft_weights=weights, cameras=("cam0",),
        max_pairs_per_sequence=1, progress=False,
    )  # fmt: skip
    overall = report["estimators"]["raft_small"]["overall"]
    assert overall["all"]["pixels"] == 64 * 36 and np.isfinite(overall["all"]["epe"])
