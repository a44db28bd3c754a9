"""Vibration: Welch PSD (scipy) of PSD vibration matches its table; a sine peaks at its frequency; white has its std."""

import numpy as np
import pytest
from scipy.signal import welch

from aquasim.sensors.imu import ImuConfig, PsdVibration, SensorErrors, SineVibration, WhiteVibration, simulate_imu

RATE_HZ = 200
# One-sided PSD, rows (frequency Hz, x, y, z) in (m/s^2)^2/Hz; zero outside 5..90 Hz.
TABLE = ((5.0, 1e-4, 2e-4, 5e-5), (20.0, 4e-4, 2e-4, 5e-5), (60.0, 4e-4, 1e-4, 1e-4), (90.0, 1e-4, 1e-4, 2e-4))


def vibration_only(accel_vibration, seconds, seed):
    """The accelerometer's error with every other error switched off."""
    quiet = SensorErrors(noise_density=0.0, bias_instability=0.0)
    config = ImuConfig(gyro=quiet, accel=SensorErrors(0.0, 0.0, vibration=accel_vibration), rate_hz=RATE_HZ)
    n = RATE_HZ * seconds
    truth = np.tile([0.0, 0.0, 9.81], (n, 1))
    readings = simulate_imu(config, np.zeros((n, 3)), truth, np.random.default_rng(seed))
    assert not readings.gyro.any()
    return readings.accel - truth


def test_psd_vibration_matches_the_table_and_never_repeats():
    x = vibration_only(PsdVibration(TABLE), seconds=600, seed=1)
    freqs, psd = welch(x, fs=RATE_HZ, nperseg=2048, axis=0)
    table = np.asarray(TABLE)
    requested = np.stack([np.interp(freqs, table[:, 0], table[:, 1 + i], left=0, right=0) for i in range(3)], axis=1)

    # Tolerance: within 10% in every 5 Hz band inside the table (Welch's scatter per band is ~2%, so 5 sigma).
    for lo in np.arange(7.5, 87.5, 5.0):
        band = (freqs >= lo) & (freqs < lo + 5.0)
        np.testing.assert_allclose(psd[band].mean(axis=0), requested[band].mean(axis=0), rtol=0.10, err_msg=f"{lo} Hz")
    # Outside the table the power is below 1% of the table's lowest level.
    outside = (freqs < 4.0) | (freqs > 91.0)
    assert psd[outside].max() < 0.01 * table[:, 1:].min()
    # Total power equals the integral of the table.
    integral = np.trapz(table[:, 1:], table[:, 0], axis=0)
    np.testing.assert_allclose(x.var(axis=0), integral, rtol=0.03)

    # No periodic tiling: beyond 0.5 s the autocorrelation is at noise level at every lag.
    for axis in range(3):
        spectrum = np.fft.rfft(x[:, axis], 2 * len(x))
        acf = np.fft.irfft(np.abs(spectrum) ** 2)[: len(x)]
        acf /= acf[0]
        assert np.abs(acf[RATE_HZ // 2 : len(x) // 2]).max() < 0.05


def test_sine_vibration_peaks_at_its_frequency_with_its_amplitude():
    amplitude, frequency = (0.02, 0.01, 0.03), 12.5
    x = vibration_only(SineVibration(amplitude, frequency), seconds=60, seed=2)
    freqs, psd = welch(x, fs=RATE_HZ, nperseg=4096, axis=0)
    resolution = freqs[1]
    for axis in range(3):
        assert abs(freqs[np.argmax(psd[:, axis])] - frequency) <= resolution
    np.testing.assert_allclose(x.std(axis=0), np.asarray(amplitude) / np.sqrt(2), rtol=0.01)
    # A random phase per axis: the axes are not in step.
    phases = np.angle(np.fft.rfft(x, axis=0)[int(round(frequency * 60))])
    assert np.ptp(phases) > 0.1


def test_white_vibration_has_its_std_and_a_flat_spectrum():
    std = (0.1, 0.2, 0.05)
    x = vibration_only(WhiteVibration(std), seconds=120, seed=3)
    np.testing.assert_allclose(x.std(axis=0), std, rtol=0.02)
    freqs, psd = welch(x, fs=RATE_HZ, nperseg=1024, axis=0)
    flat = 2 * np.asarray(std) ** 2 / RATE_HZ
    inner = (freqs > 1) & (freqs < RATE_HZ / 2 - 1)
    np.testing.assert_allclose(psd[inner].mean(axis=0), flat, rtol=0.05)
    assert x.mean(axis=0) == pytest.approx(np.zeros(3), abs=0.01)
