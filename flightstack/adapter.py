"""The MAVSDK (4.x, native) offboard adapter: fly a mission on a PX4 vehicle.

Flow: check the mission against the safety limits (before anything is armed), open the
record (``flight.json``, status running), connect, wait for the vehicle, a valid local position
and a settled estimator (its ESTIMATOR_STATUS: see
:func:`flightstack.telemetry.estimator_settled`), arm, take off to ``takeoff_altitude``, anchor
the mission frame where offboard starts, stream the first setpoint for ``prestream`` seconds,
start offboard, stream setpoints at ``rate`` Hz sampled from the trajectory (one run per
setpoint mode, back to back, each anchored where the previous one ended), hold the end point
for ``hold`` seconds, leave offboard, land and wait for the disarm.

Setpoints of the modes ``pva``, ``pv`` and ``p`` go through MAVSDK's offboard plugin; ``pvay``
(which adds the yaw rate, absent from MAVSDK's offboard API) goes out as a raw MAVLink
SET_POSITION_TARGET_LOCAL_NED through MAVSDK's MavlinkDirect plugin on the same connection, and
offboard is then entered with MAV_CMD_DO_SET_MODE (the offboard plugin would keep re-sending
its own last setpoint at 20 Hz in between). Where consecutive runs use different transports,
the first is stopped (PX4 holds position) and the next is prestreamed and started anew.

Failures raise :class:`FlightError` (``stage`` says where; MAVSDK's result enum name and the
vehicle's latest status texts are in the message). The link watchdog raises :class:`LinkLost`
when no local position arrived for ``link_timeout`` seconds or MAVSDK reports the system
disconnected: the stream stops at once (the vehicle's own offboard-loss failsafe takes over).
Setting ``abort`` (Ctrl-C) stops offboard and lands. Every tick goes to the recorder
(:mod:`flightstack.record`) as it is flown; a recorder that cannot write (disk full) stops the
flight like any failure: offboard is left and the vehicle lands.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from flightstack.frames import GeodeticOrigin, LocalFrame
from flightstack.mission import Mission
from flightstack.record import Recorder, run_labels
from flightstack.safety import MissionPeaks, SafetyLimits, check_mission, check_rate
from flightstack.setpoints import SetpointTable, check_mode, position_target_fields, tabulate
from flightstack.telemetry import (
    ESTIMATE_COLUMNS,
    VehicleState,
    estimator_settled,
    start_streams,
)
from flightstack.tracking import STALE_AFTER, derived

log = logging.getLogger("flightstack")

DEFAULT_CONNECTION = "udpin://0.0.0.0:14540"

MAV_CMD_DO_SET_MODE = 176
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6
#: setpoint modes sent as raw MAVLink (MavlinkDirect) instead of through the offboard plugin
DIRECT_MODES = frozenset({"pvay"})

__all__ = ["ESTIMATE_COLUMNS", "FlightConfig", "FlightError", "LinkLost", "Aborted", "fly"]

#: s to wait for a first ESTIMATOR_STATUS once the health flags are good; a vehicle that sends
#: none is flown on its health flags alone
ESTIMATOR_STATUS_GRACE = 3.0


class FlightError(RuntimeError):
    """A flight step failed; ``stage`` names it."""

    def __init__(self, stage: str, message: str):
        self.stage = stage
        super().__init__(f"{stage}: {message}")


class LinkLost(FlightError):
    """The vehicle stopped answering during the flight."""


class Aborted(FlightError):
    """The operator interrupted the flight (the vehicle was told to land)."""


@dataclass(frozen=True)
class FlightConfig:
    """How to fly (times in s, distances in m, rate in Hz).

    connection        MAVSDK connection URL
    rate              setpoint stream rate, 20..250 Hz
    modes             setpoint modes flown one after another ("pvay", "pva", "pv", "p")
    takeoff_altitude  climb above the ground before offboard starts
    heading_deg       NED heading of the mission's +x axis; None = align the start yaw with the
                      vehicle's yaw (no yaw jump)
    hold              time holding the end point after each run (settling is measured there)
    prestream         setpoints streamed before switching to offboard (PX4 wants > 1 s)
    settle_tolerance  3-D position error below which the vehicle counts as settled
    link_timeout      no local position for this long = link lost
    stale_after       a tick whose estimate (or truth) is older than this is not counted as
                      tracking (see flightstack.tracking)
    estimator_window  before arming, wait until the estimator's reported position accuracy
                      has not improved by more than ``estimator_tolerance`` (a fraction) over
                      this many seconds; 0 = do not wait for the estimator
    references        the missions' profiles flown (a named mission's legs: "smooth", or a
                      baseline of the same duration, see flightstack.mission); with several,
                      every setpoint mode is flown with each, references outer
    runs              explicit (mode, reference) pairs flown in this order instead of every
                      mode with every reference; each mode and reference must be in
                      ``modes`` and ``references``; empty = the full product
    """

    connection: str = DEFAULT_CONNECTION
    rate: float = 50.0
    modes: tuple[str, ...] = ("pvay",)
    takeoff_altitude: float = 2.5
    heading_deg: float | None = None
    hold: float = 5.0
    prestream: float = 1.5
    settle_tolerance: float = 0.15
    connect_timeout: float = 30.0
    ready_timeout: float = 180.0
    action_timeout: float = 15.0
    takeoff_timeout: float = 60.0
    land_timeout: float = 120.0
    link_timeout: float = 1.5
    stale_after: float = STALE_AFTER
    estimator_window: float = 5.0
    estimator_tolerance: float = 0.05
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    references: tuple[str, ...] = ("smooth",)
    runs: tuple[tuple[str, str], ...] = ()

    def __post_init__(self):
        check_rate(self.rate)
        from cosim.trajectory.missions import REFERENCES

        if isinstance(self.references, str) or not self.references:
            raise ValueError(f"references must be a non-empty sequence, got {self.references!r}")
        for r in self.references:
            if r not in REFERENCES:
                raise ValueError(f"reference must be one of {', '.join(REFERENCES)}, got {r!r}")
        object.__setattr__(self, "references", tuple(self.references))
        if isinstance(self.modes, str) or not self.modes:
            raise ValueError(
                f"modes must be a non-empty sequence of setpoint modes, got {self.modes!r}"
            )
        object.__setattr__(self, "modes", tuple(check_mode(m) for m in self.modes))
        runs = tuple((str(m), str(r)) for m, r in self.runs)
        for m, r in runs:
            if m not in self.modes or r not in self.references:
                raise ValueError(
                    f"run {m}:{r}: its mode must be one of {self.modes} and its reference one "
                    f"of {self.references}"
                )
        object.__setattr__(self, "runs", runs)
        if not isinstance(self.connection, str) or "://" not in self.connection:
            raise ValueError(
                f"connection must be a MAVSDK URL like 'udpin://0.0.0.0:14540', got "
                f"{self.connection!r}"
            )
        for name in (
            "takeoff_altitude",
            "settle_tolerance",
            "connect_timeout",
            "ready_timeout",
            "action_timeout",
            "takeoff_timeout",
            "land_timeout",
            "link_timeout",
            "stale_after",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not 0.0 < self.estimator_tolerance < 1.0:
            raise ValueError(
                f"estimator_tolerance must be in (0, 1), got {self.estimator_tolerance!r}"
            )
        for name in ("hold", "prestream", "estimator_window"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} (s) must be a finite number >= 0, got {value!r}")
        if self.heading_deg is not None and not math.isfinite(self.heading_deg):
            raise ValueError(
                f"heading_deg must be a finite number or None, got {self.heading_deg!r}"
            )


@dataclass
class RunRecord:
    """One mission run: what was sent and what the vehicle estimated, tick by tick."""

    mode: str
    frame: LocalFrame
    table: SetpointTable
    estimate: np.ndarray  # (ticks, len(ESTIMATE_COLUMNS)), NaN where not reached
    send_times: np.ndarray  # monotonic s of each send, relative to the first tick
    missed_ticks: int
    ticks_sent: int

    def tracking(self, stale_after: float = STALE_AFTER) -> dict[str, np.ndarray]:
        """Per tick: estimate and truth in the mission frame and the errors (tracking.derived)."""
        return derived(self.frame, self.table.reference, self.estimate, stale_after)


@dataclass
class FlightResult:
    mission: Mission
    config: FlightConfig
    peaks: MissionPeaks
    runs: list[RunRecord]
    ground_down: float
    messages: list[str]


class Sink:
    """Receives every run's frame and every tick (for publishing); the default does nothing."""

    def start_run(self, mode: str, frame: LocalFrame) -> None:
        pass

    def tick(self, mode: str, t: float, reference, ned, estimate) -> None:  # noqa: D401
        pass


def run_plan(config: FlightConfig) -> list[tuple[str, str, str]]:
    """The runs of a flight: (label, setpoint mode, reference), ``config.runs`` when given, else
    every mode with each reference (references outer); labels are the modes (``pva``, ``pva2``,
    ...) with one reference, else ``<mode>_<reference>``."""
    pairs = list(config.runs) or [(m, r) for r in config.references for m in config.modes]
    names = [m if len(config.references) == 1 else f"{m}_{r}" for m, r in pairs]
    return [(label, m, r) for label, (m, r) in zip(run_labels(names), pairs, strict=True)]


def flight_metadata(mission: Mission, config: FlightConfig, peaks: MissionPeaks) -> dict:
    """What ``flight.json`` says about the flight before it starts."""
    return {
        "mission": mission.name,
        "config": {k: v for k, v in asdict(config).items() if k != "limits"},
        "limits": asdict(config.limits),
        "peaks": asdict(peaks),
        "planned_runs": [label for label, _, _ in run_plan(config)],
    }


def _result_name(exc: BaseException) -> str:
    result = getattr(exc, "result", None)
    name = getattr(result, "name", None)
    return name or type(exc).__name__


class Flight:
    """One connection to one vehicle flying one mission (use :func:`fly`)."""

    def __init__(
        self,
        mission: Mission | dict[str, Mission],
        config: FlightConfig,
        sink: Sink | None,
        abort,
        recorder: Recorder | None = None,
    ):
        self.missions = _missions(mission, config)
        self.mission = self.missions[config.references[0]]
        self.config = config
        self.sink = sink or Sink()
        self.recorder = recorder or Recorder()
        self.plan = run_plan(config)
        self.labels = [label for label, _, _ in self.plan]
        self.run_index = 0
        self.abort = abort or asyncio.Event()
        self.state = VehicleState()
        self.mav = None
        self.system = None
        self.tasks: list[asyncio.Task] = []
        self.offboard_active = False
        self.transport: str | None = None  # "offboard" (plugin) or "direct" (raw MAVLink)
        self.in_air = False
        self.target_system = 1

    # -- helpers ----------------------------------------------------------------------------------
    def _fail(self, stage: str, message: str, cls=FlightError):
        recent = self.state.recent_messages()
        return cls(stage, message + (f" (vehicle says: {recent})" if recent else ""))

    async def _call(self, stage: str, coro, timeout: float | None = None):
        """Await a MAVSDK call; errors and timeouts become FlightError naming ``stage``."""
        timeout = self.config.action_timeout if timeout is None else timeout
        try:
            return await asyncio.wait_for(coro, timeout)
        except TimeoutError:
            raise self._fail(stage, f"no answer within {timeout:g} s") from None
        except FlightError:
            raise
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # MAVSDK errors carry .result (an IntEnum)
            raise self._fail(stage, f"{_result_name(exc)}: {exc}") from exc

    async def _until(
        self, stage: str, predicate, timeout: float, describe=None, watchdog: bool = False
    ):
        """Wait until ``predicate()`` holds, re-checked on every telemetry change."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if self.abort.is_set():
                raise Aborted(stage, "interrupted")
            if watchdog:
                self._check_link(stage)
            left = deadline - time.monotonic()
            if left <= 0:
                what = describe() if describe else "condition not met"
                raise self._fail(stage, f"timed out after {timeout:g} s: {what}")
            self.state.changed.clear()
            try:
                await asyncio.wait_for(self.state.changed.wait(), min(left, 0.2))
            except TimeoutError:
                pass

    def _check_link(self, stage: str) -> None:
        age = self.state.position_age()
        if not self.state.connected or age > self.config.link_timeout:
            why = (
                "MAVSDK reports the system disconnected"
                if not self.state.connected
                else (f"no local position for {age:.2f} s (limit {self.config.link_timeout:g} s)")
            )
            raise self._fail(stage, f"link lost: {why}; setpoint stream stopped", LinkLost)

    # -- phases ---------------------------------------------------------------------------------
    async def connect(self) -> None:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        cfg = self.config
        self.mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            await self.mav.add_any_connection(cfg.connection)
        except Exception as exc:
            raise FlightError("connect", f"cannot open {cfg.connection!r}: {exc}") from exc
        log.info("waiting for an autopilot on %s", cfg.connection)
        system = await self.mav.first_autopilot(timeout_s=cfg.connect_timeout)
        if system is None:
            raise FlightError(
                "connect",
                f"no autopilot heard on {cfg.connection} within {cfg.connect_timeout:g} s",
            )
        self.system = system
        self.telemetry = TelemetryAsync(system)
        self.action = ActionAsync(system)
        self.offboard = OffboardAsync(system)
        self.direct = MavlinkDirectAsync(system)
        try:
            self.target_system = int(await asyncio.wait_for(system.get_system_id(), 5.0))
        except Exception as exc:  # noqa: BLE001
            log.warning("system id unknown (%s); addressing system 1", _result_name(exc))
        self.tasks = start_streams(self.telemetry, system, self.state, self.direct)

    async def wait_ready(self) -> None:
        s = self.state
        log.info("waiting for a valid local position and the arming checks")
        await self._until(
            "wait for vehicle",
            lambda: s.has_position() and math.isfinite(s.yaw) and s.local_position_ok and s.armable,
            self.config.ready_timeout,
            lambda: (
                f"local position {'received' if s.has_position() else 'missing'}, "
                f"attitude {'received' if math.isfinite(s.yaw) else 'missing'}, "
                f"local_position_ok={s.local_position_ok}, armable={s.armable}"
            ),
        )
        await self.wait_estimator()
        for name in (
            "set_rate_position_velocity_ned",
            "set_rate_attitude_euler",
            "set_rate_ground_truth",
        ):
            try:  # best effort: PX4 may refuse a rate change, the default rates still work
                await asyncio.wait_for(getattr(self.telemetry, name)(self.config.rate), 3.0)
            except Exception as exc:  # noqa: BLE001
                log.warning("%s(%g Hz) refused: %s", name, self.config.rate, _result_name(exc))
        if s.origin is None:
            try:  # PX4 streams GPS_GLOBAL_ORIGIN at 1 Hz on its onboard link; ask once anyway
                o = await asyncio.wait_for(self.telemetry.get_gps_global_origin(), 3.0)
                s.origin = GeodeticOrigin(o.latitude_deg, o.longitude_deg, o.altitude_m)
            except Exception as exc:  # noqa: BLE001
                log.info("no global origin (%s): truth cannot be mapped", _result_name(exc))

    async def wait_estimator(self) -> None:
        """Wait until the estimator says it has aligned (see FlightConfig.estimator_window)."""
        cfg, s = self.config, self.state
        if cfg.estimator_window <= 0:
            return
        t0 = time.monotonic()
        try:
            await self._until(
                "wait for estimator", lambda: bool(s.estimator), ESTIMATOR_STATUS_GRACE
            )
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

        await self._until("wait for estimator", settled, cfg.ready_timeout, lambda: verdict[0])
        log.info("estimator settled after %.1f s: %s", time.monotonic() - t0, verdict[0])

    async def takeoff(self) -> float:
        """Arm and climb; return the ground ``down`` (NED) measured before arming."""
        cfg, s = self.config, self.state
        ground = s.down
        await self._call(
            "set takeoff altitude", self.action.set_takeoff_altitude(cfg.takeoff_altitude)
        )
        log.info("arming")
        await self._call("arm", self.action.arm())
        self.in_air = True  # from here on a failure lands the vehicle
        log.info("taking off to %.2f m", cfg.takeoff_altitude)
        await self._call("takeoff", self.action.takeoff())
        target = ground - cfg.takeoff_altitude
        await self._until(
            "takeoff",
            lambda: s.down <= target + 0.1 * cfg.takeoff_altitude and abs(s.v_down) < 0.3,
            cfg.takeoff_timeout,
            lambda: f"altitude {ground - s.down:.2f} m of {cfg.takeoff_altitude:g} m",
            watchdog=True,
        )
        return ground

    async def stream(
        self, mode: str, ground: float, first: bool, reference: str | None = None
    ) -> RunRecord:
        cfg, s = self.config, self.state
        self.mission = self.missions[reference or cfg.references[0]]
        altitude = ground - s.down
        check_mission(self.mission, cfg.limits, altitude)  # with the real anchor altitude
        heading = None if cfg.heading_deg is None else math.radians(cfg.heading_deg)
        frame = LocalFrame.anchored(s.north, s.east, s.down, s.yaw, self.mission.start(), heading)
        table = tabulate(self.mission, frame, cfg.rate, mode, cfg.hold)
        label = self.labels[self.run_index]
        self.run_index += 1
        try:
            self.recorder.begin_run(label, mode, frame, table, cfg.stale_after)
        except OSError as exc:
            raise self._fail("record", f"cannot write the run folder: {exc}") from None
        origin = None if s.origin is None else [s.origin.latitude, s.origin.longitude,
                                                 s.origin.altitude]  # fmt: skip
        self.recorder.annotate_run(reference=reference or cfg.references[0],
                                   mission=self.mission.name, estimator_origin=origin)  # fmt: skip
        self.sink.start_run(mode, frame)
        send = self._sender(mode)
        transport = "direct" if mode in DIRECT_MODES else "offboard"
        if self.offboard_active and transport != self.transport:
            if self.transport == "offboard":  # silence the plugin's own 20 Hz re-sending
                log.info("leaving offboard (hold) to switch to raw MAVLink setpoints")
                await self._call("offboard stop", self.offboard.stop())
                self.offboard_active = False
            else:
                log.info("switching to MAVSDK offboard setpoints")
        if first or transport != self.transport or not self.offboard_active:
            log.info(
                "streaming the first setpoint for %.1f s, then starting offboard", cfg.prestream
            )
            t_end = time.monotonic() + cfg.prestream
            while time.monotonic() < t_end:
                self._check_link("offboard start")
                self._check_record("offboard start")
                await self._call("first setpoint", send(table.ned[0]))
                await asyncio.sleep(1.0 / cfg.rate)
            if transport == "direct":
                await self._start_offboard_direct()
            else:
                await self._call("offboard start", self.offboard.start())
            self.offboard_active = True
            self.transport = transport
        log.info(
            "flying %s (%s) for %.1f s + %.1f s hold at %g Hz",
            self.mission.name,
            mode,
            table.duration,
            cfg.hold,
            cfg.rate,
        )
        n = len(table)
        estimate = np.full((n, len(ESTIMATE_COLUMNS)), np.nan)
        send_times = np.full(n, np.nan)
        dt = 1.0 / cfg.rate
        k = missed = sent = 0
        # the cyclic garbage collector's full passes stall the loop for up to ~0.1 s (measured
        # against the fake autopilot: 99 of 1011 ticks skipped with it, 18 without); the loop
        # creates no reference cycles, so it runs with the collector paused. The collection
        # before comes before the stream's clock starts (under load it took up to 1.6 s, which
        # counted as skipped ticks when it came after)
        gc.collect()
        gc_was_enabled = gc.isenabled()
        gc.disable()
        t0 = time.monotonic()
        self.recorder.annotate_run(t0_monotonic=t0)  # the clock of the ticks' send times
        try:
            while k < n:
                if self.abort.is_set():
                    raise Aborted("offboard stream", "interrupted")
                self._check_link("offboard stream")
                self._check_record("offboard stream")
                late = int((time.monotonic() - t0) / dt) - k
                if late > 0:  # fell behind: skip to the current tick, never burst old setpoints
                    missed += late
                    k += late
                    if k >= n:
                        break
                await self._call("setpoint", send(table.ned[k]))
                now = time.monotonic()
                snap = s.snapshot(now)
                send_times[k] = now - t0
                estimate[k] = snap
                self.recorder.tick(k, send_times[k], snap)
                self.sink.tick(
                    mode, float(table.t[k]), table.reference[k], table.ned[k], estimate[k]
                )
                sent += 1
                k += 1
                delay = t0 + k * dt - time.monotonic()
                if delay > 0:
                    await asyncio.sleep(delay)
        except FlightError as exc:
            exc.partial = RunRecord(mode, frame, table, estimate, send_times, missed, sent)
            self._end_record(None, "failed")
            raise
        except BaseException:
            self._end_record(None, "failed")
            raise
        finally:
            if gc_was_enabled:
                gc.enable()
        self._end_record(n - 1, "done")
        missed = min(missed, n - sent)  # ticks skipped past the end are not ticks
        return RunRecord(mode, frame, table, estimate, send_times, missed, sent)

    def _check_record(self, stage: str) -> None:
        if self.recorder.failure is not None:
            raise self._fail("record", f"{self.recorder.failure}; landing")

    def _end_record(self, last_k: int | None, status: str) -> None:
        try:
            self.recorder.end_run(last_k, status)
        except OSError as exc:
            if self.recorder.failure is None:  # else that failure is what gets reported
                self.recorder.failure = f"cannot finish the run's files: {exc.strerror or exc}"
        if status == "done":
            self._check_record("end of run")

    async def _start_offboard_direct(self) -> None:
        """Switch PX4 to offboard with MAV_CMD_DO_SET_MODE and check its COMMAND_ACK."""
        import json

        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkMessage

        fields = {
            "target_system": self.target_system,
            "target_component": 1,
            "command": MAV_CMD_DO_SET_MODE,
            "confirmation": 0,
            "param1": float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED),
            "param2": float(PX4_CUSTOM_MAIN_MODE_OFFBOARD),
            "param3": 0.0,
            "param4": 0.0,
            "param5": 0.0,
            "param6": 0.0,
            "param7": 0.0,
        }
        command = MavlinkMessage(
            "COMMAND_LONG", 0, 0, self.target_system, 1, json.dumps(fields, separators=(",", ":"))
        )
        ack = await self._call("offboard start", self.direct.send_command(command))
        try:
            result = int(json.loads(ack.fields_json).get("result", -1))
        except (ValueError, TypeError, AttributeError) as exc:
            raise self._fail("offboard start", f"unreadable COMMAND_ACK: {ack!r}") from exc
        if result != 0:  # MAV_RESULT_ACCEPTED
            raise self._fail("offboard start", f"DO_SET_MODE offboard: MAV_RESULT {result}")

    def _sender(self, mode: str):
        from mavsdk.asyncio.plugins.offboard import AccelerationNed, PositionNedYaw, VelocityNedYaw

        off = self.offboard
        if mode in DIRECT_MODES:
            import json

            from mavsdk.asyncio.plugins.mavlink_direct import MavlinkMessage

            direct, target, t_boot = self.direct, self.target_system, time.monotonic()

            def send_raw(row):
                ms = int((time.monotonic() - t_boot) * 1000.0)
                fields = position_target_fields(row, mode, target, 1, ms)
                text = json.dumps(fields, separators=(",", ":"))
                message = MavlinkMessage("SET_POSITION_TARGET_LOCAL_NED", 0, 0, target, 1, text)
                return direct.send_message(message)

            return send_raw

        def send(row):
            n, e, d, yaw, vn, ve, vd, an, ae, ad, _ = (float(v) for v in row)
            pos = PositionNedYaw(n, e, d, math.degrees(yaw))
            if mode == "p":
                return off.set_position_ned(pos)
            vel = VelocityNedYaw(vn, ve, vd, math.degrees(yaw))
            if mode == "pv":
                return off.set_position_velocity_ned(pos, vel)
            return off.set_position_velocity_acceleration_ned(pos, vel, AccelerationNed(an, ae, ad))

        return send

    async def land(self) -> None:
        cfg, s = self.config, self.state
        if self.offboard_active:
            await self._call("offboard stop", self.offboard.stop())
            self.offboard_active = False
        log.info("landing")
        await self._call("land", self.action.land())
        await self._until(
            "land",
            lambda: not s.armed,
            cfg.land_timeout,
            lambda: f"still armed, altitude {-s.down:.2f} m (NED down {s.down:.2f})",
            watchdog=True,
        )
        self.in_air = False

    async def emergency_land(self) -> None:
        """Best effort after a failure in the air: leave offboard, land, wait for the disarm."""
        self.abort.clear()
        try:
            if self.offboard_active:
                try:
                    await asyncio.wait_for(self.offboard.stop(), 5.0)
                except Exception as exc:  # noqa: BLE001
                    log.warning("offboard stop failed: %s", _result_name(exc))
                self.offboard_active = False
            await asyncio.wait_for(self.action.land(), 5.0)
            log.warning("landing after the failure")
            await self._until("land", lambda: not self.state.armed, self.config.land_timeout)
        except Exception as exc:  # noqa: BLE001
            log.error("could not land the vehicle: %s", exc)

    async def close(self) -> None:
        for task in self.tasks:
            task.cancel()
        for task in self.tasks:
            try:
                await task
            except BaseException:  # noqa: BLE001 - the streams end with the connection
                pass
        if self.mav is not None:
            direct = getattr(self, "direct", None)
            if direct is not None:
                direct.destroy()
                self.direct = None
            self.mav.destroy()
            self.mav = None


def _missions(mission, config: FlightConfig) -> dict[str, Mission]:
    """``{reference: Mission}`` for every reference of ``config`` (a single Mission serves a
    flight of one reference)."""
    if isinstance(mission, Mission):
        if len(config.references) != 1:
            raise ValueError(
                f"{len(config.references)} references need one mission each "
                f"(a dict reference -> Mission), got one Mission"
            )
        return {config.references[0]: mission}
    missing = [r for r in config.references if r not in mission]
    if missing:
        raise ValueError(f"no mission for the reference(s) {', '.join(missing)}")
    return dict(mission)


async def fly(
    mission: Mission | dict[str, Mission],
    config: FlightConfig,
    sink: Sink | None = None,
    abort: asyncio.Event | None = None,
    recorder: Recorder | None = None,
) -> FlightResult:
    """Fly ``mission`` (with several references: ``{reference: Mission}``); see the module
    docstring. Refuses an unsafe mission before connecting.

    ``recorder.begin`` is called before connecting (an OSError from it propagates: nothing
    was armed); the caller ends the record (``recorder.finish``) with the final status.
    """
    missions = _missions(mission, config)
    peaks = None
    for m in missions.values():  # every reference flown must pass
        p = check_mission(m, config.limits, config.takeoff_altitude)
        peaks = peaks or p
    mission = missions[config.references[0]]
    flight = Flight(missions, config, sink, abort, recorder)
    flight.recorder.begin(flight_metadata(mission, config, peaks))
    runs: list[RunRecord] = []
    try:
        await flight.connect()
        await flight.wait_ready()
        ground = await flight.takeoff()
        for i, (_, mode, reference) in enumerate(flight.plan):
            runs.append(await flight.stream(mode, ground, first=i == 0, reference=reference))
        await flight.land()
        return FlightResult(mission, config, peaks, runs, ground, list(flight.state.status_texts))
    except LinkLost as exc:
        flight.offboard_active = False  # nothing more can be sent; the vehicle's failsafe acts
        exc.runs, exc.messages = runs, list(flight.state.status_texts)
        raise
    except BaseException as exc:
        if flight.in_air and flight.system is not None:
            log.error("%s", exc)
            await flight.emergency_land()
        if isinstance(exc, FlightError):
            exc.runs = runs  # what was flown
            exc.messages = list(flight.state.status_texts)
        raise
    finally:
        await flight.close()
