"""Analytic rig trajectories: the IMU (body, FLU) pose in the world, with exact derivatives.

Every trajectory is a steady drift along a course plus sums of sinusoids in surge, sway,
heave, roll, pitch and yaw, so position, velocity, acceleration, attitude and body rate
are closed-form at any time. The IMU stream, groundtruth.csv and the Blender cameras are
all evaluated from the same object, which is what keeps them consistent to rounding.

Attitude is z-y-x Euler: R_world_imu = Rz(yaw) Ry(pitch) Rx(roll). In the FLU body frame
a positive pitch turns the nose (body +x) down, a positive roll lowers the right side.
"""

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from aquasim.errors import AquaSimError
from aquasim.sensors.rotations import invert_transform, matrix_from_quat, pose_matrix, quat_from_euler_zyx

MAX_TILT_RAD = math.radians(60.0)


def check_field(ok: bool, field: str, value: object, allowed: str) -> None:
    """Raise the one-line AquaSimError naming the field, the bad value and what is allowed."""
    if not ok:
        raise AquaSimError(f"{field}={value!r} is invalid; allowed: {allowed}")


def is_finite_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class Oscillation:
    """One sinusoid a*sin(2*pi*t/period + phase) in one degree of freedom."""

    amplitude: float
    period_s: float
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        check_field(
            is_finite_number(self.amplitude) and self.amplitude >= 0,
            "amplitude",
            self.amplitude,
            "a finite number >= 0",
        )
        check_field(
            is_finite_number(self.period_s) and self.period_s > 0, "period_s", self.period_s, "a finite number > 0"
        )
        check_field(is_finite_number(self.phase_rad), "phase_rad", self.phase_rad, "a finite number")

    def derivatives(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Value, first and second time derivative at times t."""
        w = 2.0 * math.pi / self.period_s
        s, c = np.sin(w * t + self.phase_rad), np.cos(w * t + self.phase_rad)
        return self.amplitude * s, self.amplitude * w * c, -self.amplitude * w * w * s


def _sum_derivatives(terms: tuple[Oscillation, ...], t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    total = [np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)]
    for term in terms:
        for acc, part in zip(total, term.derivatives(t)):
            acc += part
    return total[0], total[1], total[2]


@dataclass(frozen=True)
class TrajectoryState:
    """The IMU's exact kinematic state at N times; arrays have a leading axis N."""

    timestamps_s: np.ndarray
    position: np.ndarray  # (N,3) p_world_imu [m]
    velocity: np.ndarray  # (N,3) in world [m/s]
    acceleration: np.ndarray  # (N,3) in world [m/s^2], gravity not included
    quaternion: np.ndarray  # (N,4) w-first q_world_imu
    rotation: np.ndarray  # (N,3,3) R_world_imu
    angular_velocity: np.ndarray  # (N,3) of imu w.r.t. world, in the IMU frame [rad/s]


@dataclass(frozen=True)
class WaveTrajectory:
    """Drift at speed_m_s along heading_rad from origin, plus sinusoids in all six DOF.

    surge/sway are along/across the heading, heave is world z; roll and pitch oscillate
    about their means, yaw about the heading. Frozen and JSON-able via dataclasses.asdict,
    so scene.json can record every sampled phase.
    """

    kind: str
    origin: tuple[float, float, float]
    heading_rad: float
    speed_m_s: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    surge: tuple[Oscillation, ...] = ()
    sway: tuple[Oscillation, ...] = ()
    heave: tuple[Oscillation, ...] = ()
    roll: tuple[Oscillation, ...] = ()
    pitch: tuple[Oscillation, ...] = ()
    yaw: tuple[Oscillation, ...] = ()

    def state(self, timestamps_s: np.ndarray) -> TrajectoryState:
        """Exact pose, velocity, acceleration and body rate at the given times [s]."""
        t = np.asarray(timestamps_s, dtype=float).reshape(-1)
        surge, surge_d, surge_dd = _sum_derivatives(self.surge, t)
        sway, sway_d, sway_dd = _sum_derivatives(self.sway, t)
        heave, heave_d, heave_dd = _sum_derivatives(self.heave, t)
        roll, roll_d, _ = _sum_derivatives(self.roll, t)
        pitch, pitch_d, _ = _sum_derivatives(self.pitch, t)
        yaw, yaw_d, _ = _sum_derivatives(self.yaw, t)

        along = np.array([math.cos(self.heading_rad), math.sin(self.heading_rad), 0.0])
        across = np.array([-math.sin(self.heading_rad), math.cos(self.heading_rad), 0.0])
        up = np.array([0.0, 0.0, 1.0])

        def world(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
            return a[:, None] * along + b[:, None] * across + c[:, None] * up

        position = np.asarray(self.origin, dtype=float) + world(self.speed_m_s * t + surge, sway, heave)
        velocity = world(self.speed_m_s + surge_d, sway_d, heave_d)
        acceleration = world(surge_dd, sway_dd, heave_dd)

        euler = (self.roll_rad + roll, self.pitch_rad + pitch, self.heading_rad + yaw)
        return _state(t, position, velocity, acceleration, euler, (roll_d, pitch_d, yaw_d))

    def poses(self, timestamps_s: np.ndarray) -> np.ndarray:
        """(N,4,4) T_world_imu at the given times [s]."""
        s = self.state(timestamps_s)
        return pose_matrix(s.rotation, s.position)


def _state(t, position, velocity, acceleration, euler, euler_rates) -> TrajectoryState:
    """The TrajectoryState of a z-y-x Euler attitude (roll, pitch, yaw) and its time derivatives."""
    (phi, theta, psi), (roll_d, pitch_d, yaw_d) = euler, euler_rates
    sphi, cphi, sth, cth = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    body_rate = np.stack(
        [
            roll_d - yaw_d * sth,
            pitch_d * cphi + yaw_d * sphi * cth,
            -pitch_d * sphi + yaw_d * cphi * cth,
        ],
        axis=-1,
    )
    quaternion = quat_from_euler_zyx(phi, theta, psi)
    return TrajectoryState(
        timestamps_s=t,
        position=position,
        velocity=velocity,
        acceleration=acceleration,
        quaternion=quaternion,
        rotation=matrix_from_quat(quaternion),
        angular_velocity=body_rate,
    )


@dataclass(frozen=True)
class VesselParams:
    """A surface vessel drifting on waves; the IMU rides height_m above mean water level.

    Sway follows roll (same period and phase), as a hull rolling in a beam sea does.
    """

    height_m: float = 1.0
    speed_m_s: float = 0.3
    heading_rad: float = 0.0
    start_xy: tuple[float, float] = (0.0, 0.0)
    pitch_rad: float = 0.0
    heave_amplitude_m: float = 0.08
    heave_period_s: float = 4.0
    sway_amplitude_m: float = 0.05
    roll_amplitude_rad: float = math.radians(4.0)
    roll_period_s: float = 5.0
    pitch_amplitude_rad: float = math.radians(2.0)
    pitch_period_s: float = 4.0
    yaw_amplitude_rad: float = math.radians(1.5)
    yaw_period_s: float = 9.0

    def __post_init__(self) -> None:
        _check_common(self)
        check_field(
            self.height_m > self.heave_amplitude_m,
            "height_m",
            self.height_m,
            f"a height above the heave amplitude {self.heave_amplitude_m} m (the rig stays above water)",
        )


@dataclass(frozen=True)
class RovParams:
    """An ROV flying a straight transect depth_m below mean water level, with small station-keeping wobble."""

    depth_m: float = 2.0
    speed_m_s: float = 0.25
    heading_rad: float = 0.0
    start_xy: tuple[float, float] = (0.0, 0.0)
    pitch_rad: float = 0.0
    heave_amplitude_m: float = 0.03
    heave_period_s: float = 7.0
    sway_amplitude_m: float = 0.05
    sway_period_s: float = 9.0
    roll_amplitude_rad: float = math.radians(1.0)
    roll_period_s: float = 6.0
    pitch_amplitude_rad: float = math.radians(1.5)
    pitch_period_s: float = 7.0
    yaw_amplitude_rad: float = math.radians(3.0)
    yaw_period_s: float = 12.0

    def __post_init__(self) -> None:
        _check_common(self)
        check_field(
            self.depth_m > self.heave_amplitude_m,
            "depth_m",
            self.depth_m,
            f"a depth below the heave amplitude {self.heave_amplitude_m} m (the rig stays under water)",
        )


@dataclass(frozen=True)
class BobbingParams:
    """A near-static camera bobbing height_m above the surface.

    Heave and surge trace the circular orbit of a deep-water wave particle (equal
    amplitude, surge a quarter period ahead), on top of a slow drift.
    """

    height_m: float = 0.6
    speed_m_s: float = 0.03
    heading_rad: float = 0.0
    start_xy: tuple[float, float] = (0.0, 0.0)
    pitch_rad: float = 0.0
    heave_amplitude_m: float = 0.12
    heave_period_s: float = 3.0
    roll_amplitude_rad: float = math.radians(6.0)
    roll_period_s: float = 3.5
    pitch_amplitude_rad: float = math.radians(4.0)
    pitch_period_s: float = 3.0
    yaw_amplitude_rad: float = math.radians(3.0)
    yaw_period_s: float = 10.0

    def __post_init__(self) -> None:
        _check_common(self)
        check_field(
            self.height_m > self.heave_amplitude_m,
            "height_m",
            self.height_m,
            f"a height above the heave amplitude {self.heave_amplitude_m} m (the rig stays above water)",
        )


TrajectoryParams = VesselParams | RovParams | BobbingParams


def _check_common(p: TrajectoryParams) -> None:
    for f in dataclasses.fields(p):
        value = getattr(p, f.name)
        if f.name == "start_xy":
            check_field(
                isinstance(value, tuple) and len(value) == 2 and all(is_finite_number(v) for v in value),
                f.name,
                value,
                "two finite numbers (x, y) in metres",
            )
            continue
        check_field(is_finite_number(value), f.name, value, "a finite number")
        if f.name.endswith("_period_s"):
            check_field(value > 0, f.name, value, "a period > 0 s")
        if f.name.endswith(("_amplitude_m", "_amplitude_rad")) or f.name in ("speed_m_s", "height_m", "depth_m"):
            check_field(value >= 0, f.name, value, "a value >= 0")
    for axis in ("roll", "pitch"):
        mean = p.pitch_rad if axis == "pitch" else 0.0
        amplitude = getattr(p, f"{axis}_amplitude_rad")
        check_field(
            abs(mean) + amplitude <= MAX_TILT_RAD,
            f"{axis}_amplitude_rad",
            amplitude,
            f"|mean| + amplitude <= {MAX_TILT_RAD:.4f} rad (60 deg)",
        )


def _phase(rng: np.random.Generator | None) -> float:
    return float(rng.uniform(0.0, 2.0 * math.pi)) if rng is not None else 0.0


def _vessel(p: VesselParams, rng: np.random.Generator | None) -> WaveTrajectory:
    roll_phase = _phase(rng)
    return WaveTrajectory(
        kind="vessel",
        origin=(p.start_xy[0], p.start_xy[1], p.height_m),
        heading_rad=p.heading_rad,
        speed_m_s=p.speed_m_s,
        pitch_rad=p.pitch_rad,
        sway=(Oscillation(p.sway_amplitude_m, p.roll_period_s, roll_phase),),
        heave=(Oscillation(p.heave_amplitude_m, p.heave_period_s, _phase(rng)),),
        roll=(Oscillation(p.roll_amplitude_rad, p.roll_period_s, roll_phase),),
        pitch=(Oscillation(p.pitch_amplitude_rad, p.pitch_period_s, _phase(rng)),),
        yaw=(Oscillation(p.yaw_amplitude_rad, p.yaw_period_s, _phase(rng)),),
    )


def _rov(p: RovParams, rng: np.random.Generator | None) -> WaveTrajectory:
    return WaveTrajectory(
        kind="rov",
        origin=(p.start_xy[0], p.start_xy[1], -p.depth_m),
        heading_rad=p.heading_rad,
        speed_m_s=p.speed_m_s,
        pitch_rad=p.pitch_rad,
        sway=(Oscillation(p.sway_amplitude_m, p.sway_period_s, _phase(rng)),),
        heave=(Oscillation(p.heave_amplitude_m, p.heave_period_s, _phase(rng)),),
        roll=(Oscillation(p.roll_amplitude_rad, p.roll_period_s, _phase(rng)),),
        pitch=(Oscillation(p.pitch_amplitude_rad, p.pitch_period_s, _phase(rng)),),
        yaw=(Oscillation(p.yaw_amplitude_rad, p.yaw_period_s, _phase(rng)),),
    )


def _bobbing(p: BobbingParams, rng: np.random.Generator | None) -> WaveTrajectory:
    wave_phase = _phase(rng)
    return WaveTrajectory(
        kind="bobbing",
        origin=(p.start_xy[0], p.start_xy[1], p.height_m),
        heading_rad=p.heading_rad,
        speed_m_s=p.speed_m_s,
        pitch_rad=p.pitch_rad,
        surge=(Oscillation(p.heave_amplitude_m, p.heave_period_s, wave_phase + math.pi / 2),),
        heave=(Oscillation(p.heave_amplitude_m, p.heave_period_s, wave_phase),),
        roll=(Oscillation(p.roll_amplitude_rad, p.roll_period_s, _phase(rng)),),
        pitch=(Oscillation(p.pitch_amplitude_rad, p.pitch_period_s, _phase(rng)),),
        yaw=(Oscillation(p.yaw_amplitude_rad, p.yaw_period_s, _phase(rng)),),
    )


KINDS = {"vessel": (VesselParams, _vessel), "rov": (RovParams, _rov), "bobbing": (BobbingParams, _bobbing)}


def make_trajectory(
    kind: str,
    params: TrajectoryParams | Mapping[str, object] | None = None,
    rng: np.random.Generator | None = None,
) -> WaveTrajectory:
    """Build a trajectory of one kind from its parameters (dataclass, mapping or defaults).

    rng draws the phases of the oscillations; without it every phase is 0.
    """
    check_field(kind in KINDS, "trajectory kind", kind, ", ".join(KINDS))
    params_type, build = KINDS[kind]
    if params is None:
        params = params_type()
    elif isinstance(params, Mapping):
        names = {f.name for f in dataclasses.fields(params_type)}
        unknown = sorted(set(params) - names)
        check_field(
            not unknown, f"{kind} trajectory parameter", unknown[0] if unknown else None, ", ".join(sorted(names))
        )
        values = dict(params)
        if "start_xy" in values and isinstance(values["start_xy"], (list, tuple)):
            values["start_xy"] = tuple(values["start_xy"])
        params = params_type(**values)
    check_field(
        isinstance(params, params_type),
        f"{kind} trajectory params",
        type(params).__name__,
        f"{params_type.__name__}, a mapping of its fields, or None",
    )
    return build(params, rng)


#: A hull rig's cameras sit this far under the hull's waterplane [m] and look this far up or down [rad] (FLU: a
#: positive pitch looks down): 25 deg up to 10 deg down, as a GoPro on an autonomous surface vessel's hull.
HULL_DEPTH_RANGE_M = (0.05, 0.6)
HULL_PITCH_RANGE_RAD = (math.radians(-25.0), math.radians(10.0))


@dataclass(frozen=True)
class HullTrajectory:
    """A rig fixed under a floating hull: a drift at speed_m_s along heading_rad from origin, and the IMU height,
    roll and wave pitch the hull takes on the surface at sample_times_s (one sample per frame, from the water
    under its footprint: aquasim.scene.floating.ride_hull), joined by natural cubic splines, so the poses pass
    through every frame's and the IMU reads their exact, continuous derivatives. Without samples the hull
    lies on still water. The cameras' midpoint (rig_offset_m in the IMU frame) sits depth_m under the hull's
    waterplane; pitch_rad, the cameras' look pitch, adds to the hull's own."""

    kind: str = "hull"
    origin: tuple[float, float] = (0.0, 0.0)
    heading_rad: float = 0.0
    speed_m_s: float = 0.5
    pitch_rad: float = 0.0
    depth_m: float = 0.2
    length_m: float = 2.0
    beam_m: float = 1.0
    rig_offset_m: tuple[float, float, float] = (0.05, 0.0, 0.0)
    sample_times_s: tuple[float, ...] = ()
    height_m: tuple[float, ...] = ()
    roll_rad: tuple[float, ...] = ()
    wave_pitch_rad: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        low, high = HULL_DEPTH_RANGE_M
        check_field(
            is_finite_number(self.depth_m) and low <= self.depth_m <= high, "depth_m", self.depth_m, f"{low}..{high} m"
        )
        low, high = HULL_PITCH_RANGE_RAD
        check_field(
            is_finite_number(self.pitch_rad) and low - 1e-12 <= self.pitch_rad <= high + 1e-12,
            "pitch_rad",
            self.pitch_rad,
            f"{low:.4f}..{high:.4f} rad (25 deg up to 10 deg down)",
        )
        for name, lowest in (("speed_m_s", 0.0), ("length_m", 0.05), ("beam_m", 0.05)):
            value = getattr(self, name)
            check_field(is_finite_number(value) and value >= lowest, name, value, f"a finite number >= {lowest:g}")
        sizes = {len(getattr(self, n)) for n in ("sample_times_s", "height_m", "roll_rad", "wave_pitch_rad")}
        check_field(len(sizes) == 1, "hull samples", sorted(sizes), "one height, roll and pitch per sample time")

    def still_height_m(self) -> float:
        """The IMU's z on still water: the cameras' midpoint depth_m under z = 0 at the mean attitude."""
        R = matrix_from_quat(quat_from_euler_zyx(np.zeros(1), np.array([self.pitch_rad]), np.array([self.heading_rad])))
        return -self.depth_m - float((R[0] @ np.asarray(self.rig_offset_m, float))[2])

    def state(self, timestamps_s: np.ndarray) -> TrajectoryState:
        """Exact pose, velocity, acceleration and body rate at the given times [s]."""
        t = np.asarray(timestamps_s, dtype=float).reshape(-1)
        along = np.array([math.cos(self.heading_rad), math.sin(self.heading_rad), 0.0])
        if self.sample_times_s:
            knots = np.asarray(self.sample_times_s, float)
            z, roll, pitch = (_natural_spline(knots, np.asarray(v, float), t) for v in self._samples())
        else:
            zeros = np.zeros_like(t)
            z, roll, pitch = (np.full_like(t, self.still_height_m()), zeros, zeros), (zeros, zeros), (zeros, zeros)
        position = np.column_stack(
            [self.origin[0] + self.speed_m_s * t * along[0], self.origin[1] + self.speed_m_s * t * along[1], z[0]]
        )
        velocity = np.column_stack(
            [np.full_like(t, self.speed_m_s * along[0]), np.full_like(t, self.speed_m_s * along[1]), z[1]]
        )
        acceleration = np.column_stack([np.zeros_like(t), np.zeros_like(t), z[2]])
        euler = (roll[0], self.pitch_rad + pitch[0], np.full_like(t, self.heading_rad))
        return _state(t, position, velocity, acceleration, euler, (roll[1], pitch[1], np.zeros_like(t)))

    def _samples(self):
        return self.height_m, self.roll_rad, self.wave_pitch_rad

    def poses(self, timestamps_s: np.ndarray) -> np.ndarray:
        """(N,4,4) T_world_imu at the given times [s]."""
        s = self.state(timestamps_s)
        return pose_matrix(s.rotation, s.position)


def _natural_spline(knots: np.ndarray, values: np.ndarray, t: np.ndarray):
    """Value, first and second derivative at t of the natural cubic spline through (knots, values): twice
    continuously differentiable, so an IMU integrating its acceleration and rate stays on it."""
    if len(knots) == 1:
        return np.full_like(t, values[0]), np.zeros_like(t), np.zeros_like(t)
    h = np.diff(knots)
    n = len(knots)
    m = np.zeros(n)  # the second derivatives at the knots, zero at both ends; the inner ones solve a tridiagonal
    diagonal, rhs = 2.0 * (h[:-1] + h[1:]), 6.0 * np.diff(np.diff(values) / h)  # system (Thomas' algorithm)
    for i in range(1, n - 2):
        factor = h[i] / diagonal[i - 1]
        diagonal[i] -= factor * h[i]
        rhs[i] -= factor * rhs[i - 1]
    for i in range(n - 3, -1, -1):
        m[i + 1] = (rhs[i] - (h[i + 1] * m[i + 2] if i < n - 3 else 0.0)) / diagonal[i]
    k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, n - 2)
    hk, a, b = h[k], knots[k + 1] - t, t - knots[k]
    left, right = values[k] / hk - m[k] * hk / 6.0, values[k + 1] / hk - m[k + 1] * hk / 6.0
    value = (m[k] * a**3 + m[k + 1] * b**3) / (6.0 * hk) + left * a + right * b
    slope = (m[k + 1] * b**2 - m[k] * a**2) / (2.0 * hk) - left + right
    return value, slope, (m[k] * a + m[k + 1] * b) / hk


def default_T_cam0_imu(baseline_m: float = 0.12, camera_offset_m=(0.05, 0.0, 0.0)) -> np.ndarray:
    """T_cam0_imu for a forward-looking stereo rig: optical axes along body +x.

    camera_offset_m is the midpoint between the two optical centres in the IMU frame
    (FLU); by default the IMU sits midway between the cameras and 5 cm behind them,
    so cam0 (left) is at body (0.05, +baseline/2, 0) and cam1 at (0.05, -baseline/2, 0).
    Camera axes in body (FLU) terms: x right = -y, y down = -z, z forward = +x.
    """
    check_field(is_finite_number(baseline_m) and baseline_m > 0, "baseline_m", baseline_m, "a finite number > 0")
    offset = np.asarray(camera_offset_m, dtype=float)
    check_field(
        offset.shape == (3,) and bool(np.all(np.isfinite(offset))),
        "camera_offset_m",
        camera_offset_m,
        "three finite numbers (x forward, y left, z up) in metres",
    )
    R_imu_cam = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    T_imu_cam0 = pose_matrix(R_imu_cam, offset + np.array([0.0, baseline_m / 2.0, 0.0]))
    return invert_transform(T_imu_cam0)


def camera_poses(trajectory: WaveTrajectory, T_cam_imu: np.ndarray, timestamps_s: np.ndarray) -> np.ndarray:
    """(N,4,4) T_world_cam (OpenCV camera axes) of a camera rigidly mounted by T_cam_imu."""
    T_cam_imu = np.asarray(T_cam_imu, dtype=float)
    check_field(T_cam_imu.shape == (4, 4), "T_cam_imu shape", T_cam_imu.shape, "(4, 4)")
    R = T_cam_imu[:3, :3]
    rigid = (
        np.allclose(R @ R.T, np.eye(3), atol=1e-6)
        and np.linalg.det(R) > 0
        and np.allclose(T_cam_imu[3], [0.0, 0.0, 0.0, 1.0])
        and np.all(np.isfinite(T_cam_imu))
    )
    check_field(
        bool(rigid),
        "T_cam_imu",
        T_cam_imu.tolist(),
        "a rigid transform (orthonormal rotation, det +1, last row 0 0 0 1)",
    )
    return trajectory.poses(timestamps_s) @ invert_transform(T_cam_imu)
