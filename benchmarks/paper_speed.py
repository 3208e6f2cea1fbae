"""Wall time of `cosim paper` (the whole report) against its 60 s budget, with the breakdown by
stage and two references measured in the same run: the interpreter + import floor, and
`cosim crane-table` (the 60-run crane table, by default of this checkout; ``--against PYTHON``
times another installation's). Also the crane sweep of the report in one process against a local
Dask cluster of two workers (the sweep layer, ``cosim.sweep.engine``), to show whether it pays.

    python benchmarks/paper_speed.py [--repeat 1] [--against /other/venv/bin/python] [--no-workers]

The machine may be shared: the load average is printed beside each figure, and the CPU time
of the report (children's user + system) is given with its wall time; the disturbance section
(21 closed-loop flights, cosim/paper/disturbances.py) is also timed alone, wall and CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BUDGET = 60.0


def timed(cmd: list[str], cwd=None) -> tuple[float, float]:
    """(wall, CPU) seconds of a child process; raises if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()[-500:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def load() -> str:
    return f"load {os.getloadavg()[0]:.1f}"


def breakdown(timings: dict[str, float]) -> list[tuple[str, float]]:
    crane = timings.get("crane runs", 0.0)
    flights = sum(v for k, v in timings.items() if k.startswith("runs "))
    compute = sum(v for k, v in timings.items() if k.startswith("compute "))
    render = sum(v for k, v in timings.items() if k.startswith("render "))
    total = timings["total"]
    return [("crane runs (all sections, one batch)", crane),
            ("disturbance flights (21 co-simulations, native)", flights),
            ("compute (planner, flatness, motor, FMU, claims)", compute),
            ("render (figures, tables, CSV)", render),
            ("rest (writing the report)", total - crane - flights - compute - render)]  # fmt: skip


def sweep_workers() -> list[tuple[int, float, int, int]]:
    """The report's crane batch run in this process and on two Dask workers (wall s, runs,
    samples; the cluster's start-up included)."""
    from cosim.crane_table import run_cases
    from cosim.paper.report import prepare

    with tempfile.TemporaryDirectory() as tmp:
        cases = prepare(tmp, None, run=False).cases
    out = []
    for workers in (1, 2):
        start = time.perf_counter()
        run_cases(cases, workers=workers)
        out.append((workers, time.perf_counter() - start, len(cases),
                    sum(c.samples for c in cases)))  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="report runs (default 1)")
    ap.add_argument("--against", default=sys.executable, metavar="PYTHON",
                    help="the Python whose `cosim crane-table` is the reference")  # fmt: skip
    ap.add_argument(
        "--no-workers",
        action="store_true",
        help="skip the one-process / two-process comparison of the crane sweep",
    )
    args = ap.parse_args()
    python = sys.executable
    floor, _ = timed([python, "-c", "import cosim.paper.report, matplotlib.pyplot, numpy"])
    print(f"floor: interpreter + imports                 {floor:6.2f} s   ({load()})")
    with tempfile.TemporaryDirectory() as neutral:  # not a checkout: the installed package runs
        table, table_cpu = timed([args.against, "-m", "cosim.cli", "crane-table",
                                  "--no-progress"], cwd=neutral)  # fmt: skip
    print(
        f"reference: cosim crane-table of {args.against}: {table:6.2f} s wall, "
        f"{table_cpu:6.2f} s CPU   ({load()})"
    )
    walls = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            out = Path(tmp) / f"r{i}"
            wall, cpu = timed([python, "-m", "cosim.cli", "paper", "--out", str(out),
                               "--no-progress"])  # fmt: skip
            walls.append(wall)
            print(
                f"cosim paper (whole report), run {i + 1}          {wall:6.2f} s wall, "
                f"{cpu:6.2f} s CPU   ({load()})"
            )
        timings = json.loads((Path(tmp) / f"r{args.repeat - 1}" / "timings.json").read_text())
    best = min(walls)
    print(
        f"  budget {BUDGET:.0f} s: best run = {best / BUDGET:.2f} × budget; "
        f"{best / table:.2f} × the crane table; {best / floor:.1f} × the import floor"
    )
    print("  breakdown of the last run (its own clock):")
    for name, seconds in breakdown(timings):
        print(f"    {name:<48} {seconds:6.2f} s  ({seconds / timings['total']:5.1%})")
    with tempfile.TemporaryDirectory() as tmp:  # the disturbance section alone: its CPU time
        wall, cpu = timed([python, "-m", "cosim.cli", "paper", "--only", "disturbances",
                           "--out", tmp, "--no-progress"])  # fmt: skip
    print(
        f"  the disturbance section alone (21 flights, its figures): {wall:6.2f} s wall, "
        f"{cpu:6.2f} s CPU   ({load()})"
    )
    if not args.no_workers:
        runs = sweep_workers()
        for workers, seconds, n, samples in runs:
            print(
                f"  crane batch ({n} runs, {samples} samples), {workers} process(es): "
                f"{seconds:6.2f} s   ({load()})"
            )
        print(f"  two processes / one: {runs[1][1] / runs[0][1]:.2f}")


if __name__ == "__main__":
    main()
