"""``flightstack hil``: PX4 SITL flies the co-simulated x500 through the lockstep bridge
(docs/hil.md). One bring-up (:func:`flightstack.px4.hil.bring_up`) per sensor setting of
``--sensors`` (each in ``<out>/<setting>/`` when there are several), each reported
(:func:`flightstack.report.hil.report`) when it flew, then one table of all runs
(:func:`flightstack.report.hil.combined_report`)."""

from __future__ import annotations

import argparse
import math
import pathlib
import sys

from flightstack.commands.common import in_namespace, listed, unique
from flightstack.exitcodes import EXIT_FLIGHT, EXIT_INTERRUPTED


def register(sub) -> None:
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
        "1.15's own simulation; flightstack/px4/sensors.py); several, e.g. "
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
    h.add_argument(
        "--output-interval",
        type=float,
        default=0.004,
        metavar="S",
        help="s between the rows of the co-simulation's results.csv (a whole number of its 1 ms "
        "steps; default 0.004: one row per exchange with PX4, whose outputs hold for 4 ms; "
        "0.001 keeps every step); the co-simulation's own summary keeps every step",
    )
    h.add_argument("--scenario", default="px4_cube", help="the co-simulation scenario (px4_cube)")
    h.add_argument(
        "--scenario-events",
        metavar="FILE",
        default=None,
        help="wind and events for the co-simulated x500 (docs/hil.md): a TOML file with "
        "[[events]] (as in a scenario) and an optional [wind] table (the wind FMU's "
        "parameters), or a scenario whose wind and events to take (e.g. quad_cube_wind, "
        "quad_cube_motor_fault); PX4's estimator status and messages are recorded meanwhile",
    )
    h.add_argument(
        "--events-offset",
        type=float,
        default=0.0,
        metavar="S",
        help="s added to every event's time and to the wind's gust start (the co-simulated "
        "time includes PX4's start and the takeoff; default 0)",
    )
    h.add_argument(
        "--distributed",
        metavar="RUN_ID",
        default=None,
        help="the co-simulation's components run in nodes started elsewhere (cosim node "
        "--scenario px4_cube --run-id RUN_ID with the same --set this command prints, e.g. "
        "compose's hil profile); this command runs the master over zenoh",
    )
    h.add_argument("--fmu-dir", default=None,
                   help="FMU build folder (default: the user's cache, as cosim run)")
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


def _sensor_settings(text: str) -> tuple[str, ...]:
    from flightstack.px4.sensors import SENSOR_SETTINGS

    return unique(listed(text, tuple(SENSOR_SETTINGS), "sensor settings"))


def cmd_hil(args) -> int:
    from cosim._extras import need
    from flightstack.px4.sitl import find_px4

    need("pymavlink", "px4")  # PX4's parameters (flightstack/px4/params.py)
    if args.then:  # a flight follows: MAVSDK
        need("mavsdk", "px4")
    then = list(args.then)
    if then and then[0] == "--":
        then = then[1:]
    if then and then[0] != "offboard":
        raise ValueError(f"after -- only 'offboard ARGS' can follow, got {then[0]!r}")
    if then:  # the flight's ticks on PX4's lockstep loop: a beating --rates-rate is refused
        from flightstack.commands.common import on_px4_loop
        from flightstack.offboard.config import HIL_LOOP_RATE

        then = on_px4_loop(then, args.offboard.parse(then), HIL_LOOP_RATE, "flightstack hil")
    args.binary = find_px4(args.px4)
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
    if not (math.isfinite(args.output_interval) and args.output_interval > 0):
        raise ValueError(f"--output-interval must be a finite number > 0 (s), got "
                         f"{args.output_interval:g}")  # fmt: skip
    if args.sim_time is not None and not (math.isfinite(args.sim_time) and args.sim_time > 0):
        raise ValueError(f"--sim-time must be a finite number > 0 (s), got {args.sim_time:g}")
    if not math.isfinite(args.events_offset):
        raise ValueError(f"--events-offset must be a finite number (s), got {args.events_offset:g}")
    if args.scenario_events:
        from flightstack.px4.hil import scenario_events, stop_time

        if args.distributed is not None:
            raise ValueError("--scenario-events runs a scenario made here; with --distributed "
                             "the nodes would not have it")  # fmt: skip
        sim = args.sim_time or (stop_time(args.offboard.parse([*then, "--out", args.out]))
                                if then else 60.0)  # fmt: skip
        scenario_events(args, sim)  # refused here in one line, before anything starts
        args.scenario_events = str(pathlib.Path(args.scenario_events).resolve()) if pathlib.Path(
            args.scenario_events).is_file() else args.scenario_events  # fmt: skip
    args.px4_params = []
    for text in args.px4_param:
        name, sep, value = text.partition("=")
        try:
            args.px4_params.append((name.strip(), float(value)))
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise ValueError(f"--px4-param takes NAME=VALUE (a number), got {text!r}")
    if args.fmu_dir is None:  # the user's cache, where cosim run builds them
        from cosim.fmi.catalogue import DEFAULT_FMU_DIR

        args.fmu_dir = DEFAULT_FMU_DIR
    keep = [args.out, args.binary.parent.parent, args.fmu_dir]
    if args.scenario_events and pathlib.Path(args.scenario_events).is_file():
        keep.append(args.scenario_events)
    if then:
        flight = args.offboard.parse(then)
        if pathlib.Path(flight.mission).is_file():
            keep.append(flight.mission)
    offboard = args.offboard
    code = in_namespace(args, "hil", keep, lambda: run_hil(args, then, offboard))
    return run_hil(args, then, offboard) if code is None else code


def _say(text: str) -> None:
    print(f"flightstack hil: {text}", flush=True)


def run_hil(args, then: list[str], offboard) -> int:
    """One bring-up per sensor setting in ``args.sensors`` (each in ``<out>/<setting>/`` when
    there are several, then one summary of all in ``<out>/summary.md``); the exit code (the
    first that is not 0)."""
    import copy

    settings = list(args.sensors)
    if len(settings) == 1:
        return run_one(args, then, settings[0], offboard)
    out = pathlib.Path(args.out).resolve()
    codes, folders = [], []
    for setting in settings:
        one = copy.copy(args)
        one.out = str(out / setting)
        _say(f"sensors {setting}: bring-up {len(folders) + 1} of {len(settings)} in {one.out}")
        codes.append(run_one(one, then, setting, offboard))
        folders.append(out / setting)
        if codes[-1] == EXIT_INTERRUPTED:
            break  # Ctrl-C / SIGTERM stops the series
    if then:
        from flightstack.report.hil import combined_report

        try:
            combined_report(out, folders)
            print(f"all runs in {out}/summary.md")
        except (OSError, ValueError) as exc:
            print(f"flightstack hil: no combined report: {exc}", file=sys.stderr)
    return next((c for c in codes if c), 0)


def run_one(args, then: list[str], sensors: str, offboard) -> int:
    """One bring-up with the sensor setting ``sensors``, then its report when it flew; the
    exit code."""
    from flightstack.px4.hil import bring_up

    code = bring_up(args, then, sensors, offboard)
    out = pathlib.Path(args.out).resolve()
    if then and (out / "flight" / "flight.json").is_file():
        from flightstack.report.hil import report, summary_lines

        try:
            rep = report(out)
        except (OSError, ValueError) as exc:
            print(f"flightstack hil: no report: {exc}", file=sys.stderr)
            return code or EXIT_FLIGHT
        for line in summary_lines(rep):
            print(line)
        print(f"results in {out}/summary.md")
    return code
