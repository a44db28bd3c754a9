"""bench/render_quality.py --quick runs end to end and prints a table a reader can parse (times are not checked)."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.render

BENCH = Path(__file__).resolve().parents[3] / "bench" / "render_quality.py"
ROWS = ("Blender defaults", "final (before tuning)", "final", "preview", "tiny", "final, 8 samples")


def test_quick_bench_prints_finite_psnr_for_every_row():
    result = subprocess.run([sys.executable, str(BENCH), "--quick", "--repeats", "1", "--sweep", "8"],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("row "))
    table = {}
    for line in lines[header + 1: header + 1 + len(ROWS)]:
        name = next(n for n in sorted(ROWS, key=len, reverse=True) if line.startswith(n))
        fields = line[len(name):].split()
        table[name] = fields
    assert set(table) == set(ROWS)
    for name, fields in table.items():
        assert fields[0] == "64x36", (name, fields)
        assert name != "final, 8 samples" or fields[1] == "8", fields
        seconds, speed_up, psnr, unbiased = fields[3].lstrip("~"), fields[5], float(fields[6]), float(fields[7])
        assert float(seconds) > 0 and math.isfinite(psnr), (name, fields)
        assert unbiased >= psnr, (name, fields)  # the reference's own noise taken out of the error
        assert speed_up == "-" or float(speed_up) > 0, (name, fields)
    noise = re.search(r"^unbiased: .* the reference itself is ([\d.]+) dB at 64x36", result.stdout, re.MULTILINE)
    assert noise, result.stdout
    for name, fields in table.items():  # every row's error less its unbiased error is the reference's own noise
        psnr, unbiased = float(fields[6]), float(fields[7])
        if math.isfinite(unbiased):
            assert 10 ** (-psnr / 10) - 10 ** (-unbiased / 10) == pytest.approx(10 ** (-float(noise[1]) / 10),
                                                                              rel=0.05), (name, fields)
    assert re.search(r"^ground-truth pass at 64x36: \+-?[\d.]+ s per view = -?[\d.]+% ", result.stdout, re.MULTILINE)
