"""`aquasim export blend`: the first sequence of a render job as a .blend, for tuning a scene by eye in Blender."""

from __future__ import annotations

import tempfile
from pathlib import Path

from aquasim.contract.output_file import check_output_file
from aquasim.render.jobs import RenderJob, sequence_seeds
from aquasim.scene.description import SceneDescription
from aquasim.scene.spec import load_scene, sample_scene, with_rig_overrides


def job_sequence(job: RenderJob) -> SceneDescription:
    """The description of the job's first sequence, drawn exactly as `aquasim render` draws seq_0000."""
    spec = with_rig_overrides(load_scene(job.scene), job.rig)
    seed = sequence_seeds(job.seed, job.sequences)[0]
    return sample_scene(spec, seed, job.n_frames, job.settings.width, job.settings.height, job.camera)


def export_blend(job: RenderJob, out: Path, overwrite: bool = False) -> Path:
    """Build the job's first sequence in Blender and save it as out (a .blend); return its path."""
    out = check_output_file(out, ".blend", overwrite)
    desc = job_sequence(job)
    from aquasim.render.blender import auto_expose, build_scene
    from aquasim.render.blender.blend_file import save_blend

    built = build_scene(desc, job.settings)
    if desc.noise.auto_exposure_limit_ev > 0:  # the film exposure the sequence renders with, metered as it is
        with tempfile.TemporaryDirectory(prefix="aquasim_") as scratch:
            auto_expose(built, desc.noise.auto_exposure_limit_ev, desc.seed, Path(scratch) / "blender.log")
    save_blend(built, desc, out)
    return out
