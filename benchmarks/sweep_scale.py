"""Memory and disk of a large sweep: a ``--cases`` (2 000) case quad_cube Monte Carlo (random
design over the motors' winding resistance and the body's mass, native backend) on a local
cluster of ``--workers`` processes, driven from this process (which also hosts the cluster's
scheduler). A thread samples this process's resident set (``VmRSS`` of ``/proc/self/status``)
every 0.2 s; the worker processes are not counted (they hold one case at a time).

Printed: the peak driver RSS (goal < 500 MB) and the RSS after each quarter of the cases (a
driver that kept what it wrote would grow), the sweep folder's size (goal < 20 MB with metrics
only) and its parts: ``cases.parquet``, ``signals/``. With ``--signals`` (e.g. every 10 ms) the
folder grows by what the signals take and nothing else: compare its size with the bytes of
``signals/``, and the driver's RSS with the metrics-only run.

    .venv/bin/python benchmarks/sweep_scale.py [--cases 2000] [--workers 2] [--stop-time 34]
        [--signals body.x body.y body.z --every 0.01] [--out DIR]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def size_mb(path: Path) -> float:
    if path.is_file():
        return path.stat().st_size / 1e6
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--stop-time", type=float, help="s (default: the scenario's 34 s)")
    ap.add_argument("--signals", nargs="*", default=[])
    ap.add_argument("--every", type=float, default=0.01)
    ap.add_argument("--out", type=Path, help="keep the sweep folder here (default: removed)")
    args = ap.parse_args()

    from cosim.sweep.driver import run_sweep
    from cosim.sweep.spec import spec_from_flags
    from cosim.sweep.store import read_cases

    spec = spec_from_flags("quad_cube", ["motor_*.R_e=0.08:0.12", "body.mass=1.8:2.2"],
                           samples=args.cases, seed=11, stop_time=args.stop_time,
                           signals=args.signals, every=args.every if args.signals else None)
    peak = [rss_mb()]
    quarters: list[tuple[int, float]] = []
    stop = threading.Event()
    tmp = Path(tempfile.mkdtemp(prefix="cosim-sweep-scale-"))
    out = args.out or tmp / "sweep"

    def sample() -> None:
        marks = [args.cases * k // 4 for k in (1, 2, 3)]
        while not stop.wait(0.2):
            peak[0] = max(peak[0], rss_mb())
            try:
                import json

                done = json.loads((out / "sweep.json").read_text())["counts"]["done"]
            except (OSError, ValueError, KeyError):
                continue
            while marks and done >= marks[0]:
                quarters.append((marks.pop(0), rss_mb()))

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    start = time.perf_counter()
    try:
        res = run_sweep(spec, out=out, workers=args.workers, progress=True, plots=True)
    finally:
        stop.set()
        th.join()
    wall = time.perf_counter() - start
    peak[0] = max(peak[0], rss_mb())
    table = read_cases(res.folder)
    print(f"{res.cases} cases ({res.ok} ok, {res.failed} failed) in {wall:.1f} s "
          f"({res.cases / res.timings['cases']:.2f} cases/s on {args.workers} workers)")
    marks = ", ".join(f"{n} cases {m:.0f} MB" for n, m in quarters)
    print(f"driver RSS: peak {peak[0]:.0f} MB (goal < 500 MB); after {marks}; at the end "
          f"{rss_mb():.0f} MB")
    total = size_mb(res.folder)
    sig = size_mb(res.folder / "signals") if (res.folder / "signals").exists() else 0.0
    print(f"sweep folder: {total:.2f} MB (goal < 20 MB with metrics only): cases.parquet "
          f"{size_mb(res.folder / 'cases.parquet'):.2f} MB ({table.num_rows} rows, "
          f"{table.num_columns} columns), signals/ {sig:.2f} MB, the rest (sweep.json, "
          f"summary.md, plots) {total - sig - size_mb(res.folder / 'cases.parquet'):.2f} MB")
    if args.signals:
        print(f"the folder without the signals: {total - sig:.2f} MB")
    if args.out is None:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0 if res.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
