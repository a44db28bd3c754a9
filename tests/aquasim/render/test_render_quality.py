"""bench/render_quality.py: its unbiased PSNR recovers the error against a noise-free image, and --quick runs end to
end, twice over one --cache, the second time reading Blender's defaults and the references back (times unchecked)."""

from __future__ import annotations

import importlib.util
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from skimage.metrics import peak_signal_noise_ratio

BENCH = Path(__file__).resolve().parents[3] / "bench" / "render_quality.py"
ROWS = ("Blender defaults", "final (before tuning)", "final", "preview", "tiny", "final, 8 samples")


def _bench_module():
    spec = importlib.util.spec_from_file_location("render_quality", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# (row noise, reference noise, tolerance in dB, how far below the truth the plain PSNR falls at least). Measured
# over 6 seeds: unbiased within 0.22 dB of the truth (a reference much noisier than the row: 9.9 dB of bias taken
# out), 0.011 and 0.043 dB for the others, whose plain PSNR is 0.47 and 3.0 dB too low.
@pytest.mark.parametrize(
    "row_sigma, reference_sigma, tolerance, bias", [(2.0, 6.0, 0.3, 9.0), (6.0, 2.0, 0.05, 0.4), (4.0, 4.0, 0.08, 2.8)]
)
def test_unbiased_psnr_is_the_psnr_against_the_noise_free_image(row_sigma, reference_sigma, tolerance, bias):
    """Images of a known noise-free truth: the row's plain PSNR is dragged down by the reference's own noise, the
    unbiased one, from a second independent reference, matches skimage's PSNR against the truth itself."""
    bench = _bench_module()
    rng = np.random.default_rng(5)
    truth = rng.integers(40, 216, (2, 180, 320, 3)).astype(np.uint8)  # both cameras' crops

    def noisy(sigma):
        return [np.clip(np.rint(t + rng.normal(0, sigma, t.shape)), 0, 255).astype(np.uint8) for t in truth]

    row, reference, second_reference = noisy(row_sigma), noisy(reference_sigma), noisy(reference_sigma)
    error = bench.mse(row, reference)
    unbiased = bench.psnr_of(error - bench.mse(reference, second_reference) / 2)
    true_psnr = peak_signal_noise_ratio(np.stack(truth), np.stack(row), data_range=255)
    assert bench.psnr_of(bench.mse(row, list(truth))) == pytest.approx(true_psnr, abs=1e-9)
    assert unbiased == pytest.approx(true_psnr, abs=tolerance)
    assert bench.psnr_of(error) < true_psnr - bias  # what the correction is for: the plain PSNR is too low
    assert bench.psnr_of(0.0) == math.inf


def _run_quick(cache: Path) -> tuple[str, dict[str, list[str]]]:
    result = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--repeats", "1", "--sweep", "8", "--cache", str(cache)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("row "))
    table = {}
    for line in lines[header + 1 : header + 1 + len(ROWS)]:
        name = next(n for n in sorted(ROWS, key=len, reverse=True) if line.startswith(n))
        table[name] = line[len(name) :].split()
    assert set(table) == set(ROWS)
    return result.stdout, table


@pytest.mark.render
@pytest.mark.slow  # two runs of the bench: about 35 s on a busy core (measured 34 s)
def test_quick_bench_runs_twice_over_one_cache_and_the_second_reads_it_back(tmp_path):
    cache = tmp_path / "cache"
    first_out, first = _run_quick(cache)
    for name, fields in first.items():
        assert fields[0] == "64x36", (name, fields)
        assert name != "final, 8 samples" or fields[1] == "8", fields
        seconds, speed_up, psnr, unbiased = fields[3].lstrip("~"), fields[5], float(fields[6]), float(fields[7])
        assert float(seconds) > 0 and math.isfinite(psnr), (name, fields)
        assert unbiased >= psnr, (name, fields)  # the reference's own noise taken out of the error
        assert speed_up == "-" or float(speed_up) > 0, (name, fields)
    assert "'Blender defaults': one crop pair, this run" in first_out
    assert re.search(r"^ground-truth pass at 64x36: \+-?[\d.]+ s per view = -?[\d.]+% ", first_out, re.MULTILINE)
    cached = sorted(p.name for p in cache.iterdir())
    assert cached and all(re.fullmatch(r"crop_pair_64x36_[0-9a-f]{16}\.npz", name) for name in cached), cached

    second_out, second = _run_quick(cache)
    assert "'Blender defaults': one crop pair, read from --cache (an earlier run)" in second_out
    assert sorted(p.name for p in cache.iterdir()) == cached  # everything costly came from the cache
    # The same cached crops against the same cached references: the same PSNR to the last digit.
    assert first["Blender defaults"][6:8] == second["Blender defaults"][6:8]
    noise = [re.search(r"the reference itself is ([\d.]+) dB", out)[1] for out in (first_out, second_out)]
    assert noise[0] == noise[1]
