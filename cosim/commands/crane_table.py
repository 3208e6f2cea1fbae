"""`cosim crane-table`: the paper's Table 1 (crane feed-forward) for classical and smooth
trajectories at several durations."""

from __future__ import annotations

import csv
import dataclasses

from cosim.commands import about


def register(subparsers, name: str) -> None:
    p = subparsers.add_parser(
        name,
        help="the paper's Table 1: crane swing, payload error and torque cost per trajectory",
        description=about(__doc__),
    )
    p.add_argument("--length", type=float, default=0.5, help="cable length L (m), default 0.5")
    p.add_argument("--dx", type=float, default=0.5, help="rail move (m), default 0.5")
    p.add_argument("--dy", type=float, default=0.3, help="cart move (m), default 0.3")
    p.add_argument(
        "--multipliers", type=float, nargs="+", default=[1.0, 2.0, 4.0, 8.0, 16.0, 32.0],
        metavar="M", help="durations as multiples of the pendulum period T0 = 2π/√(g/L)",
    )  # fmt: skip
    p.add_argument("--dt", type=float, default=0.002, help="sample step (s), default 2 ms")
    p.add_argument("--csv", metavar="FILE", help="also write the rows as CSV")
    p.add_argument("--markdown", metavar="FILE", help="also write the table as Markdown")
    p.add_argument(
        "--workers", type=int, metavar="N",
        help="worker processes of a local Dask cluster for the crane runs (default: one per "
        "core when the runs are long enough to pay; 1: in this process)",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from cosim.crane_table import TRAJECTORIES, crane_table, markdown
    from cosim.models.crane import CraneParams

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be an integer >= 1, got {args.workers}")
    params = CraneParams(length=args.length)
    total = (len(TRAJECTORIES) + 1) * len(args.multipliers)
    from cosim.commands.run import progress_wanted  # a bar only on a terminal

    with tqdm(total=total, desc="crane table", disable=not progress_wanted(args.no_progress),
              leave=False) as bar:  # fmt: skip
        rows = crane_table(params, args.dx, args.dy, args.multipliers, dt=args.dt,
                           progress=bar.update, workers=args.workers)  # fmt: skip
    text = markdown(rows, params)
    print(text, end="")
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as f:
            f.write(text)
    if args.csv:
        with open(args.csv, "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow([fld.name for fld in dataclasses.fields(rows[0])])
            for r in rows:
                writer.writerow(dataclasses.astuple(r))
    return 0
