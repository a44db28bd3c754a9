"""How well each candidate cue alone tells virtual from real pixels, by viewpoint and look, and what it costs.

Every cue of marvis.nn.cues (and the paper's LME as the baseline) is scored as a dense map on frame 0 of cam0 of
every sequence: the ROC AUC of the map as a score for "virtual" (scikit-learn's roc_auc_score; 0.5 says nothing,
under 0.5 points the wrong way), on the seen and on the unseen looks, by the viewpoint groups of `marvis results`,
with the number of sequences and pixels behind each figure. Then each cue's CPU time on one thread for one
960x540 frame pair (frame 0 and 1 of cam0 and frame 0 of cam1 of the first sequence, upscaled), stage by stage:
the flow a cue needs is its own row (DIS), so a cue's total is its row plus the flow's.

Cues: lme_dis / lme_exact (LME 7x7, 8 bins, scale max, of DIS and of the dataset's flow), flow_magnitude (DIS),
lr_disagreement (SGBM both ways through the calibration's rectification; unmatched pixels count as 8 px, as 0 in
lr_disagreement_matched, and lr_unmatched is the unmatched mask alone), epipolar_residual (SIFT matches' epipolar
distance, nearest match), gyro_residual / homography_residual (|DIS flow - the flow of the gyroscope's rotation or
of a RANSAC homography|) with their LMEs (*_lme), and the means over the first three pairs (frames 0..3) of the
LME and of the homography residual (*_mean3).

Run: .venv/bin/python bench/cue_separability.py --data data/dataset_cues --out studies/cues/results.json
"""

import argparse
import json
import platform
import sys
import time
from collections import defaultdict
from datetime import date
from pathlib import Path

import cv2
import numpy as np
import OpenEXR
import torch
import yaml
from sklearn.metrics import roc_auc_score

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from marvis.data.features import read_bgr  # noqa: E402
from marvis.data.manifest import read_manifest  # noqa: E402
from marvis.errors import MarvisError  # noqa: E402
from marvis.nn import cues  # noqa: E402
from marvis.nn.flow import make_flow_front_end  # noqa: E402
from marvis.nn.lme import LocalMotionEntropy  # noqa: E402
from marvis.studies.results import group_order, view_bin  # noqa: E402

UNSEEN_LOOKS = ("pond", "lake_dusk", "rock_cove")  # the held-out looks of the horizon and hull sets
TEMPORAL_PAIRS = 3
COST_SIZE = (960, 540)
COST_REPEATS = 3


class Rig:
    """One sequence's calibration as the cues read it: intrinsics, lens, stereo extrinsics, IMU mounting."""

    def __init__(self, calibration: dict, calib_yaml: Path, size: tuple[int, int]):
        camchain = yaml.safe_load(calib_yaml.read_text())
        self.K0, self.K1 = np.array(calibration["K0"]), np.array(calibration["K1"])
        self.D0, self.D1 = calibration.get("D0"), calibration.get("D1")
        self.T_cam1_cam0 = np.array(calibration["T_cam1_cam0"])
        self.T_cam0_imu = np.array(camchain["cam0"]["T_cam_imu"])
        self.size = size
        self.rectification = cues.stereo_rectification(self.K0, self.K1, self.T_cam1_cam0, self.D0, self.D1, size)

    def scaled(self, size: tuple[int, int]) -> "Rig":
        """The same rig at another resolution (intrinsics scaled; lens and extrinsics as they are)."""
        scale = np.diag([size[0] / self.size[0], size[1] / self.size[1], 1.0])
        other = object.__new__(Rig)
        other.__dict__.update(self.__dict__, K0=scale @ self.K0, K1=scale @ self.K1, size=size)
        other.rectification = cues.stereo_rectification(other.K0, other.K1, other.T_cam1_cam0, other.D0, other.D1, size)
        return other


class CueMaps:
    """Computes every cue of one frame pair; each method one stage, so the bench times them one by one."""

    def __init__(self):
        self.dis = make_flow_front_end("dis")
        self.lme = LocalMotionEntropy(windows=(7,), bins=8, magnitude_scale="max")

    def entropy(self, flow: np.ndarray) -> np.ndarray:
        return self.lme(torch.from_numpy(np.ascontiguousarray(flow, dtype=np.float32)).permute(2, 0, 1)[None])[
            0, 0
        ].numpy()

    def flow(self, gray_t, gray_next):
        return self.dis(gray_t, gray_next)

    def stereo(self, gray0, gray1, rig: Rig) -> dict:
        """The disagreement with unmatched pixels (SGBM leaves the sky and flat water) counted suspect and trusted."""
        disagreement = cues.left_right_disagreement(gray0, gray1, rig.rectification, unmatched=np.nan)
        unmatched = np.isnan(disagreement)
        return {
            "lr_disagreement": np.where(unmatched, cues.UNMATCHED_DISAGREEMENT_PX, disagreement),
            "lr_disagreement_matched": np.where(unmatched, 0.0, disagreement),
            "lr_unmatched": unmatched.astype(np.float32),
        }

    def epipolar(self, gray0, gray1, rig: Rig) -> dict:
        return {
            "epipolar_residual": cues.dense_epipolar_residual(
                gray0, gray1, rig.K0, rig.K1, rig.T_cam1_cam0, rig.D0, rig.D1
            )
        }

    def gyro(self, flow, R_b1_b0, rig: Rig) -> dict:
        residual = cues.flow_residual(flow, self.rotation(R_b1_b0, rig))
        return {"gyro_residual": cues.magnitude(residual), "gyro_residual_lme": self.entropy(residual)}

    def rotation(self, R_b1_b0, rig: Rig) -> np.ndarray:
        return cues.rotation_flow(cues.camera_rotation(R_b1_b0, rig.T_cam0_imu), rig.K0, rig.size, rig.D0)

    def homography(self, flow) -> dict:
        residual = cues.flow_residual(flow, cues.homography_flow(flow))
        return {"homography_residual": cues.magnitude(residual), "homography_residual_lme": self.entropy(residual)}


def gray(dataset, files: dict) -> np.ndarray:
    return cv2.cvtColor(read_bgr(dataset.path(files["rgb"])), cv2.COLOR_BGR2GRAY)


def read_depth(path: Path) -> np.ndarray:
    """A dataset depth EXR (channel Z, metres, inf where nothing) as H x W float32."""
    with OpenEXR.File(str(path), separate_channels=True) as exr:
        return exr.channels()["Z"].pixels.astype(np.float32)


def read_gyroscope(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """EuRoC imu0.csv: timestamps [ns] and the N x 3 body rates [rad/s]."""
    table = np.loadtxt(path, delimiter=",", comments="#", dtype=np.float64)
    return table[:, 0].astype(np.int64), table[:, 1:4]


def sequence_cues(maker: CueMaps, dataset, sequence, files: dict) -> tuple[dict, np.ndarray, list]:
    """Every cue at frame 0 of cam0 ({name: H x W}), the virtual mask, and a check of the gyroscope: the median
    length on real pixels at a finite depth of the dataset's flow, and of what is left once the rotation of the
    noisy gyroscope (imu0.csv, what the cues use) and of the noise-free one (imu0_gt.csv) is out."""
    frames = sequence.frames
    grays = [gray(dataset, frame["cam0"]) for frame in frames[: TEMPORAL_PAIRS + 1]]
    right = gray(dataset, frames[0]["cam1"])
    rig = Rig(sequence.calibration, dataset.path(files["calib"]), sequence.resolution)
    times, rates = read_gyroscope(dataset.path(files["imu"]))
    flows = [maker.flow(a, b) for a, b in zip(grays, grays[1:])]
    entropies = [maker.entropy(f) for f in flows]
    residuals = [maker.homography(f)["homography_residual"] for f in flows]
    R_b1_b0 = cues.integrate_gyroscope(times, rates, frames[0]["timestamp_ns"], frames[1]["timestamp_ns"])
    exact = make_flow_front_end("ground_truth")(*grays[:2], flow_exr=dataset.path(frames[0]["cam0"]["flow"]))
    maps = {
        "lme_dis": entropies[0],
        "lme_exact": maker.entropy(exact),
        "flow_magnitude": cues.magnitude(flows[0]),
        **maker.stereo(grays[0], right, rig),
        **maker.epipolar(grays[0], right, rig),
        **maker.gyro(flows[0], R_b1_b0, rig),
        **maker.homography(flows[0]),
        "lme_dis_mean3": cues.temporal_mean(entropies),
        "homography_residual_mean3": cues.temporal_mean(residuals),
    }
    mask = cv2.imread(str(dataset.path(frames[0]["cam0"]["mask"])), cv2.IMREAD_GRAYSCALE) > 127
    # the renderer's flow is 0 on the sky (no surface there), so the check keeps real pixels at a finite depth
    real = ~mask & np.isfinite(read_depth(dataset.path(frames[0]["cam0"]["depth"])))
    times, rates = read_gyroscope(dataset.path(files["imu_gt"]))
    R_true = cues.integrate_gyroscope(times, rates, frames[0]["timestamp_ns"], frames[1]["timestamp_ns"])
    lengths = [exact, *(cues.flow_residual(exact, maker.rotation(R, rig)) for R in (R_b1_b0, R_true))]
    check = [float(np.median(cues.magnitude(field)[real])) for field in lengths] if real.any() else []
    return maps, mask, check


def collect(data: Path, scenes: list[str]) -> tuple[dict, dict, list]:
    """{(look, group): {cue: [values]}}, {(look, group): {"virtual": [flags], "sequences": n}} and the gyroscope
    checks of sequence_cues as [id, flow px, unexplained px]."""
    dataset = read_manifest(data)
    files_of = {entry["id"]: entry["files"] for entry in json.loads((data / "manifest.json").read_text())["sequences"]}
    chosen = [s for s in dataset.sequences if (not scenes or s.scene in scenes) and len(s.frames) > TEMPORAL_PAIRS]
    if not chosen:
        raise SystemExit(f"no sequence of scenes {scenes or 'any'} with {TEMPORAL_PAIRS + 1} frames or more in {data}")
    needs = "the cue bench"
    dataset.require(
        chosen,
        (
            ("calibration", "calibration", needs),
            ("cam0", "mask", needs),
            ("cam0", "flow", needs),
            ("cam1", "rgb", needs),
        ),
    )
    missing = [s.id for s in chosen if not {"imu", "imu_gt"} <= set(files_of[s.id]) or "calib" not in files_of[s.id]]
    if missing:
        raise SystemExit(f"{data}: sequence {missing[0]} names no imu or calib file, which the gyroscope cue needs")
    maker = CueMaps()
    values, truth = defaultdict(lambda: defaultdict(list)), defaultdict(lambda: {"virtual": [], "sequences": 0})
    gyro_checks = []
    started = time.perf_counter()
    for k, sequence in enumerate(chosen, 1):
        view = view_bin(sequence.camera, sequence.pitch_deg, sequence.mount)
        cell = ("unseen" if sequence.scene in UNSEEN_LOOKS else "seen", view)
        maps, mask, check = sequence_cues(maker, dataset, sequence, files_of[sequence.id])
        if check:
            gyro_checks.append([sequence.id, *check])
        for name, cue_map in maps.items():
            values[cell][name].append(cue_map.ravel())
        truth[cell]["virtual"].append(mask.ravel())
        truth[cell]["sequences"] += 1
        elapsed = time.perf_counter() - started
        print(f"\r{k}/{len(chosen)} sequences, ETA {elapsed / k * (len(chosen) - k):.0f} s ", end="", file=sys.stderr)
    print(file=sys.stderr)
    return values, truth, gyro_checks


def auc_cell(cue_values: list, flags: list, sequences: int) -> dict:
    """ROC AUC of one cue over one cell's pixels, with what it stands on; no AUC without both classes."""
    virtual = np.concatenate(flags)
    values = np.concatenate(cue_values)
    row = {"sequences": sequences, "pixels": int(virtual.size), "virtual_share": round(float(virtual.mean()), 4)}
    row["auc"] = round(float(roc_auc_score(virtual, values)), 4) if 0 < virtual.sum() < virtual.size else None
    return row


def score(values: dict, truth: dict) -> dict:
    """{cue: {look: {group or "all": auc_cell}}}."""
    cues_named = list(next(iter(values.values())))
    result = {name: defaultdict(dict) for name in cues_named}
    for look in ("seen", "unseen"):
        cells = sorted((c for c in values if c[0] == look), key=lambda c: group_order(c[1]))
        if not cells:
            continue
        for name in cues_named:
            for cell in cells:
                result[name][look][cell[1]] = auc_cell(
                    values[cell][name], truth[cell]["virtual"], truth[cell]["sequences"]
                )
            every = [v for cell in cells for v in values[cell][name]]
            flags = [f for cell in cells for f in truth[cell]["virtual"]]
            result[name][look]["all"] = auc_cell(every, flags, sum(truth[cell]["sequences"] for cell in cells))
    return {name: dict(by_look) for name, by_look in result.items()}


def timed(stage, repeats: int = COST_REPEATS) -> float:
    """The fastest of `repeats` runs of stage(), in milliseconds."""
    best = np.inf
    for _ in range(repeats):
        started = time.perf_counter()
        stage()
        best = min(best, time.perf_counter() - started)
    return round(best * 1000, 1)


def costs(data: Path) -> dict:
    """Milliseconds per 960x540 pair on one thread for each stage, from the first sequence upscaled."""
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    dataset = read_manifest(data)
    sequence = dataset.sequences[0]
    files = {entry["id"]: entry["files"] for entry in json.loads((data / "manifest.json").read_text())["sequences"]}
    rig = Rig(sequence.calibration, dataset.path(files[sequence.id]["calib"]), sequence.resolution).scaled(COST_SIZE)
    frames = sequence.frames

    def upscaled(files_of_camera):
        return cv2.resize(gray(dataset, files_of_camera), COST_SIZE, interpolation=cv2.INTER_CUBIC)

    left, following, right = upscaled(frames[0]["cam0"]), upscaled(frames[1]["cam0"]), upscaled(frames[0]["cam1"])
    maker = CueMaps()
    flow = maker.flow(left, following)
    times, rates = read_gyroscope(dataset.path(files[sequence.id]["imu"]))
    R_b1_b0 = cues.integrate_gyroscope(times, rates, frames[0]["timestamp_ns"], frames[1]["timestamp_ns"])
    return {
        "dis_flow": timed(lambda: maker.flow(left, following)),
        "lme": timed(lambda: maker.entropy(flow)),
        "lr_disagreement": timed(lambda: maker.stereo(left, right, rig)),
        "epipolar_residual": timed(lambda: maker.epipolar(left, right, rig)),
        "gyro_residual_and_lme": timed(lambda: maker.gyro(flow, R_b1_b0, rig)),
        "homography_residual_and_lme": timed(lambda: maker.homography(flow)),
        "temporal_mean_of_3": timed(lambda: cues.temporal_mean([flow[..., 0]] * TEMPORAL_PAIRS)),
    }


def machine() -> str:
    """The CPU's model name and core count, as /proc/cpuinfo gives them (the platform's name elsewhere)."""
    cpuinfo = Path("/proc/cpuinfo")
    names = [
        line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines() if line.startswith("model name")
    ]
    return f"{len(names)}-core {names[0]}" if names else platform.machine()


def print_table(scores: dict) -> None:
    names = list(scores)
    for look in scores[names[0]]:
        groups = list(scores[names[0]][look])
        print(f"\n{look} looks: ROC AUC for virtual (sequences, pixels, virtual share)\n")
        print("| cue | " + " | ".join(groups) + " |")
        print("|---|" + "---:|" * len(groups))
        for name in names:
            cells = [scores[name][look][g]["auc"] for g in groups]
            print(f"| {name} | " + " | ".join("-" if a is None else f"{a:.3f}" for a in cells) + " |")
        cells = [scores[names[0]][look][g] for g in groups]
        print(
            "| *(n)* | "
            + " | ".join(f"{c['sequences']}, {c['pixels']:,}, {c['virtual_share']:.0%}" for c in cells)
            + " |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--data", type=Path, required=True, help="a dataset root (manifest.json) with IMU and calibration"
    )
    parser.add_argument("--scenes", nargs="*", default=[], help="scene names (default: every scene)")
    parser.add_argument("--out", type=Path, help="write the AUCs and costs here as JSON")
    parser.add_argument("--skip-costs", action="store_true", help="score only, time nothing")
    args = parser.parse_args()
    try:
        values, truth, gyro_checks = collect(args.data, args.scenes)
        scores = score(values, truth)
        stage_costs = {} if args.skip_costs else costs(args.data)
    except MarvisError as exc:
        raise SystemExit(str(exc)) from None
    print_table(scores)
    explained = np.array([row[1:] for row in gyro_checks])
    print(
        f"\nreal pixels' exact flow at a finite depth (median of medians): {np.median(explained[:, 0]):.3f} px; "
        f"less the gyroscope's rotation: {np.median(explained[:, 1]):.3f} px "
        f"(noise-free gyroscope: {np.median(explained[:, 2]):.3f} px)"
    )
    if stage_costs:
        print(f"\nms per {COST_SIZE[0]}x{COST_SIZE[1]} pair, one thread:", json.dumps(stage_costs))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        report = {
            "command": " ".join(["bench/cue_separability.py", *sys.argv[1:]]),
            "data": str(args.data),
            "date": date.today().isoformat(),
            "machine": machine(),
            "scored": "frame 0 of cam0 of every sequence; *_mean3 over pairs (0,1), (1,2), (2,3)",
            "auc": scores,
            "gyroscope_check_real_pixels_px": {
                "columns": ["sequence", "exact flow", "less rotation", "less noise-free rotation"],
                "rows": gyro_checks,
            },
            "ms_per_960x540_pair_one_thread": stage_costs,
        }
        args.out.write_text(json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    main()
