"""`cosim report RUN_DIR [OTHER_RUN_DIR]`: rebuild summary.md and plots of a run from its
results.csv or results.parquet and print the summary; with a second run, compare the two column
by column (whatever their formats).

Also the folder of a run that was killed (SIGKILL, out of memory, a power cut) or is still
running: its rows on disk are read as they are (a torn last line, or a Parquet file the writer
had not finished, ignored and counted) and the status says
"incomplete (process ended at t = … s)"; run.json is then left as the run wrote it."""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.commands import about


def register(subparsers, name: str = "report") -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        name, help="summarise (or compare) co-simulation runs", description=about(__doc__)
    )
    p.add_argument("run_dir", type=Path, help="out/<run> folder with results.csv or .parquet")
    p.add_argument("other", type=Path, nargs="?", help="a second run to compare with")
    p.add_argument("--no-plots", action="store_true", help="do not redraw the PNG plots")
    p.set_defaults(func=main)
    return p


def compare(a, b) -> tuple[bool, list[str]]:
    """Bitwise comparison of two runs; returns (identical, report lines)."""
    import numpy as np

    lines = []
    common = [c for c in a.columns if c in b.columns]
    rows = min(len(a.data), len(b.data))
    identical = a.columns == b.columns and len(a.data) == len(b.data)
    if len(a.data) != len(b.data):
        lines.append(f"rows differ: {len(a.data)} vs {len(b.data)} (comparing {rows})")
    for c in sorted(set(a.columns) ^ set(b.columns)):
        lines.append(f"only in one run: {c}")
    worst = 0.0
    for c in common:
        x, y = a.column(c)[:rows], b.column(c)[:rows]
        same = np.array_equal(x, y, equal_nan=True)
        if not same:
            identical = False
            d = float(np.nanmax(np.abs(x - y)))
            worst = max(worst, d)
            lines.append(f"{c}: max |difference| = {d:.3e}")
    lines.append("identical (bitwise)" if identical else f"differ: max |difference| = {worst:.3e}")
    return identical, lines


def main(args) -> int:
    from cosim.results import load_run, write_run

    if args.other is not None:
        identical, lines = compare(load_run(args.run_dir), load_run(args.other))
        print("\n".join(lines))
        return 0 if identical else 1
    plotter = None
    if not args.no_plots:  # the plot worker loads matplotlib while the results are read
        from cosim.plots import PlotWorkers

        plotter = PlotWorkers()
    try:
        rd = load_run(args.run_dir)
        # the record stays as the run wrote it (a streamed file is never rewritten); run.json
        # gets the recomputed metrics only once the run has ended (a live run rewrites it then)
        write_run(rd, args.run_dir, plots=plotter is not None, csv=False,
                  meta=rd.status != "running", plotter=plotter)  # fmt: skip
    finally:
        if plotter is not None:
            plotter.close()
    print((args.run_dir / "summary.md").read_text(), end="")
    return 0
