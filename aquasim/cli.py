"""`aquasim` command line: render, scenes, show, preview, view, export, dataset build/plan, validate, merge."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from aquasim.dataset.workers import DEFAULT_FRAMES_PER_WORKER
from aquasim.errors import AquaSimError
from aquasim.render.settings import DEVICES, ENGINES, PRESETS, WATER_MESHES, preset
from aquasim.scene.camera import parse_resolution
from aquasim.scene.spec import CAMERA_PLACEMENTS, available_scenes, load_scene


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line (and exit code 2), like every other input error."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _add_sequence_options(parser: argparse.ArgumentParser) -> None:
    """The options that fix how a sequence looks, shared by `render` and `export blend` so both draw the same one."""
    parser.add_argument("--preset", default="preview", choices=list(PRESETS), help="quality preset (default preview)")
    parser.add_argument("--engine", choices=ENGINES, help="render engine (default cycles)")
    parser.add_argument("--device", choices=DEVICES, help="cpu, gpu (CUDA/OptiX/HIP/oneAPI/Metal) or auto (default)")
    parser.add_argument("--samples", type=int, help="samples per pixel (overrides the preset)")
    parser.add_argument("--resolution", help="WIDTHxHEIGHT (overrides the preset), e.g. 960x540")
    parser.add_argument(
        "--water-mesh",
        choices=WATER_MESHES,
        help="the water's top: adaptive (cells sized to what the cameras see; default) or grid (the uniform grid)",
    )
    parser.add_argument("--camera", choices=CAMERA_PLACEMENTS, help="rig above or below the water (default: scene's)")
    parser.add_argument("--baseline", type=float, help="stereo baseline in metres (default: scene's, 0.12)")
    parser.add_argument("--fov", type=float, help="horizontal field of view in degrees (default: scene's)")
    parser.add_argument("--fps", type=float, help="frame rate (default: scene's, 30)")
    parser.add_argument(
        "--camera-offset",
        help="X,Y,Z: the stereo rig's centre in the IMU frame, metres (x forward, y left, z up; default 0.05,0,0)",
    )


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="aquasim", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_render(commands)
    commands.add_parser("scenes", help="list the available scenes")
    for add_command in (_add_show, _add_preview, _add_view, _add_export, _add_dataset, _add_validate, _add_merge):
        add_command(commands)
    return parser


def _add_render(commands) -> None:
    render = commands.add_parser("render", help="render stereo sequences of a scene into a dataset")
    render.add_argument("--scene", required=True, help="scene name (see `aquasim scenes`)")
    render.add_argument("--n", type=int, default=120, help="frames per sequence (default 120)")
    render.add_argument("--out", type=Path, required=True, help="dataset root directory")
    render.add_argument("--seed", type=int, default=0, help="job seed; each sequence derives its own (default 0)")
    render.add_argument("--sequences", type=int, default=1, help="number of sequences (default 1)")
    _add_sequence_options(render)
    render.add_argument(
        "--virtual-labels",
        action="store_true",
        help="also write virtual_labels: the object each virtual pixel's reflection/refraction shows",
    )
    render.add_argument("--overwrite", action="store_true", help="replace an output made with other parameters")


def _add_show(commands) -> None:
    show = commands.add_parser("show", help="print the fully sampled parameters of one sequence of a scene")
    show.add_argument("--scene", required=True, help="scene name (see `aquasim scenes`)")
    show.add_argument("--seed", type=int, default=0, help="the sequence's seed")
    show.add_argument("--camera", choices=CAMERA_PLACEMENTS, help="rig above or below the water (default: scene's)")


def _add_preview(commands) -> None:
    preview = commands.add_parser("preview", help="write a contact sheet PNG per sequence of a dataset")
    preview.add_argument("dataset", type=Path, help="dataset root (holds manifest.json)")
    preview.add_argument("--out", type=Path, help="output directory (default: DATASET/preview)")
    preview.add_argument(
        "--overview",
        type=Path,
        metavar="FILE.png",
        help="instead, one PNG with a frame of up to 28 sequences and their viewpoint and waves",
    )


def _add_view(commands) -> None:
    view = commands.add_parser("view", help="look at a sequence of a dataset in Rerun (or write a .rrd recording)")
    view.add_argument("dataset", type=Path, help="dataset root (holds manifest.json)")
    view.add_argument("--sequence", help="sequence id, e.g. harbor/seq_0000 (default: the first)")
    view.add_argument("--out", type=Path, help="write a Rerun recording FILE.rrd instead of opening the viewer")
    view.add_argument("--overwrite", action="store_true", help="replace an existing --out file")


def _add_export(commands) -> None:
    export = commands.add_parser(
        "export", help="export for other tools: euroc, rosbag (ROS 2), coco, folders (image/mask), blend (Blender)"
    )
    formats = export.add_subparsers(dest="format", required=True, parser_class=_Parser)
    euroc = formats.add_parser("euroc", help="the EuRoC ASL layout (mav0/...)")
    euroc.add_argument("sequence", type=Path, help="a sequence directory, e.g. DATASET/harbor/seq_0000")
    euroc.add_argument("out", type=Path, help="output directory (mav0/ is written inside)")
    euroc.add_argument("--colour", action="store_true", help="keep sRGB colour images (EuRoC's are grayscale)")
    rosbag = formats.add_parser("rosbag", help="a ROS 2 bag (MCAP) of the images, camera info, IMU and ground truth")
    rosbag.add_argument("sequence", type=Path, help="a sequence directory, e.g. DATASET/harbor/seq_0000")
    rosbag.add_argument("out", type=Path, help="the bag: a directory holding metadata.yaml and one .mcap file")
    rosbag.add_argument("--mask", action="store_true", help="also write /cam0/mask (mono8, 255 = virtual)")
    rosbag.add_argument("--overwrite", action="store_true", help="replace an existing bag at OUT")
    coco = formats.add_parser("coco", help="cam0 frames and COCO instance annotations (RLE) per split")
    folders = formats.add_parser("folders", help="cam0 frames and masks as images/SPLIT/ and masks/SPLIT/")
    for sub in (coco, folders):
        sub.add_argument("dataset", type=Path, help="dataset root (holds manifest.json)")
        sub.add_argument("out", type=Path, help="output directory, written beside and renamed when complete")
        sub.add_argument("--overwrite", action="store_true", help="replace an earlier export of this kind at OUT")
    folders.add_argument(
        "--mask-values", type=int, choices=(1, 255), default=1,
        help="a virtual pixel's value: 1 (class indices, default) or 255 (the dataset's mask files as they are)",
    )  # fmt: skip
    blend = formats.add_parser("blend", help="the sequence `aquasim render` draws, as a .blend to open in Blender")
    blend.add_argument("--scene", required=True, help="scene name (see `aquasim scenes`)")
    blend.add_argument("--n", type=int, default=120, help="frames (default 120)")
    blend.add_argument(
        "--seed", type=int, default=0, help="job seed, as for `aquasim render`: its seq_0000 (default 0)"
    )
    blend.add_argument("--out", type=Path, required=True, help="the .blend file to write")
    _add_sequence_options(blend)
    blend.add_argument("--overwrite", action="store_true", help="replace an existing --out file")


def _add_dataset(commands) -> None:
    dataset = commands.add_parser("dataset", help="multi-scene datasets from a config (configs/dataset/*.toml)")
    dataset_commands = dataset.add_subparsers(dest="dataset_command", required=True, parser_class=_Parser)
    build = dataset_commands.add_parser("build", help="render every sequence of a config, then write the manifest")
    plan = dataset_commands.add_parser("plan", help="print the sequences a config (or a shard) renders; no render")
    for sub in (build, plan):
        sub.add_argument("--config", type=Path, required=True, help="e.g. configs/dataset/default.toml")
        sub.add_argument("--shard", help="I/N: only shard I of N (I from 0), for array jobs; see `aquasim merge`")
        sub.add_argument(
            "--scenes", help="a,b: only these scenes' sequences, each as the whole config draws it (seed, id, split)"
        )
    build.add_argument("--out", type=Path, required=True, help="dataset root directory (one per shard)")
    build.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local: one worker process at a time; ray: sequences in parallel on a Ray cluster",
    )
    build.add_argument("--ray-address", help="HOST:PORT of a running Ray cluster (default: start a local one)")
    build.add_argument("--ray-node-ip", help="this machine's address in the Ray cluster (ray start --node-ip-address)")
    build.add_argument("--workers", type=int, help="CPUs of the local Ray cluster: sequences side by side (default 2)")
    build.add_argument("--cpus-per-task", type=float, help="CPUs Ray reserves per sequence (default 1)")
    build.add_argument(
        "--frames-per-worker",
        type=int,
        default=DEFAULT_FRAMES_PER_WORKER,
        help=f"a fresh Blender process after this many frames (default {DEFAULT_FRAMES_PER_WORKER})",
    )
    build.add_argument("--overwrite", action="store_true", help="replace an output made with another config")


def _add_validate(commands) -> None:
    validate = commands.add_parser(
        "validate", help="check a dataset against the data contract, list every problem, name the level it meets"
    )
    validate.add_argument("dataset", type=Path, help="dataset root (holds manifest.json)")
    validate.add_argument(
        "--complete", action="store_true", help="demand the complete level: every layer aquasim writes (default: core)"
    )


def _add_merge(commands) -> None:
    merge = commands.add_parser("merge", help="combine the outputs of `dataset build --shard I/N` into one dataset")
    merge.add_argument("shards", type=Path, nargs="+", help="the output directory of every shard")
    merge.add_argument("--out", type=Path, required=True, help="merged dataset root (hard links where possible)")
    merge.add_argument("--overwrite", action="store_true", help="replace an output of another job in --out")


def _render_job(args, sequences: int, virtual_labels: bool = False):
    """The RenderJob the sequence options describe (render's, and export blend's with one sequence)."""
    from aquasim.render.jobs import RenderJob

    width, height = parse_resolution(args.resolution) if args.resolution else (None, None)
    offset = None
    if args.camera_offset is not None:
        try:
            offset = [float(v) for v in args.camera_offset.split(",")]
        except ValueError:
            raise AquaSimError(
                f"--camera-offset {args.camera_offset!r}: expected X,Y,Z in metres, e.g. 0.05,0,0.1"
            ) from None
    settings = preset(
        args.preset,
        engine=args.engine,
        samples=args.samples,
        width=width,
        height=height,
        device=args.device,
        water_mesh=args.water_mesh,
    )
    return RenderJob(
        scene=args.scene,
        n_frames=args.n,
        sequences=sequences,
        seed=args.seed,
        preset=args.preset,
        settings=settings,
        camera=args.camera,
        virtual_labels=virtual_labels,
        rig={
            key: value
            for key, value in (
                ("baseline_m", args.baseline),
                ("fov_deg", args.fov),
                ("fps", args.fps),
                ("camera_offset_m", offset),
            )
            if value is not None
        },
    )


def _render(args) -> int:
    from aquasim.render.jobs import render_job

    job = _render_job(args, args.sequences, args.virtual_labels)
    command = "aquasim " + shlex.join(sys.argv[1:])
    manifest = render_job(job, args.out, overwrite=args.overwrite, command=command)
    print(f"wrote {manifest}")
    print(
        f"look at it: {args.out}/{args.scene}/seq_0000/cam0/rgb/ (colour) and .../cam0/mask/ (virtual = white), "
        f"or `aquasim preview {args.out}` for a contact sheet"
    )
    return 0


def _scenes(_args) -> int:
    """One line per scene; a broken scene file is listed with its error instead of hiding the others."""
    broken = 0
    for name in available_scenes():
        try:
            print(f"{name:12s} {load_scene(name).description}")
        except AquaSimError as exc:
            broken += 1
            print(f"{name:12s} (invalid: {exc})")
    return 2 if broken else 0


def _show(args) -> int:
    from aquasim.scene.spec import sample_scene

    desc = sample_scene(load_scene(args.scene), args.seed, n_frames=1, width=960, height=540, camera=args.camera)
    summary = desc.summary()
    shown = {
        "scene": summary["scene"],
        "seed": summary["seed"],
        "parameters": summary["parameters"]["drawn"],
        "trajectory": summary["trajectory"],
        "imu": summary["imu"],
        "objects": [
            {
                "id": o.instance_id,
                "category": o.category,
                "medium": o.medium,
                "position_m": [round(float(v), 3) for v in o.pose(0)[:3, 3]],
            }
            for o in desc.objects
        ],
    }
    print(json.dumps(shown, indent=2))
    return 0


def _preview(args) -> int:
    from aquasim.contract.files import write_png
    from aquasim.dataset.preview import overview_sheet, write_previews

    if args.overview is not None:
        write_png(args.overview, overview_sheet(args.dataset))
        print(f"wrote {args.overview}")
        return 0
    for path in write_previews(args.dataset, args.out):
        print(f"wrote {path}")
    return 0


def _export(args) -> int:
    if args.format == "euroc":
        from aquasim.sensors.euroc import export_euroc

        print(f"wrote {export_euroc(args.sequence, args.out, grayscale=not args.colour)}")
    elif args.format == "rosbag":
        from aquasim.sensors.rosbag import export_rosbag

        bag = export_rosbag(args.sequence, args.out, mask=args.mask, overwrite=args.overwrite)
        print(f"wrote {bag}; play it: ros2 bag play {bag}")
    elif args.format == "coco":
        from aquasim.dataset.export_coco import export_coco

        print(f"wrote {export_coco(args.dataset, args.out, overwrite=args.overwrite)} (annotations/instances_*.json)")
    elif args.format == "folders":
        from aquasim.dataset.export_folders import export_folders

        print(f"wrote {export_folders(args.dataset, args.out, args.mask_values, args.overwrite)} (images/, masks/)")
    else:
        from aquasim.render.blend_export import export_blend

        blend = export_blend(_render_job(args, sequences=1), args.out, overwrite=args.overwrite)
        print(f"wrote {blend}; open it: blender {blend} (dataset frame i is Blender frame i + 1)")
    return 0


def _view(args) -> int:
    from aquasim.dataset.rerun_view import view_sequence

    written = view_sequence(args.dataset, args.sequence, args.out, overwrite=args.overwrite)
    print(f"wrote {written}; open it: rerun {written}" if written else "sent the sequence to the Rerun viewer")
    return 0


def _dataset(args) -> int:
    from aquasim.dataset.build import Shard, build_dataset, plan_text, render_serially
    from aquasim.dataset.config import load_dataset_config

    config = load_dataset_config(args.config)
    shard = Shard.parse(args.shard) if args.shard else None
    only_scenes = tuple(scene for scene in (args.scenes or "").split(",") if scene)
    if args.dataset_command == "plan":
        print(plan_text(config, shard, only_scenes))
        return 0
    if args.backend == "ray":
        from aquasim.dataset.ray_backend import ray_backend

        backend = ray_backend(
            args.ray_address,
            2 if args.workers is None else args.workers,
            1.0 if args.cpus_per_task is None else args.cpus_per_task,
            args.ray_node_ip,
        )
    else:
        for flag, value in (
            ("--ray-address", args.ray_address),
            ("--ray-node-ip", args.ray_node_ip),
            ("--workers", args.workers),
            ("--cpus-per-task", args.cpus_per_task),
        ):
            if value is not None:
                raise AquaSimError(
                    f"{flag}: only with --backend ray (the local backend renders one sequence at "
                    f"a time; Cycles already uses every core)"
                )
        backend = render_serially
    command = "aquasim " + shlex.join(sys.argv[1:])
    summary = build_dataset(
        config, args.out, shard, backend, args.frames_per_worker, args.overwrite, command, only_scenes=only_scenes
    )
    print(summary.text())
    if shard:
        print(f"when every shard is done: aquasim merge --out DATASET SHARD_OUTPUTS... (this one: {args.out})")
    else:
        print(f"check it: aquasim validate {args.out}")
    return 0


def _validate(args) -> int:
    from aquasim.dataset.validate import validate_dataset

    report = validate_dataset(args.dataset, stream=sys.stderr, complete=args.complete)
    for problem in report.problems:
        print(problem)
    checked = f"{report.sequences} sequences, {report.frames} frames, {report.files} files checked"
    if report.ok:
        if "complete" in report.short_of and not args.complete:
            lacking = report.short_of["complete"]
            print(f"not complete ({len(lacking)} absences, --complete lists them); the first: {lacking[0]}")
        print(f"{args.dataset}: valid at level {report.level} ({checked})")
        return 0
    print(f"{args.dataset}: {len(report.problems)} problems ({checked})")
    return 1


def _merge(args) -> int:
    from aquasim.dataset.merge import merge_shards

    command = "aquasim " + shlex.join(sys.argv[1:])
    print(f"wrote {merge_shards(args.shards, args.out, command=command, overwrite=args.overwrite)}")
    print(f"check it: aquasim validate {args.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _build_parser().parse_args(argv)
    try:
        handlers = {
            "render": _render,
            "scenes": _scenes,
            "show": _show,
            "preview": _preview,
            "view": _view,
            "export": _export,
            "dataset": _dataset,
            "validate": _validate,
            "merge": _merge,
        }
        return handlers[args.command](args)
    except AquaSimError as exc:
        print(f"aquasim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aquasim: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
