"""The phases of an offboard flight, in the order a pilot flies them, each one function of the
:class:`~flightstack.offboard.pilot.Pilot`:

connect → wait for the vehicle (a valid local position, the arming checks) → wait for the
estimator to settle → read the vehicle (PX4's limits and failsafe parameters, checked with the
margin; with ``rates`` runs PX4's hover thrust) → upload the fence → arm (home) → take off →
settle (the flight's one mission frame, anchored once the vehicle has stopped; "ned"/"enu"
missions: at home) → per run: prepare (check, tabulate, open the record; the previous run's
end point is held meanwhile, :class:`HoldStream`) → transit (to the run's start, where the
previous run did not end there) → engage (prestream and start offboard, or switch transport
without leaving it) → stream (the trajectory's ticks) → hold (the end point's ticks) → land;
abort (leave offboard and land) after a failure in the air.

Every tick in the air is watched (:meth:`~flightstack.offboard.pilot.Pilot.watch`): the link,
PX4's mode and arming (PX4 leaving offboard or disarming ends the flight at once, nothing
commanded over PX4's choice), the fence around home.

Each raises :class:`~flightstack.offboard.errors.FlightError` naming itself when it fails.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from flightstack.mission.frames import (
    GeodeticOrigin,
    LocalFrame,
    about_px4_origin,
    as_flown,
    geodetic_frame,
    home_frame,
    mission_frame,
    wrap_angle,
)
from flightstack.mission.missions import Mission
from flightstack.mission.rates import RatesLaw, RatesSettings
from flightstack.mission.safety import (
    FENCE_ACTIONS,
    MissionRejected,
    check_fence,
    check_mission,
    check_vehicle_limits,
)
from flightstack.mission.setpoints import CLOSED_LOOP_MODES, SetpointTable, tabulate
from flightstack.mission.tracking import ESTIMATE_COLUMNS
from flightstack.offboard.config import stream_rate
from flightstack.offboard.errors import Aborted, FlightError, RefusedInAir, result_name
from flightstack.offboard.outputs import RunRecord
from flightstack.offboard.pilot import Pilot, mavsdk_tmp_folders
from flightstack.offboard.senders import (
    hold_sender,
    rates_sender,
    sender,
    start_offboard_direct,
    transport,
)
from flightstack.offboard.telemetry import estimator_settled, start_streams

log = logging.getLogger("flightstack")

#: s to wait for a first ESTIMATOR_STATUS once the health flags are good; a vehicle that sends
#: none is flown on its health flags alone
ESTIMATOR_STATUS_GRACE = 3.0
#: PX4's parameters read before arming (recorded in flight.json; the limits checked with the
#: margin, the offboard-loss ones against the longest gap between setpoints); integers
VEHICLE_READ = ("MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MPC_TILTMAX_AIR",
                "COM_OF_LOSS_T", "COM_OBL_RC_ACT", "GF_ACTION", "GF_MAX_HOR_DIST",
                "GF_MAX_VER_DIST")  # fmt: skip
INTEGER_PARAMETERS = frozenset({"COM_OBL_RC_ACT", "GF_ACTION"})
#: a run whose start is farther than this (m; or its yaw more than TRANSIT_YAW rad) from where
#: the previous run ended is flown to first (a transit, not recorded as a run)
TRANSIT_TOLERANCE = 0.05
TRANSIT_YAW = math.radians(2.0)
#: the transit's limits: path speed (m/s) and acceleration (m/s²), yaw rate (rad/s) and yaw
#: acceleration (rad/s²)
TRANSIT_SPEED, TRANSIT_ACCEL = 1.0, 1.0
TRANSIT_YAW_RATE, TRANSIT_YAW_ACCEL = 0.5, 0.5
#: the transit's pop period (s): its speed and acceleration are small, so a short period is
#: still gentle, and the move is not stretched (a leg lasts at least 16 periods)
TRANSIT_PERIOD = 0.1


async def connect(p: Pilot) -> None:
    """Open the MAVSDK connection, wait for an autopilot, start the telemetry streams."""
    from cosim._extras import need

    need("mavsdk", "px4")
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    cfg = p.config
    p.mavsdk_tmp_before = mavsdk_tmp_folders()
    p.mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await p.mav.add_any_connection(cfg.connection)
    except Exception as exc:
        raise FlightError("connect", f"cannot open {cfg.connection!r}: {exc}") from exc
    log.info("waiting for an autopilot on %s", cfg.connection)
    system = await p.mav.first_autopilot(timeout_s=cfg.connect_timeout)
    if system is None:
        raise FlightError(
            "connect",
            f"no autopilot heard on {cfg.connection} within {cfg.connect_timeout:g} s",
        )
    p.system = system
    p.telemetry = TelemetryAsync(system)
    p.action = ActionAsync(system)
    p.offboard = OffboardAsync(system)
    p.direct = MavlinkDirectAsync(system)
    try:
        p.target_system = int(await asyncio.wait_for(system.get_system_id(), 5.0))
    except Exception as exc:  # noqa: BLE001
        log.warning("system id unknown (%s); addressing system 1", result_name(exc))
    p.tasks = start_streams(p.telemetry, system, p.state, p.direct)


async def wait_for_vehicle(p: Pilot) -> None:
    """A valid local position, an attitude and the arming checks; then the estimator
    (:func:`wait_for_estimator`), the telemetry rates and the estimator's global origin."""
    s = p.state
    log.info("waiting for a valid local position and the arming checks")
    await p.until(
        "wait for vehicle",
        lambda: s.has_position() and math.isfinite(s.yaw) and s.local_position_ok and s.armable,
        p.config.ready_timeout,
        lambda: (
            f"local position {'received' if s.has_position() else 'missing'}, "
            f"attitude {'received' if math.isfinite(s.yaw) else 'missing'}, "
            f"local_position_ok={s.local_position_ok}, armable={s.armable}"
        ),
    )
    await wait_for_estimator(p)
    rate = max(stream_rate(p.config, mode) for _, mode, _ in p.plan)
    for name in (
        "set_rate_position_velocity_ned",
        "set_rate_attitude_euler",
        "set_rate_ground_truth",
    ):
        try:  # best effort: PX4 may refuse a rate change, the default rates still work
            await asyncio.wait_for(getattr(p.telemetry, name)(rate), 3.0)
        except Exception as exc:  # noqa: BLE001
            log.warning("%s(%g Hz) refused: %s", name, rate, result_name(exc))
    if s.origin is None:
        try:  # PX4 streams GPS_GLOBAL_ORIGIN at 1 Hz on its onboard link; ask once anyway
            o = await asyncio.wait_for(p.telemetry.get_gps_global_origin(), 3.0)
            s.origin = GeodeticOrigin(o.latitude_deg, o.longitude_deg, o.altitude_m)
        except Exception as exc:  # noqa: BLE001
            log.info("no global origin (%s): truth cannot be mapped", result_name(exc))


async def wait_for_estimator(p: Pilot) -> None:
    """Wait until the estimator says it has aligned (see FlightConfig.estimator_window)."""
    cfg, s = p.config, p.state
    if cfg.estimator_window <= 0:
        return
    t0 = time.monotonic()
    try:
        await p.until("wait for estimator", lambda: bool(s.estimator), ESTIMATOR_STATUS_GRACE)
    except Aborted:
        raise
    except FlightError:
        log.warning(
            "no ESTIMATOR_STATUS within %g s: flying on the health flags alone",
            ESTIMATOR_STATUS_GRACE,
        )
        return
    log.info(
        "waiting for the estimator to settle (accuracy improving < %g %% over %g s)",
        100 * cfg.estimator_tolerance,
        cfg.estimator_window,
    )
    verdict = ["no report"]

    def settled():
        ok, verdict[0] = estimator_settled(
            s.estimator, cfg.estimator_window, cfg.estimator_tolerance, time.monotonic()
        )
        return ok

    await p.until("wait for estimator", settled, cfg.ready_timeout, lambda: verdict[0])
    log.info("estimator settled after %.1f s: %s", time.monotonic() - t0, verdict[0])


async def read_hover_thrust(p: Pilot) -> None:
    """For ``rates`` runs: PX4's normalised hover thrust (MPC_THR_HOVER; ``hover_thrust`` of
    the settings when given), which the rates law's thrust is normalised with."""
    if p.config.hover_thrust is not None:
        p.hover_thrust = float(p.config.hover_thrust)
        return
    from mavsdk.asyncio.plugins.param import ParamAsync

    value = await p.call("read MPC_THR_HOVER", ParamAsync(p.system).get_param_float(
        "MPC_THR_HOVER"))  # fmt: skip
    if not (isinstance(value, int | float) and 0.05 <= value <= 0.95):
        raise p.fail("read MPC_THR_HOVER", f"hover thrust {value!r} outside [0.05, 0.95]")
    p.hover_thrust = float(value)
    log.info("PX4's hover thrust MPC_THR_HOVER = %.4g", p.hover_thrust)


async def _get_param(p: Pilot, name: str):
    """PX4's value of ``name`` (None when PX4 has no such parameter or does not answer)."""
    get = p.param.get_param_int if name in INTEGER_PARAMETERS else p.param.get_param_float
    try:
        return float(await asyncio.wait_for(get(name), 5.0))
    except Exception as exc:  # noqa: BLE001 - an older PX4 may lack one: recorded as unknown
        log.warning("PX4 parameter %s not read (%s)", name, result_name(exc))
        return None


async def read_vehicle(p: Pilot, peaks) -> None:
    """Read PX4's limits and offboard-loss parameters (:data:`VEHICLE_READ`), record them, and
    refuse (before arming) a mission beyond ``limit_margin`` of PX4's limits."""
    from mavsdk.asyncio.plugins.param import ParamAsync

    cfg = p.config
    if p.param is None:
        p.param = ParamAsync(p.system)
    p.vehicle = {name: await _get_param(p, name) for name in VEHICLE_READ}
    loss = p.vehicle.get("COM_OF_LOSS_T")
    p.recorder.annotate(vehicle=dict(p.vehicle), limit_margin=cfg.limit_margin)
    log.info("PX4: %s", ", ".join(f"{k} = {v:g}" for k, v in p.vehicle.items() if v is not None))
    bad = []
    for pk in peaks:
        bad += [v for v in check_vehicle_limits(pk, p.vehicle, cfg.limit_margin) if v not in bad]
    if bad:
        raise MissionRejected(bad)
    if loss is not None and loss <= 2.0 / min(stream_rate(cfg, m) for _, m, _ in p.plan):
        raise MissionRejected([
            f"PX4's COM_OF_LOSS_T = {loss:g} s is not above two setpoint periods: offboard "
            "would be lost at the first late tick"
        ])  # fmt: skip


def check_geodetic(p: Pilot) -> None:
    """Before arming, for "lla" missions: PX4's estimator origin must be known; each is planned
    again in PX4's local frame (:func:`~flightstack.mission.frames.about_px4_origin`: its
    latitudes and longitudes where PX4 puts them) and the fence checked over it from here
    (home is where the vehicle arms: where it stands now). MissionRejected (refused before
    arming) otherwise."""
    if not any(mission_frame(m) == "lla" for m in p.missions.values()):
        return
    s = p.state
    if s.origin is None:
        raise MissionRejected([
            "frame 'lla' needs PX4's global origin (GPS_GLOBAL_ORIGIN) to place its "
            "latitudes and longitudes; none was received"
        ])  # fmt: skip
    for reference, m in list(p.missions.items()):
        if mission_frame(m) == "lla":
            p.missions[reference] = about_px4_origin(m, s.origin)
    p.mission = p.missions[p.config.references[0]]
    lla = [m for m in p.missions.values() if mission_frame(m) == "lla"]
    home = (-s.north, -s.east)  # the plans' metres are from PX4's origin
    fence = p.config.fence
    if fence is not None:
        bad = check_fence(lla, fence, p.config.takeoff_altitude, {m.name: home for m in lla})
        if bad:
            raise MissionRejected(bad)
    first = {m.name: [float(v) for v in m.plan.waypoints[0, :2]] for m in lla}
    for name, (n, e) in first.items():
        log.info("%s: its first waypoint is %.2f m north, %.2f m east of home", name,
                 n - s.north, e - s.east)  # fmt: skip
    p.recorder.annotate(geodetic={"px4_origin": [s.origin.latitude, s.origin.longitude,
                                                 s.origin.altitude],
                                  "first_waypoint_ned": first})  # fmt: skip


async def upload_fence(p: Pilot) -> None:
    """Give PX4 the fence (GF_MAX_HOR_DIST, GF_MAX_VER_DIST about home, GF_ACTION), each
    confirmed by PX4's echo; the previous values are restored after the landing."""
    fence = p.config.fence
    if fence is None:
        p.recorder.annotate(fence=None)
        return
    wanted = {"GF_MAX_HOR_DIST": float(fence.radius), "GF_MAX_VER_DIST": float(fence.max_altitude),
              "GF_ACTION": FENCE_ACTIONS[fence.action]}  # fmt: skip
    for name, value in wanted.items():
        before = p.vehicle.get(name)
        if name in INTEGER_PARAMETERS:
            await p.call(f"upload fence ({name})", p.param.set_param_int(name, int(value)))
        else:
            await p.call(f"upload fence ({name})", p.param.set_param_float(name, value))
        if before is not None and name not in p.fence_restore:
            p.fence_restore[name] = before
    log.info("fence: %g m around home, up to %g m, PX4 action %s",
             fence.radius, fence.max_altitude, fence.action)  # fmt: skip
    p.recorder.annotate(fence={"radius": fence.radius, "max_altitude": fence.max_altitude,
                               "margin": fence.margin, "action": fence.action,
                               "uploaded": wanted, "previous": dict(p.fence_restore)})  # fmt: skip


async def restore_fence(p: Pilot) -> None:
    """Best effort, on the ground: PX4's fence parameters as they were before the flight."""
    for name, value in p.fence_restore.items():
        try:
            if name in INTEGER_PARAMETERS:
                await asyncio.wait_for(p.param.set_param_int(name, int(value)), 5.0)
            else:
                await asyncio.wait_for(p.param.set_param_float(name, float(value)), 5.0)
        except Exception as exc:  # noqa: BLE001
            log.warning("could not restore %s = %g: %s", name, value, result_name(exc))
    p.fence_restore.clear()


async def arm(p: Pilot) -> float:
    """Tell PX4 the takeoff altitude and arm; return the ground ``down`` (NED) measured
    before arming. Home (the fence's centre) is where the vehicle arms, as PX4's."""
    s = p.state
    ground = s.down
    await p.call("set takeoff altitude", p.action.set_takeoff_altitude(p.config.takeoff_altitude))
    log.info("arming")
    p.home = (s.north, s.east, s.down)
    await p.call("arm", p.action.arm())
    p.in_air = True  # from here on a failure lands the vehicle
    p.armed_at = time.monotonic()
    await p.until("arm", lambda: s.armed, 5.0, lambda: "PX4 does not report armed")
    p.armed_seen = True
    p.recorder.annotate(home_ned=list(p.home))
    return ground


async def take_off(p: Pilot, ground: float) -> None:
    """Climb to the takeoff altitude above ``ground`` and wait until the climb has stopped."""
    cfg, s = p.config, p.state
    log.info("taking off to %.2f m", cfg.takeoff_altitude)
    await p.call("takeoff", p.action.takeoff())
    p.expect({"TAKEOFF", "HOLD"})  # PX4 climbs, then holds; anything else is PX4's choice
    target = ground - cfg.takeoff_altitude
    await p.until(
        "takeoff",
        lambda: s.down <= target + 0.1 * cfg.takeoff_altitude and abs(s.v_down) < 0.3,
        cfg.takeoff_timeout,
        lambda: f"altitude {ground - s.down:.2f} m of {cfg.takeoff_altitude:g} m",
        watchdog=True,
    )


@dataclass
class Run:
    """One run being flown: its table, what was sent and estimated so far, and its clock."""

    label: str
    mode: str
    frame: LocalFrame
    table: SetpointTable
    send: object  # the transport's send(row)
    estimate: np.ndarray = field(init=False)
    send_times: np.ndarray = field(init=False)
    k: int = 0  # the next tick
    missed: int = 0
    sent: int = 0
    t0: float = math.nan  # monotonic s of tick 0
    #: closed-loop modes: the law, its transports and the fallback (None = flying the law)
    law: RatesLaw | None = None
    send_command: object = None
    send_hold: object = None
    ground: float = math.nan  # NED down of the ground (the altitude band is measured from it)
    fallback: dict | None = None
    hold_row: np.ndarray | None = None
    recorded: bool = True  # False: a transit (no record, no sink)
    mission: Mission | None = None
    #: rates: PX4's thrust at the switch (normalised; NaN unknown) and the law's start offset
    #: to it (N), faded out over the handover ramp
    thrust_px4: float = math.nan
    start_offset: float = 0.0
    #: m above the ground of the mission's start point (what the run was checked at)
    altitude: float = math.nan
    #: the ticks on PX4's clock (None: on this process's): PX4's boot time (s) of tick 0
    px4_t0: float | None = None
    clock: object = None  # flightstack.offboard.telemetry.Px4Clock when px4_t0 is set

    def __post_init__(self):
        n = len(self.table)
        self.estimate = np.full((n, len(ESTIMATE_COLUMNS)), np.nan)
        self.send_times = np.full(n, np.nan)

    def start_clock(self, p: Pilot) -> None:
        """Tick 0 is now: on PX4's clock when the flight asks for it (``clock`` "px4") and PX4's
        stamps have mapped it, at a fixed phase of PX4's cycles when its loop rate is known
        (half a cycle before a cycle starts, so a tick's transport jitter does not move it
        from one cycle to the next); else on this process's monotonic clock."""
        now = time.monotonic()
        clock = p.state.clock
        if p.config.clock == "px4" and clock is not None and math.isfinite(clock.offset):
            t = clock.to_px4(now)
            loop = p.config.px4_loop_rate
            if loop is not None:
                period = 1.0 / loop
                t = (math.ceil(t / period) + 0.5) * period
            self.px4_t0, self.clock = t, clock
            self.t0 = clock.to_monotonic(t)
        else:
            self.px4_t0, self.clock = None, None
            self.t0 = now

    def base(self) -> float:
        """The monotonic time of tick 0 as the clock maps it now (PX4's offset is followed)."""
        if self.px4_t0 is None:
            return self.t0
        return self.clock.to_monotonic(self.px4_t0)

    @property
    def mission_ticks(self) -> int:
        """Ticks of the trajectory (t ≤ duration); the rest of the table is the hold."""
        return int(np.searchsorted(self.table.t, self.table.duration + 1e-9, side="right"))

    def record(self) -> RunRecord:
        return RunRecord(self.mode, self.frame, self.table, self.estimate, self.send_times,
                         self.missed, self.sent)  # fmt: skip


def _settled(p: Pilot, now: float):
    """``(ok, mean position, mean speed, drift)`` of the estimates of the last
    ``anchor_window`` s (ok: within the anchor bounds, see FlightConfig)."""
    cfg = p.config
    window = [h for h in p.state.history if h[0] >= now - cfg.anchor_window]
    if len(window) < 3 or window[0][0] > now - 0.8 * cfg.anchor_window:
        return False, None, math.nan, math.nan
    a = np.array([h[1:] for h in window])
    speed = float(np.linalg.norm(a[:, 3:6].mean(axis=0)))
    drift = float(np.linalg.norm(a[-1, :3] - a[0, :3]))
    ok = speed <= cfg.anchor_speed and drift <= cfg.anchor_speed * cfg.anchor_window
    return ok, a[:, :3].mean(axis=0), speed, drift


async def settle(p: Pilot, ground: float) -> LocalFrame:
    """The flight's one mission frame: wait until the vehicle has stopped at PX4's hold point
    (mean speed and drift over ``anchor_window`` within the bounds; else refused in the air
    after ``anchor_timeout`` s), then anchor the first run's mission there ("anchor") or at
    home ("ned", "enu"; "lla": PX4's local origin at home's altitude). Every run of the flight is
    flown in this frame."""
    cfg, s = p.config, p.state
    mission = p.missions[p.plan[0][2]]
    kind = mission_frame(mission)
    t0 = time.monotonic()
    verdict = [False, None, math.nan, math.nan]

    def ok() -> bool:
        verdict[:] = _settled(p, time.monotonic())
        return verdict[0]

    try:
        await p.until("anchor", ok, cfg.anchor_timeout, watchdog=True)
    except Aborted:
        raise
    except FlightError as exc:
        if type(exc) is not FlightError or "timed out" not in str(exc):
            raise
        why = (f"the vehicle did not settle within {cfg.anchor_timeout:g} s: mean speed "
               f"{verdict[2]:.3f} m/s, moved {verdict[3]:.3f} m in the last "
               f"{cfg.anchor_window:g} s (bounds {cfg.anchor_speed:g} m/s, "
               f"{cfg.anchor_speed * cfg.anchor_window:.3g} m)")  # fmt: skip
        raise p.fail("anchor", why, RefusedInAir) from None
    n, e, d = (float(v) for v in verdict[1])
    if kind == "anchor":
        heading = None if cfg.heading_deg is None else math.radians(cfg.heading_deg)
        frame = LocalFrame.anchored(n, e, d, s.yaw, mission.start(), heading)
    elif kind == "lla":  # planned about PX4's origin before arming (check_geodetic)
        frame = geodetic_frame(p.home[2])
    else:
        frame = home_frame(kind, *p.home)
    waited = time.monotonic() - t0
    log.info("settled after %.1f s (mean speed %.3f m/s, moved %.3f m in %g s): frame %s",
             waited, verdict[2], verdict[3], cfg.anchor_window, kind)  # fmt: skip
    p.recorder.annotate(anchor={"frame": kind, "settled_after_s": waited,
                                "mean_speed": verdict[2], "drift": verdict[3],
                                "position_ned": [n, e, d], "yaw": s.yaw,
                                "bounds": {"speed": cfg.anchor_speed,
                                           "window_s": cfg.anchor_window}})  # fmt: skip
    p.frame, p.anchor_ned = frame, (n, e, d)
    return frame


def prepare(p: Pilot, label: str, mode: str, ground: float, reference: str | None,
            altitude: float) -> Run:  # fmt: skip
    """Check the run's mission at the real altitude of the frame's anchor (refused in the air
    if it fails), tabulate it in the flight's frame and open the run's record. Blocking: runs
    in a thread while the previous run's end point is held."""
    cfg, s = p.config, p.state
    mission = as_flown(p.missions[reference or cfg.references[0]])
    try:
        check_mission(mission, cfg.limits.with_margin(cfg.limit_margin), altitude)
    except MissionRejected as exc:
        raise p.fail("anchor", str(exc).replace("before arming", "in the air"),
                     RefusedInAir) from None  # fmt: skip
    frame = p.frame
    table = tabulate(mission, frame, stream_rate(cfg, mode), mode, cfg.hold)
    try:
        p.recorder.begin_run(label, mode, frame, table, cfg.stale_after)
    except OSError as exc:
        raise p.fail("record", f"cannot write the run folder: {exc}") from None
    origin = None if s.origin is None else [s.origin.latitude, s.origin.longitude,
                                             s.origin.altitude]  # fmt: skip
    p.recorder.annotate_run(reference=reference or cfg.references[0],
                            mission=mission.name, estimator_origin=origin)  # fmt: skip
    run = Run(label, mode, frame, table, sender(p, mode), ground=ground, altitude=altitude)
    run.mission = mission
    if mode in CLOSED_LOOP_MODES:
        lim = cfg.limits
        settings = RatesSettings(p.hover_thrust, max_tilt_deg=lim.max_tilt_deg,
                                 max_yaw_rate_deg=lim.max_yaw_rate_deg,
                                 handover_ramp=cfg.rates_ramp)  # fmt: skip
        run.law = RatesLaw(frame, settings)
        run.send_command, run.send_hold = rates_sender(p), hold_sender(p)
        p.recorder.annotate_run(rates={**rates_note(p, run), "fallback": None})
    return run


async def anchor(p: Pilot, mode: str, ground: float, reference: str | None) -> Run:
    """The run of ``mode`` in the flight's frame (settled and anchored for the first run), its
    record open; the previous run's end point is held while this is prepared."""
    cfg = p.config
    if p.frame is None:
        await settle(p, ground)
    label = p.labels[p.run_index]
    p.run_index += 1
    # the frame's anchor altitude above the ground: where the mission's start point is
    absolute = mission_frame(p.missions[reference or cfg.references[0]]) != "anchor"
    altitude = cfg.takeoff_altitude if absolute else ground - p.frame.down
    run = await asyncio.to_thread(prepare, p, label, mode, ground, reference, altitude)
    p.mission = run.mission
    p.sink.start_run(mode, run.frame)
    return run


class HoldStream:
    """A position held at the stream rate (the previous run's end point) while the flight
    prepares the next run, so PX4 never goes without setpoints between runs; the watch runs
    at every one of its ticks. :meth:`stop` re-raises what ended it.

    After a run on MAVSDK's offboard plugin (``mode`` one of its modes) the plugin itself
    re-sends the run's last setpoint, the end point, at 20 Hz: then this only watches, and the
    gap statistics skip the hold (counted in ``Pilot.plugin_holds``)."""

    def __init__(self, p: Pilot, send, row, rate: float, where: str, mode: str):
        self.p, self.row, self.dt, self.where = p, row, 1.0 / rate, where
        self.send = send if transport(mode) == "direct" else None
        if self.send is None:
            p.plugin_holds += 1
            p.last_send = math.nan  # the plugin's own re-sending covers the hold
        self.stopping = False
        self.wake = asyncio.Event()
        self.task = asyncio.create_task(self._loop())

    async def _loop(self) -> None:
        p = self.p
        next_t = time.monotonic()
        while not self.stopping:
            p.watch("between runs")
            if self.send is not None:
                p.gap_where = self.where
                await p.call("hold setpoint", self.send(self.row))
                p.note_send()
            next_t += self.dt
            delay = next_t - time.monotonic()
            if delay < 0:  # behind: no burst
                next_t, delay = time.monotonic(), 0.0
            if self.stopping:
                break
            try:
                await asyncio.wait_for(self.wake.wait(), delay)
            except TimeoutError:
                pass

    async def stop(self) -> None:
        """End the hold (re-raising what ended it, if anything). The loop is woken and left
        to finish the send it may be in, so no hold setpoint goes out after this returns
        (the next stream's first setpoint never has a hold one behind it: one setpoint type
        at a time). Cancelled only when that send hangs past the action timeout — then
        repeatedly: Python 3.11's ``asyncio.wait_for`` can swallow a cancellation that
        arrives as its call completes (seen here: the hold then ran on for good)."""
        self.stopping = True
        self.wake.set()
        task = self.task
        await asyncio.wait({task}, timeout=self.dt + self.p.config.action_timeout)
        while not task.done():
            task.cancel()
            await asyncio.wait({task}, timeout=0.1)
        if not task.cancelled() and task.exception() is not None:
            raise task.exception()


async def stop_hold(p: Pilot) -> None:
    if p.hold_stream is not None:
        hs, p.hold_stream = p.hold_stream, None
        await hs.stop()


def _transit_mission(start, end) -> Mission:
    """A smooth straight move (x, y, z, ψ) from ``start`` to ``end`` within the transit's
    limits (:data:`TRANSIT_SPEED` ...)."""
    from cosim.trajectory.limits import Limits
    from cosim.trajectory.multiaxis import point_to_point

    traj = point_to_point(start, end, axes=("x", "y", "z", "psi"),
                          path_limits=Limits(velocity=TRANSIT_SPEED, acceleration=TRANSIT_ACCEL),
                          limits={"psi": Limits(velocity=TRANSIT_YAW_RATE,
                                                acceleration=TRANSIT_YAW_ACCEL)},
                          period=TRANSIT_PERIOD)  # fmt: skip
    return Mission("transit", traj)


async def transit(p: Pilot, run: Run, previous: Run | None) -> bool:
    """Where the vehicle is not at this run's start (both in the flight's frame: the previous
    run's end, or for the first run of a "ned"/"enu" mission the settled take-off point), fly
    there first (a smooth straight move, not recorded as a run), then hold there. True when
    this engaged offboard (the first run)."""
    cfg = p.config
    if previous is None:
        if mission_frame(run.mission) == "anchor":
            return False  # the frame is anchored at the run's start
        x, y, z = (float(v) for v in p.frame.position_from_ned(*p.anchor_ned))
        here = np.array([x, y, z, float(p.frame.yaw_from_ned(p.state.yaw))])
        mode = "pvay" if transport(run.mode) == "direct" else "pva"
    else:
        here = previous.table.reference[-1, [0, 1, 2, 3]].copy()
        mode = "pvay" if transport(previous.mode) == "direct" else "pva"
    start = run.table.reference[0, [0, 1, 2, 3]]
    turn = float(wrap_angle(start[3] - here[3]))
    if np.linalg.norm(here[:3] - start[:3]) <= TRANSIT_TOLERANCE and abs(turn) <= TRANSIT_YAW:
        return False
    target = np.array([*start[:3], here[3] + turn])  # the short way round
    table = tabulate(_transit_mission(here, target), p.frame, cfg.rate, mode, 0.0)
    log.info("transit of %.2f m to the start of %s (%.1f s)",
             float(np.linalg.norm(here[:3] - start[:3])), run.label, table.duration)  # fmt: skip
    hop = Run(f"transit to {run.label}", mode, p.frame, table, sender(p, mode),
              ground=run.ground, recorded=False)  # fmt: skip
    if previous is None:
        await engage(p, hop, True)
    else:
        await stop_hold(p)
    hop.start_clock(p)
    await _send_ticks(p, hop, len(table))
    p.hold_stream = HoldStream(p, hop.send, table.ned[-1], cfg.rate, f"after {hop.label}",
                               mode)  # fmt: skip
    return True


async def engage(p: Pilot, run: Run, first: bool) -> None:
    """Offboard on the run's transport. The first run: stream the first setpoint for
    ``prestream`` s and start offboard (PX4 must then report OFFBOARD). Later runs are already
    in offboard (the previous end point held meanwhile): a change of transport hands the
    stream over without leaving offboard (MAVSDK's offboard plugin is destroyed, which ends its
    own re-sending, before raw setpoints go out; the plugin is started anew after raw ones)."""
    cfg = p.config
    kind = transport(run.mode)
    if not first and p.offboard_active:
        await stop_hold(p)
        if kind != p.transport:  # (a transit flies on the previous run's transport)
            if p.transport == "offboard":
                log.info("handing the stream from MAVSDK's offboard plugin to raw MAVLink")
                _renew_offboard_plugin(p)
                if run.law is None:  # a closed-loop run's first tick follows at once
                    await p.call("first setpoint", run.send(run.table.ned[0]))
                    p.note_send()
            else:
                log.info("handing the stream from raw MAVLink to MAVSDK's offboard plugin")
                await p.call("first setpoint", run.send(run.table.ned[0]))
                p.note_send()
                await p.call("offboard start", p.offboard.start())
            p.transport = kind
        return
    p.expect({"HOLD"})  # PX4 holds after the takeoff until offboard starts
    log.info("streaming the first setpoint for %.1f s, then starting offboard", cfg.prestream)
    t_end = time.monotonic() + cfg.prestream
    while time.monotonic() < t_end:
        p.watch("offboard start")
        p.check_record("offboard start")
        await p.call("first setpoint", run.send(run.table.ned[0]))
        await asyncio.sleep(1.0 / cfg.rate)
    if kind == "direct":
        await start_offboard_direct(p)
    else:
        await p.call("offboard start", p.offboard.start())
    p.offboard_active = True
    p.transport = kind
    p.last_send = time.monotonic()
    p.expect({"OFFBOARD"}, confirm="OFFBOARD")


def _renew_offboard_plugin(p: Pilot) -> None:
    """End MAVSDK's offboard plugin (and its 20 Hz re-sending of its last setpoint) without
    a mode change; a new one serves later plugin runs."""
    from mavsdk.asyncio.plugins.offboard import OffboardAsync

    if p.offboard is not None:
        p.offboard.destroy()
    p.offboard = OffboardAsync(p.system)


def silence(p: Pilot) -> None:
    """Stop everything this flight sends to PX4, commanding nothing (PX4 has taken over): the
    hold stream and MAVSDK's offboard plugin's re-sending."""
    if p.hold_stream is not None:
        p.hold_stream.stopping = True
        p.hold_stream.task.cancel()
        p.hold_stream = None
    if p.offboard is not None:
        p.offboard.destroy()
        p.offboard = None
    p.offboard_active = False


async def _send_ticks(p: Pilot, run: Run, end: int) -> None:
    """Send the run's ticks up to (not including) ``end`` on the run's clock; a tick whose time
    has passed is skipped (counted as missed), never sent late in a burst."""
    table, s = run.table, p.state
    dt = 1.0 / table.rate
    delay = run.base() + run.k * dt - time.monotonic()
    if delay > 0:  # tick 0 on PX4's clock may lie up to 1.5 of its cycles ahead
        await asyncio.sleep(delay)
    while run.k < end:
        if p.abort.is_set():
            raise Aborted("offboard stream", "interrupted")
        p.watch("offboard stream")
        p.check_record("offboard stream")
        if p.follower is not None and run.recorded and follow_tick(p, run, run.k):
            return  # the table changed: the caller goes on to the run's new end
        base = run.base()
        late = int((time.monotonic() - base) / dt) - run.k
        if late > 0:  # fell behind: skip to the current tick, never burst old setpoints
            run.missed += late
            run.k += late
            if run.k >= end:
                break
        k = run.k
        if run.law is not None:  # closed loop: the command from the estimate of this instant
            now = time.monotonic()
            snap = s.snapshot(now)
            await p.call("setpoint", _closed_loop(p, run, k, snap, max(late, 0) * dt))
        else:
            await p.call("setpoint", run.send(table.ned[k]))
            now = time.monotonic()
            snap = s.snapshot(now)
        p.gap_where = f"{run.label} tick {k}"
        p.note_send()
        run.send_times[k] = now - run.t0
        run.estimate[k] = snap
        if run.recorded:
            p.recorder.tick(k, run.send_times[k], snap)
            p.sink.tick(run.mode, float(table.t[k]), table.reference[k], table.ned[k],
                        run.estimate[k])  # fmt: skip
        run.sent += 1
        run.k += 1
        delay = base + run.k * dt - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)


async def fresh_estimate(p: Pilot) -> None:
    """Wait until the position and the attitude are fresher than ``stale_after`` (the telemetry
    tasks catch up after the work before a closed-loop run's clock starts)."""
    cfg, s = p.config, p.state

    def fresh() -> bool:
        now = time.monotonic()
        return now - s.position_time <= cfg.stale_after and now - s.attitude_time <= cfg.stale_after

    await p.until("offboard stream", fresh, cfg.link_timeout,
                  lambda: f"position {s.position_age():.2f} s old", watchdog=True)  # fmt: skip


def _trouble(p: Pilot, run: Run, snap, late: float) -> str | None:
    """Why a closed-loop tick cannot fly the law (None: it can)."""
    cfg, s = p.config, p.state
    if late > cfg.late_after:
        return f"tick late by {late:.3f} s (limit {cfg.late_after:g} s)"
    age = snap[9]
    if not age <= cfg.stale_after:
        return f"position estimate {age:.3f} s old (limit {cfg.stale_after:g} s)"
    attitude_age = time.monotonic() - s.attitude_time
    if not attitude_age <= cfg.stale_after:
        return f"attitude estimate {attitude_age:.3f} s old (limit {cfg.stale_after:g} s)"
    if not all(math.isfinite(v) for v in snap[:9]):
        return "estimate not finite"
    lim = cfg.limits
    altitude = run.ground - snap[2]
    x, y, _ = run.frame.position_from_ned(snap[0], snap[1], snap[2])
    ox, oy = run.frame.origin[0], run.frame.origin[1]
    low = 0.5 * lim.min_altitude  # half the planned minimum: room for the tracking error
    if not low <= altitude <= lim.max_altitude:
        return f"altitude {altitude:.2f} m outside [{low:g}, {lim.max_altitude:g}] m"
    if max(abs(float(x) - ox), abs(float(y) - oy)) > lim.geofence_half_width:
        return f"outside the geofence ({lim.geofence_half_width:g} m around the anchor)"
    return None


def _closed_loop(p: Pilot, run: Run, k: int, snap, late: float):
    """The send of closed-loop tick ``k``: the law's command, or, once the run has fallen back
    (a late tick, a stale estimate, a limit crossed), the position hold."""
    if run.fallback is None:
        why = _trouble(p, run, snap, late)
        if why is not None:
            t = float(run.table.t[k])
            run.fallback = {"tick": int(k), "t": t, "reason": why}
            run.hold_row = run.table.ned[k].copy()
            log.warning("%s: falling back to a position hold at t = %.2f s: %s",
                        run.label, t, why)  # fmt: skip
            p.recorder.annotate_run(rates={**rates_note(p, run), "fallback": run.fallback})
    if run.fallback is not None:
        return run.send_hold(run.hold_row)
    weight = run.law.ramp_weight(float(run.table.t[k]))
    return run.send_command(run.law.command(run.table.flat[k], snap, weight, run.start_offset))


#: s: PX4's thrust (ATTITUDE_TARGET) older than this at a rates run's start is not used (the
#: hover feed-forward stands for it)
THRUST_FRESH = 0.5


def start_from_px4(p: Pilot, run: Run) -> None:
    """A rates run's thrust starts from PX4's own (its latest ATTITUDE_TARGET, if fresher than
    :data:`THRUST_FRESH`): the law's start offset (:meth:`RatesLaw.start_offset`)."""
    s = p.state
    fresh = time.monotonic() - s.thrust_px4_time <= THRUST_FRESH
    run.thrust_px4 = s.thrust_px4 if fresh else math.nan
    run.start_offset = run.law.start_offset(run.table.flat[0], run.thrust_px4)
    if not fresh:
        log.info("%s: PX4's thrust not known (no fresh ATTITUDE_TARGET): the thrust starts "
                 "from the hover feed-forward", run.label)  # fmt: skip


def rates_note(p: Pilot, run: Run) -> dict:
    return {"hover_thrust": p.hover_thrust, "rate": run.table.rate,
            "late_after": p.config.late_after, "handover_ramp_s": p.config.rates_ramp,
            "px4_loop_rate": p.config.px4_loop_rate,
            "clock": "px4" if run.px4_t0 is not None else "local",
            "px4_thrust_at_start": run.thrust_px4 if math.isfinite(run.thrust_px4) else None,
            "start_offset_n": run.start_offset}  # fmt: skip


async def stream(p: Pilot, run: Run) -> None:
    """The trajectory: its ticks (t ≤ duration) at the stream rate (a replan of --follow moves
    the end)."""
    while run.k < run.mission_ticks:
        await _send_ticks(p, run, run.mission_ticks)


async def hold(p: Pilot, run: Run) -> None:
    """The end point, held for ``hold`` s (settling is measured there; a replan of --follow
    during the hold streams its motion, then the hold again)."""
    while run.k < len(run.table):
        await _send_ticks(p, run, len(run.table))


def follow_tick(p: Pilot, run: Run, k: int) -> bool:
    """--follow (flightstack.offboard.follow): a target that arrived since the last tick
    replans the run's reference from its commanded state at tick ``k`` and the table from
    ``k`` on (the rows before stay as sent; the record reads the table as it writes its rows).
    True when the table changed; a refused replan is logged, the motion continues."""
    from flightstack.mission.safety import MissionRejected, check_fence, check_mission
    from flightstack.offboard.follow import axis_limits, replanned

    target = p.follower.take()
    if target is None:
        return False
    cfg, table = p.config, run.table
    t0 = float(table.t[k])
    limits = cfg.limits.with_margin(cfg.limit_margin)
    note = {"tick": int(k), "t": t0, "target": vars(target).copy()}
    try:
        mission = replanned(run.mission, t0, target, axis_limits(limits), p.follower.period)
        check_mission(mission, limits, run.altitude)
        if cfg.fence is not None:
            bad = check_fence([mission], cfg.fence, run.altitude)
            if bad:
                raise MissionRejected(bad)
        new = tabulate(mission, run.frame, table.rate, run.mode, cfg.hold)
    except ValueError as exc:  # MissionRejected is one
        log.warning("follow: replan at t = %.3f s refused, the motion in progress continues: "
                    "%s", t0, exc)  # fmt: skip
        p.follower.replans.append({**note, "refused": str(exc)})
        return False
    n = len(new)
    for name in ("reference", "ned", "flat"):
        old, fresh = getattr(table, name), getattr(new, name)
        if old is not None:
            fresh[:k] = old[:k]  # as sent (the same values: the plan starts at t0)
    grow = n - len(run.estimate)
    if grow > 0:
        run.estimate = np.vstack([run.estimate, np.full((grow, run.estimate.shape[1]), np.nan)])
        run.send_times = np.concatenate([run.send_times, np.full(grow, np.nan)])
    # the record's formatter reads these attributes as it writes: t and the rows first
    table.t, table.reference, table.ned, table.flat = new.t, new.reference, new.ned, new.flat
    table.duration = new.duration
    run.mission = p.mission = mission
    p.follower.replans.append({**note, "end": mission.duration})
    p.recorder.annotate_run(follow=list(p.follower.replans), ticks=n, duration=new.duration)
    log.info("follow: replanned at t = %.3f s to (%.3g, %.3g, %.3g, %.3g), there at t = %.3f s",
             t0, target.x, target.y, target.z, target.psi, mission.duration)  # fmt: skip
    return True


async def land(p: Pilot) -> None:
    """Leave offboard, land and wait for the disarm."""
    cfg, s = p.config, p.state
    await stop_hold(p)
    p.expect(None)
    if p.offboard_active:
        await p.call("offboard stop", p.offboard.stop())
        p.offboard_active = False
    log.info("landing")
    p.landing = True
    await p.call("land", p.action.land())
    p.expect({"LAND"})  # a pilot taking over the landing is PX4's choice too
    await p.until(
        "land",
        lambda: not s.armed,
        cfg.land_timeout,
        lambda: f"still armed, altitude {-s.down:.2f} m (NED down {s.down:.2f})",
        watchdog=True,
    )
    p.in_air = False


async def abort(p: Pilot) -> None:
    """Best effort after a failure in the air: leave offboard, land, wait for the disarm."""
    p.abort.clear()
    if p.hold_stream is not None:
        p.hold_stream.stopping = True
        p.hold_stream.task.cancel()
        p.hold_stream = None
    p.expect(None)
    p.landing = True
    try:
        if p.offboard_active:
            try:
                await asyncio.wait_for(p.offboard.stop(), 5.0)
            except Exception as exc:  # noqa: BLE001
                log.warning("offboard stop failed: %s", result_name(exc))
            p.offboard_active = False
        await asyncio.wait_for(p.action.land(), 5.0)
        log.warning("landing after the failure")
        await p.until("land", lambda: not p.state.armed, p.config.land_timeout)
        p.in_air = False
    except Exception as exc:  # noqa: BLE001
        log.error("could not land the vehicle: %s", exc)
