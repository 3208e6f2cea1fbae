"""``flightstack offboard``: fly a mission offboard (:func:`flightstack.offboard.flight.fly`),
record it (:mod:`flightstack.record`), publish it on zenoh (:mod:`flightstack.publish`) and
report it (:mod:`flightstack.report.flight`)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import pathlib
import signal
import sys

from cosim.spec.bus import BusConfig, add_config_argument
from flightstack.commands.common import listed, unique
from flightstack.exitcodes import (
    EXIT_FENCE,
    EXIT_FLIGHT,
    EXIT_INTERRUPTED,
    EXIT_LINK,
    EXIT_OK,
    EXIT_PX4,
    EXIT_REFUSED,
    EXIT_REFUSED_IN_AIR,
    STATUS_OF_EXIT,
)

log = logging.getLogger("flightstack")


def register(sub) -> None:
    add_offboard_arguments(sub.add_parser("offboard", help="fly a mission offboard"))


def _modes(text: str) -> tuple[str, ...]:
    from flightstack.mission.setpoints import SETPOINT_MODES

    return listed(text, sorted(SETPOINT_MODES), "setpoint modes")


def _references(text: str) -> tuple[str, ...]:
    from cosim.trajectory.missions import REFERENCES

    return listed(text, REFERENCES, "references")


def _runs(text: str) -> tuple[tuple[str, str], ...]:
    """``MODE:REFERENCE,...`` (a run without ``:REFERENCE`` flies ``smooth``)."""
    from cosim.trajectory.missions import REFERENCES
    from flightstack.mission.setpoints import SETPOINT_MODES

    runs = []
    for item in (i.strip() for i in text.split(",")):
        if not item:
            continue
        mode, _, ref = item.partition(":")
        mode, ref = mode.strip(), (ref.strip() or "smooth")
        if mode not in SETPOINT_MODES or ref not in REFERENCES:
            raise argparse.ArgumentTypeError(
                f"runs are a comma-separated list of MODE:REFERENCE, MODE one of "
                f"{sorted(SETPOINT_MODES)}, REFERENCE one of {list(REFERENCES)}; got {item!r}"
            )
        runs.append((mode, ref))
    if not runs:
        raise argparse.ArgumentTypeError(f"no runs in {text!r}")
    return tuple(runs)


def add_offboard_arguments(p: argparse.ArgumentParser) -> None:
    from flightstack.mission.tracking import STALE_AFTER
    from flightstack.offboard.config import DEFAULT_CONNECTION

    p.add_argument(
        "--mission",
        default="cube",
        help="a named mission (cube) or a waypoint file (.csv or .toml); default cube",
    )
    p.add_argument(
        "--scale",
        default="1",
        help="scale of a named mission (the cube's 64 m edge times SCALE), or 'fit' "
        "for the largest scale the safety limits accept; default 1",
    )
    p.add_argument("--rate", type=float, default=50.0, help="setpoint rate, Hz (20..250; 50)")
    p.add_argument(
        "--connection",
        default=DEFAULT_CONNECTION,
        help=f"MAVSDK connection URL (default {DEFAULT_CONNECTION})",
    )
    p.add_argument("--out", default="out/flight", help="output folder (default out/flight)")
    p.add_argument(
        "--setpoints",
        type=_modes,
        default=("pvay",),
        help="setpoint modes flown back to back: pvay (position+velocity+acceleration+yaw"
        " rate, raw MAVLink), pva (position+velocity+acceleration), pv, p (position only),"
        " rates (body rates + thrust from the geometric controller with the flatness"
        " feed-forward, raw MAVLink); e.g. pva,pvay; default pvay",
    )
    p.add_argument(
        "--reference",
        type=_references,
        default=("smooth",),
        help="profile of a named mission's legs: smooth (the paper's family) or a baseline of "
        "the same duration (min_jerk, min_snap, min_crackle); several, e.g. "
        "smooth,min_snap,min_jerk, fly each with every setpoint mode; default smooth",
    )
    p.add_argument(
        "--runs",
        type=_runs,
        default=None,
        help="explicit runs flown in this order instead of --setpoints x --reference, e.g. "
        "pvay:smooth,pva:smooth,p:smooth,pvay:min_snap,pvay:min_jerk",
    )
    p.add_argument(
        "--rates-rate",
        type=float,
        default=125.0,
        help="loop rate of the rates mode, Hz (20..250; 125: a divisor of PX4's 250 Hz loop, "
        "a rate that is not one beats with it and is refused when --px4-loop-rate is known)",
    )
    p.add_argument(
        "--rates-ramp",
        type=float,
        default=0.5,
        help="s over which a rates run's feedback is ramped in at its start, from the "
        "reference's own rates and PX4's own thrust (0..10; 0.5)",
    )
    p.add_argument(
        "--px4-loop-rate",
        type=float,
        default=None,
        help="Hz of PX4's loop the ticks are put on (hil sets 250, sitl SIH's 250; default "
        "unknown: a --rates-rate that does not divide 250 Hz is then only warned about)",
    )
    p.add_argument(
        "--clock",
        choices=("px4", "local"),
        default="px4",
        help="the ticks' clock: px4 (PX4's boot clock from its stamps, once known; default) "
        "or local (this machine's)",
    )
    p.add_argument(
        "--foxglove",
        action="store_true",
        help="serve the flight live to Foxglove (its WebSocket protocol; the [mcap] extra): "
        "reference, estimate, truth and errors as `cosim watch --foxglove` serves a run",
    )
    p.add_argument(
        "--port",
        type=int,
        default=8765,
        help="--foxglove's port on 127.0.0.1 (default 8765; 0: any free one)",
    )
    p.add_argument(
        "--hover-thrust",
        type=float,
        default=None,
        help="normalised hover thrust the rates mode's thrust is scaled with (default: PX4's "
        "MPC_THR_HOVER, read before the first rates run)",
    )
    p.add_argument(
        "--late-after",
        type=float,
        default=0.05,
        help="s: a rates tick later than this falls back to a position hold (0.05)",
    )
    p.add_argument("--takeoff-altitude", type=float, default=2.5, help="m above ground (2.5)")
    p.add_argument(
        "--hold",
        type=float,
        default=5.0,
        help="s holding the end point after each run (settling is measured; 5)",
    )
    p.add_argument(
        "--heading",
        type=float,
        default=None,
        help="NED heading (deg) of the mission's +x axis; default: the vehicle's yaw "
        "at the start (90 = ENU: x east, y north)",
    )
    p.add_argument(
        "--prestream",
        type=float,
        default=1.5,
        help="s of setpoints streamed before switching to offboard (PX4 wants > 1; 1.5)",
    )
    p.add_argument("--settle-tolerance", type=float, default=0.15, help="m (0.15)")
    p.add_argument("--vehicle", default="px4", help="zenoh key: flightstack/<vehicle>/... (px4)")
    p.add_argument("--no-zenoh", action="store_true", help="do not publish on zenoh")
    add_config_argument(p)
    p.add_argument(
        "--geofence",
        type=float,
        default=50.0,
        help="radius (m) of the fence around home (where the vehicle arms), up to "
        "--max-altitude: every run must stay --fence-margin inside it, it is uploaded to PX4 "
        "(GF_MAX_HOR_DIST, GF_MAX_VER_DIST) and checked at every tick in flight (50)",
    )
    p.add_argument(
        "--fence-margin",
        type=float,
        default=1.0,
        help="m the planned runs must stay inside the fence (room for the tracking error; 1)",
    )
    p.add_argument(
        "--fence-action",
        default="land",
        choices=("none", "warning", "hold", "return", "land"),
        help="what PX4 does when its copy of the fence is breached (GF_ACTION; land)",
    )
    p.add_argument(
        "--no-fence",
        action="store_true",
        help="no fence: nothing uploaded to PX4, nothing checked around home",
    )
    p.add_argument(
        "--limit-margin",
        type=float,
        default=0.9,
        help="fraction of PX4's speed and tilt limits (MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN, "
        "MPC_TILTMAX_AIR, read from PX4; before connecting: the --max-* values) a mission may "
        "use, --scale fit included (0.9)",
    )
    p.add_argument(
        "--anchor-speed",
        type=float,
        default=0.1,
        help="m/s: the mission frame is anchored once the vehicle's mean speed over "
        "--anchor-window is at most this and it moved at most speed x window (0.1)",
    )
    p.add_argument("--anchor-window", type=float, default=1.0, help="s (1)")
    p.add_argument(
        "--anchor-timeout",
        type=float,
        default=20.0,
        help="s to wait for the vehicle to settle after the takeoff; then the flight is "
        "refused in the air and lands (20)",
    )
    p.add_argument("--min-altitude", type=float, default=1.0, help="m above ground (1)")
    p.add_argument("--max-altitude", type=float, default=50.0, help="m above ground (50)")
    p.add_argument("--max-speed", type=float, default=12.0, help="horizontal m/s (12)")
    p.add_argument("--max-climb", type=float, default=3.0, help="m/s (3)")
    p.add_argument("--max-descent", type=float, default=1.5, help="m/s (1.5)")
    p.add_argument("--max-tilt", type=float, default=45.0, help="deg (45)")
    p.add_argument("--connect-timeout", type=float, default=30.0, help="s (30)")
    p.add_argument(
        "--ready-timeout",
        type=float,
        default=180.0,
        help="s to wait for a valid local position and the arming checks (180)",
    )
    p.add_argument(
        "--link-timeout",
        type=float,
        default=1.5,
        help="s without a position estimate that count as link loss (1.5)",
    )
    p.add_argument(
        "--stale-after",
        type=float,
        default=STALE_AFTER,
        help=f"s: a tick whose estimate (or truth) is older is not counted as tracking "
        f"({STALE_AFTER:g})",
    )
    p.add_argument(
        "--estimator-window",
        type=float,
        default=5.0,
        help="before arming, wait until the estimator's reported position accuracy has stopped "
        "improving (by more than 5%%) over this many s; 0 = do not wait (5)",
    )
    p.add_argument(
        "--follow",
        metavar="KEY",
        default=None,
        type=_follow_key,
        help="replan in flight to the targets published on this zenoh key: JSON {x, y, z, "
        "psi[, vx, vy, vz]} in the mission's frame (z up, m, rad, m/s), each from the "
        "commanded reference state (position .. pop), within the safety limits "
        "(docs/flightstack.md)",
    )
    p.add_argument(
        "--follow-period",
        type=_follow_period,
        default=None,
        help="s: the pop period P of the replans of --follow (0.5; a replan lasts >= 8 P)",
    )
    p.add_argument(
        "--check-only",
        action="store_true",
        help="check the mission against the limits and print its peaks; do not fly",
    )
    p.set_defaults(func=cmd_offboard)


def _follow_key(text: str) -> str:
    """--follow KEY, checked while the arguments are parsed (so ``sitl``/``hil -- offboard``
    refuse it before anything starts): :func:`flightstack.offboard.follow.check_follow_key`."""
    from flightstack.offboard.follow import check_follow_key

    try:
        return check_follow_key(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be one zenoh key: not empty, none of * $ ? #, no empty chunk between /, "
            f"got {text!r}") from None  # fmt: skip


def _follow_period(text: str) -> float:
    """--follow-period P (s), checked while the arguments are parsed:
    :func:`flightstack.offboard.follow.check_follow_period`."""
    from flightstack.offboard.follow import check_follow_period

    try:
        return check_follow_period(float(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0 (s), got {text!r}") from None


def _limits(args):
    from flightstack.mission.safety import SafetyLimits

    return SafetyLimits(
        max_horizontal_speed=args.max_speed,
        max_climb_rate=args.max_climb,
        max_descent_rate=args.max_descent,
        max_tilt_deg=args.max_tilt,
        min_altitude=args.min_altitude,
        max_altitude=args.max_altitude,
    )


def _fence(args):
    from flightstack.mission.safety import Fence

    if args.no_fence:
        return None
    return Fence(radius=args.geofence, max_altitude=args.max_altitude, margin=args.fence_margin,
                 action=args.fence_action)  # fmt: skip


def _mission(args, limits, reference: str = "smooth", fence=None):
    """The mission of ``reference``; ``--scale fit``: the largest scale within ``limits``
    (the margin already applied) and the fence."""
    from flightstack.mission.missions import load_mission
    from flightstack.mission.safety import check_fence, largest_scale

    if args.scale == "fit":
        alt = args.takeoff_altitude
        scale = largest_scale(
            lambda s: load_mission(args.mission, s, reference), limits, alt,
            also=None if fence is None else (lambda m: check_fence([m], fence, alt)),
        )  # fmt: skip
        scale = math.floor(scale * 1000) / 1000
        log.info("largest scale within the limits: %g", scale)
    else:
        try:
            scale = float(args.scale)
        except ValueError:
            raise ValueError(f"scale must be a number > 0 or 'fit', got {args.scale!r}") from None
    return load_mission(args.mission, scale, reference)


def _follower(args, sink):
    """--follow's :class:`~flightstack.offboard.follow.Follower`, subscribed on the zenoh
    session of the published flight (else on one of its own, returned to be closed)."""
    from cosim.bus import open_session
    from flightstack.offboard.follow import DEFAULT_PERIOD, Follower

    period = DEFAULT_PERIOD if args.follow_period is None else args.follow_period
    follower = Follower(args.follow, period)
    session = None
    for s in getattr(sink, "sinks", [sink]):
        if getattr(s, "session", None) is not None:
            session = s.session
            break
    own = None
    if session is None:
        bus = BusConfig.from_env(BusConfig().with_config_file(args.zenoh_config,
                                                              "--zenoh-config"))
        session = own = open_session(bus)
    follower.subscribe(session)
    log.info("following the targets on %s (replans at P = %g s)", args.follow, period)
    return follower, own


def _install_mavsdk_logging(verbose: bool) -> None:
    try:
        from mavsdk.logging import LogLevel, log_subscribe
    except ImportError:
        return
    mlog = logging.getLogger("flightstack.mavsdk")
    levels = {
        LogLevel.DEBUG: logging.DEBUG,
        LogLevel.INFO: logging.DEBUG,
        LogLevel.WARN: logging.WARNING,
        LogLevel.ERROR: logging.ERROR,
    }

    def handler(level, message, file, line):
        lvl = levels.get(level, logging.INFO)
        if verbose and lvl < logging.INFO:
            lvl = logging.INFO
        mlog.log(lvl, "MAVSDK: %s", message)
        return True

    log_subscribe(handler)


def cmd_offboard(args) -> int:
    from cosim._extras import need
    from flightstack.mission.frames import as_flown
    from flightstack.mission.safety import MissionRejected, check_fence, check_mission
    from flightstack.offboard.config import FlightConfig
    from flightstack.offboard.errors import (
        Aborted,
        FenceBreached,
        FlightError,
        LinkLost,
        RefusedInAir,
        YieldedToPX4,
    )
    from flightstack.offboard.flight import fly
    from flightstack.record import FolderRecorder

    limits = _limits(args)
    fence = _fence(args)
    modes = [m for m, _ in args.runs] if args.runs else list(args.setpoints)
    if "rates" in modes and args.px4_loop_rate is not None:
        from flightstack.offboard.config import beat_reason

        why = beat_reason(args.rates_rate, args.px4_loop_rate)
        if why is not None:
            raise ValueError(f"--rates-rate {why}")
    config = FlightConfig(
        connection=args.connection,
        rate=args.rate,
        modes=unique(m for m, _ in args.runs) if args.runs else args.setpoints,
        takeoff_altitude=args.takeoff_altitude,
        heading_deg=args.heading,
        hold=args.hold,
        prestream=args.prestream,
        settle_tolerance=args.settle_tolerance,
        connect_timeout=args.connect_timeout,
        ready_timeout=args.ready_timeout,
        link_timeout=args.link_timeout,
        stale_after=args.stale_after,
        estimator_window=args.estimator_window,
        limits=limits,
        references=unique(r for _, r in args.runs) if args.runs else args.reference,
        runs=args.runs or (),
        rates_rate=args.rates_rate,
        rates_ramp=args.rates_ramp,
        px4_loop_rate=args.px4_loop_rate,
        clock=args.clock,
        hover_thrust=args.hover_thrust,
        late_after=args.late_after,
        fence=fence,
        limit_margin=args.limit_margin,
        anchor_speed=args.anchor_speed,
        anchor_window=args.anchor_window,
        anchor_timeout=args.anchor_timeout,
    )
    if "rates" in config.modes and config.px4_loop_rate is None:
        from flightstack.offboard.config import HIL_LOOP_RATE, beat_reason

        why = beat_reason(config.rates_rate, HIL_LOOP_RATE)
        if why is not None:
            log.warning("--rates-rate %s (PX4's usual loop rate assumed: give --px4-loop-rate "
                        "to have it checked)", why)  # fmt: skip
    # the --max-* limits stand for PX4's until PX4's own are read: the margin applies
    margined = limits.with_margin(config.limit_margin)
    try:
        missions = {r: as_flown(_mission(args, margined, r, fence)) for r in config.references}
        peaks = {r: check_mission(m, margined, config.takeoff_altitude)
                 for r, m in missions.items()}  # fmt: skip
        bad = [] if fence is None else check_fence(missions.values(), fence,
                                                   config.takeoff_altitude)  # fmt: skip
        if bad:
            raise MissionRejected(bad)
    except MissionRejected as exc:
        print(f"flightstack offboard: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    from flightstack.mission.missions import check_lines

    if args.check_only:
        for r, m in missions.items():
            print(f"{m.name}: accepted")
            for name, value in vars(peaks[r]).items():
                print(f"  {name}: {value:.4g}")
            for line in check_lines(m):
                print(f"  {line}")
        return EXIT_OK
    for line in {w for m in missions.values() for w in m.warnings}:
        log.warning("mission: %s", line)
    need("mavsdk", "px4")  # a flight: MAVSDK (the checks above need none)
    _install_mavsdk_logging(getattr(args, "verbose", False))
    sink = None
    if not args.no_zenoh:
        try:
            from flightstack.publish import ZenohSink

            bus = BusConfig.from_env(BusConfig().with_config_file(args.zenoh_config,
                                                                  "--zenoh-config"))
            sink = ZenohSink(args.vehicle, config=bus, stale_after=config.stale_after)
            log.info("publishing on zenoh under %s/", sink.prefix)
        except ValueError:
            raise
        except Exception as exc:  # noqa: BLE001 - the flight does not need the bus
            log.warning("zenoh publishing disabled: %s", exc)
    if args.foxglove:
        from cosim.viewers import need
        from flightstack.publish import FoxgloveSink, Sinks

        need("foxglove", "foxglove-sdk")
        try:
            live = FoxgloveSink(args.port, vehicle=args.vehicle, stale_after=config.stale_after)
        except BaseException:
            if sink is not None:
                sink.close()
            raise
        print(f"foxglove: ws://{live.host}:{live.port} serving the flight", file=sys.stderr,
              flush=True)  # fmt: skip
        sink = live if sink is None else Sinks([sink, live])

    follower = None
    if args.follow is not None:
        try:
            follower, follow_session = _follower(args, sink)
        except BaseException:
            if sink is not None:
                sink.close()
            raise
    out = pathlib.Path(args.out)
    recorder = FolderRecorder(out)

    async def run():
        abort = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, abort.set)
        try:
            return await fly(missions, config, sink, abort, recorder, follower)
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)

    code, status, messages = EXIT_OK, STATUS_OF_EXIT[EXIT_OK], []
    try:
        result = asyncio.run(run())
        messages = result.messages
    except MissionRejected as exc:  # PX4's own limits, read before arming
        print(f"flightstack offboard: {exc}", file=sys.stderr)
        code, status = EXIT_REFUSED, f"{STATUS_OF_EXIT[EXIT_REFUSED]} — {exc.violations}"
    except FlightError as exc:
        print(f"flightstack offboard: {exc}", file=sys.stderr)
        messages = list(getattr(exc, "messages", []))
        code = EXIT_FLIGHT
        for cls, c in ((LinkLost, EXIT_LINK), (Aborted, EXIT_INTERRUPTED),
                       (YieldedToPX4, EXIT_PX4), (RefusedInAir, EXIT_REFUSED_IN_AIR),
                       (FenceBreached, EXIT_FENCE)):  # fmt: skip
            if isinstance(exc, cls):
                code = c
        if isinstance(exc, YieldedToPX4):  # its message starts "interrupted by PX4 (...)"
            status = str(exc).split(": ", 1)[-1]
        else:
            status = f"{STATUS_OF_EXIT[code]} — {exc}"
    except OSError as exc:
        if recorder.begun:  # the record was open: not a failure of its creation
            raise
        print(
            f"flightstack offboard: cannot create the run folder {out}: "
            f"{exc.strerror or exc}; nothing was armed",
            file=sys.stderr,
        )
        return EXIT_FLIGHT
    finally:
        if follower is not None:
            follower.close()
            if follow_session is not None:
                follow_session.close()
        if sink is not None:
            sink.close()
    try:
        recorder.finish(status, messages=messages)
        from flightstack.report.flight import report_folder, summary_lines

        rep = report_folder(out)
    except OSError as exc:
        if recorder.failure is None:  # else the flight's failure line already said it
            print(
                f"flightstack offboard: cannot write the results in {out}: "
                f"{exc.strerror or exc} (the telemetry written so far stays readable: "
                "flightstack report DIR)",
                file=sys.stderr,
            )
        return code if code != EXIT_OK else EXIT_FLIGHT
    if code != EXIT_OK:
        if any(m.ticks_recorded for m in rep.metrics):
            print(f"flightstack offboard: partial record in {out}", file=sys.stderr)
        return code
    for line in summary_lines(rep):
        print(line)
    print(f"results in {out}/summary.md")
    return EXIT_OK
