"""``flightstack sitl``: start PX4 SITL (the SIH quadrotor, :class:`flightstack.px4.sitl.Px4Sitl`),
optionally fly ``-- offboard ARGS`` on it, then stop it."""

from __future__ import annotations

import argparse
import pathlib
import signal
import sys
import time

from flightstack.commands.common import in_namespace
from flightstack.exitcodes import EXIT_FLIGHT, EXIT_INTERRUPTED, EXIT_OK


def register(sub) -> None:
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


def cmd_sitl(args) -> int:
    from cosim._extras import need
    from flightstack.px4.sitl import find_px4

    if args.then:  # a flight follows: MAVSDK
        need("mavsdk", "px4")
    then = list(args.then)
    if then and then[0] == "--":
        then = then[1:]
    if then and then[0] != "offboard":
        raise ValueError(f"after -- only 'offboard ARGS' can follow, got {then[0]!r}")
    flight = args.offboard.parse(then) if then else None
    if flight is not None:  # the ticks on SIH's loop: a beating --rates-rate is refused
        from flightstack.commands.common import on_px4_loop
        from flightstack.offboard.config import SIH_LOOP_RATE

        then = on_px4_loop(then, flight, SIH_LOOP_RATE, "flightstack sitl")
    binary = find_px4(args.px4)
    # PX4's logs go into the flight's run folder
    out = args.out or (flight.out if flight is not None else "out/sitl")
    keep = [out, binary.parent.parent]
    if args.workdir:
        keep.append(args.workdir)
    if flight is not None and pathlib.Path(flight.mission).is_file():
        keep.append(flight.mission)
    code = in_namespace(args, "sitl", keep, lambda: _run_sitl(args, binary, then, out))
    return _run_sitl(args, binary, then, out) if code is None else code


def _run_sitl(args, binary, then: list[str], out) -> int:
    from flightstack.px4.sitl import Px4Sitl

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
            code = args.offboard.fly(then)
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
