"""`cosim ctl RUN set C.P=V | override C.IN=V [--for T] | pause | resume | stop`: control a
running co-simulation over the bus (cosim.run.control). The command is applied at the next
communication point the master stops at and answered with the simulated time it took effect;
one that the run refuses (a parameter that is not tunable, an unknown input) changes nothing
and is said in one line. Exit codes: 0 applied, 2 refused or bad arguments, 5 no master of RUN
answered on the bus. The bus is found as `cosim watch` finds it (--connect, --mode,
--zenoh-config or the COSIM_ZENOH_* variables)."""

from __future__ import annotations

import argparse
import json
import sys

from cosim.commands import about
from cosim.spec.bus import add_config_argument


def register(subparsers, name: str = "ctl") -> argparse.ArgumentParser:
    p = subparsers.add_parser(name, help="control a running co-simulation (set, override, "
                              "pause, resume, stop)", description=about(__doc__))  # fmt: skip
    p.add_argument("run", help="the run id (run.json's run_id)")
    p.add_argument("op", choices=("set", "override", "pause", "resume", "stop"))
    p.add_argument("assignment", nargs="?", metavar="C.V=VALUE",
                   help="with set (a tunable parameter) or override (an input)")  # fmt: skip
    p.add_argument("--for", dest="duration", type=float, metavar="S",
                   help="with override: hold the input this long (default: to the end)")
    p.add_argument("--timeout", type=float, default=10.0,
                   help="s to wait for the master's answer (default 10)")  # fmt: skip
    p.add_argument("--mode", choices=("peer", "client"), help="zenoh mode (env COSIM_ZENOH_MODE)")
    p.add_argument("--connect", action="append", help="zenoh endpoint to connect to")
    p.add_argument("--listen", action="append", help="zenoh endpoint to listen on")
    add_config_argument(p)
    p.set_defaults(func=main)
    return p


def command(args) -> dict:
    """The JSON command of the arguments (``ValueError`` naming the argument)."""
    from cosim.commands.run import parse_setting

    cmd: dict = {"op": args.op}
    if args.op in ("set", "override"):
        if not args.assignment:
            raise ValueError(f"{args.op} takes COMPONENT.VARIABLE=VALUE")
        comp, name, value = parse_setting(args.assignment)
        cmd.update(target=f"{comp}.{name}", value=value)
        if args.duration is not None:
            if args.op != "override":
                raise ValueError("--for is the duration of an override")
            cmd["for"] = args.duration
    elif args.assignment or args.duration is not None:
        raise ValueError(f"{args.op} takes no assignment and no --for")
    return cmd


def main(args) -> int:
    from cosim.bus import BusError, check_key_chunk, open_session
    from cosim.commands.watch import bus_config
    from cosim.run.control import command_key, parse_command
    from cosim.run.faults import ExitCode

    if not args.timeout > 0:
        raise ValueError(f"--timeout must be > 0 s, got {args.timeout:g}")
    run = check_key_chunk(args.run, "RUN")
    cmd = command(args)
    parse_command(json.dumps(cmd))  # the master's own checks of the fields, here first
    cfg = bus_config(args)
    session = open_session(cfg)
    try:
        replies = list(session.get(command_key(run), payload=json.dumps(cmd),
                                   timeout=args.timeout))  # fmt: skip
    finally:
        session.close()
    answers = [json.loads(r.ok.payload.to_bytes()) for r in replies if r.ok is not None]
    if not answers:
        where = ", ".join(cfg.connect or cfg.listen) or "the default bus"
        raise BusError(f"no master of run {run!r} answered on {where} within "
                       f"{args.timeout:g} s (is it running, with a bus?)")
    answer = answers[0]
    if "error" in answer:
        print(f"cosim ctl: refused: {answer['error']}", file=sys.stderr)
        return ExitCode.USAGE
    print(f"applied at t = {answer['applied_at']:.6g} s: {answer['what']}")
    return ExitCode.OK
