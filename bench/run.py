"""Run one bench script and keep what it printed as its last run, with the machine, date, commit and command.

Run: .venv/bin/python bench/run.py SCRIPT [ARGS...]   e.g. bench/run.py imu, bench/run.py marvis_speed --quick

The script runs as a child process with its output shown live and also written to bench/results/SCRIPT.txt
(a temporary name, renamed once the script exits 0), so a failed or interrupted run leaves the last good record.
docs/benchmarks.md quotes these records.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parent
RESULTS = BENCH / "results"


def cpu_name() -> str:
    """The CPU's model name from /proc/cpuinfo, or what platform knows elsewhere."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def git_commit() -> str:
    """The checkout's commit, with '+changes' when the tree differs from it."""

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=BENCH, capture_output=True, text=True).stdout.strip()

    commit = git("rev-parse", "--short=12", "HEAD") or "unknown"
    return commit + ("+changes" if git("status", "--porcelain", "--untracked-files=no") else "")


def header(command: list[str]) -> str:
    lines = [
        f"command: {shlex.join(command)}",
        f"date: {datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"machine: {cpu_name()}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}",
        f"commit: {git_commit()}",
    ]
    return "\n".join(lines) + "\n\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("script", help="a bench script's name, e.g. imu (bench/imu.py)")
    parser.add_argument("args", nargs=argparse.REMAINDER, help="the script's own arguments")
    options = parser.parse_args()
    script = BENCH / f"{Path(options.script).stem}.py"
    if not script.is_file() or script.name == Path(__file__).name:
        names = sorted(p.stem for p in BENCH.glob("*.py") if p.name != Path(__file__).name)
        print(f"bench/run.py: no bench script {options.script!r}; one of: {', '.join(names)}", file=sys.stderr)
        return 2
    command = [sys.executable, str(script.relative_to(BENCH.parent)), *options.args]
    RESULTS.mkdir(exist_ok=True)
    record = RESULTS / f"{script.stem}.txt"
    partial = record.with_name(f".{record.name}.partial")
    with partial.open("w") as out:
        out.write(header(["python", *command[1:]]))
        child = subprocess.Popen(command, cwd=BENCH.parent, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for line in child.stdout:
            sys.stdout.write(line)
            sys.stdout.flush()
            out.write(line)
    if child.wait() != 0:
        partial.unlink()
        print(f"bench/run.py: {script.name} exited {child.returncode}; {record} kept as it was", file=sys.stderr)
        return child.returncode
    partial.replace(record)
    print(f"recorded {record.relative_to(BENCH.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
