"""`marvis` command line: train, train-flow, flow-eval, eval, predict, import, bench, export, pack, results."""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
from pathlib import Path

from marvis.errors import MarvisError

# marvis.nn.networks.MODELS, without importing torch
MODELS = ("marvis", "marvis-s", "marvis-xs", "marvis-xxs", "marvis-t", "unet", "fpn", "pspnet", "deeplabv3", "pan")
# marvis.data.features.FLOW_FRONT_ENDS, without importing torch
FLOW_FRONT_ENDS = ("dis", "farneback", "deepflow", "dualtvl1", "rlof", "pcaflow", "raft_small", "ground_truth")
RUNTIMES = ("torch", "onnxruntime", "openvino")  # marvis.deploy.runtimes.RUNTIMES, without importing torch
OPENVINO_PRECISIONS = ("default", "f32", "bf16", "int8")  # marvis.deploy.runtimes.OPENVINO_PRECISIONS, likewise

DEVICE_HELP = "cpu, cuda, or auto: CUDA when torch sees a device, else the CPU (default cpu)"
CHECKPOINT_HELP = "a checkpoint from marvis train (default: the shipped model, marvis/weights/marvis.pt)"


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line (and exit code 2), like every other input error."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="marvis", description="MARVIS: real/virtual segmentation on water.")
    parser.add_argument("--version", action="version", version=_version())
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add_command in (
        _add_train, _add_train_flow, _add_flow_eval, _add_eval, _add_predict, _add_import,
        _add_bench, _add_export, _add_calibrate, _add_pack, _add_results, _add_compare,
    ):  # fmt: skip
        add_command(commands)
    return parser


def _add_device(command: argparse.ArgumentParser, default: str | None = None, help_text: str = DEVICE_HELP) -> None:
    command.add_argument("--device", choices=["cpu", "cuda", "auto"], default=default, help=help_text)


def _add_training_data(command: argparse.ArgumentParser) -> None:
    command.add_argument("--data", action="append", help="dataset root holding manifest.json (repeat for several)")


def _add_resume(command: argparse.ArgumentParser) -> None:
    command.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")


def _add_scored_split(command: argparse.ArgumentParser) -> None:
    """--split and --scenes of the commands that score a dataset against its truth."""
    command.add_argument(
        "--split", default="test", choices=["train", "val", "test", "all"], help="default test; all = every sequence"
    )
    command.add_argument("--scenes", type=_names, default=(), help="comma-separated scenes to score (default all)")


def _add_json_report(command: argparse.ArgumentParser) -> None:
    command.add_argument("--json", type=Path, help="also write the report as JSON to this file")


def _add_cache_dir(command: argparse.ArgumentParser) -> None:
    command.add_argument("--cache-dir", default="runs/feature_cache", help="feature cache (default runs/feature_cache)")


def _add_train(commands) -> None:
    train = commands.add_parser("train", help="train on AquaSim datasets (split train, validated on val)")
    _add_training_data(train)
    train.add_argument("--config", type=Path, help="TOML file of training settings (TrainConfig field names)")
    train.add_argument("--epochs", type=int, help="epochs (default 30)")
    train.add_argument("--batch-size", type=int, help="samples per step and process (default 8)")
    train.add_argument("--lr", type=float, help="initial AdamW learning rate (default 1e-3)")
    train.add_argument(
        "--lr-schedule",
        choices=["exponential", "cosine"],
        help="exponential: times 0.9 per epoch (default, the paper's); cosine: to 0 over the run's steps",
    )
    train.add_argument(
        "--ema-decay",
        type=float,
        help="validate and save an EMA of the weights with this decay per step (default 0: off)",
    )
    train.add_argument("--resolution", help="WIDTHxHEIGHT to train at, e.g. 480x270 (default: as rendered)")
    _add_network_inputs(train)
    train.add_argument("--scenes", type=_names, help="comma-separated scenes to train and validate on (default all)")
    train.add_argument(
        "--train-share",
        type=float,
        help="train on this share of each scene's and placement's train sequences, e.g. 0.25 (default 1: all)",
    )
    _add_device(train)
    train.add_argument("--workers", type=int, help="DataLoader workers per process (default 2)")
    train.add_argument("--threads", type=int, help="torch threads per process (default: one per core)")
    train.add_argument("--seed", type=int, help="default 0")
    train.add_argument("--cache-dir", help="where per-sample features are cached (default runs/feature_cache)")
    train.add_argument("--no-augment", action="store_true", help="train without photometric jitter and flips")
    train.add_argument("--out", help="run directory: checkpoints, metrics.csv, curves.png (default runs/marvis)")
    _add_resume(train)
    train.add_argument(
        "--init", nargs="?", const="shipped", metavar="CHECKPOINT",
        help="fine-tune: start from this checkpoint's weights (alone: the shipped model, marvis/weights/marvis.pt)",
    )  # fmt: skip


def _add_network_inputs(train: argparse.ArgumentParser) -> None:
    """train's choice of network, its input features and its EGC loss term (the ablations' knobs)."""
    train.add_argument("--flow", choices=FLOW_FRONT_ENDS, help="flow front end (default dis; docs/flow.md)")
    train.add_argument("--flow-weights", help="RAFT-small state_dict for --flow raft_small (marvis train-flow's)")
    train.add_argument(
        "--model",
        choices=MODELS,
        help="marvis (default), a faster MARVIS (marvis/nn/networks.py) or a baseline from segmentation_models_pytorch",
    )
    train.add_argument("--image", choices=["gray", "rgb"], help="frame channels the network sees (default gray)")
    train.add_argument(
        "--lme-windows", type=_windows, help="comma-separated LME window sizes, e.g. 3,7,11, or none (default 7)"
    )
    train.add_argument("--lme-bins", type=int, help="LME histogram bins for magnitude and angle (default 8)")
    train.add_argument(
        "--lme-scale", help="LME magnitude normalisation: max (default), pNN, px:V, width:F or log:F (docs/marvis.md)"
    )
    train.add_argument(
        "--cues", type=_names, help="comma-separated motion cues beside the LME: flow_magnitude, homography_residual"
    )
    train.add_argument("--egc-weight", type=float, help="weight of the EGC loss term; 0 turns it off (default 0.1)")


def _add_train_flow(commands) -> None:
    train_flow = commands.add_parser(
        "train-flow", help="train RAFT-small on AquaSim's ground-truth flow (split train, validated on val)"
    )
    _add_training_data(train_flow)
    train_flow.add_argument("--config", type=Path, help="TOML file of flow training settings (FlowTrainConfig names)")
    train_flow.add_argument("--scenes", type=_names, help="comma-separated scenes to train and validate on")
    train_flow.add_argument("--iterations", type=int, help="optimizer steps (default 20000)")
    train_flow.add_argument("--batch-size", type=int, help="pairs per step (default 8)")
    train_flow.add_argument("--crop", help="WIDTHxHEIGHT of the random crops, multiples of 8, >= 128 (default 256x128)")
    train_flow.add_argument("--lr", type=float, help="peak AdamW learning rate, one-cycle schedule (default 4e-4)")
    train_flow.add_argument(
        "--virtual",
        choices=["surface", "ignore"],
        help="surface: learn the dataset's flow at virtual pixels too (the water surface's motion); "
        "ignore: no loss there (default surface)",
    )
    _add_device(train_flow)
    train_flow.add_argument("--threads", type=int, help="torch threads (default: one per core)")
    train_flow.add_argument("--seed", type=int, help="default 0")
    train_flow.add_argument("--stop-at", type=int, help="stop after that step (validated, saved); --resume goes on")
    train_flow.add_argument(
        "--out", help="run directory: last.pt, best.pt, raft_small.pt, metrics.csv, curves.png (runs/raft_small)"
    )
    _add_resume(train_flow)


def _add_flow_eval(commands) -> None:
    flow_eval = commands.add_parser(
        "flow-eval", help="end-point error of each flow front end against the dataset's flow, and its CPU time"
    )
    flow_eval.add_argument("--data", action="append", help="dataset root (repeat for several); none: only --time")
    _add_scored_split(flow_eval)
    flow_eval.add_argument(
        "--estimators",
        type=_names,
        help="comma-separated names from docs/flow.md (default: every CPU one, and raft_small with --flow-weights)",
    )
    flow_eval.add_argument("--flow-weights", type=Path, help="RAFT-small state_dict file, for raft_small")
    flow_eval.add_argument("--cameras", type=_names, default=("cam0", "cam1"), help="default cam0,cam1")
    flow_eval.add_argument("--max-pairs", type=_positive, help="pairs per sequence and camera, spread evenly")
    flow_eval.add_argument("--time", action="store_true", help="also time each estimator per pair, one CPU thread")
    flow_eval.add_argument("--time-resolution", default="960x540", help="WIDTHxHEIGHT timed (default 960x540)")
    flow_eval.add_argument(
        "--time-frames", type=int, default=6, help="synthetic frames timed (pairs = frames - 1; default 6)"
    )
    _add_device(flow_eval, "cpu", help_text="where raft_small is scored: " + DEVICE_HELP)
    _add_json_report(flow_eval)
    flow_eval.add_argument("--markdown", type=Path, help="also write the report's Markdown tables to this file")


def _add_eval(commands) -> None:
    evaluate = commands.add_parser("eval", help="IoU, F1, precision, recall of a checkpoint on a split")
    evaluate.add_argument("--checkpoint", type=Path, required=True)
    evaluate.add_argument("--data", action="append", help="dataset root (repeat for several)")
    evaluate.add_argument("--frames", type=Path, help="instead of --data: a folder of frames, scored on --masks")
    evaluate.add_argument("--masks", type=Path, help="with --frames: their masks, matched by name (see marvis import)")
    _add_virtual(evaluate)
    _add_scored_split(evaluate)
    evaluate.add_argument(
        "--resolution", help="WIDTHxHEIGHT to resize and score at (default: the checkpoint's training resolution)"
    )
    evaluate.add_argument(
        "--scale-lme-windows",
        action="store_true",
        help="scale the LME windows by the change from the training width (default: fixed in pixels)",
    )
    _add_json_report(evaluate)
    evaluate.add_argument(
        "--sheet", type=Path, help="also draw each sequence's middle frame, truth and prediction (PNG)"
    )
    _add_cache_dir(evaluate)
    evaluate.add_argument("--workers", type=int, default=2, help="DataLoader workers (default 2)")
    _add_device(evaluate, "cpu")


def _add_predict(commands) -> None:
    predict = commands.add_parser("predict", help="a mask per frame of a video, a frame folder or a dataset")
    predict.add_argument("--checkpoint", type=Path, help=CHECKPOINT_HELP)
    predict.add_argument(
        "--input", type=Path, required=True, help="video file, folder of frames, or dataset root (its cam0 frames)"
    )
    predict.add_argument(
        "--out", type=Path, required=True, help="writes OUT/masks/NNNNNN.png (a dataset: OUT/SEQUENCE/masks/)"
    )
    predict.add_argument("--overlay", type=Path, help="also write the frames with virtual regions tinted (.mp4/.avi)")
    predict.add_argument(
        "--resolution", help="WIDTHxHEIGHT the network runs at, masks at the frames' size (default: its training size)"
    )
    predict.add_argument(
        "--runtime", choices=("auto", *RUNTIMES), default="auto",
        help="network runtime (default auto: the fastest this CPU runs natively, printed with why)",
    )  # fmt: skip
    predict.add_argument("--threads", type=_positive, default=1, help="torch, OpenCV and runtime threads (default 1)")
    predict.add_argument(
        "--precision", choices=OPENVINO_PRECISIONS, default="default",
        help="OpenVINO's (default: auto's, or the plugin's); int8 is calibrated by NNCF; bf16 needs AMX or AVX512-BF16",
    )  # fmt: skip
    predict.add_argument(
        "--calibration-data", action="append", default=[],
        help="int8: a dataset root whose train split calibrates (repeat; default the checkpoint's training data)",
    )  # fmt: skip
    predict.add_argument(
        "--split", default="all", choices=["train", "val", "test", "all"], help="a dataset's sequences (default all)"
    )
    _add_device(predict, "cpu")


def _add_virtual(command: argparse.ArgumentParser) -> None:
    command.add_argument(
        "--virtual", type=_class_values,
        help="masks are class-index maps: these comma-separated values are virtual (default: 0/255 or 0/1 masks)",
    )  # fmt: skip


def _add_import(commands) -> None:
    folder = commands.add_parser("import", help="a folder of frames and masks as a core-level dataset (manifest)")
    folder.add_argument("--frames", type=Path, required=True, help="cam0's frames; one folder is one sequence")
    folder.add_argument("--masks", type=Path, help="their masks, matched by file name (0/255, 0/1 or class indices)")
    _add_virtual(folder)
    folder.add_argument("--right", type=Path, help="cam1's frames, matched by file name (stereo)")
    folder.add_argument("--calibration", type=Path, help="with --right: JSON of K0, K1, T_cam1_cam0, baseline_m")
    folder.add_argument("--fps", type=float, help="frame rate: timestamps for the timing level (default: none)")
    folder.add_argument("--id", help="the sequence's id (default: the frames folder's name)")
    folder.add_argument("--split", default="test", choices=["train", "val", "test"], help="default test")
    folder.add_argument("--out", type=Path, required=True, help="the dataset root: manifest.json and the files")


def _add_bench(commands) -> None:
    bench = commands.add_parser("bench", help="parameters and frames per second per stage and runtime")
    bench.add_argument("--checkpoint", type=Path, help=CHECKPOINT_HELP)
    bench.add_argument("--resolution", default="960x540", help="WIDTHxHEIGHT (default 960x540)")
    bench.add_argument("--threads", type=int, default=1, help="torch, OpenCV and runtime threads (default 1)")
    bench.add_argument("--frames", type=int, default=21, help="frames timed (pairs = frames - 1; default 21)")
    bench.add_argument(
        "--runtime", action="append", choices=("auto", *RUNTIMES),
        help="time this runtime (repeat; auto: the one predict chooses; default every installed one and auto's)",
    )  # fmt: skip
    bench.add_argument("--no-compile", action="store_true", help="skip the torch.compile variants")
    _add_device(bench, "cpu")
    bench.add_argument("--batch", type=int, default=1, help="consecutive frame pairs per network call (default 1)")


def _add_export(commands) -> None:
    export = commands.add_parser("export", help="the network as ONNX (dynamic size) and a JSON of its pipeline")
    export.add_argument("--checkpoint", type=Path, help=CHECKPOINT_HELP)
    export.add_argument("--out", type=Path, required=True, help="the .onnx file; the sidecar is OUT with .json")
    export.add_argument("--opset", type=int, default=17, help="ONNX opset, 17 or newer (default 17)")


def _add_calibrate(commands) -> None:
    calibrate = commands.add_parser(
        "calibrate", help="keep real frame pairs beside a checkpoint that calibrate its INT8 network without a dataset"
    )
    calibrate.add_argument("--checkpoint", type=Path, help=CHECKPOINT_HELP)
    calibrate.add_argument(
        "--data", type=Path, action="append", required=True, help="a dataset whose train split gives the pairs"
    )
    calibrate.add_argument(
        "--scenes", type=_names, help="comma-separated scenes to draw from (default: those the checkpoint trained on)"
    )
    calibrate.add_argument("--pairs", type=int, default=16, help="frame pairs to keep (default 16)")
    calibrate.add_argument(
        "--int8-cache", type=Path, default=Path("runs/int8_cache"), help="where the INT8 model is kept"
    )


def _add_pack(commands) -> None:
    pack = commands.add_parser(
        "pack", help="a checkpoint as the shipped float16 model, scored on a plan's seen and unseen scenes, with a card"
    )
    pack.add_argument("--checkpoint", type=Path, required=True, help="the run's best.pt (chosen on validation)")
    pack.add_argument(
        "--plan", type=Path, default=Path("studies/horizon/plan.toml"), help="dataset, seen/unseen scenes (study plan)"
    )
    pack.add_argument(
        "--out", type=Path, required=True, help="the model file, e.g. marvis/weights/marvis.pt; its card beside it"
    )
    _add_cache_dir(pack)
    pack.add_argument("--workers", type=int, default=1, help="DataLoader workers while scoring (default 1)")
    _add_device(pack, "cpu")


def _add_results(commands) -> None:
    results = commands.add_parser("results", help="train and score a study's runs; write its report and results.json")
    results.add_argument("--config", type=Path, default=Path("studies/baseline/plan.toml"), help="the study's plan")
    results.add_argument("--out", type=Path, help="one directory per run and seed (default: the plan's out)")
    results.add_argument(
        "--doc", type=Path, help="the report, with iou.png and results.json beside it (default: README.md by the plan)"
    )
    results.add_argument("--device", choices=["cpu", "cuda", "auto"], default="cpu", help=DEVICE_HELP)
    results.add_argument("--retime", action="store_true", help="measure the CPU speed of finished runs again")


def _add_compare(commands) -> None:
    compare = commands.add_parser(
        "compare", help="one run of two `marvis results` reports on the same sequences: paired IoU differences"
    )
    compare.add_argument("report", type=Path, help="a study's results.json (written by `marvis results`)")
    compare.add_argument("--baseline", type=Path, required=True, help="the report it is compared with")
    compare.add_argument("--run", default="MARVIS", help="the run's name in the report (default MARVIS)")
    compare.add_argument("--baseline-run", help="the run's name in the baseline (default: --run)")


def _windows(text: str) -> tuple[int, ...]:
    if text.strip().lower() == "none":
        return ()
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected sizes like 3,7,11 or none, got {text!r}") from None


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def _class_values(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected class values like 1 or 3,4, got {text!r}") from None


def _names(text: str) -> tuple[str, ...]:
    return tuple(name.strip() for name in text.split(",") if name.strip())


def _version() -> str:
    from marvis import __version__

    return __version__


def _chosen_device(kind: str):
    """The torch.device for --device, after saying on stderr which one auto picked (or which GPU)."""
    from marvis.device import describe_choice, resolve_device

    device = resolve_device(kind)
    line = describe_choice(kind, device)
    if line is not None:
        print(line, file=sys.stderr)
    return device


def _train(args) -> int:
    from marvis.data.manifest import parse_resolution
    from marvis.training.train import config_with_overrides, init_input_settings, read_config_file, train

    base = read_config_file(args.config) if args.config else {}
    init = args.init if args.init is not None else base.get("init")
    if init is not None:  # fine-tuning takes the checkpoint's inputs unless the file or a flag says otherwise
        base = {**init_input_settings(init), **base}
    config = config_with_overrides(
        base,
        data=tuple(args.data) if args.data else None,
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        lr_schedule=args.lr_schedule,
        ema_decay=args.ema_decay,
        resolution=parse_resolution(args.resolution) if args.resolution else None,
        flow=args.flow,
        flow_weights=args.flow_weights,
        model=args.model,
        image=args.image,
        lme_windows=args.lme_windows,
        lme_bins=args.lme_bins,
        lme_scale=args.lme_scale,
        cues=args.cues,
        egc_weight=args.egc_weight,
        scenes=args.scenes,
        train_share=args.train_share,
        device=_chosen_device(args.device).type if args.device else None,
        workers=args.workers,
        threads=args.threads,
        seed=args.seed,
        cache_dir=args.cache_dir,
        augment=False if args.no_augment else None,
        out=args.out,
        resume=True if args.resume else None,
        init=args.init,
    )
    result = train(config)
    if result.rank == 0:
        print(f"wrote {result.last_checkpoint} and {result.best_checkpoint}")
    return 0


def _train_flow(args) -> int:
    from marvis.data.manifest import parse_resolution
    from marvis.training.flow_train import flow_config_with_overrides, read_flow_config_file, train_flow

    base = read_flow_config_file(args.config) if args.config else {}
    config = flow_config_with_overrides(
        base,
        data=tuple(args.data) if args.data else None,
        scenes=args.scenes,
        iterations=args.iterations,
        batch_size=args.batch_size,
        crop=parse_resolution(args.crop, "crop") if args.crop else None,
        lr=args.lr,
        virtual=args.virtual,
        device=_chosen_device(args.device).type if args.device else None,
        threads=args.threads,
        seed=args.seed,
        stop_at=args.stop_at,
        out=args.out,
        resume=True if args.resume else None,
    )
    result = train_flow(config)
    print(f"wrote {result.last_checkpoint}, {result.best_checkpoint} and {result.weights} (pass it as --flow-weights)")
    return 0


def _flow_eval(args) -> int:
    from marvis.data.manifest import parse_resolution
    from marvis.studies.flow_eval import (
        default_estimators,
        evaluate_flow,
        format_flow_report,
        time_estimators,
        write_flow_report,
    )  # fmt: skip

    if not args.data and not args.time:
        raise MarvisError("flow-eval needs --data (to score), --time (to time) or both")
    estimators = args.estimators or default_estimators(args.flow_weights)
    report = {}
    if args.data:
        device = _chosen_device(args.device).type
        report = evaluate_flow(
            args.data, args.split, args.scenes, estimators, args.flow_weights, args.cameras, args.max_pairs,
            device=device,
        )  # fmt: skip
    if args.time:
        width, height = parse_resolution(args.time_resolution)
        report["timing"] = time_estimators(estimators, width, height, args.time_frames, raft_weights=args.flow_weights)
    print(format_flow_report(report), end="")
    write_flow_report(report, args.json, args.markdown)
    for path in (args.json, args.markdown):
        if path is not None:
            print(f"wrote {path}")
    return 0


@contextlib.contextmanager
def _eval_data(args):
    """(dataset roots, split) to score: --data's, or --frames and --masks imported into a temporary dataset."""
    if (args.frames is None) == (not args.data):
        raise MarvisError("eval scores --data DATASET or --frames DIR with --masks DIR: give one of the two")
    if args.frames is None:
        if args.masks is not None or args.virtual is not None:
            raise MarvisError("--masks and --virtual go with --frames (a dataset's masks are in its manifest)")
        yield args.data, args.split
        return
    if args.masks is None:
        raise MarvisError("--frames needs --masks to score against (marvis predict --input DIR predicts without)")
    from marvis.data.importer import FolderImport, import_folders

    with tempfile.TemporaryDirectory(prefix="marvis-eval-") as folder:
        job = FolderImport(args.frames, args.masks, virtual=args.virtual)
        yield [import_folders(job, Path(folder) / "dataset")], "all"


def _import(args) -> int:
    from marvis.data.importer import FolderImport, import_folders

    job = FolderImport(
        args.frames, args.masks, args.right, args.calibration, args.virtual, args.fps, args.id, args.split
    )
    root = import_folders(job, args.out)
    print(f"wrote {root / 'manifest.json'}; check it: aquasim validate {root}, score on it: marvis eval --data {root}")
    return 0


def _eval(args) -> int:
    from marvis.data.manifest import parse_resolution
    from marvis.training.evaluate import evaluate, format_table, report_json

    device = _chosen_device(args.device).type
    with _eval_data(args) as (data, split):
        report = evaluate(
            args.checkpoint,
            data,
            split,
            cache_dir=args.cache_dir,
            workers=args.workers,
            device=device,
            scenes=args.scenes,
            sheet=args.sheet,
            resolution=parse_resolution(args.resolution) if args.resolution else None,
            scale_lme_windows=args.scale_lme_windows,
        )
    print(format_table(report))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(report_json(report) + "\n")
        print(f"wrote {args.json}")
    if args.sheet:
        print(f"wrote {args.sheet}")
    return 0


def _predict(args) -> int:
    import cv2
    import torch

    from marvis.data.manifest import parse_resolution
    from marvis.deploy.predict import WARM_UP_FRAMES, predict

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    device = _chosen_device(args.device).type
    summary = predict(
        args.checkpoint, args.input, args.out, device, args.runtime, args.threads, args.overlay, args.split,
        precision=args.precision, calibration_data=args.calibration_data,
        resolution=parse_resolution(args.resolution) if args.resolution else None, log=print,
    )  # fmt: skip
    scored = "" if summary.iou is None else f"; IoU {summary.iou:.4f} against the dataset's masks"
    steady = "" if summary.steady_fps is None else f"; {summary.steady_fps:.1f} after the first {WARM_UP_FRAMES} frames"
    print(f"wrote {summary.frames} masks under {args.out} ({summary.runtime}, {summary.fps:.1f} FPS{steady}){scored}")
    if args.overlay:
        print(f"wrote {args.overlay}")
    return 0


def _export(args) -> int:
    from marvis.deploy.export import export_onnx
    from marvis.training.checkpoint import checkpoint_or_shipped

    model_path, sidecar_path = export_onnx(checkpoint_or_shipped(args.checkpoint), args.out, args.opset)
    print(f"wrote {model_path} and {sidecar_path}")
    return 0


def _bench(args) -> int:
    from marvis.data.manifest import parse_resolution
    from marvis.deploy.bench import bench
    from marvis.deploy.predict import int8_calibration
    from marvis.nn.model import count_parameters
    from marvis.training.checkpoint import checkpoint_or_shipped, load_model
    from marvis.training.evaluate import network_settings

    if args.threads < 1 or args.batch < 1 or args.frames < args.batch + 1:
        raise MarvisError(
            f"--threads and --batch must be >= 1 and --frames >= batch + 1, "
            f"got {args.threads}, {args.batch} and {args.frames}"
        )
    device = _chosen_device(args.device)
    if device.type != "cpu" and set(args.runtime or ()) - {"torch", "auto"}:
        raise MarvisError("--runtime onnxruntime and openvino run on the CPU only; use --device cpu for them")
    width, height = parse_resolution(args.resolution)
    checkpoint = checkpoint_or_shipped(args.checkpoint)
    model, settings, payload = load_model(checkpoint)
    print(f"{checkpoint}: {payload['architecture']}, {count_parameters(model):,} parameters")
    calibration = int8_calibration(checkpoint, model, settings.in_channels, payload, (), "runs/int8_cache")
    for line in bench(
        model,
        network_settings(checkpoint, settings, payload),  # the size predict runs the network at
        width,
        height,
        args.frames,
        args.threads,
        compile_network=not args.no_compile,
        device=device,
        batch=args.batch,
        runtimes=args.runtime,
        int8_cache="runs/int8_cache",
        int8_origin=calibration.origin,
        int8_missing=calibration.missing,
    ):
        print(line)
    return 0


def _calibrate(args) -> int:
    from marvis.deploy.auto import installed_packages
    from marvis.deploy.export import onnx_bytes
    from marvis.deploy.quantize import FramePairInputs, calibration_frames_path, int8_model, write_calibration_frames
    from marvis.training.checkpoint import checkpoint_or_shipped, load_model
    from marvis.training.evaluate import network_settings

    if args.pairs < 1:
        raise MarvisError(f"--pairs must be >= 1, got {args.pairs}")
    checkpoint = checkpoint_or_shipped(args.checkpoint)
    model, settings, payload = load_model(checkpoint)
    settings = network_settings(checkpoint, settings, payload)
    scenes = args.scenes if args.scenes is not None else tuple((payload.get("train_config") or {}).get("scenes") or ())
    path = calibration_frames_path(checkpoint)
    origin = write_calibration_frames(args.data, scenes, settings, path, args.pairs)
    line = f"wrote {path} ({origin})"
    if {"openvino", "nncf"} <= installed_packages():
        inputs = FramePairInputs(path, settings)
        quantized = int8_model(onnx_bytes(model, settings.in_channels), inputs, args.int8_cache)
        line += f"; the INT8 network calibrated on them is {quantized.parent}"
    print(line)
    return 0


def _pack(args) -> int:
    from marvis.studies.pack import pack

    result = pack(args.checkpoint, args.plan, args.out, args.cache_dir, args.workers, _chosen_device(args.device).type)
    print(
        f"wrote {result.weights} ({result.size_bytes:,} bytes, float16), {result.calibration_frames} and "
        f"{result.card}: IoU "
        f"{result.in_domain['overall']['iou']:.4f} in-domain test, {result.unseen['overall']['iou']:.4f} unseen"
    )
    return 0


def _results(args) -> int:
    from marvis.studies.results import read_plan, run_results, study_files

    plan = read_plan(args.config)
    files = study_files(plan, args.doc)
    results = run_results(plan, args.out, files, _chosen_device(args.device).type, args.retime)
    print(f"wrote {files.report} ({len(results)} runs), {files.figure} and {files.results}")
    return 0


def _compare(args) -> int:
    from marvis.studies.compare import compare, comparison_table, run_seeds

    seeds = run_seeds(args.report, args.run)
    baseline = run_seeds(args.baseline, args.baseline_run or args.run)
    print(
        f"{args.run} in {args.report} ({len(seeds)} seeds) against {args.baseline_run or args.run} in "
        f"{args.baseline} ({len(baseline)} seeds): seed means of micro IoU (%), the difference with its 95% "
        "bootstrap interval over test sequences, n.s. where it holds 0"
    )
    print(comparison_table(compare(seeds, baseline)))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _build_parser().parse_args(argv)
    handlers = {
        "train": _train, "train-flow": _train_flow, "flow-eval": _flow_eval, "eval": _eval, "predict": _predict,
        "import": _import, "bench": _bench, "export": _export, "calibrate": _calibrate, "pack": _pack,
        "results": _results, "compare": _compare,
    }  # fmt: skip
    try:
        return handlers[args.command](args)
    except MarvisError as exc:
        print(f"marvis: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("marvis: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
