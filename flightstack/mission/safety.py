"""Checks a mission must pass before the vehicle is armed.

The trajectory is sampled densely in the mission frame (z up, relative to its start point,
which is put at the anchor ``takeoff_altitude`` above the ground) and every peak is compared
with the vehicle's limits: speeds, accelerations, tilt, yaw rate, the altitude band and a
geofence box around the anchor. Every violation is listed; one is enough to refuse.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from flightstack.mission.missions import Mission

#: standard gravity (m/s²)
GRAVITY = 9.80665
#: stream rates accepted (Hz): PX4 offboard needs > 2 Hz; below 20 Hz pos+vel+acc setpoints
#: sample a 1 s-period trajectory too coarsely to be smooth
MIN_RATE_HZ = 20.0
MAX_RATE_HZ = 250.0


class MissionRejected(ValueError):
    """The mission violates the safety limits; ``violations`` lists each one."""

    def __init__(self, violations: list[str]):
        self.violations = list(violations)
        super().__init__("mission refused before arming: " + "; ".join(self.violations))


@dataclass(frozen=True)
class SafetyLimits:
    """Limits a mission must respect (defaults: PX4 1.15 multicopter parameter defaults).

    max_horizontal_speed   m/s   MPC_XY_VEL_MAX (12)
    max_climb_rate         m/s   MPC_Z_VEL_MAX_UP (3)
    max_descent_rate       m/s   MPC_Z_VEL_MAX_DN (1.5)
    max_horizontal_accel   m/s²  MPC_ACC_HOR_MAX (5)
    max_up_accel           m/s²  MPC_ACC_UP_MAX (4)
    max_down_accel         m/s²  MPC_ACC_DOWN_MAX (3)
    max_tilt_deg           deg   MPC_TILTMAX_AIR (45): thrust tilt = atan(a_h / (g + a_z))
    max_yaw_rate_deg       deg/s conservative, well below MC_YAWRATE_MAX (200)
    min_altitude           m     lowest point above the ground (takeoff point) during the mission
    max_altitude           m     highest point above the ground
    geofence_half_width    m     |x|, |y| of the mission frame relative to the anchor
    max_duration           s     longest mission accepted (battery margin of a small quad)
    """

    max_horizontal_speed: float = 12.0
    max_climb_rate: float = 3.0
    max_descent_rate: float = 1.5
    max_horizontal_accel: float = 5.0
    max_up_accel: float = 4.0
    max_down_accel: float = 3.0
    max_tilt_deg: float = 45.0
    max_yaw_rate_deg: float = 90.0
    min_altitude: float = 1.0
    max_altitude: float = 50.0
    geofence_half_width: float = 50.0
    max_duration: float = 900.0

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.max_tilt_deg >= 90:
            raise ValueError(f"max_tilt_deg must be in (0, 90), got {self.max_tilt_deg!r}")
        if self.min_altitude >= self.max_altitude:
            raise ValueError(
                f"min_altitude ({self.min_altitude}) must be below max_altitude "
                f"({self.max_altitude})"
            )


@dataclass(frozen=True)
class MissionPeaks:
    """What the checker measured (mission frame, relative to the start point)."""

    duration: float
    horizontal_speed: float
    climb_rate: float
    descent_rate: float
    horizontal_accel: float
    up_accel: float
    down_accel: float
    tilt_deg: float
    yaw_rate_deg: float
    min_altitude: float
    max_altitude: float
    max_abs_x: float
    max_abs_y: float


def check_rate(rate: float) -> float:
    if not (isinstance(rate, int | float) and math.isfinite(rate)):
        raise ValueError(f"rate (Hz) must be a number in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}]")
    if not MIN_RATE_HZ <= rate <= MAX_RATE_HZ:
        raise ValueError(f"rate (Hz) must be in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}], got {rate!r}")
    return float(rate)


def mission_peaks(mission: Mission, takeoff_altitude: float, samples_per_s: float = 200.0):
    """Sample the mission (at least 2001 points) and measure its peaks."""
    n = max(2001, int(math.ceil(mission.duration * samples_per_s)) + 1)
    t = np.linspace(0.0, mission.duration, n)
    d = mission.derivatives(t)
    if not np.all(np.isfinite(d[:3])):
        raise MissionRejected(["trajectory has non-finite position, velocity or acceleration"])
    p, v, a = d[0], d[1], d[2]
    rel = p[:3] - p[:3, :1]
    altitude = takeoff_altitude + rel[2]
    a_h = np.hypot(a[0], a[1])
    tilt = np.degrees(np.arctan2(a_h, GRAVITY + a[2]))
    return MissionPeaks(
        duration=mission.duration,
        horizontal_speed=float(np.hypot(v[0], v[1]).max()),
        climb_rate=float(max(0.0, v[2].max())),
        descent_rate=float(max(0.0, -v[2].min())),
        horizontal_accel=float(a_h.max()),
        up_accel=float(max(0.0, a[2].max())),
        down_accel=float(max(0.0, -a[2].min())),
        tilt_deg=float(tilt.max()),
        yaw_rate_deg=float(np.degrees(np.abs(v[3]).max())),
        min_altitude=float(altitude.min()),
        max_altitude=float(altitude.max()),
        max_abs_x=float(np.abs(rel[0]).max()),
        max_abs_y=float(np.abs(rel[1]).max()),
    )


def check_mission(mission: Mission, limits: SafetyLimits, takeoff_altitude: float) -> MissionPeaks:
    """Return the mission's peaks, or raise :class:`MissionRejected` listing every violation."""
    if not (math.isfinite(takeoff_altitude) and takeoff_altitude > 0):
        raise ValueError(
            f"takeoff_altitude (m) must be a finite number > 0, got {takeoff_altitude!r}"
        )
    pk = mission_peaks(mission, takeoff_altitude)
    bad = []

    def above(label, value, limit, unit):
        if value > limit * (1 + 1e-9):
            bad.append(f"{label} {value:.3g} {unit} exceeds {limit:.3g} {unit}")

    above("duration", pk.duration, limits.max_duration, "s")
    above("horizontal speed", pk.horizontal_speed, limits.max_horizontal_speed, "m/s")
    above("climb rate", pk.climb_rate, limits.max_climb_rate, "m/s")
    above("descent rate", pk.descent_rate, limits.max_descent_rate, "m/s")
    above("horizontal acceleration", pk.horizontal_accel, limits.max_horizontal_accel, "m/s²")
    above("upward acceleration", pk.up_accel, limits.max_up_accel, "m/s²")
    above("downward acceleration", pk.down_accel, limits.max_down_accel, "m/s²")
    above("tilt", pk.tilt_deg, limits.max_tilt_deg, "deg")
    above("yaw rate", pk.yaw_rate_deg, limits.max_yaw_rate_deg, "deg/s")
    above("altitude", pk.max_altitude, limits.max_altitude, "m")
    above("|x| from the anchor", pk.max_abs_x, limits.geofence_half_width, "m")
    above("|y| from the anchor", pk.max_abs_y, limits.geofence_half_width, "m")
    if pk.min_altitude < limits.min_altitude:
        bad.append(
            f"altitude {pk.min_altitude:.3g} m falls below the minimum {limits.min_altitude:.3g} m "
            f"(takeoff altitude {takeoff_altitude:.3g} m)"
        )
    if bad:
        raise MissionRejected(bad)
    return pk


def largest_scale(factory, limits: SafetyLimits, takeoff_altitude: float, hi: float = 1.0):
    """The largest ``scale`` in (0, hi] whose ``factory(scale)`` mission passes the checks.

    Bisection (relative accuracy 1e-3); ``ValueError`` when not even a tiny scale passes.
    """

    def ok(s):
        try:
            check_mission(factory(s), limits, takeoff_altitude)
            return True
        except MissionRejected:
            return False

    if ok(hi):
        return hi
    lo = hi * 1e-4
    if not ok(lo):
        raise ValueError("no scale in (0, 1] makes the mission fit the safety limits")
    while hi / lo > 1.001:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo
