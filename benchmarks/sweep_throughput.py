"""Throughput of ``cosim sweep`` against the same cases stepped one after another: the quad_cube
mission (native backend, metrics only), ``--cases`` cases of a random design over the motors'
winding resistance and the body's mass.

Baseline (this process, no Dask): the sweep's own runner (``cosim.sweep.runner``) steps each
case through the master on the native backend, one after another (``run_record``: no metrics,
no table, no files), with the instances kept from case to case as a worker keeps them
(``cosim.sweep.instances``: fmi2Reset, then the case's parameters). The same runner with new
instances for every case (as before the instances were kept) is timed on the first
``--fresh`` cases and printed beside it. The baseline records every output of every step, as
``cosim run`` does, and reduces it with ``cosim.results.metrics`` within its time (the C
reductions of fmus/master/metrics.c over the record; their time per case is printed). Then
the sweep itself (``cosim.sweep.driver.run_sweep``) with a local cluster of ``--workers``
processes: its cases/s from the first case submitted to the last row received (the cluster's
start-up, in which the workers import the modules a case runs, is printed apart). A sweep's
case records only its kept signals (none here) and its metrics are reduced by the C loop as it
steps (``cosim.sweep.runner``), so its stepping time, the ``wall_time_s`` of its row, includes
those reductions and the loop's check that every output is finite. Printed ratios:

- speed-up = sweep cases/s / baseline cases/s (goal >= 1.85 with 2 workers on 2 cores);
- per-case overhead of the sweep layer = (workers x sweep time - sum of the cases' stepping
  time on the workers) / cases, divided by the mean stepping time of a case (goal <= 3 %):
  scheduling, transfer, metrics, writing, and whatever the driver and the scheduler (in this
  process) take from the two cores.

A control tells the machine from the sweep layer: the same cases split over ``--workers``
plain processes started at once (no Dask, each stepping its share one after another): what the
machine gives that many processes now. On a loaded machine it falls short of ``workers`` x the
baseline too; the sweep's cases/s against the control's is then the sweep layer's own cost
(goal >= 0.95). The CPU time of this process over the sweep (the driver and the local
cluster's scheduler) and the load average before and after are printed.

The case table of the sweep is checked against the baseline's metrics for every case and
every metric, bit for bit. A shared
machine varies by +-20 %: rerun it on a quiet one.

    .venv/bin/python benchmarks/sweep_throughput.py [--cases 40] [--workers 2] [--stop-time 34]
"""

from __future__ import annotations

import argparse
import statistics
import struct
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--stop-time", type=float, help="s (default: the scenario's 34 s)")
    ap.add_argument("--fresh", type=int, default=20,
                    help="cases timed with new instances each (default 20; 0: none)")
    ap.add_argument("--share", type=int, nargs=2, metavar=("K", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args()

    from cosim.results import metrics
    from cosim.sweep import design
    from cosim.sweep.driver import run_sweep
    from cosim.sweep.runner import prepare
    from cosim.sweep.spec import spec_from_flags
    from cosim.sweep.store import read_cases

    spec = spec_from_flags("quad_cube", ["motor_*.R_e=0.08:0.12", "body.mass=1.9:2.1"],
                           samples=args.cases, seed=7, stop_time=args.stop_time)  # fmt: skip
    values = design.cases(spec)
    runner = prepare(spec, values=values)
    runner.run_record(values[0])  # warm: FMUs extracted and loaded once, as on a worker
    if args.share:  # a control process: its share of the cases, one after another
        k, n = args.share
        print(READY, flush=True)
        sys.stdin.readline()
        for v in values[k::n]:
            runner.run_record(v)
        return 0
    print(f"load average before: {load()}")
    start = time.perf_counter()
    serial_steps, expected, reducing = [], [], []
    for v in values:
        rec = runner.run_record(v)
        serial_steps.append(rec.wall_time)
        t0 = time.perf_counter()
        m = metrics(rec)
        reducing.append(time.perf_counter() - t0)
        expected.append([m[name] for name in runner.metrics])
    serial = time.perf_counter() - start
    print(f"baseline: {len(values)} cases one after another in this process (native backend, "
          f"no Dask): {serial:.2f} s = {len(values) / serial:.2f} cases/s; stepping "
          f"{statistics.median(serial_steps) * 1e3:.1f} ms per case (median); its metrics "
          f"(the C reductions over the whole record) {statistics.median(reducing) * 1e3:.2f} "
          "ms per case (median)")
    if args.fresh:
        start = time.perf_counter()
        for v in values[: args.fresh]:
            runner.run_record(v, keep=False)
        fresh = (time.perf_counter() - start) / min(args.fresh, len(values))
        print(f"new instances for every case (first {min(args.fresh, len(values))} cases): "
              f"{fresh * 1e3:.1f} ms per case against {serial / len(values) * 1e3:.1f} ms with "
              f"the instances kept ({fresh * len(values) / serial:.2f}x)")
    control = run_control(args)
    print(f"control: the same cases over {args.workers} plain processes at once (no Dask): "
          f"{control:.2f} s = {len(values) / control:.2f} cases/s = "
          f"{serial / control:.2f}x the baseline (what the machine gives {args.workers} "
          "processes now)")
    import resource

    cpu0 = resource.getrusage(resource.RUSAGE_SELF)
    with tempfile.TemporaryDirectory() as tmp:
        res = run_sweep(spec, out=Path(tmp) / "sweep", workers=args.workers, progress=False,
                        plots=False)  # fmt: skip
        table = read_cases(res.folder)
        steps = table.column("wall_time_s").to_pylist()
        # sorted by case: each case's metrics as bytes, against the baseline's
        columns = [table.column(name).to_pylist() for name in runner.metrics]
        got = [struct.pack(f"{len(columns)}d", *row) for row in zip(*columns, strict=True)]
    expected = [struct.pack(f"{len(m)}d", *m) for m in expected]
    if res.status != "ok" or got != expected:
        print(f"sweep: status {res.status}; metrics equal to the baseline's: {got == expected}")
        return 1
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    driver_cpu = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
    t = res.timings["cases"]
    rate, base = len(values) / t, len(values) / serial
    mean_step = sum(steps) / len(steps)
    overhead = (args.workers * t - sum(steps)) / len(steps)
    print(f"sweep: {args.workers} workers (local cluster, started in "
          f"{res.timings['cluster']:.2f} s): {t:.2f} s = {rate:.2f} cases/s; stepping "
          f"{statistics.median(steps) * 1e3:.1f} ms per case on the workers (median); every "
          "case's metrics equal the baseline's")
    print(f"speed-up: {rate / base:.2f}x the baseline (goal >= 1.85); "
          f"{rate * control / len(values):.2f}x the control (goal >= 0.95)")
    print(f"per-case overhead of the sweep layer: {overhead * 1e3:.1f} ms = "
          f"{100 * overhead / mean_step:.1f} % of a case's stepping time (goal <= 3 %)")
    print(f"driver and scheduler (this process, cluster start and close included): "
          f"{driver_cpu:.2f} s of CPU = {100 * driver_cpu / (res.timings['cluster'] + t):.1f} % "
          "of one core over the sweep")
    print(f"load average after: {load()}")
    return 0


READY = "ready"


def load() -> str:
    """The 1, 5 and 15 minute load averages."""
    import os

    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def run_control(args) -> float:
    """Wall time of the cases split over ``args.workers`` plain processes released together
    (each has loaded its FMUs before the clock starts)."""
    import subprocess

    cmd = [sys.executable, __file__, "--cases", str(args.cases)]
    if args.stop_time is not None:
        cmd += ["--stop-time", str(args.stop_time)]
    procs = [subprocess.Popen([*cmd, "--share", str(k), str(args.workers)], text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
             for k in range(args.workers)]  # fmt: skip
    for p in procs:
        assert p.stdout.readline().strip() == READY
    start = time.perf_counter()
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    for p in procs:
        p.wait()
    return time.perf_counter() - start


if __name__ == "__main__":
    sys.exit(main())
