"""The latest vehicle state, kept up to date by MAVSDK telemetry streams.

Each stream runs as an asyncio task writing into :class:`VehicleState`; the setpoint loop
reads a consistent snapshot at every tick (:meth:`VehicleState.snapshot`, columns
:data:`flightstack.mission.tracking.ESTIMATE_COLUMNS`). ``position_time`` (monotonic seconds)
is the arrival time of the latest local position: the link watchdog compares it with the
clock.

Two positions are kept:

- the **estimate**: PX4's local position (LOCAL_POSITION_NED through MAVSDK's
  ``position_velocity_ned``), what PX4's controllers fly on;
- the **truth**, where the autopilot offers one: the simulator's true position, which PX4
  SITL sends as HIL_STATE_QUATERNION when asked (MAVSDK's telemetry ``ground_truth``:
  latitude, longitude, altitude; MAVLink quantises them to 1e-7 deg ≈ 1.1 cm and 1 mm). It is
  mapped into PX4's local NED frame through the estimator's geodetic origin
  (GPS_GLOBAL_ORIGIN), so truth and estimate are compared in one frame. MAVSDK's
  ``odometry`` is PX4's estimate again (ODOMETRY), not a truth.

The estimator's own report (ESTIMATOR_STATUS: solution flags, horizontal and vertical
position accuracy) is followed through MAVSDK's MavlinkDirect plugin for the warm-up check
(:func:`estimator_settled`).

**PX4's clock.** With MavlinkDirect the estimate (LOCAL_POSITION_NED, ATTITUDE) and the truth
(HIL_STATE_QUATERNION, also its attitude: the true yaw) are read as raw messages, with the
time PX4 stamped them (``time_boot_ms``, ``time_usec``). PX4's boot clock is mapped onto this
process's monotonic clock by the smallest ``arrival − stamp`` of the last
:data:`CLOCK_WINDOW` position messages (:class:`Px4Clock`: the least-delayed message bounds
the offset; what is left is the transport's minimum latency, well under a millisecond on one
host), so each sample has the instant it describes, not the instant it arrived; errors are
measured at that instant (:mod:`flightstack.mission.tracking`).

**PX4's thrust**: its attitude controller's collective thrust setpoint (ATTITUDE_TARGET, which
PX4 streams on its onboard link) is kept with its arrival time: a ``rates`` run starts its
thrust from it (:mod:`flightstack.mission.rates`, the handover).

**PX4's mode and arming** (HEARTBEAT, through MAVSDK's ``flight_mode`` and ``armed``) are kept
with the time of every change (:attr:`VehicleState.mode_changes`): the flight watches them to
yield when PX4 leaves offboard or disarms (:mod:`flightstack.offboard.watch`).
"""

from __future__ import annotations

import asyncio
import collections
import json
import logging
import math
import time
from dataclasses import dataclass, field

from flightstack.mission.frames import GeodeticOrigin

log = logging.getLogger("flightstack")

# ESTIMATOR_STATUS flags (MAVLink ESTIMATOR_STATUS_FLAGS)
ESTIMATOR_ATTITUDE = 1
ESTIMATOR_VELOCITY_HORIZ = 2
ESTIMATOR_VELOCITY_VERT = 4
ESTIMATOR_POS_HORIZ_REL = 8
ESTIMATOR_POS_HORIZ_ABS = 16
ESTIMATOR_POS_VERT_ABS = 32
ESTIMATOR_GPS_GLITCH = 1024
ESTIMATOR_ACCEL_ERROR = 2048
#: what a flight needs from the estimator: attitude, velocity and a local position
ESTIMATOR_REQUIRED = (
    ESTIMATOR_ATTITUDE
    | ESTIMATOR_VELOCITY_HORIZ
    | ESTIMATOR_VELOCITY_VERT
    | ESTIMATOR_POS_HORIZ_REL
    | ESTIMATOR_POS_VERT_ABS
)
ESTIMATOR_FAULTS = ESTIMATOR_GPS_GLITCH | ESTIMATOR_ACCEL_ERROR
#: position messages over which PX4's clock offset is the smallest arrival − stamp
CLOCK_WINDOW = 500


class Px4Clock:
    """PX4's boot clock on this process's monotonic clock: ``offset`` = the smallest
    ``arrival − stamp`` (s) over the last :data:`CLOCK_WINDOW` stamped messages."""

    def __init__(self, window: int = CLOCK_WINDOW):
        self._samples: collections.deque = collections.deque(maxlen=window)
        self.offset = math.nan

    def observe(self, stamp_s: float, arrival: float) -> float:
        """Note one message stamped ``stamp_s`` (PX4 s) arriving at ``arrival`` (monotonic s);
        return its instant on the monotonic clock."""
        d = arrival - stamp_s
        full = len(self._samples) == self._samples.maxlen
        evicted = self._samples[0] if full else None
        self._samples.append(d)
        if evicted is not None and evicted == self.offset:  # the minimum left the window
            self.offset = min(self._samples)
        elif not d >= self.offset:  # a new minimum (or the first sample: offset NaN)
            self.offset = d
        return stamp_s + self.offset

    def to_monotonic(self, stamp_s: float) -> float:
        return stamp_s + self.offset

    def to_px4(self, monotonic: float) -> float:
        """PX4's boot time (s) at the monotonic instant ``monotonic`` (NaN: not known yet)."""
        return monotonic - self.offset


@dataclass
class VehicleState:
    north: float = math.nan
    east: float = math.nan
    down: float = math.nan
    v_north: float = math.nan
    v_east: float = math.nan
    v_down: float = math.nan
    roll: float = math.nan  # rad
    pitch: float = math.nan  # rad
    yaw: float = math.nan  # rad, NED heading
    armed: bool = False
    flight_mode: str = "UNKNOWN"
    landed_state: str = "UNKNOWN"
    connected: bool = True
    local_position_ok: bool = False
    armable: bool = False
    position_time: float = -math.inf
    position_count: int = 0
    attitude_time: float = -math.inf
    # the truth (simulator), in PX4's local NED frame once the origin is known
    true_north: float = math.nan
    true_east: float = math.nan
    true_down: float = math.nan
    truth_time: float = -math.inf
    truth_count: int = 0
    origin: GeodeticOrigin | None = None
    # PX4's stamps of the latest estimate and truth, on the monotonic clock (NaN: unknown)
    position_stamp: float = math.nan
    truth_stamp: float = math.nan
    yaw_true: float = math.nan  # rad, NED heading of the truth's attitude
    # PX4's mode and arming, every change as (monotonic time, mode name, armed)
    mode_time: float = -math.inf
    mode_changes: collections.deque = field(default_factory=lambda: collections.deque(maxlen=64))
    # the latest estimates: (arrival time, north, east, down, v_north, v_east, v_down)
    history: collections.deque = field(default_factory=lambda: collections.deque(maxlen=2000))
    # the estimator's own report: (arrival time, flags, horizontal, vertical accuracy in m)
    estimator: collections.deque = field(default_factory=lambda: collections.deque(maxlen=600))
    status_texts: collections.deque = field(default_factory=lambda: collections.deque(maxlen=8))
    changed: asyncio.Event | None = None
    #: PX4's boot clock on the monotonic clock (:class:`Px4Clock`; None before the streams run)
    clock: Px4Clock | None = None
    #: PX4's own collective thrust setpoint (ATTITUDE_TARGET, normalised 0..1) and its arrival
    thrust_px4: float = math.nan
    thrust_px4_time: float = -math.inf

    def has_position(self) -> bool:
        return all(math.isfinite(v) for v in (self.north, self.east, self.down))

    def position_age(self, now: float | None = None) -> float:
        return (time.monotonic() if now is None else now) - self.position_time

    def snapshot(self, now: float | None = None) -> tuple[float, ...]:
        """The tick's record, in the order of ``flightstack.mission.tracking.ESTIMATE_COLUMNS``."""
        now = time.monotonic() if now is None else now
        return (
            self.north,
            self.east,
            self.down,
            self.v_north,
            self.v_east,
            self.v_down,
            self.roll,
            self.pitch,
            self.yaw,
            now - self.position_time,
            self.true_north,
            self.true_east,
            self.true_down,
            now - self.truth_time,
            now - self.position_stamp,
            now - self.truth_stamp,
            self.yaw_true,
        )

    def remember(self) -> None:
        self.history.append((self.position_time, self.north, self.east, self.down,
                             self.v_north, self.v_east, self.v_down))  # fmt: skip

    def notify(self) -> None:
        if self.changed is not None:
            self.changed.set()

    def recent_messages(self) -> str:
        return " | ".join(self.status_texts)


def estimator_settled(
    history, window: float, tolerance: float, now: float | None = None
) -> tuple[bool, str]:
    """Whether the estimator's reports say it has aligned, and why (for the log).

    Settled = the latest report has the flags of :data:`ESTIMATOR_REQUIRED` and none of
    :data:`ESTIMATOR_FAULTS`, and over the last ``window`` s neither the horizontal nor the
    vertical position accuracy improved by more than the fraction ``tolerance`` on its best
    value before that window (the covariance has stopped shrinking). Needs reports spanning
    more than ``window`` s.
    """
    if not history:
        return False, "no ESTIMATOR_STATUS received"
    latest_t, flags, h_acc, v_acc = history[-1]
    missing = ESTIMATOR_REQUIRED & ~flags
    if missing or flags & ESTIMATOR_FAULTS:
        return False, f"estimator flags 0x{flags:x} (missing 0x{missing:x})"
    now = latest_t if now is None else now
    before = [(h, v) for t, _, h, v in history if t < now - window]
    recent = [(h, v) for t, _, h, v in history if t >= now - window]
    if not before or len(recent) < 2:
        return False, f"accuracy {h_acc:.3g} m horizontal, {v_acc:.3g} m vertical (watching)"
    for i, name in ((0, "horizontal"), (1, "vertical")):
        best_before = min(x[i] for x in before)
        best_recent = min(x[i] for x in recent)
        if best_recent < (1.0 - tolerance) * best_before:
            return False, (
                f"{name} accuracy still improving ({best_before:.3g} -> {best_recent:.3g} m "
                f"in {window:g} s)"
            )
    return True, f"accuracy {h_acc:.3g} m horizontal, {v_acc:.3g} m vertical"


async def _follow(stream, update) -> None:
    async for item in stream:
        update(item)


def start_streams(telemetry, system, state: VehicleState, direct=None) -> list[asyncio.Task]:
    """Tasks copying MAVSDK's telemetry streams into ``state``.

    ``direct`` (MAVSDK's MavlinkDirect plugin) adds ESTIMATOR_STATUS and GPS_GLOBAL_ORIGIN.
    """
    state.changed = asyncio.Event()
    last_truth = [math.nan, math.nan, math.nan]  # geodetic, until the origin is known
    clock = state.clock = Px4Clock()

    def on_position(pv):
        state.north, state.east, state.down = (
            pv.position.north_m,
            pv.position.east_m,
            pv.position.down_m,
        )
        state.v_north, state.v_east, state.v_down = (
            pv.velocity.north_m_s,
            pv.velocity.east_m_s,
            pv.velocity.down_m_s,
        )
        state.position_time = time.monotonic()
        state.position_count += 1
        state.remember()
        state.notify()

    def on_attitude(e):
        state.roll, state.pitch, state.yaw = (
            math.radians(e.roll_deg),
            math.radians(e.pitch_deg),
            math.radians(e.yaw_deg),
        )
        state.attitude_time = time.monotonic()

    def on_ground_truth(gt):
        last_truth[:] = (gt.latitude_deg, gt.longitude_deg, gt.absolute_altitude_m)
        if state.origin is None or not all(math.isfinite(v) for v in last_truth):
            return
        n, e, d = state.origin.to_ned(*last_truth)
        state.true_north, state.true_east, state.true_down = float(n), float(e), float(d)
        state.truth_time = time.monotonic()
        state.truth_count += 1

    def on_armed(armed):
        if bool(armed) != state.armed:
            state.mode_changes.append((time.monotonic(), state.flight_mode, bool(armed)))
        state.armed = bool(armed)
        state.notify()

    def on_mode(mode):
        name = getattr(mode, "name", str(mode))
        if name != state.flight_mode:
            state.mode_time = time.monotonic()
            state.mode_changes.append((state.mode_time, name, state.armed))
        state.flight_mode = name
        state.notify()

    def on_landed(landed):
        state.landed_state = getattr(landed, "name", str(landed))
        state.notify()

    def on_health(h):
        state.local_position_ok = bool(h.is_local_position_ok)
        state.armable = bool(h.is_armable)
        state.notify()

    def on_text(s):
        kind = getattr(getattr(s, "type", None), "name", "")
        state.status_texts.append(f"{kind} {s.text}".strip())

    def on_connected(c):
        state.connected = bool(c)
        state.notify()

    def fields(message) -> dict:
        try:
            return json.loads(message.fields_json)
        except (ValueError, TypeError, AttributeError):
            return {}

    def on_estimator(message):
        f = fields(message)
        try:
            entry = (
                time.monotonic(),
                int(f["flags"]),
                float(f["pos_horiz_accuracy"]),
                float(f["pos_vert_accuracy"]),
            )
        except (KeyError, TypeError, ValueError):
            return
        state.estimator.append(entry)
        state.notify()

    def on_local_position(message):
        f = fields(message)
        try:
            values = [float(f[k]) for k in ("x", "y", "z", "vx", "vy", "vz")]
            stamp = float(f["time_boot_ms"]) * 1e-3
        except (KeyError, TypeError, ValueError):
            return
        now = time.monotonic()
        state.north, state.east, state.down, state.v_north, state.v_east, state.v_down = values
        state.position_time = now
        state.position_stamp = clock.observe(stamp, now)
        state.position_count += 1
        state.remember()
        state.notify()

    def on_attitude_raw(message):
        f = fields(message)
        try:
            state.roll, state.pitch, state.yaw = (float(f[k]) for k in ("roll", "pitch", "yaw"))
        except (KeyError, TypeError, ValueError):
            return
        state.attitude_time = time.monotonic()

    def on_hil_state(message):
        f = fields(message)
        try:
            q = [float(v) for v in f["attitude_quaternion"]]
            geo = (f["lat"] * 1e-7, f["lon"] * 1e-7, f["alt"] * 1e-3)
            stamp = float(f["time_usec"]) * 1e-6
        except (KeyError, TypeError, ValueError, IndexError):
            return
        w, x, y, z = q
        last_truth[:] = geo
        if state.origin is None:
            return
        n, e, d = state.origin.to_ned(*geo)
        state.true_north, state.true_east, state.true_down = float(n), float(e), float(d)
        state.yaw_true = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        state.truth_time = time.monotonic()
        state.truth_stamp = clock.to_monotonic(stamp) if math.isfinite(clock.offset) else math.nan
        state.truth_count += 1

    def on_attitude_target(message):
        f = fields(message)
        try:
            thrust = float(f["thrust"])
        except (KeyError, TypeError, ValueError):
            return
        if math.isfinite(thrust):
            state.thrust_px4, state.thrust_px4_time = thrust, time.monotonic()

    def on_origin(message):
        f = fields(message)
        try:
            origin = GeodeticOrigin(
                f["latitude"] * 1e-7, f["longitude"] * 1e-7, f["altitude"] * 1e-3
            )
        except (KeyError, TypeError, ValueError) as exc:
            log.warning("unreadable GPS_GLOBAL_ORIGIN %r: %s", f, exc)
            return
        if origin != state.origin:
            if state.origin is not None:
                log.warning("the estimator's global origin moved to %s", origin)
            state.origin = origin

    if direct is not None:  # PX4's own messages, with its timestamps
        pairs = [
            (direct.subscribe_message("LOCAL_POSITION_NED"), on_local_position),
            (direct.subscribe_message("ATTITUDE"), on_attitude_raw),
            (direct.subscribe_message("HIL_STATE_QUATERNION"), on_hil_state),
        ]
    else:
        pairs = [
            (telemetry.subscribe_position_velocity_ned(), on_position),
            (telemetry.subscribe_attitude_euler(), on_attitude),
            (telemetry.subscribe_ground_truth(), on_ground_truth),
        ]
    pairs += [
        (telemetry.subscribe_armed(), on_armed),
        (telemetry.subscribe_flight_mode(), on_mode),
        (telemetry.subscribe_landed_state(), on_landed),
        (telemetry.subscribe_health(), on_health),
        (telemetry.subscribe_status_text(), on_text),
        (system.is_connected_state(), on_connected),
    ]
    if direct is not None:
        pairs += [
            (direct.subscribe_message("ESTIMATOR_STATUS"), on_estimator),
            (direct.subscribe_message("GPS_GLOBAL_ORIGIN"), on_origin),
            (direct.subscribe_message("ATTITUDE_TARGET"), on_attitude_target),
        ]
    return [asyncio.create_task(_follow(stream, fn)) for stream, fn in pairs]
