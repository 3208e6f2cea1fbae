"""Checks a mission must pass before the vehicle is armed.

The trajectory is sampled densely in the mission frame (z up, relative to its start point,
which is put at the anchor ``takeoff_altitude`` above the ground) and every peak is compared
with the vehicle's limits: speeds, accelerations, tilt, yaw rate, the altitude band and the
extent of the mission around its start point. Every violation is listed; one is enough to
refuse.

The **geofence** is another check (:class:`Fence`, :func:`check_fence`): a cylinder centred on
home (where the vehicle armed) with a ceiling, the shape of PX4's own fence (GF_MAX_HOR_DIST,
GF_MAX_VER_DIST), checked over every run of the flight in the home frame before arming and
uploaded to PX4; in flight the flight stack checks the estimate against it at every tick.

The speed and tilt limits are PX4's (MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN, MPC_TILTMAX_AIR:
PX4's position controller clips its setpoints to them, so a mission flown at a limit has no
room left for the position loop's correction). The mission may use at most ``margin`` of each
(:meth:`SafetyLimits.with_margin`, :func:`check_vehicle_limits`; default
:data:`LIMIT_MARGIN`). PX4's MPC_ACC_* are not applied in offboard (the acceleration
setpoint is used as given, bounded only by the tilt and the thrust), so the acceleration limits
here are this project's own bounds, not PX4's.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from flightstack.mission.frames import as_flown, mission_frame
from flightstack.mission.missions import Mission

#: standard gravity (m/s²)
GRAVITY = 9.80665
#: stream rates accepted (Hz): PX4 offboard needs > 2 Hz; below 20 Hz pos+vel+acc setpoints
#: sample a 1 s-period trajectory too coarsely to be smooth
MIN_RATE_HZ = 20.0
MAX_RATE_HZ = 250.0
#: the fraction of PX4's speed and tilt limits a mission may use (the rest is left to the
#: position loop's correction): 0.9
LIMIT_MARGIN = 0.9
#: PX4's parameters behind the limits checked with the margin: field -> parameter
VEHICLE_PARAMETERS = {
    "max_horizontal_speed": "MPC_XY_VEL_MAX",
    "max_climb_rate": "MPC_Z_VEL_MAX_UP",
    "max_descent_rate": "MPC_Z_VEL_MAX_DN",
    "max_tilt_deg": "MPC_TILTMAX_AIR",
}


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
    max_horizontal_accel   m/s²  this project's bound (5; PX4's MPC_ACC_HOR_MAX default, which
                                 PX4 does not apply to offboard setpoints)
    max_up_accel           m/s²  this project's bound (4; MPC_ACC_UP_MAX's default, ditto)
    max_down_accel         m/s²  this project's bound (3; MPC_ACC_DOWN_MAX's default, ditto)
    max_tilt_deg           deg   MPC_TILTMAX_AIR (45): thrust tilt = atan(a_h / (g + a_z))
    max_yaw_rate_deg       deg/s conservative, well below MC_YAWRATE_MAX (200)
    min_altitude           m     lowest point above the ground (takeoff point) during the mission
    max_altitude           m     highest point above the ground
    geofence_half_width    m     |x|, |y| of the mission frame relative to its start point (the
                                 mission's extent; the fence around home is :class:`Fence`)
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


    def with_margin(self, margin: float = LIMIT_MARGIN) -> SafetyLimits:
        """These limits with the speeds and the tilt (PX4's parameters, see
        :data:`VEHICLE_PARAMETERS`) times ``margin`` (in (0, 1])."""
        check_margin(margin)
        return replace(self, **{f: getattr(self, f) * margin for f in VEHICLE_PARAMETERS})


def check_margin(margin) -> float:
    if not (isinstance(margin, int | float) and math.isfinite(margin) and 0 < margin <= 1):
        raise ValueError(f"limit margin must be in (0, 1], got {margin!r}")
    return float(margin)


@dataclass(frozen=True)
class Fence:
    """The geofence: a cylinder of ``radius`` (m) about home (where the vehicle armed, PX4's
    home) up to ``max_altitude`` (m above home), PX4's GF_MAX_HOR_DIST and GF_MAX_VER_DIST.
    Every run must stay ``margin`` (m) inside it (room for the tracking error) before arming;
    in flight the estimate must stay inside it. ``action``: what PX4 does on a breach of its
    own copy (GF_ACTION: "none", "warning", "hold", "return", "land")."""

    radius: float = 50.0
    max_altitude: float = 50.0
    margin: float = 1.0
    action: str = "land"

    def __post_init__(self):
        for name in ("radius", "max_altitude"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"fence {name} (m) must be a finite number > 0, got {v!r}")
        if not (isinstance(self.margin, int | float) and 0 <= self.margin < self.radius):
            raise ValueError(
                f"fence margin (m) must be in [0, radius = {self.radius:g}), got {self.margin!r}"
            )
        if self.action not in FENCE_ACTIONS:
            raise ValueError(
                f"fence action must be one of {', '.join(FENCE_ACTIONS)}, got {self.action!r}"
            )

    def breach(self, north: float, east: float, up: float) -> str | None:
        """Why a point (m from home: north, east, up) is outside the fence, or None."""
        horizontal = math.hypot(north, east)
        if not horizontal <= self.radius:
            return f"{horizontal:.2f} m from home (fence radius {self.radius:g} m)"
        if not up <= self.max_altitude:
            return f"{up:.2f} m above home (fence ceiling {self.max_altitude:g} m)"
        return None


#: PX4's GF_ACTION values
FENCE_ACTIONS = {"none": 0, "warning": 1, "hold": 2, "return": 3, "land": 5}


def mission_extent_from_home(mission: Mission, takeoff_altitude: float, samples_per_s=200.0,
                             offset: tuple[float, float] = (0.0, 0.0)):  # fmt: skip
    """(largest horizontal distance from home, highest altitude above home) of ``mission``
    flown from the take-off point (``frame`` "anchor": its start put ``takeoff_altitude``
    above home; "ned"/"enu": its coordinates are metres from home, z up; "lla": metres from
    its plan's geodetic origin, home being ``-offset`` (north, east, m) from that)."""
    mission = as_flown(mission)
    n = max(2001, int(math.ceil(mission.duration * samples_per_s)) + 1)
    p = mission.derivatives(np.linspace(0.0, mission.duration, n))[0, :3]
    if mission_frame(mission) == "anchor":
        rel = p - p[:, :1]
        rel[2] += takeoff_altitude
    else:
        rel = p.copy()
        if mission_frame(mission) == "lla":  # flown mirrored: x north, y west
            rel[0] += offset[0]
            rel[1] -= offset[1]
    return float(np.hypot(rel[0], rel[1]).max()), float(rel[2].max())


def check_fence(missions, fence: Fence, takeoff_altitude: float,
                offsets: dict | None = None) -> list[str]:  # fmt: skip
    """The violations of ``fence`` (less its margin) by any of ``missions`` (each run of the
    flight, in the home frame; runs share one frame, so each is where it is planned). An
    "lla" mission is checked once ``offsets`` gives, by its name, the (north, east) to add to
    its metres for home's (PX4's origin known: ``-home``), else left out."""
    bad = []
    inner_r, inner_z = fence.radius - fence.margin, fence.max_altitude - fence.margin
    for m in missions:
        offset = (offsets or {}).get(m.name)
        if mission_frame(m) == "lla" and offset is None:
            continue
        r, z = mission_extent_from_home(m, takeoff_altitude, offset=offset or (0.0, 0.0))
        if r > inner_r * (1 + 1e-9):
            bad.append(f"{m.name} reaches {r:.3g} m from home: the fence radius "
                       f"{fence.radius:g} m less its {fence.margin:g} m margin is "
                       f"{inner_r:.3g} m")  # fmt: skip
        if z > inner_z * (1 + 1e-9):
            bad.append(f"{m.name} reaches {z:.3g} m above home: the fence ceiling "
                       f"{fence.max_altitude:g} m less its {fence.margin:g} m margin is "
                       f"{inner_z:.3g} m")  # fmt: skip
    return bad


def check_vehicle_limits(peaks: MissionPeaks, vehicle: dict, margin: float) -> list[str]:
    """The violations of PX4's own limits (``vehicle``: parameter -> value, as read from PX4;
    a missing one is not checked) times ``margin`` by the mission's ``peaks``."""
    check_margin(margin)
    measured = {
        "MPC_XY_VEL_MAX": ("horizontal speed", peaks.horizontal_speed, "m/s"),
        "MPC_Z_VEL_MAX_UP": ("climb rate", peaks.climb_rate, "m/s"),
        "MPC_Z_VEL_MAX_DN": ("descent rate", peaks.descent_rate, "m/s"),
        "MPC_TILTMAX_AIR": ("tilt", peaks.tilt_deg, "deg"),
    }
    bad = []
    for name, (label, value, unit) in measured.items():
        limit = vehicle.get(name)
        if limit is None or not math.isfinite(limit):
            continue
        if value > margin * limit * (1 + 1e-9):
            bad.append(f"{label} {value:.3g} {unit} exceeds {margin:g} x {name} = "
                       f"{margin * limit:.3g} {unit} (PX4's {name} is {limit:g})")  # fmt: skip
    return bad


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
    mission = as_flown(mission)
    n = max(2001, int(math.ceil(mission.duration * samples_per_s)) + 1)
    t = np.linspace(0.0, mission.duration, n)
    d = mission.derivatives(t)
    if not np.all(np.isfinite(d[:3])):
        raise MissionRejected(["trajectory has non-finite position, velocity or acceleration"])
    p, v, a = d[0], d[1], d[2]
    rel = p[:3] - p[:3, :1]
    # "anchor": the start put takeoff_altitude above the ground; "ned"/"enu": z from home
    absolute = mission_frame(mission) != "anchor"
    altitude = p[2] if absolute else takeoff_altitude + rel[2]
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


def largest_scale(
    factory, limits: SafetyLimits, takeoff_altitude: float, hi: float = 1.0, also=None
):
    """The largest ``scale`` in (0, hi] whose ``factory(scale)`` mission passes the checks
    (and ``also(mission)``, a list of violations, e.g. the fence's, is empty).

    Bisection (relative accuracy 1e-3); ``ValueError`` when not even a tiny scale passes.
    """

    def ok(s):
        m = factory(s)
        try:
            check_mission(m, limits, takeoff_altitude)
        except MissionRejected:
            return False
        return not (also is not None and also(m))

    if ok(hi):
        return hi
    lo = hi * 1e-4
    if not ok(lo):
        raise ValueError("no scale in (0, 1] makes the mission fit the safety limits")
    while hi / lo > 1.001:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo
