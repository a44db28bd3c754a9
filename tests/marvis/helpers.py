"""Helpers shared by the marvis tests."""

import contextlib
import io
from types import SimpleNamespace

import torch

from marvis.cli import main
from marvis.training.train import TrainConfig


def tiny_train_config(dataset, out, **changes) -> TrainConfig:
    """A 2-epoch, one-thread, in-process training configuration on a synthetic dataset."""
    settings = dict(
        data=(str(dataset),),
        out=str(out),
        epochs=2,
        batch_size=2,
        workers=0,
        threads=1,
        cache_dir=str(out.parent / "feature_cache"),
        progress=False,
    )
    return TrainConfig(**{**settings, **changes})


def run_marvis(*args, cwd=".") -> SimpleNamespace:
    """`marvis ARGS` run in this process from `cwd` (a fresh interpreter costs seconds of imports per call), with
    what it printed: returncode, stdout and stderr, as subprocess.run gives them. torch's thread count is restored
    after, since `--threads` sets it for the process."""
    stdout, stderr, threads = io.StringIO(), io.StringIO(), torch.get_num_threads()
    with contextlib.chdir(cwd), contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            returncode = main([str(arg) for arg in args])
        except SystemExit as exit_:  # argparse's usage errors
            returncode = exit_.code
    torch.set_num_threads(threads)
    return SimpleNamespace(returncode=returncode, stdout=stdout.getvalue(), stderr=stderr.getvalue())
