"""A one-line progress bar on stderr: frames done, frames per second, ETA."""

from __future__ import annotations

import sys
import time


class Progress:
    """Redraws in place on a terminal; on a pipe (CI, logs) prints a line at most every `every_s` seconds."""

    def __init__(self, total: int, label: str = "frames", stream=sys.stderr, every_s: float = 10.0):
        self.total, self.label, self.stream, self.every_s = total, label, stream, every_s
        self.done = 0
        self.skipped = 0
        self.start = time.monotonic()
        self.last_print = float("-inf")
        self.tty = getattr(stream, "isatty", lambda: False)()

    def advance(self, n: int = 1, skipped: bool = False, note: str = "") -> None:
        self.done += n
        if skipped:
            self.skipped += n
        now = time.monotonic()
        finished = self.done >= self.total
        if self.tty or finished or now - self.last_print >= self.every_s:
            self.last_print = now
            end = "\n" if finished or not self.tty else ""
            self.stream.write(("\r" if self.tty else "") + self.line(now, note) + end)
            self.stream.flush()

    def line(self, now: float, note: str = "") -> str:
        rendered = self.done - self.skipped
        elapsed = max(now - self.start, 1e-9)
        rate = rendered / elapsed
        remaining = self.total - self.done
        eta = remaining / rate if rate > 0 else float("nan")
        width = 24
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        eta_text = "--:--" if eta != eta else f"{int(eta // 60):02d}:{int(eta % 60):02d}"
        skipped = f" ({self.skipped} already done)" if self.skipped else ""
        return (
            f"{note}[{bar}] {self.label} {self.done}/{self.total}{skipped}  {rate:.2f} {self.label}/s  ETA {eta_text}"
        )
