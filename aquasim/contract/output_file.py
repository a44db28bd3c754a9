"""Checks on a single output file before any work is done, so a bad --out fails in one line, not after a render."""

from __future__ import annotations

import os
from pathlib import Path

from aquasim.errors import AquaSimError


def check_output_file(path: Path, suffix: str, overwrite: bool, option: str = "--out") -> Path:
    """path, once it is sure to be writable: the right suffix, an existing folder, no file in the way."""
    path = Path(path)
    if path.suffix != suffix:
        raise AquaSimError(f"{option} {path}: the file name must end in {suffix}")
    if path.is_dir():
        raise AquaSimError(f"{option} {path}: is a directory; allowed: a {suffix} file name")
    if path.exists() and not overwrite:
        raise AquaSimError(f"{option} {path}: exists; pass --overwrite to replace it")
    folder = path.parent
    if not folder.is_dir():
        raise AquaSimError(f"{option} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise AquaSimError(f"{option} {path}: folder {folder} is not writable")
    return path


def temporary_sibling(path: Path) -> Path:
    """Where to write path before renaming it: same folder (an atomic rename), same suffix, hidden."""
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
