"""`cosim export-fmu SCENARIO|FILE.ssp out.fmu`: the whole co-simulation as one co-simulation
FMU (the scenario's FMUs inside, stepped by the C master loop in each doStep) for any FMI host;
details in docs/export-fmu.md."""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.commands import about
from cosim.commands.run import add_override_arguments, scenario_from_args


def register(subparsers, name: str = "export-fmu") -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        name, help="export a scenario as one co-simulation FMU", description=about(__doc__)
    )
    p.add_argument("scenario", help="shipped name, TOML file or .ssp archive")
    p.add_argument("file", type=Path, help="the .fmu file to write")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version of the outer interface (default 2; the children stay "
                   "as they are)")  # fmt: skip
    p.add_argument("--output", action="append", default=[], metavar="COMPONENT.SIGNAL",
                   help="an output of the FMU (repeatable; default: the scenario's [summary] "
                   "signals)")  # fmt: skip
    p.add_argument("--threads", type=int, default=1, metavar="N",
                   help="step the components on N threads inside each doStep (Jacobi "
                   "scenarios; default 1)")  # fmt: skip
    add_override_arguments(p)
    p.set_defaults(func=main)
    return p


def main(args) -> int:
    from cosim.export_fmu import export_fmu
    from cosim.run import RunSession

    sc = scenario_from_args(args)
    if args.file.suffix != ".fmu":
        raise ValueError(f"the FMU's file name must end in .fmu, got {str(args.file)!r}")
    with RunSession(sc, fmu_dir=args.fmu_dir) as session:
        out = export_fmu(session.sc, session.fmu_paths, session.descriptions, args.file,
                         outputs=args.output or None, fmi=args.fmi,
                         threads=args.threads)  # fmt: skip
    print(f"{out} ({len(sc.components)} components, FMI {args.fmi}.0 co-simulation)")
    return 0
