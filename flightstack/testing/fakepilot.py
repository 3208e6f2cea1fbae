"""A small simulated PX4-like autopilot speaking MAVLink over UDP (for tests and dry runs).

It answers what the flight stack uses: heartbeats with PX4 custom modes, SYS_STATUS health
bits, arming and disarming, mode changes (offboard only after a fresh setpoint, as PX4),
takeoff, land (then disarm), parameters (PARAM_SET / PARAM_REQUEST_READ echo), message
intervals, and SET_POSITION_TARGET_LOCAL_NED setpoints honouring their type mask. The vehicle is
a point mass following the setpoint with a PD law plus the acceleration feed-forward, and a
first-order yaw loop (gain ``kyaw``) plus the yaw-rate feed-forward when the type mask carries
it, as PX4's attitude controller: without the feed-forward a ramp in yaw at rate r lags by
r / kyaw, with it the lag vanishes. It sends LOCAL_POSITION_NED, ATTITUDE and
EXTENDED_SYS_STATE.

ATTITUDE_TARGET (10 Hz) reports the collective thrust (:meth:`FakeAutopilot.thrust`): PX4's hover
estimate ``hover_estimate`` (default MPC_THR_HOVER) scaled by the position law's vertical
acceleration, or the commanded thrust under SET_ATTITUDE_TARGET.

SET_ATTITUDE_TARGET with body rates and thrust (the attitude ignored, as the ``rates`` mode
sends it) flies a rigid attitude instead: the body (FRD → NED, ``attitude``) turns at the
commanded body rates (an ideal rate loop), and the normalised thrust T accelerates it along
−body z by ``g T / hover_thrust`` (MPC_THR_HOVER, answered to PARAM_REQUEST_READ); ATTITUDE
then reports its roll, pitch and yaw. The latest setpoint of either kind decides which law flies
(PX4's offboard does the same). ``pause_position(s)`` stops LOCAL_POSITION_NED for ``s`` seconds
(the estimate goes stale while the link stays up); every attitude target is kept in
``attitude_targets`` as ``(wall time, type_mask, roll rate, pitch rate, yaw rate, thrust)``.

Estimate and truth: the point mass is the truth; LOCAL_POSITION_NED (the estimate) is the truth
plus ``estimate_bias`` (NED, m), and the controller flies on the estimate, as PX4 does, so the
vehicle truly sits ``-estimate_bias`` off every setpoint while its estimate tracks it. With
``ground_truth`` it also sends the truth as HIL_STATE_QUATERNION (latitude, longitude,
altitude through the geodetic ``origin`` of its local frame, as PX4 SITL does) and the origin as
GPS_GLOBAL_ORIGIN (2 Hz, and on request). ESTIMATOR_STATUS (10 Hz) reports full solution flags
and a position accuracy that decays from ``accuracy_initial`` to ``accuracy_final`` with time
constant ``accuracy_tau`` (s), like an estimator converging after start.

Parameters: PX4 1.15's defaults of the ones the flight stack reads or sets
(:data:`DEFAULT_PARAMS`, PX4's parameter reference), typed as PX4 types them (integers
bytewise in PARAM_VALUE's float, as PX4 encodes them). PX4's own behaviour that the flight
stack must yield to: the **offboard-loss failsafe** (no setpoint for COM_OF_LOSS_T s while in
offboard: the mode of COM_OBL_RC_ACT, 0 position → POSCTL, 3 return, 4 land, 5 hold →
AUTO.LOITER, 7 disarm) and the **geofence** (GF_MAX_HOR_DIST from home, GF_MAX_VER_DIST above
home, home set at arming; GF_ACTION 2 hold, 3 return, 5 land), each announced by a
STATUSTEXT; return (AUTO.RTL) flies home at ``rtl_speed`` and lands. A ground station's or a
pilot's switch is :meth:`FakeAutopilot.set_mode`, a disarm in the air
:meth:`FakeAutopilot.force_disarm`, setpoints lost on the way :meth:`drop_setpoints`.

After the takeoff climb the vehicle may drift (``settle_speed`` m/s north, decaying with
``settle_tau`` s of wall time, :meth:`FakeAutopilot.drift_speed`) as a real one still moves
when PX4 reports the climb done.

Timestamps: LOCAL_POSITION_NED and ATTITUDE carry ``time_boot_ms`` and HIL_STATE_QUATERNION
``time_usec`` of the fake's own boot clock (``time.monotonic() - boot``); ``boot`` is kept, so
tests can map them. ``yaw_bias`` (rad) is added to the yaw the fake reports in ATTITUDE (its
estimate); the yaw loop flies on it, so the true yaw sits ``-yaw_bias`` off the setpoint;
HIL_STATE_QUATERNION carries the true attitude.

The setpoint stream as PX4 sees it: every setpoint received, of either message, is kept in
``stream`` as ``(wall time, kind, flags)`` — ``kind`` the message and its type mask
(``"position/0"``, ``"attitude/128"``: one setpoint type), ``flags`` the offboard control mode
PX4's MAVLink receiver derives from it (``offboard_control_mode``: position, velocity,
acceleration, attitude, body_rate, as :data:`CONTROL_FLAGS`). :meth:`stream_blocks` groups it
into the runs of one type; a second sender streaming beside the first (MAVSDK's offboard
plugin re-sending its last setpoint at 20 Hz while raw SET_ATTITUDE_TARGET runs, say) shows as
blocks that alternate.

Faults for tests: ``deny_arm``, ``deny_offboard``, ``no_local_position`` and ``go_silent()``
(stops sending and receiving, like a lost link). Every received setpoint is kept in
``setpoints`` as ``(wall time, type_mask, x, y, z, vx, vy, vz, afx, afy, afz, yaw, yaw_rate)``.
"""

from __future__ import annotations

import math
import os
import struct
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from flightstack.mission.frames import GeodeticOrigin  # noqa: E402

# PX4 custom modes: main mode in bits 16..23, sub mode in bits 24..31
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_SUB_AUTO_TAKEOFF = 2
PX4_SUB_AUTO_LOITER = 3
PX4_SUB_AUTO_RTL = 5
PX4_SUB_AUTO_LAND = 6

#: PX4 1.15's defaults of the parameters the flight stack reads or sets (PX4's parameter
#: reference): name -> (value, MAVLink type: 9 REAL32, 6 INT32)
DEFAULT_PARAMS = {
    "MIS_TAKEOFF_ALT": (2.5, 9),
    "MPC_XY_VEL_MAX": (12.0, 9),
    "MPC_Z_VEL_MAX_UP": (3.0, 9),
    "MPC_Z_VEL_MAX_DN": (1.5, 9),
    "MPC_TILTMAX_AIR": (45.0, 9),
    "COM_OF_LOSS_T": (1.0, 9),
    "COM_OBL_RC_ACT": (0, 6),
    "GF_ACTION": (2, 6),
    "GF_MAX_HOR_DIST": (0.0, 9),
    "GF_MAX_VER_DIST": (0.0, 9),
}

HEALTH_BITS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)

IGNORE_POSITION = 0b111
IGNORE_VELOCITY = 0b111 << 3
IGNORE_ACCELERATION = 0b111 << 6
IGNORE_YAW = 1 << 10
IGNORE_YAW_RATE = 1 << 11
#: SET_ATTITUDE_TARGET type mask: body roll, pitch, yaw rate ignored (bits 0..2), attitude
ATTITUDE_RATES_IGNORE = 0b111
ATTITUDE_IGNORE = 1 << 7
#: PX4's offboard_control_mode flags, in the order ``stream`` keeps them
CONTROL_FLAGS = ("position", "velocity", "acceleration", "attitude", "body_rate")


def control_flags(message: str, mask: int) -> tuple[bool, ...]:
    """PX4's offboard control mode (:data:`CONTROL_FLAGS`) of one setpoint message, as PX4
    1.15's MAVLink receiver sets it: from SET_POSITION_TARGET_LOCAL_NED position, velocity,
    acceleration where the type mask does not ignore them; from SET_ATTITUDE_TARGET the
    attitude when not ignored, else the body rates."""
    if message == "position":
        return (not mask & IGNORE_POSITION, not mask & IGNORE_VELOCITY,
                not mask & IGNORE_ACCELERATION, False, False)  # fmt: skip
    attitude = not mask & ATTITUDE_IGNORE
    rates = not attitude and (mask & ATTITUDE_RATES_IGNORE) != ATTITUDE_RATES_IGNORE
    return (False, False, False, attitude, rates)


def px4_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


class FakeAutopilot:
    """Simulated autopilot sending to ``127.0.0.1:port`` (where the flight stack listens)."""

    def __init__(
        self,
        port: int,
        *,
        rate_hz: float = 50.0,
        climb_rate: float = 4.0,
        descent_rate: float = 4.0,
        start_down: float = -0.1,
        start_yaw: float = 0.0,
        kp: float = 6.0,
        kd: float = 4.0,
        kyaw: float = 4.0,
        deny_arm: bool = False,
        deny_offboard: bool = False,
        no_local_position: bool = False,
        estimate_bias: tuple[float, float, float] = (0.0, 0.0, 0.0),
        ground_truth: bool = False,
        origin: tuple[float, float, float] = (47.397742, 8.545594, 488.0),
        accuracy_initial: float = 0.5,
        accuracy_final: float = 0.5,
        accuracy_tau: float = 1.0,
        on_first_setpoint=None,
        hover_thrust: float = 0.5,
        params: dict | None = None,
        settle_speed: float = 0.0,
        settle_tau: float = 1.0,
        yaw_bias: float = 0.0,
        rtl_speed: float = 3.0,
        hover_estimate: float | None = None,
    ):
        self.port = port
        self.dt = 1.0 / rate_hz
        self.climb_rate = climb_rate
        self.descent_rate = descent_rate
        self.kp, self.kd, self.kyaw = kp, kd, kyaw
        self.deny_arm = deny_arm
        self.deny_offboard = deny_offboard
        self.no_local_position = no_local_position
        self.estimate_bias = tuple(float(b) for b in estimate_bias)
        self.ground_truth = ground_truth
        self.origin = GeodeticOrigin(*origin)
        self.accuracy_initial = accuracy_initial
        self.accuracy_final = accuracy_final
        self.accuracy_tau = accuracy_tau
        self.on_first_setpoint = on_first_setpoint
        self.arm_accuracy = math.nan  # the reported accuracy when arming was accepted
        self.offboard_since = math.inf  # monotonic time offboard was last entered
        self.params = {k: v for k, (v, _) in DEFAULT_PARAMS.items()}
        self.param_types = {k: t for k, (_, t) in DEFAULT_PARAMS.items()}
        self.params["MPC_THR_HOVER"], self.param_types["MPC_THR_HOVER"] = float(hover_thrust), 9
        for name, value in (params or {}).items():
            self.params[name] = value
            self.param_types.setdefault(name, 6 if isinstance(value, int) else 9)
        self.settle_speed, self.settle_tau = float(settle_speed), float(settle_tau)
        self.yaw_bias = float(yaw_bias)
        self.rtl_speed = float(rtl_speed)
        # PX4's hover-thrust estimate (its collective thrust at a hold; MPC_USE_HTE), which may
        # differ from MPC_THR_HOVER; ATTITUDE_TARGET reports the thrust from it
        self.hover_estimate = float(hover_thrust if hover_estimate is None else hover_estimate)
        self.accel_down = 0.0  # the position law's last NED down acceleration (m/s²)
        self.home = None  # NED position at arming (PX4 sets home there)
        self.climb_done_at = math.inf  # monotonic time the takeoff climb ended
        self.failsafes: list[tuple[float, str]] = []  # (monotonic time, what PX4 did)
        self._drop_setpoints_until = -math.inf
        self.attitude = [[math.cos(start_yaw), -math.sin(start_yaw), 0.0],
                         [math.sin(start_yaw), math.cos(start_yaw), 0.0],
                         [0.0, 0.0, 1.0]]  # fmt: skip
        self.rates_command = None  # (type_mask, (p, q, r) FRD rad/s, thrust 0..1)
        self.attitude_targets: list[tuple] = []
        self.control = "position"  # which setpoint came last: "position" or "rates"
        self._position_paused_until = -math.inf
        self.pos = [0.0, 0.0, start_down]
        self.vel = [0.0, 0.0, 0.0]
        self.yaw = start_yaw
        self.yaw_rate = 0.0
        self.ground_down = start_down
        self.armed = False
        self.mode = px4_mode(PX4_MAIN_POSCTL)
        self.setpoint = None  # (type_mask, p, v, a, yaw, yaw_rate)
        self.last_setpoint_time = -math.inf
        self.setpoints: list[tuple] = []
        self.stream: list[tuple[float, str, tuple[bool, ...]]] = []
        self.commands: list[int] = []
        self.modes: list[int] = []
        self._landed_since = None
        self._fence_breached = False
        self._pending_texts: list[str] = []
        self._silent = threading.Event()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._conn = None
        self._thread = None
        self._t0 = time.monotonic()
        self.boot = self._t0  # the monotonic time of time_boot_ms = 0

    # -- lifecycle ------------------------------------------------------------------------------
    def start(self) -> FakeAutopilot:
        self._conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{self.port}", source_system=1, source_component=1, dialect="common"
        )
        self._thread = threading.Thread(target=self._run, name="fake-autopilot", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self._conn is not None:
            self._conn.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def pause_position(self, seconds: float) -> None:
        """Send no LOCAL_POSITION_NED for ``seconds`` (the estimate goes stale)."""
        self._position_paused_until = time.monotonic() + seconds

    def set_mode(self, main: int, sub: int = 0) -> None:
        """Switch PX4's mode as a ground station or a pilot would (not through the flight
        stack's connection)."""
        with self._lock:
            self.mode = px4_mode(main, sub)
            self.modes.append(self.mode)

    def force_disarm(self) -> None:
        """Disarm now, in the air or not (a kill switch, a ground station's forced disarm)."""
        with self._lock:
            self.armed = False

    def drop_setpoints(self, seconds: float) -> None:
        """Ignore every setpoint received in the next ``seconds`` (they are lost on the way)."""
        self._drop_setpoints_until = time.monotonic() + seconds

    def stream_blocks(self, since: float = -math.inf) -> list[tuple[str, float, float, int]]:
        """The setpoint stream (from ``since``, monotonic s) as runs of one type: ``(kind,
        first time, last time, count)`` in order; with one sender at a time the kinds change
        only where the flight hands over."""
        with self._lock:
            items = [x for x in self.stream if x[0] >= since]
        blocks: list[list] = []
        for t, kind, _ in items:
            if blocks and blocks[-1][0] == kind:
                blocks[-1][2] = t
                blocks[-1][3] += 1
            else:
                blocks.append([kind, t, t, 1])
        return [tuple(b) for b in blocks]

    def go_silent(self) -> None:
        """Stop sending and answering: the link appears lost."""
        self._silent.set()

    # -- state ----------------------------------------------------------------------------------
    @property
    def main_mode(self) -> int:
        return (self.mode >> 16) & 0xFF

    @property
    def in_air(self) -> bool:
        return self.pos[2] < self.ground_down - 0.05

    def _ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF

    def accuracy(self) -> float:
        """The position accuracy (m) the estimator reports now."""
        age = time.monotonic() - self._t0
        a0, a1 = self.accuracy_initial, self.accuracy_final
        return a1 + (a0 - a1) * math.exp(-age / self.accuracy_tau)

    def drift_speed(self, at: float) -> float:
        """The true speed (m/s, north) of the drift after the takeoff climb at monotonic time
        ``at``, ``settle_speed · exp(−(at − climb_done_at) / settle_tau)``; 0 before the climb
        ends or without a drift. The vehicle moves at it while it holds after the climb. It
        decays in wall time, so a test can ask what it was at a moment it noted (when the
        flight stack anchored its frame, say)."""
        age = at - self.climb_done_at
        if self.settle_speed <= 0 or not age >= 0:
            return 0.0
        return self.settle_speed * math.exp(-age / self.settle_tau)

    def estimate(self) -> list[float]:
        """The position estimate (NED, m): the truth plus the bias."""
        return [p + b for p, b in zip(self.pos, self.estimate_bias, strict=True)]

    # -- loop -----------------------------------------------------------------------------------
    def _run(self) -> None:
        next_tick = time.monotonic()
        next_slow = next_estimator = next_tick
        while not self._stop.is_set():
            while True:
                msg = self._conn.recv_match(blocking=False)
                if msg is None:
                    break
                if not self._silent.is_set():
                    self._handle(msg)
            now = time.monotonic()
            if now >= next_tick:
                with self._lock:
                    self._physics(self.dt)
                if not self._silent.is_set():
                    self._send_fast()
                    self._send_texts()
                next_tick += self.dt
                if next_tick < now - 1.0:
                    next_tick = now
            if now >= next_slow and not self._silent.is_set():
                self._send_slow()
                next_slow += 0.5
            if now >= next_estimator and not self._silent.is_set():
                if not self.no_local_position:
                    self._send_estimator_status()
                self._conn.mav.attitude_target_send(self._ms(), 0, [1.0, 0.0, 0.0, 0.0], 0.0,
                                                    0.0, 0.0, self.thrust())  # fmt: skip
                next_estimator += 0.1
            time.sleep(0.001)

    def _send_texts(self) -> None:
        with self._lock:
            texts, self._pending_texts = self._pending_texts, []
        for text in texts:
            self._conn.mav.statustext_send(mav.MAV_SEVERITY_WARNING, text.encode()[:50])

    def _send_slow(self) -> None:
        c = self._conn.mav
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        c.heartbeat_send(
            mav.MAV_TYPE_QUADROTOR,
            mav.MAV_AUTOPILOT_PX4,
            base,
            self.mode,
            mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY,
        )
        health = HEALTH_BITS
        if self.no_local_position:
            health &= ~(
                mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | mav.MAV_SYS_STATUS_PREARM_CHECK
            )
        c.sys_status_send(HEALTH_BITS, HEALTH_BITS, health, 100, 12000, -1, 90, 0, 0, 0, 0, 0, 0)
        if self.in_air:
            landed = mav.MAV_LANDED_STATE_IN_AIR
            if self.main_mode == PX4_MAIN_AUTO and (self.mode >> 24) == PX4_SUB_AUTO_LAND:
                landed = mav.MAV_LANDED_STATE_LANDING
        else:
            landed = mav.MAV_LANDED_STATE_ON_GROUND
        c.extended_sys_state_send(mav.MAV_VTOL_STATE_MC, landed)
        if self.ground_truth:
            self._send_origin()

    def _send_estimator_status(self) -> None:
        flags = (
            mav.ESTIMATOR_ATTITUDE
            | mav.ESTIMATOR_VELOCITY_HORIZ
            | mav.ESTIMATOR_VELOCITY_VERT
            | mav.ESTIMATOR_POS_HORIZ_REL
            | mav.ESTIMATOR_POS_HORIZ_ABS
            | mav.ESTIMATOR_POS_VERT_ABS
        )
        flags = (flags | self._flags_gained) & ~self._flags_lost  # estimator_fault()
        acc = self.accuracy()
        self._conn.mav.estimator_status_send(self._ms() * 1000, flags, 0, 0, 0, 0, 0, 0, acc, acc)

    #: ESTIMATOR_STATUS flags set and cleared by :meth:`estimator_fault` (none by default)
    _flags_gained = 0
    _flags_lost = 0

    def estimator_fault(self, gained: int = 0, lost: int = 0, text: str | None = None) -> None:
        """From now on ESTIMATOR_STATUS carries the flags ``gained`` and lacks ``lost``
        (ESTIMATOR_STATUS_FLAGS bits, e.g. ESTIMATOR_ACCEL_ERROR), and ``text`` (if any) goes
        out once as STATUSTEXT: what PX4's estimator and failure detector say of a fault."""
        with self._lock:
            self._flags_gained, self._flags_lost = int(gained), int(lost)
            if text:
                self._pending_texts.append(text)

    def _send_origin(self) -> None:
        o = self.origin
        self._conn.mav.gps_global_origin_send(
            round(o.latitude * 1e7), round(o.longitude * 1e7), round(o.altitude * 1e3)
        )

    def _send_fast(self) -> None:
        c = self._conn.mav
        ms = self._ms()
        if not self.no_local_position and time.monotonic() >= self._position_paused_until:
            c.local_position_ned_send(ms, *self.estimate(), *self.vel)
        roll, pitch = self.roll_pitch()
        yaw_est = (self.yaw + self.yaw_bias + math.pi) % (2.0 * math.pi) - math.pi
        c.attitude_send(ms, roll, pitch, yaw_est, 0.0, 0.0, self.yaw_rate)
        if self.ground_truth:
            lat, lon, alt = self.origin.from_ned(*self.pos)
            half = 0.5 * self.yaw
            c.hil_state_quaternion_send(
                ms * 1000,
                [math.cos(half), 0.0, 0.0, math.sin(half)],
                0.0,
                0.0,
                self.yaw_rate,
                round(float(lat) * 1e7),
                round(float(lon) * 1e7),
                round(float(alt) * 1e3),
                *(max(-32767, min(32767, round(v * 100))) for v in self.vel),
                0,
                0,
                0,
                0,
                1000,
            )

    def thrust(self) -> float:
        """The collective thrust (0..1) ATTITUDE_TARGET reports: the commanded one under
        SET_ATTITUDE_TARGET, else the hover estimate times (g − a_down) / g of the position
        law's acceleration (``hover_estimate`` at a hold)."""
        if self.main_mode == PX4_MAIN_OFFBOARD and self.control == "rates":
            return float(self.rates_command[2])
        g = 9.80665
        a_down = self.accel_down if self.main_mode == PX4_MAIN_OFFBOARD else 0.0
        return min(max(self.hover_estimate * (g - a_down) / g, 0.0), 1.0)

    def roll_pitch(self) -> tuple[float, float]:
        """Roll and pitch (rad, ZYX) of the attitude (0, 0 outside the rates law)."""
        r = self.attitude
        pitch = -math.asin(max(-1.0, min(1.0, r[2][0])))
        return math.atan2(r[2][1], r[2][2]), pitch

    def _rates_physics(self, dt: float) -> None:
        """The rigid attitude under a SET_ATTITUDE_TARGET (see the module docstring)."""
        _, (wp, wq, wr), thrust = self.rates_command
        r = self.attitude
        # R ← R (I + sin θ K + (1 − cos θ) K²), the exact rotation by the body rates over dt
        w = math.sqrt(wp * wp + wq * wq + wr * wr)
        if w * dt > 0.0:
            th, k = w * dt, (wp / w, wq / w, wr / w)
            kk = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]]
            k2 = [[sum(kk[i][m] * kk[m][j] for m in range(3)) for j in range(3)]
                  for i in range(3)]  # fmt: skip
            step = [[(1.0 if i == j else 0.0) + math.sin(th) * kk[i][j]
                     + (1.0 - math.cos(th)) * k2[i][j] for j in range(3)]
                    for i in range(3)]  # fmt: skip
            r = [[sum(r[i][m] * step[m][j] for m in range(3)) for j in range(3)]
                 for i in range(3)]  # fmt: skip
            self.attitude = r
        g = 9.80665
        a = g * thrust / self.params["MPC_THR_HOVER"]
        acc = [-a * r[0][2], -a * r[1][2], -a * r[2][2] + g]  # thrust along −body z (FRD)
        for i in range(3):
            self.vel[i] += acc[i] * dt
            self.pos[i] += self.vel[i] * dt
        self.yaw = math.atan2(r[1][0], r[0][0])
        self.yaw_rate = wr  # about body z, ≈ the yaw rate near level

    def _level(self) -> None:
        """Back to a level attitude at the current yaw (outside the rates law)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        self.attitude = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]

    def _physics(self, dt: float) -> None:
        main = self.main_mode
        sub = self.mode >> 24
        self.yaw_rate = 0.0
        if not (main == PX4_MAIN_OFFBOARD and self.control == "rates"):
            self._level()
        if not self.armed:
            self.vel = [0.0, 0.0, 0.0]
            return
        if main == PX4_MAIN_AUTO and sub == PX4_SUB_AUTO_TAKEOFF:
            target = self.ground_down - self.params["MIS_TAKEOFF_ALT"]
            self.vel = [0.0, 0.0, -self.climb_rate]
            self.pos[2] = max(target, self.pos[2] - self.climb_rate * dt)
            if self.pos[2] <= target:
                self.vel = [0.0, 0.0, 0.0]
                self.mode = px4_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER)
                self.climb_done_at = time.monotonic()
        elif main == PX4_MAIN_AUTO and sub == PX4_SUB_AUTO_RTL:
            home = self.home or self.pos
            dn, de = home[0] - self.pos[0], home[1] - self.pos[1]
            dist = math.hypot(dn, de)
            step = self.rtl_speed * dt
            if dist <= step:
                self.pos[0], self.pos[1] = home[0], home[1]
                self.vel = [0.0, 0.0, 0.0]
                self.mode = px4_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND)
            else:
                self.vel = [self.rtl_speed * dn / dist, self.rtl_speed * de / dist, 0.0]
                self.pos[0] += self.vel[0] * dt
                self.pos[1] += self.vel[1] * dt
        elif main == PX4_MAIN_AUTO and sub == PX4_SUB_AUTO_LAND:
            self.vel = [0.0, 0.0, self.descent_rate]
            self.pos[2] = min(self.ground_down, self.pos[2] + self.descent_rate * dt)
            if self.pos[2] >= self.ground_down:
                self.vel = [0.0, 0.0, 0.0]
                if self._landed_since is None:
                    self._landed_since = time.monotonic()
                elif time.monotonic() - self._landed_since > 0.5:
                    self.armed = False  # PX4 disarms after landing (COM_DISARM_LAND)
                    self._landed_since = None
        elif main == PX4_MAIN_OFFBOARD and self.control == "rates":
            self._rates_physics(dt)
        elif main == PX4_MAIN_OFFBOARD and self.setpoint is not None:
            mask, p, v, a, yaw, yaw_rate = self.setpoint
            est = self.estimate()  # the controller flies on the estimate
            for i in range(3):
                acc = 0.0
                if not mask & IGNORE_POSITION:
                    acc += self.kp * (p[i] - est[i])
                vref = 0.0 if mask & IGNORE_VELOCITY else v[i]
                acc += self.kd * (vref - self.vel[i])
                if not mask & IGNORE_ACCELERATION:
                    acc += a[i]
                self.vel[i] += acc * dt
                self.pos[i] += self.vel[i] * dt
                if i == 2:
                    self.accel_down = acc
            if not mask & IGNORE_YAW and math.isfinite(yaw):
                # the yaw loop flies on the estimate (the truth + yaw_bias)
                error = (yaw - self.yaw - self.yaw_bias + math.pi) % (2.0 * math.pi) - math.pi
                rate = self.kyaw * error
                if not mask & IGNORE_YAW_RATE and math.isfinite(yaw_rate):
                    rate += yaw_rate
                self.yaw_rate = rate
                self.yaw = (self.yaw + rate * dt + math.pi) % (2.0 * math.pi) - math.pi
        elif main == PX4_MAIN_AUTO and sub == PX4_SUB_AUTO_LOITER and self.settle_speed > 0:
            # still drifting after the climb, slowing down
            speed = self.drift_speed(time.monotonic())
            self.vel = [speed, 0.0, 0.0]
            self.pos[0] += speed * dt
        else:  # hold: stop where it is
            self.vel = [0.0, 0.0, 0.0]
        self._failsafes()

    # -- PX4's own decisions ----------------------------------------------------------------------
    def _failsafe(self, mode: int, what: str) -> None:
        self.mode = mode
        self.modes.append(mode)
        self.failsafes.append((time.monotonic(), what))
        self._pending_texts.append(what)

    def _failsafes(self) -> None:
        """The offboard-loss failsafe and the geofence (see the module docstring)."""
        now = time.monotonic()
        if self.main_mode == PX4_MAIN_OFFBOARD and now - self.last_setpoint_time > float(
            self.params["COM_OF_LOSS_T"]
        ):
            action = int(self.params["COM_OBL_RC_ACT"])
            if action == 7:
                self.armed = False
                self.failsafes.append((now, "Failsafe activated: offboard lost, disarming"))
                self._pending_texts.append("Failsafe activated: offboard lost, disarming")
            else:
                mode = {3: px4_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_RTL),
                        4: px4_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND),
                        5: px4_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER)}.get(
                            action, px4_mode(PX4_MAIN_POSCTL))  # fmt: skip
                self._failsafe(mode, "Failsafe activated: no offboard")
        if self.home is None or not self.in_air:
            return
        horizontal = math.hypot(self.pos[0] - self.home[0], self.pos[1] - self.home[1])
        up = self.home[2] - self.pos[2]
        h_max, v_max = float(self.params["GF_MAX_HOR_DIST"]), float(self.params["GF_MAX_VER_DIST"])
        breach = (h_max > 0 and horizontal > h_max) or (v_max > 0 and up > v_max)
        action = int(self.params["GF_ACTION"])
        target = {2: px4_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER),
                  3: px4_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_RTL),
                  5: px4_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND)}.get(action)  # fmt: skip
        if breach and not self._fence_breached:
            self._fence_breached = True
            if target is not None and self.mode != target:
                self._failsafe(target, "Geofence exceeded")
            elif action == 1:
                self._pending_texts.append("Geofence exceeded")
        elif not breach:
            self._fence_breached = False

    # -- messages -------------------------------------------------------------------------------
    def _ack(self, command: int, result: int) -> None:
        self._conn.mav.command_ack_send(command, result)

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind.startswith("SET_") and time.monotonic() < self._drop_setpoints_until:
            return  # lost on the way
        if kind == "SET_ATTITUDE_TARGET":
            with self._lock:
                m = msg
                rates = (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)
                self.rates_command = (m.type_mask, rates, m.thrust)
                self.control = "rates"
                self.last_setpoint_time = time.monotonic()
                self.attitude_targets.append((self.last_setpoint_time, m.type_mask, *rates,
                                              m.thrust))  # fmt: skip
                self.stream.append((self.last_setpoint_time, f"attitude/{m.type_mask}",
                                    control_flags("attitude", m.type_mask)))  # fmt: skip
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            with self._lock:
                m = msg
                self.control = "position"
                self.setpoint = (
                    m.type_mask,
                    (m.x, m.y, m.z),
                    (m.vx, m.vy, m.vz),
                    (m.afx, m.afy, m.afz),
                    m.yaw,
                    m.yaw_rate,
                )
                self.last_setpoint_time = time.monotonic()
                self.stream.append((self.last_setpoint_time, f"position/{m.type_mask}",
                                    control_flags("position", m.type_mask)))  # fmt: skip
                if not self.setpoints and self.on_first_setpoint is not None:
                    self.on_first_setpoint(m)
                self.setpoints.append(
                    (
                        self.last_setpoint_time,
                        m.type_mask,
                        m.x,
                        m.y,
                        m.z,
                        m.vx,
                        m.vy,
                        m.vz,
                        m.afx,
                        m.afy,
                        m.afz,
                        m.yaw,
                        m.yaw_rate,
                    )
                )
        elif kind == "COMMAND_LONG":
            self.commands.append(msg.command)
            self._command(msg)
        elif kind == "PARAM_SET":
            name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id
            kind_ = self.param_types.get(name, msg.param_type or mav.MAV_PARAM_TYPE_REAL32)
            with self._lock:
                if kind_ == mav.MAV_PARAM_TYPE_REAL32:
                    self.params[name] = float(msg.param_value)
                else:  # PX4 encodes integers bytewise in the float
                    self.params[name] = struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
                self.param_types[name] = kind_
            self._param_value(name)
        elif kind == "PARAM_REQUEST_READ":
            name = msg.param_id.rstrip("\x00")
            if name in self.params:
                self._param_value(name)

    def _param_value(self, name: str) -> None:
        names = sorted(self.params)
        kind = self.param_types.get(name, mav.MAV_PARAM_TYPE_REAL32)
        value = self.params[name]
        if kind != mav.MAV_PARAM_TYPE_REAL32:
            value = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        self._conn.mav.param_value_send(
            name.encode(), float(value), kind, len(names), names.index(name)
        )

    def _command(self, msg) -> None:
        c = msg.command
        ok, denied = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_DENIED
        with self._lock:
            if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
                if msg.param1 >= 0.5:
                    if self.deny_arm or self.no_local_position:
                        self._ack(c, denied)
                        return
                    self.armed = True
                    self.arm_accuracy = self.accuracy()
                    self.home = list(self.pos)
                else:
                    self.armed = False
                self._ack(c, ok)
            elif c == mav.MAV_CMD_DO_SET_MODE:
                main, sub = int(msg.param2), int(msg.param3)
                if main == PX4_MAIN_OFFBOARD and (
                    self.deny_offboard or time.monotonic() - self.last_setpoint_time > 0.5
                ):
                    self._ack(c, denied)
                    return
                self.mode = px4_mode(main, sub)
                self.modes.append(self.mode)
                if main == PX4_MAIN_OFFBOARD:
                    self.offboard_since = time.monotonic()
                self._ack(c, ok)
            elif c == mav.MAV_CMD_NAV_TAKEOFF:
                if not self.armed:
                    self._ack(c, denied)
                    return
                self.mode = px4_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_TAKEOFF)
                self.modes.append(self.mode)
                self._ack(c, ok)
            elif c == mav.MAV_CMD_NAV_LAND:
                self.mode = px4_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND)
                self.modes.append(self.mode)
                self._ack(c, ok)
            elif c == mav.MAV_CMD_REQUEST_MESSAGE:
                if int(msg.param1) == mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN and self.ground_truth:
                    self._ack(c, ok)
                    self._send_origin()
                else:
                    self._ack(c, mav.MAV_RESULT_UNSUPPORTED)
            elif c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                self._ack(c, ok)
            else:
                self._ack(c, mav.MAV_RESULT_UNSUPPORTED)
