"""marvis/files.py: a file appears under its name complete or not at all, even when the writer is killed."""

import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from marvis.files import atomic_path, write_bytes, write_text


def _leftovers(directory, keep):
    return sorted(p.name for p in directory.iterdir() if p.name not in keep)


def test_write_text_creates_parents_and_leaves_only_the_file(tmp_path):
    path = tmp_path / "a" / "b" / "metrics.csv"
    write_text(path, "epoch,loss\n1,0.5\n")
    assert path.read_text() == "epoch,loss\n1,0.5\n"
    assert _leftovers(path.parent, {"metrics.csv"}) == []


def test_a_failed_write_keeps_the_previous_file_and_removes_its_temporary(tmp_path):
    path = tmp_path / "result.json"
    write_bytes(path, b"previous")
    with pytest.raises(RuntimeError, match="disk full"), atomic_path(path) as temporary:
        temporary.write_bytes(b"half of the new")
        raise RuntimeError("disk full")
    assert path.read_bytes() == b"previous"
    assert _leftovers(tmp_path, {"result.json"}) == []


def test_temporaries_are_unique_beside_the_file_and_keep_its_suffix(tmp_path):
    path = tmp_path / "curves.png"
    with atomic_path(path) as first, atomic_path(path) as second:
        assert first != second and first.parent == second.parent == tmp_path
        assert first.suffix == second.suffix == ".png"  # matplotlib and OpenCV pick the format by suffix
        assert first.name.startswith(".") and not path.exists()  # hidden, and nothing under the name yet
        first.write_bytes(b"first")
        second.write_bytes(b"second")
    assert path.read_bytes() == b"first"  # the outer writer finished last and wins whole
    assert _leftovers(tmp_path, {"curves.png"}) == []


WRITER = """
import sys
from pathlib import Path
from marvis.files import atomic_path
with atomic_path(Path(sys.argv[1])) as temporary, open(temporary, "wb") as file:
    file.write(b"x" * 1_000_000)
    file.flush()
    print("written", flush=True)
    sys.stdin.read()  # wait here, mid-write, until killed
"""


def test_a_writer_killed_mid_write_leaves_the_previous_file_whole(tmp_path):
    path = tmp_path / "last.pt"
    write_bytes(path, b"epoch 1")
    writer = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=os.getcwd(),
    )
    assert writer.stdout.readline().strip() == "written"
    os.kill(writer.pid, signal.SIGKILL)
    writer.wait(timeout=30)
    assert writer.returncode == -signal.SIGKILL
    assert path.read_bytes() == b"epoch 1"
    (temporary,) = [p for p in tmp_path.iterdir() if p != path]  # the killed run's hidden, partial temporary
    assert temporary.name.startswith(".last.") and temporary.stat().st_size == 1_000_000


def test_files_get_the_permissions_of_any_other_file(tmp_path):
    status = Path("/proc/self/status").read_text().splitlines()
    umask = int(next(line for line in status if line.startswith("Umask:")).split()[1], 8)
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    write_text(tmp_path / "atomic.txt", "x")
    assert (
        stat.S_IMODE((tmp_path / "atomic.txt").stat().st_mode) == stat.S_IMODE(plain.stat().st_mode) == 0o666 & ~umask
    )
