"""Allan deviation (allantools) of long static records recovers each grade's white noise and Gauss-Markov drift."""

import math

import allantools
import numpy as np
import pytest
from scipy.signal import lfilter

from aquasim.sensors.imu import first_order_recursion, imu_grade, simulate_imu

RATE_HZ = 20  # the model is rate-aware; a low rate keeps a 40 000 s record cheap
DURATION_S = 40_000
TAUS_S = np.array([0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100, 150, 200, 300, 500])

# The grades in the units datasheets use: (gyro ARW deg/sqrt(h), gyro BI deg/h, accel VRW m/s/sqrt(h), accel BI m/s^2).
DATASHEET = {"low": (0.75, 10.0, 0.05, 2e-4), "mid": (0.25, 3.5, 0.03, 5e-5), "high": (0.002, 0.1, 2.5e-5, 3.6e-6)}


def gauss_markov_avar(tau, std, correlation_time):
    """Allan variance of a first-order Gauss-Markov process (IEEE Std 952 / El-Sheimy et al. 2008)."""
    x = tau / correlation_time
    return std**2 / x**2 * (2 * x - 3 + 4 * np.exp(-x) - np.exp(-2 * x))


def measured_avar(data):
    """Allan variance averaged over the three axes."""
    curves = [allantools.oadev(data[:, i], rate=RATE_HZ, data_type="freq", taus=TAUS_S) for i in range(3)]
    np.testing.assert_allclose(curves[0][0], TAUS_S)
    return np.mean([c[1] ** 2 for c in curves], axis=0)


@pytest.mark.parametrize("grade", ["low", "mid", "high"])
def test_allan_deviation_recovers_the_grade(grade):
    arw, gyro_bi, vrw, accel_bi = DATASHEET[grade]
    expected = {  # SI: rad/s/sqrt(Hz), rad/s, m/s^2/sqrt(Hz), m/s^2
        "gyro": (math.radians(arw) / 60, math.radians(gyro_bi) / 3600),
        "accel": (vrw / 60, accel_bi),
    }
    config = imu_grade(grade, rate_hz=RATE_HZ)
    n = RATE_HZ * DURATION_S
    static = simulate_imu(config, np.zeros((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1)), np.random.default_rng(7))
    tc = 100.0

    for name, data in (("gyro", static.gyro), ("accel", static.accel)):
        density, bias_std = expected[name]
        avar = measured_avar(data - data.mean(axis=0))
        white, drift = density**2 / TAUS_S, gauss_markov_avar(TAUS_S, bias_std, tc)

        # White-noise density: sigma(tau) * sqrt(tau) where theory says white noise is >= 98% of the variance.
        white_region = white / (white + drift) >= 0.98
        assert white_region.sum() >= 3, white_region
        density_hat = np.median(np.sqrt(avar[white_region] * TAUS_S[white_region]))
        # Measured: within 0.31% at worst (high accel); 800 000 samples put its scatter near 0.3%.
        assert density_hat == pytest.approx(density, rel=0.01), (name, density_hat, density)

        # Bias-instability region: the whole curve from Tc/2 to 5 Tc follows white + Gauss-Markov theory.
        # Measured: within 7.2% at worst, at tau = 500 s, where 40 000 s hold only 80 independent spans (scatter
        # ~8%); so the bound stays 10%, and docs/sensors.md claims the densities, not this curve, to 1%.
        drift_region = TAUS_S >= tc / 2
        np.testing.assert_allclose(np.sqrt(avar[drift_region]), np.sqrt(white + drift)[drift_region], rtol=0.10)

        # And a least-squares fit of the two linear coefficients gives back the configured bias instability.
        design = np.stack([1 / TAUS_S, gauss_markov_avar(TAUS_S, 1.0, tc)], axis=1) / avar[:, None]
        (n2, s2), *_ = np.linalg.lstsq(design, np.ones_like(avar), rcond=None)
        # Measured: bias instability within 5.1% (low accel; it rests on the scattered long-tau end), density 0.43%.
        assert math.sqrt(s2) == pytest.approx(bias_std, rel=0.10), (name, math.sqrt(s2), bias_std)
        assert math.sqrt(n2) == pytest.approx(density, rel=0.01)

    # The drift the readings carry is reported as the bias; its short-time random walk is imu.yaml's.
    for errors, bias in ((config.gyro, static.gyro_bias), (config.accel, static.accel_bias)):
        step = RATE_HZ  # increments over 1 s << Tc
        increments = bias[step::step] - bias[:-step:step]
        # Measured: within 0.34% (gyro) and 0.007% (accel) of imu.yaml's random walk.
        assert math.sqrt(increments.var()) == pytest.approx(errors.kalibr_random_walk(), rel=0.01)


def test_the_gauss_markov_recursion_is_scipys_first_order_filter_to_the_bit():
    drive = np.random.default_rng(3).standard_normal((5000, 3))
    for decay in (0.0, 0.5, 0.999, math.exp(-1.0 / (200.0 * 100.0))):
        expected = lfilter([1.0], [1.0, -decay], drive, axis=0)
        np.testing.assert_array_equal(first_order_recursion(drive, decay), expected)
