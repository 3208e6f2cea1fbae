"""`cosim node --scenario S --component NAME`: host one component's FMU and serve the
master's lockstep commands over zenoh (one process or container per component).

A node that cannot start its FMU tells the master why over the bus (the master names it in
one line) and exits with 4; so does one started while another node of its component serves
the run ("duplicate node for C on host H ..."); one whose FMU fails in a step exits with 1; a
normal stop with 0; the bus gone or unreachable (its router's session closed, or the router
not answering) with 7; the master gone or unreachable (nothing from it for --master-timeout s
while the router answers) with 8."""

from __future__ import annotations

import argparse
import signal
from pathlib import Path

from cosim.commands import about
from cosim.commands.run import add_override_arguments, scenario_from_args


def register(subparsers, name: str = "node") -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        name, help="host one component for a distributed run", description=about(__doc__)
    )
    p.add_argument("--scenario", default="quad_cube", help="shipped name or TOML file")
    p.add_argument(
        "--component",
        required=True,
        help="instance name in the scenario (or several, comma-separated, hosted together)",
    )
    p.add_argument("--run-id", required=True, help="the run id the master uses")
    p.add_argument(
        "--fmu",
        action="append",
        metavar="[NAME=]FILE",
        help="FMU file of a hosted component (repeatable; default: by the component's kind)",
    )
    add_override_arguments(p)
    p.add_argument("--wait-timeout", type=float, default=120.0, help="s to wait for a master")
    p.add_argument("--idle-timeout", type=float, default=60.0, help="s without a step: give up")
    p.add_argument(
        "--master-timeout",
        type=float,
        default=3.5,
        help="s without a step or a heartbeat of the master: ask the router whether the "
        "master or the bus is unreachable, and stop (exit 8 or 7)",
    )
    p.set_defaults(func=main, hard_exit=True)
    return p


def _sigterm(signum, frame):
    raise KeyboardInterrupt


def fmu_files(values, names: list[str]) -> dict[str, Path]:
    """``--fmu FILE`` (one component) or ``--fmu NAME=FILE`` -> component -> file."""
    out: dict[str, Path] = {}
    for v in values or []:
        name, sep, path = v.partition("=")
        if not sep or name not in names:  # a plain file name (which may hold a '=')
            if len(names) != 1:
                raise ValueError("--fmu FILE needs exactly one --component; use --fmu NAME=FILE")
            name, path = names[0], v
        out[name] = Path(path)
    return out


def main(args) -> int:
    from cosim.bus import check_key_chunk
    from cosim.run.node import Node

    check_key_chunk(args.run_id, "--run-id")
    for opt in ("wait_timeout", "idle_timeout", "master_timeout"):
        if getattr(args, opt) <= 0:
            raise ValueError(f"--{opt.replace('_', '-')} must be > 0 s, got {getattr(args, opt)}")
    sc = scenario_from_args(args)
    signal.signal(signal.SIGTERM, _sigterm)
    names = [c.strip() for c in args.component.split(",") if c.strip()]
    component = names[0] if len(names) == 1 else names
    node = Node(sc, component, args.run_id, fmu_files(args.fmu, names), fmu_dir=args.fmu_dir)
    return node.serve(wait_timeout=args.wait_timeout, idle_timeout=args.idle_timeout,
                      master_timeout=args.master_timeout)
