"""Atomic writes: every file marvis writes appears under its final name complete, or not at all.

A killed run (kill -9, full disk) leaves the previous version or nothing, never a truncated file that a
resumed run would trust.
"""

from __future__ import annotations

import contextlib
import csv
import os
import uuid
from collections.abc import Iterator
from pathlib import Path


def _new_temporary(path: Path) -> Path:
    """Create a new, empty, hidden file beside path: O_EXCL makes it this writer's alone, and mode 0o666 lets
    the umask decide permissions as for any other file (mkstemp's 0o600 would hide datasets from other users)."""
    while True:
        temporary = path.with_name(f".{path.stem}.{uuid.uuid4().hex[:12]}.tmp{path.suffix}")
        try:
            os.close(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return temporary
        except FileExistsError:
            continue


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A unique temporary path beside `path` (same suffix, so writers pick the format by name) to write to.

    On a clean exit the file is fsynced and renamed over `path`; on an exception it is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = _new_temporary(path)
    try:
        yield temporary
        with open(temporary, "rb") as written:
            os.fsync(written.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` atomically."""
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)


def write_csv(path: Path, columns: list[str], rows: list[dict]) -> None:
    """A CSV file of `rows` under the header `columns`, written whole or not at all."""
    with atomic_path(path) as temporary, temporary.open("w", newline="") as file:
        writer = csv.DictWriter(file, columns)
        writer.writeheader()
        writer.writerows(rows)


def write_text(path: Path, text: str) -> None:
    """Write `text` (UTF-8) to `path` atomically."""
    write_bytes(path, text.encode("utf-8"))
