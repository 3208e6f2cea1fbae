"""`flightstack` command line: fly planner trajectories offboard on PX4, start PX4 SITL.

One sub-command per module in ``flightstack.commands``; each defines ``register(subparsers)``,
which adds its parser and sets ``func`` (called with the parsed namespace, returns the exit
code).

    flightstack offboard --mission cube --scale 0.1 --rate 50 --out out/flight
    flightstack offboard --mission waypoints.toml --setpoints pva,p
    flightstack sitl --isolate -- offboard --mission cube --scale 0.1 --out out/sitl
    flightstack report out/flight          # summary and plots again from the folder (also of a
                                           # killed flight: "incomplete (process ended at ...)")

Exit codes (flightstack/exitcodes.py): 0 done, 2 invalid arguments, 3 refused before arming
(the limits, the fence, PX4's own limits: nothing was armed), 4 a flight step failed (MAVSDK
error or timeout, or the record could not be written: the vehicle lands), 5 link lost, 6
interrupted by PX4 (it left offboard or disarmed: nothing commanded over it), 7 refused in the
air (the vehicle lands), 8 fence breached (the vehicle holds and lands), 130 interrupted (the
vehicle was told to land).
"""

from __future__ import annotations

import argparse
import logging
import sys

from flightstack.commands import hil, offboard, report, sitl
from flightstack.exitcodes import EXIT_INTERRUPTED, EXIT_USAGE
from flightstack.px4.hil import Offboard

#: the sub-commands, in the order of the help
COMMANDS = (offboard, sitl, hil, report)


class OneLineParser(argparse.ArgumentParser):
    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``flightstack`` argument parser."""
    parser = OneLineParser(prog="flightstack", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log MAVSDK's messages too")
    sub = parser.add_subparsers(dest="command", parser_class=OneLineParser)
    for command in COMMANDS:
        command.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    # sitl and hil fly "offboard ARGS" through this command line, handed down to them
    args.offboard = Offboard(parse=lambda a: build_parser().parse_args(a), fly=main)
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
