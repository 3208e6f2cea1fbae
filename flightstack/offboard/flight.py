"""The MAVSDK (4.x, native) offboard flight: fly a mission on a PX4 vehicle.

Flow (each step a phase of :mod:`flightstack.offboard.phases`): check the mission against the
safety limits (before anything is armed), open the record (``flight.json``, status running),
connect, wait for the vehicle, a valid local position and a settled estimator (its
ESTIMATOR_STATUS: see :func:`flightstack.offboard.telemetry.estimator_settled`), arm, take off
to ``takeoff_altitude``, then per run (one per setpoint mode and reference, back to back, each
anchored where the previous one ended): anchor the mission frame where offboard starts, stream
the first setpoint for ``prestream`` seconds and start offboard, stream setpoints at ``rate``
Hz sampled from the trajectory, hold the end point for ``hold`` seconds; then leave offboard,
land and wait for the disarm. How each setpoint goes out: :mod:`flightstack.offboard.senders`.
Where consecutive runs use different transports, the first is stopped (PX4 holds position) and
the next is prestreamed and started anew.

Failures raise :class:`~flightstack.offboard.errors.FlightError` (``stage`` says where;
MAVSDK's result enum name and the vehicle's latest status texts are in the message). The link
watchdog raises :class:`~flightstack.offboard.errors.LinkLost` when no local position arrived
for ``link_timeout`` seconds or MAVSDK reports the system disconnected: the stream stops at
once (the vehicle's own offboard-loss failsafe takes over). Setting ``abort`` (Ctrl-C) stops
offboard and lands. Every tick goes to the recorder (:mod:`flightstack.record`) as it is
flown; a recorder that cannot write (disk full) stops the flight like any failure: offboard is
left and the vehicle lands.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import math
from dataclasses import asdict

from flightstack.mission.frames import as_flown
from flightstack.mission.missions import Mission
from flightstack.mission.safety import MissionPeaks, MissionRejected, check_fence, check_mission
from flightstack.mission.setpoints import CLOSED_LOOP_MODES
from flightstack.offboard import phases
from flightstack.offboard.config import FlightConfig, run_plan
from flightstack.offboard.errors import FlightError, LinkLost, RefusedInAir, YieldedToPX4
from flightstack.offboard.outputs import FlightResult, Recorder, RunRecord, Sink
from flightstack.offboard.pilot import Pilot

log = logging.getLogger("flightstack")


def missions_by_reference(mission, config: FlightConfig) -> dict[str, Mission]:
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


def flight_metadata(mission: Mission, config: FlightConfig, peaks: MissionPeaks) -> dict:
    """What ``flight.json`` says about the flight before it starts."""
    return {
        "mission": mission.name,
        "config": {k: v for k, v in asdict(config).items() if k != "limits"},
        "limits": asdict(config.limits),
        "peaks": asdict(peaks),
        "planned_runs": [label for label, _, _ in run_plan(config)],
    }


async def fly_run(p: Pilot, mode: str, ground: float, first: bool, reference: str | None,
                  previous=None):  # fmt: skip
    """One run: (settle and anchor the flight's frame), prepare, transit, engage, stream,
    hold; its :class:`RunRecord` (and the :class:`~flightstack.offboard.phases.Run`)."""
    cfg = p.config
    run = await phases.anchor(p, mode, ground, reference)
    engaged = await phases.transit(p, run, previous)
    if run.law is not None and not (first and not engaged):
        # closed loop: tick 0 needs an estimate of this instant; waited for while the hold
        # still streams, so the hold's last setpoint is followed by the run's first tick
        await phases.fresh_estimate(p)
    await phases.engage(p, run, first and not engaged)
    log.info(
        "flying %s (%s) for %.1f s + %.1f s hold at %g Hz",
        p.mission.name,
        mode,
        run.table.duration,
        cfg.hold,
        run.table.rate,
    )
    if run.law is not None and first and not engaged:  # (offboard was just started)
        await phases.fresh_estimate(p)
    run.start_clock(p)
    if run.law is not None:  # which clock the ticks are on, PX4's thrust: known now
        phases.start_from_px4(p, run)
        p.recorder.annotate_run(rates={**phases.rates_note(p, run), "fallback": None})
    p.run_label, p.run_t0 = run.label, run.t0
    p.recorder.annotate_run(t0_monotonic=run.t0)  # the clock of the ticks' send times
    try:
        await phases.stream(p, run)
        await phases.hold(p, run)
    except FlightError as exc:
        exc.partial = run.record()
        p.end_record(None, "failed")
        raise
    except BaseException:
        p.end_record(None, "failed")
        raise
    # the end point held (and watched) while the run's files are closed and the next is made
    p.hold_stream = phases.HoldStream(p, run.send if run.law is None or run.fallback is None
                                      else run.send_hold,
                                      run.hold_row if run.fallback is not None
                                      else run.table.ned[-1], run.table.rate,
                                      f"after {run.label}", run.mode)  # fmt: skip
    n = len(run.table)
    p.run_label, p.run_t0 = None, math.nan
    await asyncio.to_thread(p.end_record, n - 1, "done")
    run.missed = min(run.missed, n - run.sent)  # ticks skipped past the end are not ticks
    return run.record(), run


def _stream_note(p: Pilot) -> dict:
    """What flight.json says about the setpoint stream: the longest gap between two setpoints
    this flight sent while PX4 was in offboard (runs, transits and the holds between runs)
    against PX4's COM_OF_LOSS_T; holds after a run on MAVSDK's offboard plugin are the plugin's
    own 20 Hz re-sending (counted, not measured)."""
    loss = p.vehicle.get("COM_OF_LOSS_T")
    return {"longest_gap_s": p.longest_gap, "longest_gap_at": p.longest_gap_where,
            "held_by_mavsdk_plugin": p.plugin_holds,
            "com_of_loss_t": loss, "com_obl_rc_act": p.vehicle.get("COM_OBL_RC_ACT"),
            "within_com_of_loss_t": None if loss is None else p.longest_gap < loss}  # fmt: skip


async def fly(
    mission: Mission | dict[str, Mission],
    config: FlightConfig,
    sink: Sink | None = None,
    abort: asyncio.Event | None = None,
    recorder: Recorder | None = None,
    follower=None,
) -> FlightResult:
    """Fly ``mission`` (with several references: ``{reference: Mission}``); see the module
    docstring. Refuses an unsafe mission (its limits with the margin, the fence over every
    run) before connecting.

    ``recorder.begin`` is called before connecting (an OSError from it propagates: nothing
    was armed); the caller ends the record (``recorder.finish``) with the final status.
    ``follower`` (:class:`flightstack.offboard.follow.Follower`): targets that replan the
    reference in flight (``--follow``).
    """
    missions = {r: as_flown(m) for r, m in missions_by_reference(mission, config).items()}
    limits = config.limits.with_margin(config.limit_margin)
    peaks = None
    all_peaks = []
    for m in missions.values():  # every reference flown must pass
        pk = check_mission(m, limits, config.takeoff_altitude)
        peaks = peaks or pk
        all_peaks.append(pk)
    if config.fence is not None:
        bad = check_fence(missions.values(), config.fence, config.takeoff_altitude)
        if bad:
            raise MissionRejected(bad)
    mission = missions[config.references[0]]
    meta = flight_metadata(mission, config, peaks)
    p = Pilot(missions, config, sink, abort, recorder, follower)
    p.recorder.begin(meta)
    runs: list[RunRecord] = []
    gc_was_enabled = gc.isenabled()
    try:
        await phases.connect(p)
        await phases.wait_for_vehicle(p)
        await phases.read_vehicle(p, all_peaks)
        if any(mode in CLOSED_LOOP_MODES for _, mode, _ in p.plan):
            await phases.read_hover_thrust(p)
        phases.check_geodetic(p)
        await phases.upload_fence(p)
        ground = await phases.arm(p)
        await phases.take_off(p, ground)
        # the cyclic garbage collector's full passes stall the loop for up to ~0.1 s
        # (measured against the fake autopilot: 99 of 1011 ticks skipped with it, 18
        # without; a collection under load took up to 1.6 s); the flight creates no reference
        # cycles, so from here to the landing it runs with the collector paused, after one
        # collection before offboard starts
        gc.collect()
        gc.disable()
        previous = None
        for i, (_, mode, reference) in enumerate(p.plan):
            record, previous = await fly_run(p, mode, ground, i == 0, reference, previous)
            runs.append(record)
        p.recorder.annotate(stream=_stream_note(p))
        await phases.land(p)
        await phases.restore_fence(p)
        return FlightResult(mission, config, peaks, runs, ground, list(p.state.status_texts))
    except LinkLost as exc:
        phases.silence(p)  # nothing more can be sent; the vehicle's failsafe acts
        exc.runs, exc.messages = runs, list(p.state.status_texts)
        raise
    except YieldedToPX4 as exc:
        phases.silence(p)  # PX4 decides from here: nothing more is sent or commanded
        log.error("%s", exc)
        exc.runs, exc.messages = runs, list(p.state.status_texts)
        raise
    except BaseException as exc:
        if isinstance(exc, MissionRejected) and p.in_air:  # checks of the vehicle in the air
            exc = RefusedInAir("anchor", str(exc).replace("before arming", "in the air"))
        if p.in_air and p.system is not None:
            log.error("%s", exc)
            await phases.abort(p)
            if not p.in_air:
                await phases.restore_fence(p)
        if isinstance(exc, FlightError):
            exc.runs = runs  # what was flown
            exc.messages = list(p.state.status_texts)
            raise exc from None
        raise
    finally:
        if gc_was_enabled:
            gc.enable()
        if p.longest_gap > 0:
            p.recorder.annotate(stream=_stream_note(p))
        await p.close()
