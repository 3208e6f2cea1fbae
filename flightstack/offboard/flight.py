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
import time
from dataclasses import asdict

from flightstack.mission.missions import Mission
from flightstack.mission.safety import MissionPeaks, check_mission
from flightstack.mission.setpoints import CLOSED_LOOP_MODES
from flightstack.offboard import phases
from flightstack.offboard.config import FlightConfig, run_plan
from flightstack.offboard.errors import FlightError, LinkLost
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


async def fly_run(p: Pilot, mode: str, ground: float, first: bool, reference: str | None):
    """One run: anchor, engage, stream, hold; its :class:`RunRecord`."""
    cfg = p.config
    run = phases.anchor(p, mode, ground, reference)
    await phases.engage(p, run, first)
    log.info(
        "flying %s (%s) for %.1f s + %.1f s hold at %g Hz",
        p.mission.name,
        mode,
        run.table.duration,
        cfg.hold,
        run.table.rate,
    )
    # the cyclic garbage collector's full passes stall the loop for up to ~0.1 s (measured
    # against the fake autopilot: 99 of 1011 ticks skipped with it, 18 without); the loop
    # creates no reference cycles, so it runs with the collector paused. The collection
    # before comes before the stream's clock starts (under load it took up to 1.6 s, which
    # counted as skipped ticks when it came after)
    gc.collect()
    gc_was_enabled = gc.isenabled()
    gc.disable()
    if run.law is not None:  # closed loop: tick 0 needs an estimate of this instant
        await phases.fresh_estimate(p)
    run.t0 = time.monotonic()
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
    finally:
        if gc_was_enabled:
            gc.enable()
    n = len(run.table)
    p.end_record(n - 1, "done")
    run.missed = min(run.missed, n - run.sent)  # ticks skipped past the end are not ticks
    return run.record()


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
    missions = missions_by_reference(mission, config)
    peaks = None
    for m in missions.values():  # every reference flown must pass
        pk = check_mission(m, config.limits, config.takeoff_altitude)
        peaks = peaks or pk
    mission = missions[config.references[0]]
    meta = flight_metadata(mission, config, peaks)
    p = Pilot(missions, config, sink, abort, recorder)
    p.recorder.begin(meta)
    runs: list[RunRecord] = []
    try:
        await phases.connect(p)
        await phases.wait_for_vehicle(p)
        if any(mode in CLOSED_LOOP_MODES for _, mode, _ in p.plan):
            await phases.read_hover_thrust(p)
        ground = await phases.arm(p)
        await phases.take_off(p, ground)
        for i, (_, mode, reference) in enumerate(p.plan):
            runs.append(await fly_run(p, mode, ground, i == 0, reference))
        await phases.land(p)
        return FlightResult(mission, config, peaks, runs, ground, list(p.state.status_texts))
    except LinkLost as exc:
        p.offboard_active = False  # nothing more can be sent; the vehicle's failsafe acts
        exc.runs, exc.messages = runs, list(p.state.status_texts)
        raise
    except BaseException as exc:
        if p.in_air and p.system is not None:
            log.error("%s", exc)
            await phases.abort(p)
        if isinstance(exc, FlightError):
            exc.runs = runs  # what was flown
            exc.messages = list(p.state.status_texts)
        raise
    finally:
        await p.close()
