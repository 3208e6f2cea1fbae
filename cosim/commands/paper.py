"""`cosim paper`: every figure and table of the paper regenerated beside the paper's own
numbers, and its claims checked (Markdown + HTML report with PNG figures and CSV tables)."""

from __future__ import annotations

import math
import sys


def register(subparsers, name: str) -> None:
    from cosim.paper import SECTIONS

    p = subparsers.add_parser(
        name,
        help="regenerate the paper's figures and tables and check its claims",
        description=__doc__,
    )
    p.add_argument("--out", default="out/paper", metavar="DIR",
                   help="report folder (default out/paper)")  # fmt: skip
    p.add_argument(
        "--only", nargs="+", metavar="NAME", choices=list(SECTIONS),
        help=f"only these sections (and what they need): {', '.join(SECTIONS)}",
    )  # fmt: skip
    p.add_argument("--length", type=float, default=0.5,
                   help="crane cable length L (m) assumed for section 7, default 0.5")  # fmt: skip
    p.add_argument("--dx", type=float, default=0.5, help="crane rail move (m), default 0.5")
    p.add_argument("--dy", type=float, default=0.3, help="crane cart move (m), default 0.3")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of a local Dask cluster for the crane runs "
                        "(default: one per core when it pays; 1: in this process)")  # fmt: skip
    p.add_argument("--hil", metavar="DIR", default=None,
                   help="a flightstack hil folder (its hil.json files) for the section judging "
                   "the paper's motor-current claim under PX4; default: that section says it "
                   "was not run")  # fmt: skip
    p.add_argument(
        "--disturbances", choices=("full", "short", "off"), default="full",
        help="the disturbance section's flights (cosim/paper/disturbances.py): full (calm, "
        "light/moderate/severe wind, 20/40/60 %% loss of one motor: 21 flights of 35 s), short "
        "(calm, light and severe wind, a 40 %% loss: 12 flights) or off (the section left out)",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from cosim.commands.run import progress_wanted  # a bar only on a terminal
    from cosim.paper import SECTIONS
    from cosim.paper.context import CraneSetup
    from cosim.paper.disturbances import PRESETS
    from cosim.paper.report import build

    if not (math.isfinite(args.length) and args.length > 0):
        raise ValueError(f"--length must be a finite number > 0 (m), got {args.length}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be an integer >= 1, got {args.workers}")
    setup = CraneSetup(length=args.length, dx=args.dx, dy=args.dy)
    only, disturbances = args.only, None
    if args.disturbances == "off":
        if only and "disturbances" in only:
            raise ValueError("--disturbances off leaves out the section --only asks for")
        only = only or [name for name in SECTIONS if name != "disturbances"]
    else:
        disturbances = PRESETS[args.disturbances]
    result = build(args.out, only, setup=setup, workers=args.workers,
                   progress=progress_wanted(args.no_progress), hil=args.hil,
                   disturbances=disturbances)  # fmt: skip
    print(f"cosim paper: {len(result.sections)} sections, {result.crane_runs} crane runs "
          f"({result.crane_samples} samples), {result.flights} flights in "
          f"{result.timings['total']:.1f} s -> {result.out / 'report.md'}")  # fmt: skip
    for name, error in result.failures.items():
        print(f"cosim paper: section {name} failed: {error}", file=sys.stderr)
    return 1 if result.failures else 0
