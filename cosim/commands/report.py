"""`cosim report RUN_DIR [OTHER_RUN_DIR]`: rebuild summary.md and plots of a run from its
results.csv or results.parquet and print the summary; with a second run, compare the two: the
summary metrics side by side (units, both run ids, the difference and the ratio), then whether
the signals are bitwise identical (`--signals`: the largest difference of every column that
differs). Exit code 0 when identical, 1 when not.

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
    p.add_argument("--signals", action="store_true",
                   help="with a second run: every differing column's largest difference")
    p.set_defaults(func=main)
    return p


#: the unit of a summary metric, from its name's suffix (cosim.results.metrics)
_UNITS = (("_rad_s2", "rad/s²"), ("_rad_s", "rad/s"), ("_per_s", "1/s"), ("_deg", "deg"),
          ("_m", "m"), ("_J", "J"), ("_W", "W"), ("_A", "A"), ("_s", "s"),
          ("_factor", "1"))  # fmt: skip
#: metrics of the wall clock: shown, but a difference in them is not a difference of the runs
_CLOCK = ("wall_time_s", "real_time_factor", "macro_steps_per_s")


def metric_unit(name: str) -> str:
    return next((u for suffix, u in _UNITS if name.endswith(suffix)), "")


def metrics_table(a, b) -> list[str]:
    """The summary metrics of two runs side by side: metric [unit], A, B, B - A, B / A."""
    from cosim.results import metrics

    ma = a.metrics or (metrics(a) if len(a.rows) else {})
    mb = b.metrics or (metrics(b) if len(b.rows) else {})
    names = [k for k in ma if k in mb] + [k for k in mb if k not in ma]
    names += [k for k in ma if k not in mb]
    if not names:
        return ["(no summary metrics in either run)"]
    rows = []
    for k in names:
        x, y = ma.get(k), mb.get(k)
        unit = metric_unit(k)
        label = f"{k} [{unit}]" if unit else k
        diff = f"{y - x:+.4g}" if x is not None and y is not None else "—"
        ratio = f"{y / x:.4g}" if x not in (None, 0) and y is not None else "—"
        rows.append((label, _num(x), _num(y), diff, ratio))
    head = ("metric", "A", "B", "B - A", "B / A")
    width = [max(len(r[i]) for r in [head, *rows]) for i in range(5)]
    fmt = "  ".join(f"{{:{'<' if i == 0 else '>'}{w}}}" for i, w in enumerate(width))
    return [fmt.format(*head), *(fmt.format(*r) for r in rows)]


def _num(x) -> str:
    return "—" if x is None else f"{x:.6g}"


def compare(a, b) -> tuple[bool, list[str]]:
    """Bitwise comparison of two runs; returns (identical, report lines): what differs in
    shape, then each differing column (lines starting with two spaces), then the verdict."""
    import numpy as np

    lines = []
    common = [c for c in a.columns if c in b.columns]
    rows = min(len(a.data), len(b.data))
    identical = a.columns == b.columns and len(a.data) == len(b.data)
    if len(a.data) != len(b.data):
        lines.append(f"rows differ: {len(a.data)} vs {len(b.data)} (comparing {rows})")
    for c in sorted(set(a.columns) ^ set(b.columns)):
        lines.append(f"only in one run: {c}")
    worst, worst_col, differing = 0.0, "", 0
    for c in common:
        x, y = a.column(c)[:rows], b.column(c)[:rows]
        same = np.array_equal(x, y, equal_nan=True)
        if not same:
            identical = False
            differing += 1
            d = float(np.nanmax(np.abs(x - y)))
            scale = float(np.nanmax(np.abs(x))) if len(x) else 0.0
            rel = d / scale if scale > 0 else float("inf")
            if rel > worst or not worst_col:
                worst, worst_col = rel, c
            lines.append(f"  {c}: max |difference| = {d:.3e} (relative to its max |A|: "
                         f"{rel:.3e})")  # fmt: skip
    for name in sorted(set(a.strings) | set(b.strings)):
        if a.strings.get(name) != b.strings.get(name):
            identical = False
            lines.append(f"  {name}: the String values differ")
    if identical:
        lines.append("signals: identical (bitwise)")
    else:
        lines.append(f"signals: {differing} of {len(common)} columns differ; the largest "
                     f"relative difference {worst:.3e} in {worst_col}")  # fmt: skip
    return identical, lines


def main(args) -> int:
    from cosim.results import load_run, write_run

    if args.other is not None:
        a, b = load_run(args.run_dir), load_run(args.other)
        identical, lines = compare(a, b)
        print(f"A: {args.run_dir} (run {a.run_id}, {a.scenario or '?'}, {a.mode}, "
              f"{a.status})")  # fmt: skip
        print(f"B: {args.other} (run {b.run_id}, {b.scenario or '?'}, {b.mode}, {b.status})")
        print("\n".join(metrics_table(a, b)))
        detail = lines[:-1] if args.signals else [x for x in lines[:-1]
                                                  if not x.startswith("  ")]
        print("\n".join([*detail, lines[-1]]))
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
