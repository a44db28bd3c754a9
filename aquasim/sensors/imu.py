"""IMU model: exact readings from a trajectory plus bias, Gauss-Markov drift, white noise, vibration.

Sign convention: the accelerometer measures specific force f = R_imu_world (a - g) with
g = (0, 0, -GRAVITY_M_S2) in the z-up world, so a level IMU at rest reads
(0, 0, +9.81) m/s^2. The gyroscope measures the IMU's angular velocity relative to the
world (Earth rotation is ignored), in the IMU frame.

Measured = true + constant_bias + drift + white noise + vibration, per axis. The drift
is a first-order Gauss-Markov process whose steady-state standard deviation is
`bias_instability` and whose correlation time is `correlation_time_s` (the meaning
gnss-ins-sim documents for its b_drift/b_corr). Units are SI throughout: rad/s and
m/s^2, noise densities per sqrt(Hz), PSDs one-sided in unit^2/Hz.
"""

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from aquasim.sensors.trajectory import TrajectoryState, check_field, is_finite_number

GRAVITY_M_S2 = 9.81

Vector3 = tuple[float, float, float]


def _is_vector3(value: object, minimum: float | None = None) -> bool:
    return (
        isinstance(value, tuple)
        and len(value) == 3
        and all(is_finite_number(v) for v in value)
        and (minimum is None or all(v >= minimum for v in value))
    )


@dataclass(frozen=True)
class WhiteVibration:
    """Broadband vibration: white Gaussian with this standard deviation per axis (sensor units)."""

    std: Vector3

    def __post_init__(self) -> None:
        check_field(_is_vector3(self.std, 0.0), "vibration std", self.std, "three finite numbers >= 0")

    def sample(self, n: int, rate_hz: float, rng: np.random.Generator) -> np.ndarray:
        return rng.standard_normal((n, 3)) * np.asarray(self.std)


@dataclass(frozen=True)
class SineVibration:
    """A rotating machine's tone: amplitude per axis at one frequency, random phase per axis."""

    amplitude: Vector3
    frequency_hz: float

    def __post_init__(self) -> None:
        check_field(
            _is_vector3(self.amplitude, 0.0), "vibration amplitude", self.amplitude, "three finite numbers >= 0"
        )
        check_field(
            is_finite_number(self.frequency_hz) and self.frequency_hz > 0,
            "vibration frequency_hz",
            self.frequency_hz,
            "a finite number > 0",
        )

    def highest_frequency_hz(self) -> float:
        return self.frequency_hz

    def sample(self, n: int, rate_hz: float, rng: np.random.Generator) -> np.ndarray:
        phase = rng.uniform(0.0, 2.0 * math.pi, 3)
        t = np.arange(n) / rate_hz
        return np.asarray(self.amplitude) * np.sin(2.0 * math.pi * self.frequency_hz * t[:, None] + phase)


@dataclass(frozen=True)
class PsdVibration:
    """Vibration with a one-sided PSD table: rows (frequency_hz, x, y, z) in unit^2/Hz.

    The PSD is interpolated linearly in frequency and is zero outside the table. The
    series is synthesised over the whole record at once (Gaussian spectrum shaped by the
    PSD, one inverse FFT), so nothing repeats within a record.
    """

    table: tuple[tuple[float, float, float, float], ...]

    def __post_init__(self) -> None:
        rows_ok = (
            isinstance(self.table, tuple)
            and len(self.table) >= 2
            and all(
                isinstance(r, tuple) and len(r) == 4 and all(is_finite_number(v) and v >= 0 for v in r)
                for r in self.table
            )
        )
        check_field(
            rows_ok,
            "vibration psd table",
            self.table,
            "at least two rows (frequency_hz, x, y, z) of finite numbers >= 0",
        )
        freqs = [r[0] for r in self.table]
        check_field(
            all(b > a for a, b in zip(freqs, freqs[1:])), "vibration psd frequencies", freqs, "strictly increasing"
        )

    def highest_frequency_hz(self) -> float:
        return self.table[-1][0]

    def sample(self, n: int, rate_hz: float, rng: np.random.Generator) -> np.ndarray:
        table = np.asarray(self.table)
        freqs = np.fft.rfftfreq(n, 1.0 / rate_hz)
        psd = np.stack([np.interp(freqs, table[:, 0], table[:, 1 + i], left=0.0, right=0.0) for i in range(3)], axis=1)
        # E|X_k|^2 = psd * rate * n / 2 makes the one-sided periodogram 2|X_k|^2/(rate n) equal the PSD.
        gaussian = rng.standard_normal(psd.shape) + 1j * rng.standard_normal(psd.shape)
        spectrum = np.sqrt(psd * rate_hz * n / 4.0) * gaussian
        spectrum[0] = 0.0
        if n % 2 == 0:
            spectrum[-1] = np.sqrt(psd[-1] * rate_hz * n / 2.0) * rng.standard_normal(3)
        return np.fft.irfft(spectrum, n=n, axis=0)


Vibration = WhiteVibration | SineVibration | PsdVibration


@dataclass(frozen=True)
class SensorErrors:
    """Error model of one triad (gyroscope in rad/s, accelerometer in m/s^2), the same on each axis."""

    noise_density: float  # white noise, unit/sqrt(Hz): ARW for the gyro, VRW for the accel
    bias_instability: float  # steady-state std of the Gauss-Markov drift, unit
    correlation_time_s: float = 100.0
    constant_bias: Vector3 = (0.0, 0.0, 0.0)
    vibration: Vibration | None = None

    def __post_init__(self) -> None:
        check_field(
            is_finite_number(self.noise_density) and self.noise_density >= 0,
            "noise_density",
            self.noise_density,
            "a finite number >= 0",
        )
        check_field(
            is_finite_number(self.bias_instability) and self.bias_instability >= 0,
            "bias_instability",
            self.bias_instability,
            "a finite number >= 0",
        )
        check_field(
            is_finite_number(self.correlation_time_s) and self.correlation_time_s > 0,
            "correlation_time_s",
            self.correlation_time_s,
            "a finite number > 0",
        )
        check_field(_is_vector3(self.constant_bias), "constant_bias", self.constant_bias, "three finite numbers")
        check_field(
            self.vibration is None or isinstance(self.vibration, (WhiteVibration, SineVibration, PsdVibration)),
            "vibration",
            self.vibration,
            "None, WhiteVibration, SineVibration or PsdVibration",
        )

    def kalibr_random_walk(self) -> float:
        """Bias random walk [unit/s/sqrt(Hz)] matching the drift for times much shorter than its correlation time."""
        return self.bias_instability * math.sqrt(2.0 / self.correlation_time_s)


@dataclass(frozen=True)
class ImuConfig:
    """The simulated IMU: one error model per triad and the output rate."""

    gyro: SensorErrors
    accel: SensorErrors
    rate_hz: int = 200
    grade: str = "custom"

    def __post_init__(self) -> None:
        check_field(
            isinstance(self.rate_hz, int) and not isinstance(self.rate_hz, bool) and self.rate_hz > 0,
            "imu rate_hz",
            self.rate_hz,
            "a whole number of Hz > 0",
        )
        nyquist = self.rate_hz / 2.0
        for name, errors in (("gyro", self.gyro), ("accel", self.accel)):
            check_field(isinstance(errors, SensorErrors), name, errors, "SensorErrors")
            vib = errors.vibration
            if isinstance(vib, (SineVibration, PsdVibration)):
                top = vib.highest_frequency_hz()
                sine = isinstance(vib, SineVibration)
                check_field(
                    top < nyquist if sine else top <= nyquist,
                    f"{name} vibration frequency_hz",
                    top,
                    f"{'below' if sine else 'at most'} the Nyquist frequency {nyquist:g} Hz of rate_hz={self.rate_hz}",
                )


_DEG = math.pi / 180.0
# Built-in grades, the values of gnss-ins-sim's low/mid/high accuracy models, as
# (gyro ARW deg/sqrt(h), gyro bias instability deg/h, accel VRW m/s/sqrt(h), accel bias instability m/s^2).
GRADES = {
    "low": (0.75, 10.0, 0.05, 2.0e-4),
    "mid": (0.25, 3.5, 0.03, 5.0e-5),
    "high": (0.002, 0.1, 2.5e-5, 3.6e-6),
}
GRADE_CORRELATION_TIME_S = 100.0


def imu_grade(name: str, rate_hz: int = 200) -> ImuConfig:
    """A built-in grade ("low", "mid", "high") converted to SI units."""
    check_field(name in GRADES, "imu grade", name, ", ".join(GRADES) + " (or custom parameters)")
    arw, gyro_bi, vrw, accel_bi = GRADES[name]
    return ImuConfig(
        gyro=SensorErrors(arw * _DEG / 60.0, gyro_bi * _DEG / 3600.0, GRADE_CORRELATION_TIME_S),
        accel=SensorErrors(vrw / 60.0, accel_bi, GRADE_CORRELATION_TIME_S),
        rate_hz=rate_hz,
        grade=name,
    )


def _as_tuple(value: object) -> object:
    """Lists from YAML/JSON become tuples; anything else is left for validation to reject."""
    return tuple(value) if isinstance(value, list) else value


def _vibration_from_mapping(spec: object, where: str) -> Vibration:
    check_field(
        isinstance(spec, Mapping) and spec.get("kind") in ("white", "sine", "psd"),
        f"{where}.kind",
        spec.get("kind") if isinstance(spec, Mapping) else spec,
        "white, sine or psd",
    )
    fields = {"white": {"std"}, "sine": {"amplitude", "frequency_hz"}, "psd": {"table"}}[spec["kind"]]
    given = set(spec) - {"kind"}
    check_field(given == fields, f"{where} keys", sorted(given), ", ".join(sorted(fields)))
    if spec["kind"] == "white":
        return WhiteVibration(_as_tuple(spec["std"]))
    if spec["kind"] == "sine":
        return SineVibration(_as_tuple(spec["amplitude"]), spec["frequency_hz"])
    table = spec["table"]
    return PsdVibration(tuple(_as_tuple(row) for row in table) if isinstance(table, (list, tuple)) else table)


def _sensor_from_mapping(base: SensorErrors | None, spec: object, where: str) -> SensorErrors:
    spec = {} if spec is None else spec
    check_field(isinstance(spec, Mapping), where, spec, "a mapping of SensorErrors fields")
    names = {f.name for f in dataclasses.fields(SensorErrors)}
    unknown = sorted(set(spec) - names)
    check_field(not unknown, f"{where} key", unknown[0] if unknown else None, ", ".join(sorted(names)))
    values = dict(spec)
    if "constant_bias" in values:
        values["constant_bias"] = _as_tuple(values["constant_bias"])
    if values.get("vibration") is not None:
        values["vibration"] = _vibration_from_mapping(values["vibration"], f"{where}.vibration")
    if base is None:
        missing = sorted({"noise_density", "bias_instability"} - set(values))
        check_field(
            not missing,
            f"{where} custom parameter",
            missing[0] if missing else None,
            "noise_density and bias_instability are required for grade custom",
        )
        return SensorErrors(**values)
    return dataclasses.replace(base, **values)


def imu_config_from_mapping(spec: Mapping[str, object]) -> ImuConfig:
    """ImuConfig from scene data: {grade, rate_hz, gyro: {...}, accel: {...}}, SI units.

    grade is low, mid (default), high or custom; gyro/accel override SensorErrors
    fields and are required in full for custom. A vibration is
    {kind: white, std: [x, y, z]}, {kind: sine, amplitude: [x, y, z], frequency_hz: f}
    or {kind: psd, table: [[f, x, y, z], ...]}.
    """
    check_field(isinstance(spec, Mapping), "imu", spec, "a mapping")
    unknown = sorted(set(spec) - {"grade", "rate_hz", "gyro", "accel"})
    check_field(not unknown, "imu key", unknown[0] if unknown else None, "grade, rate_hz, gyro, accel")
    grade = spec.get("grade", "mid")
    rate_hz = spec.get("rate_hz", 200)
    if grade == "custom":
        gyro_base = accel_base = None
    else:
        base = imu_grade(grade, rate_hz)
        gyro_base, accel_base = base.gyro, base.accel
    return ImuConfig(
        gyro=_sensor_from_mapping(gyro_base, spec.get("gyro"), "imu.gyro"),
        accel=_sensor_from_mapping(accel_base, spec.get("accel"), "imu.accel"),
        rate_hz=rate_hz,
        grade=grade,
    )


def true_imu(state: TrajectoryState) -> tuple[np.ndarray, np.ndarray]:
    """Error-free (gyro [rad/s], accel [m/s^2]) in the IMU frame, gravity included in accel."""
    gravity = np.array([0.0, 0.0, -GRAVITY_M_S2])
    specific_force = np.einsum("nji,nj->ni", state.rotation, state.acceleration - gravity)
    return state.angular_velocity.copy(), specific_force


def gauss_markov(n: int, std: float, correlation_time_s: float, rate_hz: float, rng: np.random.Generator) -> np.ndarray:
    """(n,3) stationary first-order Gauss-Markov samples, exactly discretised (not Euler-stepped)."""
    decay = math.exp(-1.0 / (rate_hz * correlation_time_s))
    drive = rng.standard_normal((n, 3)) * (std * math.sqrt(1.0 - decay * decay))
    drive[0] = rng.standard_normal(3) * std  # start in the stationary distribution
    return first_order_recursion(drive, decay)


def first_order_recursion(drive: np.ndarray, decay: float) -> np.ndarray:
    """y[k] = drive[k] + decay * y[k - 1] (y[-1] = 0) along axis 0: scipy.signal.lfilter([1], [1, -decay]) with
    the same operations in the same order, without importing scipy.signal, which took 0.9 s of every render
    process's start-up (2-core Intel Xeon @ 2.60GHz, 2026-12-22)."""
    out = np.empty_like(drive, dtype=np.float64)
    previous = np.zeros(drive.shape[1:])
    for k, row in enumerate(drive):
        previous = row + decay * previous
        out[k] = previous
    return out


@dataclass(frozen=True)
class ImuReadings:
    """Simulated measurements and the bias (constant + drift) that went into them, all (N,3)."""

    gyro: np.ndarray
    accel: np.ndarray
    gyro_bias: np.ndarray
    accel_bias: np.ndarray


def _corrupt(
    errors: SensorErrors, truth: np.ndarray, rate_hz: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    n = truth.shape[0]
    drift = gauss_markov(n, errors.bias_instability, errors.correlation_time_s, rate_hz, rng)
    bias = np.asarray(errors.constant_bias) + drift
    measured = truth + bias + rng.standard_normal((n, 3)) * (errors.noise_density * math.sqrt(rate_hz))
    if errors.vibration is not None:
        measured = measured + errors.vibration.sample(n, rate_hz, rng)
    return measured, bias


def simulate_imu(
    config: ImuConfig, true_gyro: np.ndarray, true_accel: np.ndarray, rng: np.random.Generator
) -> ImuReadings:
    """Corrupt true readings sampled at config.rate_hz with the configured errors."""
    true_gyro, true_accel = np.asarray(true_gyro, dtype=float), np.asarray(true_accel, dtype=float)
    check_field(
        true_gyro.ndim == 2 and true_gyro.shape[1] == 3 and true_gyro.shape == true_accel.shape,
        "true readings shape",
        (true_gyro.shape, true_accel.shape),
        "two equal (N, 3) arrays",
    )
    gyro, gyro_bias = _corrupt(config.gyro, true_gyro, config.rate_hz, rng)
    accel, accel_bias = _corrupt(config.accel, true_accel, config.rate_hz, rng)
    return ImuReadings(gyro=gyro, accel=accel, gyro_bias=gyro_bias, accel_bias=accel_bias)


def kalibr_imu_parameters(config: ImuConfig) -> dict[str, float]:
    """The four Kalibr noise parameters (continuous time) and update_rate for imu.yaml."""
    return {
        "accelerometer_noise_density": config.accel.noise_density,
        "accelerometer_random_walk": config.accel.kalibr_random_walk(),
        "gyroscope_noise_density": config.gyro.noise_density,
        "gyroscope_random_walk": config.gyro.kalibr_random_walk(),
        "update_rate": float(config.rate_hz),
    }
