"""`flightstack` command line: fly planner trajectories offboard on PX4, start PX4 SITL.

    flightstack offboard --mission cube --scale 0.1 --rate 50 --out out/flight
    flightstack offboard --mission waypoints.toml --setpoints pva,p
    flightstack sitl --isolate -- offboard --mission cube --scale 0.1 --out out/sitl
    flightstack report out/flight          # summary and plots again from the folder (also of a
                                           # killed flight: "incomplete (process ended at ...)")

Exit codes: 0 done, 2 invalid arguments, 3 mission refused by the safety checks (nothing was
armed), 4 a flight step failed (MAVSDK error or timeout, or the record could not be written:
the vehicle lands), 5 link lost, 130 interrupted (the vehicle was told to land).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import pathlib
import signal
import sys
import time

from flightstack.exitcodes import (
    EXIT_FLIGHT,
    EXIT_INTERRUPTED,
    EXIT_LINK,
    EXIT_OK,
    EXIT_REFUSED,
    EXIT_USAGE,
)

log = logging.getLogger("flightstack")


class OneLineParser(argparse.ArgumentParser):
    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _listed(text: str, accepted, what: str) -> tuple[str, ...]:
    """The comma-separated items of ``text``, each one of ``accepted`` (in this order in the
    message); ``ArgumentTypeError`` naming them otherwise."""
    items = tuple(t.strip() for t in text.split(",") if t.strip())
    if not items or any(t not in accepted for t in items):
        raise argparse.ArgumentTypeError(
            f"{what} are a comma-separated list of {', '.join(accepted)}; got {text!r}"
        )
    return items


def _modes(text: str) -> tuple[str, ...]:
    from flightstack.setpoints import SETPOINT_MODES

    return _listed(text, sorted(SETPOINT_MODES), "setpoint modes")


def _references(text: str) -> tuple[str, ...]:
    from cosim.trajectory.missions import REFERENCES

    return _listed(text, REFERENCES, "references")


def _runs(text: str) -> tuple[tuple[str, str], ...]:
    """``MODE:REFERENCE,...`` (a run without ``:REFERENCE`` flies ``smooth``)."""
    from cosim.trajectory.missions import REFERENCES
    from flightstack.setpoints import SETPOINT_MODES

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


def _sensor_settings(text: str) -> tuple[str, ...]:
    from flightstack.sensorsettings import SENSOR_SETTINGS

    return _unique(_listed(text, tuple(SENSOR_SETTINGS), "sensor settings"))


def _unique(items) -> tuple:
    return tuple(dict.fromkeys(items))


def add_offboard_arguments(p: argparse.ArgumentParser) -> None:
    from flightstack.adapter import DEFAULT_CONNECTION
    from flightstack.tracking import STALE_AFTER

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
        " rate, raw MAVLink), pva (position+velocity+acceleration), pv, p (position only);"
        " e.g. pva,pvay; default pvay",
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
    p.add_argument(
        "--geofence",
        type=float,
        default=50.0,
        help="half width (m) of the box around the anchor the mission must stay in",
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
        "--check-only",
        action="store_true",
        help="check the mission against the limits and print its peaks; do not fly",
    )
    p.set_defaults(func=cmd_offboard)


def build_parser() -> argparse.ArgumentParser:
    """The ``flightstack`` argument parser."""
    parser = OneLineParser(prog="flightstack", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log MAVSDK's messages too")
    sub = parser.add_subparsers(dest="command", parser_class=OneLineParser)
    add_offboard_arguments(sub.add_parser("offboard", help="fly a mission offboard"))
    s = sub.add_parser("sitl", help="start PX4 SITL (SIH quadrotor), optionally fly, then stop it")
    s.add_argument("--px4", default=None, help="px4 binary or build folder (default $PX4_SITL_BIN)")
    s.add_argument(
        "--isolate",
        action="store_true",
        help="run PX4 (and the flight) in a new network namespace with only loopback",
    )
    s.add_argument("--workdir", default=None, help="PX4 working folder (default: a fresh one)")
    s.add_argument(
        "--out",
        default=None,
        help="folder whose px4/ keeps PX4's console output (px4.log) and flight logs (.ulg); "
        "default: the flight's --out, or out/sitl without a flight",
    )
    s.add_argument(
        "--ready-timeout",
        type=float,
        default=120.0,
        help="s to wait for PX4's 'Ready for takeoff' (120)",
    )
    s.add_argument(
        "--warmup",
        type=float,
        default=0.0,
        help="extra s to wait after ready before flying (0: the flight itself waits for the "
        "estimator to settle, ~33 s after PX4's start for SIH; longer gains nothing)",
    )
    s.add_argument("--in-namespace", action="store_true", help=argparse.SUPPRESS)
    s.add_argument(
        "then",
        nargs=argparse.REMAINDER,
        help="optional: -- offboard ARGS to fly once PX4 is ready, then stop PX4",
    )
    s.set_defaults(func=cmd_sitl)
    h = sub.add_parser(
        "hil",
        help="PX4 SITL flies the co-simulated x500 through the lockstep bridge (cosim px4_cube), "
        "optionally with an offboard flight on top",
    )
    h.add_argument("--px4", default=None, help="px4 binary or build folder (default $PX4_SITL_BIN)")
    h.add_argument(
        "--isolate",
        action="store_true",
        help="run PX4, the co-simulation and the flight in new network and mount namespaces "
        "(only loopback, a private /tmp)",
    )
    h.add_argument("--out", default="out/hil", help="the run folder (default out/hil)")
    h.add_argument(
        "--sensors",
        type=_sensor_settings,
        default=("default",),
        help="sensor noise: default (the documented noise and bias of fmus/sensors/sensors.c), "
        "perfect (no noise, only the dither PX4 needs) or px4_1_15 (the sensor models of PX4 "
        "1.15's own simulation; flightstack/sensorsettings.py); several, e.g. "
        "default,perfect, fly the same flight once with "
        "each (<out>/<setting>/, one summary of all in <out>/summary.md)",
    )
    h.add_argument("--seed", type=int, default=1, help="seed of the sensor noise (1)")
    h.add_argument(
        "--sensor",
        action="append",
        default=[],
        metavar="PARAMETER=VALUE",
        help="a parameter of the sensors component (fmus/sensors/sensors.c), e.g. "
        "accel_random_walk=0 (repeatable)",
    )
    h.add_argument(
        "--realtime-factor",
        type=float,
        default=1.0,
        help="simulated s per wall s (1: paced, needed under an offboard flight, which streams "
        "in wall time; 0: as fast as PX4 answers)",
    )
    h.add_argument(
        "--sim-time",
        type=float,
        default=None,
        help="co-simulated s to run (default: long enough for the flight; 60 without one)",
    )
    h.add_argument("--scenario", default="px4_cube", help="the co-simulation scenario (px4_cube)")
    h.add_argument(
        "--distributed",
        metavar="RUN_ID",
        default=None,
        help="the co-simulation's components run in nodes started elsewhere (cosim node "
        "--scenario px4_cube --run-id RUN_ID with the same --set this command prints, e.g. "
        "compose's hil profile); this command runs the master over zenoh",
    )
    h.add_argument("--fmu-dir", default="build/fmus", help="FMU build folder (build/fmus)")
    h.add_argument(
        "--ready-timeout",
        type=float,
        default=120.0,
        help="s to wait for the co-simulation to step and for PX4's 'Ready for takeoff' (120)",
    )
    h.add_argument("--nice", type=int, default=5, help="niceness of PX4 (5)")
    h.add_argument(
        "--px4-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a PX4 parameter set before PX4 boots (PX4's rcS sources it after the airframe; "
        "the estimator reads some only at start), e.g. EKF2_HGT_REF=0 (repeatable)",
    )
    h.add_argument("--in-namespace", action="store_true", help=argparse.SUPPRESS)
    h.add_argument(
        "then",
        nargs=argparse.REMAINDER,
        help="optional: -- offboard ARGS to fly (its --out is <out>/flight)",
    )
    h.set_defaults(func=cmd_hil)
    r = sub.add_parser(
        "report",
        help="summary.md, summary.json and plots again from a run folder (also of a killed flight)",
    )
    r.add_argument("dir", help="the run folder (the flight's --out)")
    r.add_argument("--no-plots", action="store_true", help="write the summary only")
    r.set_defaults(func=cmd_report)
    return parser


def _limits(args):
    from flightstack.safety import SafetyLimits

    return SafetyLimits(
        max_horizontal_speed=args.max_speed,
        max_climb_rate=args.max_climb,
        max_descent_rate=args.max_descent,
        max_tilt_deg=args.max_tilt,
        min_altitude=args.min_altitude,
        max_altitude=args.max_altitude,
        geofence_half_width=args.geofence,
    )


def _mission(args, limits, reference: str = "smooth"):
    from flightstack.mission import load_mission
    from flightstack.safety import largest_scale

    if args.scale == "fit":
        scale = largest_scale(
            lambda s: load_mission(args.mission, s, reference), limits, args.takeoff_altitude
        )
        scale = math.floor(scale * 1000) / 1000
        log.info("largest scale within the limits: %g", scale)
    else:
        try:
            scale = float(args.scale)
        except ValueError:
            raise ValueError(f"scale must be a number > 0 or 'fit', got {args.scale!r}") from None
    return load_mission(args.mission, scale, reference)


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
    from flightstack.adapter import Aborted, FlightConfig, FlightError, LinkLost, fly
    from flightstack.record import FolderRecorder
    from flightstack.safety import MissionRejected, check_mission

    limits = _limits(args)
    config = FlightConfig(
        connection=args.connection,
        rate=args.rate,
        modes=_unique(m for m, _ in args.runs) if args.runs else args.setpoints,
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
        references=_unique(r for _, r in args.runs) if args.runs else args.reference,
        runs=args.runs or (),
    )
    try:
        missions = {r: _mission(args, limits, r) for r in config.references}
        peaks = {r: check_mission(m, limits, config.takeoff_altitude) for r, m in missions.items()}
    except MissionRejected as exc:
        print(f"flightstack offboard: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    if args.check_only:
        for r, m in missions.items():
            print(f"{m.name}: accepted")
            for name, value in vars(peaks[r]).items():
                print(f"  {name}: {value:.4g}")
        return EXIT_OK
    _install_mavsdk_logging(getattr(args, "verbose", False))
    sink = None
    if not args.no_zenoh:
        try:
            from flightstack.publish import ZenohSink

            sink = ZenohSink(args.vehicle, stale_after=config.stale_after)
            log.info("publishing on zenoh under %s/", sink.prefix)
        except ValueError:
            raise
        except Exception as exc:  # noqa: BLE001 - the flight does not need the bus
            log.warning("zenoh publishing disabled: %s", exc)

    out = pathlib.Path(args.out)
    recorder = FolderRecorder(out)

    async def run():
        abort = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, abort.set)
        try:
            return await fly(missions, config, sink, abort, recorder)
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)

    code, status, messages = EXIT_OK, "completed", []
    try:
        result = asyncio.run(run())
        messages = result.messages
    except MissionRejected as exc:  # re-checked at the real anchor altitude
        print(f"flightstack offboard: {exc}", file=sys.stderr)
        code, status = EXIT_REFUSED, f"refused — {exc}"
    except FlightError as exc:
        print(f"flightstack offboard: {exc}", file=sys.stderr)
        messages = list(getattr(exc, "messages", []))
        if isinstance(exc, LinkLost):
            code, status = EXIT_LINK, f"failed — {exc}"
        elif isinstance(exc, Aborted):
            code, status = EXIT_INTERRUPTED, f"interrupted — {exc}"
        else:
            code, status = EXIT_FLIGHT, f"failed — {exc}"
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
        if sink is not None:
            sink.close()
    try:
        recorder.finish(status, messages=messages)
        from flightstack.report import report_folder, summary_lines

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


def cmd_report(args) -> int:
    from flightstack.report import report_folder, summary_lines

    try:
        rep = report_folder(args.dir, plots=not args.no_plots)
    except OSError as exc:
        print(f"flightstack report: cannot write into {args.dir}: {exc}", file=sys.stderr)
        return EXIT_FLIGHT
    print(f"{args.dir}: {rep.status}")
    if rep.torn:
        print(f"{rep.torn} torn last line(s) ignored")
    for line in summary_lines(rep):
        print(line)
    print(f"summary in {args.dir}/summary.md")
    return EXIT_OK


def cmd_sitl(args) -> int:
    from flightstack.sitl import find_px4

    binary = find_px4(args.px4)
    then = list(args.then)
    if then and then[0] == "--":
        then = then[1:]
    if then and then[0] != "offboard":
        raise ValueError(f"after -- only 'offboard ARGS' can follow, got {then[0]!r}")
    flight = build_parser().parse_args(then) if then else None
    # PX4's logs go into the flight's run folder
    out = args.out or (flight.out if flight is not None else "out/sitl")
    keep = [out, binary.parent.parent]
    if args.workdir:
        keep.append(args.workdir)
    if flight is not None and pathlib.Path(flight.mission).is_file():
        keep.append(flight.mission)
    code = _in_namespace(args, "sitl", keep, lambda: _run_sitl(args, binary, then, out))
    return _run_sitl(args, binary, then, out) if code is None else code


def _in_namespace(args, command: str, keep: list, body) -> int | None:
    """Re-run this command in new network and mount namespaces (``--isolate``); in there,
    bring up loopback and a private /tmp keeping ``keep``, then ``body()``. None: not isolated
    (the caller runs ``body`` itself)."""
    from flightstack.sitl import bring_up_loopback, isolated_command, private_tmp

    if args.isolate and not args.in_namespace:
        import subprocess

        argv = [a for a in args.argv if a != "--isolate"]
        argv.insert(argv.index(command) + 1, "--in-namespace")
        child = subprocess.Popen(isolated_command(argv))
        # SIGTERM (e.g. from a timeout) goes on to the namespace, which stops PX4 cleanly
        previous = signal.signal(signal.SIGTERM, lambda *_: child.send_signal(signal.SIGTERM))
        try:
            while True:
                try:
                    return child.wait()
                except KeyboardInterrupt:  # Ctrl-C reaches the child through the terminal
                    continue
        finally:
            signal.signal(signal.SIGTERM, previous)
    if args.in_namespace:
        bring_up_loopback()
        try:
            with private_tmp(keep):
                return body()
        except RuntimeError as exc:
            print(f"flightstack {command}: {exc}", file=sys.stderr)
            return EXIT_FLIGHT
    return None


def cmd_hil(args) -> int:
    from flightstack.hil import Offboard, run_hil
    from flightstack.sitl import find_px4

    args.binary = find_px4(args.px4)
    then = list(args.then)
    if then and then[0] == "--":
        then = then[1:]
    if then and then[0] != "offboard":
        raise ValueError(f"after -- only 'offboard ARGS' can follow, got {then[0]!r}")
    if "--out" in then:
        raise ValueError("the flight's record goes to <hil --out>/flight: give --out to hil")
    if not (math.isfinite(args.realtime_factor) and 0 <= args.realtime_factor <= 1000):
        raise ValueError(f"--realtime-factor must be in [0, 1000], got {args.realtime_factor:g}")
    if then and args.realtime_factor != 1.0:
        raise ValueError(
            "an offboard flight streams its setpoints in wall time: fly with --realtime-factor 1"
        )
    if args.distributed is not None and len(args.sensors) > 1:
        raise ValueError("--distributed: the nodes carry one sensor setting; give one --sensors")
    if args.sim_time is not None and not (math.isfinite(args.sim_time) and args.sim_time > 0):
        raise ValueError(f"--sim-time must be a finite number > 0 (s), got {args.sim_time:g}")
    args.px4_params = []
    for text in args.px4_param:
        name, sep, value = text.partition("=")
        try:
            args.px4_params.append((name.strip(), float(value)))
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise ValueError(f"--px4-param takes NAME=VALUE (a number), got {text!r}")
    keep = [args.out, args.binary.parent.parent, args.fmu_dir]
    if then:
        flight = build_parser().parse_args(then)
        if pathlib.Path(flight.mission).is_file():
            keep.append(flight.mission)
    offboard = Offboard(parse=build_parser().parse_args, fly=main)
    code = _in_namespace(args, "hil", keep, lambda: run_hil(args, then, offboard))
    return run_hil(args, then, offboard) if code is None else code


def _run_sitl(args, binary, then: list[str], out) -> int:
    from flightstack.sitl import Px4Sitl

    sitl = Px4Sitl(binary, args.workdir, keep=pathlib.Path(out) / "px4")
    print(
        f"starting PX4 SITL SIH quadrotor: {binary} (console {sitl.log_path}, flight logs "
        f"{sitl.keep / 'log'})",
        flush=True,
    )

    def terminate(*_):  # SIGTERM stops PX4 like Ctrl-C, never leaves it running
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminate)
    sitl.start()
    code = EXIT_OK
    try:
        ready = sitl.wait_ready(args.ready_timeout)
        print(f"PX4 ready for takeoff after {ready:.1f} s", flush=True)
        if args.warmup > 0:
            print(f"letting the estimator settle for {args.warmup:g} s", flush=True)
            time.sleep(args.warmup)
        if then:
            code = main(then)
            signal.signal(signal.SIGTERM, terminate)  # the flight's own handler is gone now
        else:
            print("running; Ctrl-C stops PX4", flush=True)
            while sitl.proc.poll() is None:
                time.sleep(0.5)
            code = EXIT_FLIGHT
    except KeyboardInterrupt:
        code = EXIT_INTERRUPTED
    except RuntimeError as exc:
        print(f"flightstack sitl: {exc}", file=sys.stderr)
        code = EXIT_FLIGHT
    finally:
        rc = sitl.stop()
        print(f"PX4 SITL stopped (exit code {rc})", flush=True)
        logs = sitl.flight_logs()
        print(
            f"PX4's console output {sitl.log_path} and {len(logs)} flight log(s) kept"
            + (f": {', '.join(str(x) for x in logs)}" if logs else ""),
            flush=True,
        )
        sitl.cleanup()
    return code


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    if not logging.getLogger().handlers:
        logging.basicConfig(
            level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s", datefmt="%H:%M:%S"
        )
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"flightstack {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"flightstack {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
