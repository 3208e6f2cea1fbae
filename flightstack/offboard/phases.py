"""The phases of an offboard flight, in the order a pilot flies them, each one function of the
:class:`~flightstack.offboard.pilot.Pilot`:

connect → wait for the vehicle (a valid local position, the arming checks) → wait for the
estimator to settle → (with ``rates`` runs: read PX4's hover thrust) → arm → take off → per
run: anchor (the mission frame where offboard starts) → engage (prestream, start offboard) →
stream (the trajectory's ticks) → hold (the end point's ticks) → land; abort (leave offboard
and land) after a failure in the air.

Each raises :class:`~flightstack.offboard.errors.FlightError` naming itself when it fails.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from flightstack.mission.frames import GeodeticOrigin, LocalFrame
from flightstack.mission.rates import RatesLaw, RatesSettings
from flightstack.mission.safety import check_mission
from flightstack.mission.setpoints import CLOSED_LOOP_MODES, SetpointTable, tabulate
from flightstack.mission.tracking import ESTIMATE_COLUMNS
from flightstack.offboard.config import stream_rate
from flightstack.offboard.errors import Aborted, FlightError, result_name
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


async def connect(p: Pilot) -> None:
    """Open the MAVSDK connection, wait for an autopilot, start the telemetry streams."""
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


async def arm(p: Pilot) -> float:
    """Tell PX4 the takeoff altitude and arm; return the ground ``down`` (NED) measured
    before arming."""
    ground = p.state.down
    await p.call("set takeoff altitude", p.action.set_takeoff_altitude(p.config.takeoff_altitude))
    log.info("arming")
    await p.call("arm", p.action.arm())
    p.in_air = True  # from here on a failure lands the vehicle
    return ground


async def take_off(p: Pilot, ground: float) -> None:
    """Climb to the takeoff altitude above ``ground`` and wait until the climb has stopped."""
    cfg, s = p.config, p.state
    log.info("taking off to %.2f m", cfg.takeoff_altitude)
    await p.call("takeoff", p.action.takeoff())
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

    def __post_init__(self):
        n = len(self.table)
        self.estimate = np.full((n, len(ESTIMATE_COLUMNS)), np.nan)
        self.send_times = np.full(n, np.nan)

    @property
    def mission_ticks(self) -> int:
        """Ticks of the trajectory (t ≤ duration); the rest of the table is the hold."""
        return int(np.searchsorted(self.table.t, self.table.duration + 1e-9, side="right"))

    def record(self) -> RunRecord:
        return RunRecord(self.mode, self.frame, self.table, self.estimate, self.send_times,
                         self.missed, self.sent)  # fmt: skip


def anchor(p: Pilot, mode: str, ground: float, reference: str | None) -> Run:
    """Check the run's mission at the real anchor altitude, anchor the mission frame where the
    vehicle is, tabulate the setpoints and open the run's record."""
    cfg, s = p.config, p.state
    p.mission = p.missions[reference or cfg.references[0]]
    altitude = ground - s.down
    check_mission(p.mission, cfg.limits, altitude)  # with the real anchor altitude
    heading = None if cfg.heading_deg is None else math.radians(cfg.heading_deg)
    frame = LocalFrame.anchored(s.north, s.east, s.down, s.yaw, p.mission.start(), heading)
    table = tabulate(p.mission, frame, stream_rate(cfg, mode), mode, cfg.hold)
    label = p.labels[p.run_index]
    p.run_index += 1
    try:
        p.recorder.begin_run(label, mode, frame, table, cfg.stale_after)
    except OSError as exc:
        raise p.fail("record", f"cannot write the run folder: {exc}") from None
    origin = None if s.origin is None else [s.origin.latitude, s.origin.longitude,
                                             s.origin.altitude]  # fmt: skip
    p.recorder.annotate_run(reference=reference or cfg.references[0],
                            mission=p.mission.name, estimator_origin=origin)  # fmt: skip
    p.sink.start_run(mode, frame)
    run = Run(label, mode, frame, table, sender(p, mode), ground=ground)
    if mode in CLOSED_LOOP_MODES:
        lim = cfg.limits
        settings = RatesSettings(p.hover_thrust, max_tilt_deg=lim.max_tilt_deg,
                                 max_yaw_rate_deg=lim.max_yaw_rate_deg)  # fmt: skip
        run.law = RatesLaw(frame, settings)
        run.send_command, run.send_hold = rates_sender(p), hold_sender(p)
        p.recorder.annotate_run(rates={**_rates_note(p, run), "fallback": None})
    return run


async def engage(p: Pilot, run: Run, first: bool) -> None:
    """Offboard on the run's transport: where the previous run used the other transport, stop
    it (PX4 holds position); then, unless offboard is already on with this transport, stream
    the first setpoint for ``prestream`` s and start offboard."""
    cfg = p.config
    kind = transport(run.mode)
    if p.offboard_active and kind != p.transport:
        if p.transport == "offboard":  # silence the plugin's own 20 Hz re-sending
            log.info("leaving offboard (hold) to switch to raw MAVLink setpoints")
            await p.call("offboard stop", p.offboard.stop())
            p.offboard_active = False
        else:
            log.info("switching to MAVSDK offboard setpoints")
    if first or kind != p.transport or not p.offboard_active:
        log.info("streaming the first setpoint for %.1f s, then starting offboard", cfg.prestream)
        t_end = time.monotonic() + cfg.prestream
        while time.monotonic() < t_end:
            p.check_link("offboard start")
            p.check_record("offboard start")
            await p.call("first setpoint", run.send(run.table.ned[0]))
            await asyncio.sleep(1.0 / cfg.rate)
        if kind == "direct":
            await start_offboard_direct(p)
        else:
            await p.call("offboard start", p.offboard.start())
        p.offboard_active = True
        p.transport = kind


async def _send_ticks(p: Pilot, run: Run, end: int) -> None:
    """Send the run's ticks up to (not including) ``end`` on the run's clock; a tick whose time
    has passed is skipped (counted as missed), never sent late in a burst."""
    table, s = run.table, p.state
    dt = 1.0 / table.rate
    while run.k < end:
        if p.abort.is_set():
            raise Aborted("offboard stream", "interrupted")
        p.check_link("offboard stream")
        p.check_record("offboard stream")
        late = int((time.monotonic() - run.t0) / dt) - run.k
        if late > 0:  # fell behind: skip to the current tick, never burst old setpoints
            run.missed += late
            run.k += late
            if run.k >= end:
                break
        k = run.k
        if run.law is not None:  # closed loop: the command from the estimate of this instant
            now = time.monotonic()
            snap = s.snapshot(now)
            await p.call("setpoint", _closed_loop(p, run, k, snap, late * dt))
        else:
            await p.call("setpoint", run.send(table.ned[k]))
            now = time.monotonic()
            snap = s.snapshot(now)
        run.send_times[k] = now - run.t0
        run.estimate[k] = snap
        p.recorder.tick(k, run.send_times[k], snap)
        p.sink.tick(run.mode, float(table.t[k]), table.reference[k], table.ned[k],
                    run.estimate[k])  # fmt: skip
        run.sent += 1
        run.k += 1
        delay = run.t0 + run.k * dt - time.monotonic()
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
            p.recorder.annotate_run(rates={**_rates_note(p, run), "fallback": run.fallback})
    if run.fallback is not None:
        return run.send_hold(run.hold_row)
    return run.send_command(run.law.command(run.table.flat[k], snap))


def _rates_note(p: Pilot, run: Run) -> dict:
    return {"hover_thrust": p.hover_thrust, "rate": run.table.rate,
            "late_after": p.config.late_after}  # fmt: skip


async def stream(p: Pilot, run: Run) -> None:
    """The trajectory: its ticks (t ≤ duration) at the stream rate."""
    await _send_ticks(p, run, run.mission_ticks)


async def hold(p: Pilot, run: Run) -> None:
    """The end point, held for ``hold`` s (settling is measured there)."""
    await _send_ticks(p, run, len(run.table))


async def land(p: Pilot) -> None:
    """Leave offboard, land and wait for the disarm."""
    cfg, s = p.config, p.state
    if p.offboard_active:
        await p.call("offboard stop", p.offboard.stop())
        p.offboard_active = False
    log.info("landing")
    await p.call("land", p.action.land())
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
    except Exception as exc:  # noqa: BLE001
        log.error("could not land the vehicle: %s", exc)
