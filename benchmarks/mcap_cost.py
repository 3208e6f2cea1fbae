"""What ``--format mcap`` costs a run against ``--format csv`` (and ``parquet``), and the files'
sizes: the quad_cube mission (default 34 s, 1 ms step, 54 signals, local mode, the Python or
native backend), run in this one process alternately with each format's ``ResultsStream``
(what ``cosim run`` does: rows handed to a writer thread; for MCAP the thread logs every
row's messages on the SDK's channels and ends an MCAP chunk per flush). The order rotates
(csv mcap parquet, mcap parquet csv, ...) so that a drift of the machine's load cancels out.

Prints per run the stepping wall time (``RunRecord.wall_time``), the time until the file is
complete and its size; then per format the median stepping time and its ratio to CSV's (the
goal for MCAP: <= 1.1), the writer's CPU time (the writer thread's, and for MCAP its writer
process's, start-up included: the work that competes for the cores) and the size against
Parquet's. Then the MCAP writer's own cost with no run beside it: the start-up of its process
(``python -m cosim.viewers.mcapfile``'s imports) and its CPU time per row for the last run's
rows, written in this process in batches of 1 000 as the writer process does. A shared machine
varies by +-20 % and more from run to run.

    .venv/bin/python benchmarks/mcap_cost.py [--rounds 2] [--stop-time 34] [--backend native]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

FORMATS = ("csv", "mcap", "parquet")


def size(path: Path) -> int:
    if path.is_dir():
        return sum(f.stat().st_size for f in path.iterdir())
    return path.stat().st_size


def alone(rec) -> None:
    """The MCAP writer without a run beside it: its process's start-up, its CPU per row."""
    import subprocess

    from cosim.viewers.mcapfile import McapFile

    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import cosim.viewers.mcapfile, foxglove"], check=True)
    start = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        f = McapFile(Path(tmp) / "alone.mcap", rec.columns, rec.meta)
        f.begin(rec.meta)
        rows = rec.rows
        cpu = time.process_time()
        for k in range(0, len(rows), 1000):
            f.rows(rows[k : k + 1000], flush=True)
        per_row = (time.process_time() - cpu) / len(rows)
        f.close()
    print(f"mcap writer alone: start-up {start:.3f} s (wall), {per_row * 1e6:.1f} us of CPU "
          f"per row ({len(rows)} rows; the CSV writer thread: see its CPU above)")  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="quad_cube")
    ap.add_argument("--rounds", type=int, default=2, help="runs of each format")
    ap.add_argument("--stop-time", type=float)
    ap.add_argument("--backend", choices=("python", "native"), default="native")
    args = ap.parse_args()

    from cosim.results import FORMATS as NAMES
    from cosim.results import ResultsStream
    from cosim.run import RunSession
    from cosim.spec import load_scenario

    sc = load_scenario(args.scenario)
    if args.stop_time:
        sc = sc.with_overrides(stop_time=args.stop_time)
    print(f"{sc.name}: {sc.n_steps} steps of {sc.step:g} s, backend {args.backend}, load "
          f"average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")  # fmt: skip
    results: dict[str, list[tuple[float, float, float, int]]] = {f: [] for f in FORMATS}
    with RunSession(sc) as session, tempfile.TemporaryDirectory() as tmp:
        session.run(backend=args.backend, publish_every=0, run_id="warm-up")
        for r in range(args.rounds):
            order = FORMATS[r % 3 :] + FORMATS[: r % 3]
            for fmt in order:
                out = Path(tmp) / f"{fmt}{r}"
                sink = ResultsStream(out, format=fmt)
                kids = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                rec = session.run(backend=args.backend, publish_every=0, run_id=f"{fmt}{r}",
                                  sinks=[sink])  # fmt: skip
                sink.close(rec)
                done = time.perf_counter() - t0
                after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the MCAP writer process
                cpu = sink.stream.writer_cpu + (after.ru_utime + after.ru_stime
                                                - kids.ru_utime - kids.ru_stime)  # fmt: skip
                n = size(out / NAMES[fmt])
                results[fmt].append((rec.wall_time, done, cpu, n))
                print(f"  {fmt:8s} stepping {rec.wall_time:7.3f} s, file complete after "
                      f"{done:7.3f} s, writer CPU {cpu:6.3f} s, {n / 1e6:8.3f} MB")  # fmt: skip
    med = {f: statistics.median(x[0] for x in v) for f, v in results.items()}
    cpu = {f: statistics.median(x[2] for x in v) for f, v in results.items()}
    sizes = {f: v[-1][3] for f, v in results.items()}
    print("format    stepping (median)  / csv   writer CPU   size      / parquet")
    for f in FORMATS:
        print(f"{f:8s}  {med[f]:9.3f} s      {med[f] / med['csv']:5.2f}x  {cpu[f]:7.3f} s  "
              f"{sizes[f] / 1e6:7.3f} MB  {sizes[f] / sizes['parquet']:5.2f}x")  # fmt: skip
    alone(rec)
    ratio = med["mcap"] / med["csv"]
    print(f"mcap stepping cost / csv: {ratio:.2f}x (goal <= 1.1x: "
          f"{'met' if ratio <= 1.1 else 'NOT met'})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
