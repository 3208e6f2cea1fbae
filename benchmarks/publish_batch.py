"""What publishing the signals costs the master's stepping thread, by batch size: the quad
mission (``cosim run``'s default, native backend unless ``--backend``) run in this process
with ``--publish-every 0`` and with the scenario's publishing at several batch sizes
(``cosim.bus.BATCH``: publishing points per put), in turn, several rounds.

    python benchmarks/publish_batch.py [--rounds 5] [--batches 1,16,32,64,128] [--backend native]

Printed per configuration, medians over the rounds: the CPU time of the stepping thread in the
master's loop (``time.thread_time``: what the machine's other load stretches least), its ratio
to the run without publishing (the goal for the native backend: <= 1.10, publishing at most
10 % of the stepping), and the CPU time of the batches' puts alone. The runs publish on a bus
of their own (a temporary ``COSIM_BUS_DIR``), with no subscriber; the load average is printed
beside the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5, help="rounds of every configuration")
    ap.add_argument("--batches", default="1,16,32,64,128", help="batch sizes (points per put)")
    ap.add_argument("--backend", choices=("python", "native"), default="native")
    args = ap.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    if args.rounds < 1 or any(b < 1 for b in batches):
        raise SystemExit("--rounds and every batch must be >= 1")
    tmp = tempfile.TemporaryDirectory(prefix="cosim-publish-batch-")
    os.environ["COSIM_BUS_DIR"] = str(Path(tmp.name) / "bus")  # before cosim.bus is imported
    sys._cosim_no_hard_exit = True  # cosim.cli.main returns instead of ending the process

    import cosim.bus as bus
    import cosim.run.master as master
    from cosim.cli import main as cosim

    spent = {"loop": 0.0, "put": 0.0}

    def timed(name, f):
        def call(*a, **k):
            t = time.thread_time()
            try:
                return f(*a, **k)
            finally:
                spent[name] += time.thread_time() - t

        return call

    master.Master._loop = timed("loop", master.Master._loop)
    master.SignalBatches._put = timed("put", master.SignalBatches._put)
    configs = [("--publish-every 0", None), *((f"batch {b}", b) for b in batches)]
    results: dict[str, list[tuple[float, float]]] = {name: [] for name, _ in configs}
    load = os.getloadavg()[0]
    fmus = str(ROOT / "build" / "fmus")
    for r in range(args.rounds + 1):  # the first round warms the caches: not counted
        for name, batch in configs if r % 2 == 0 else configs[::-1]:
            bus.BATCH = batch or 1
            every = ["--publish-every", "0"] if batch is None else []
            spent.update(loop=0.0, put=0.0)
            with contextlib.redirect_stdout(io.StringIO()):
                code = cosim(
                    [
                        "run",
                        "--backend",
                        args.backend,
                        "--no-plots",
                        "--no-progress",
                        "--fmu-dir",
                        fmus,
                        "--out",
                        str(Path(tmp.name) / "run"),
                        *every,
                    ]
                )
            if code != 0:
                raise SystemExit(f"cosim run ({name}) failed: exit code {code}")
            if r:
                results[name].append((spent["loop"], spent["put"]))
    off = statistics.median(loop for loop, _ in results["--publish-every 0"])
    print(f"the quad mission, --backend {args.backend}, {args.rounds} rounds; load {load:.1f} "
          f"at the start, {os.getloadavg()[0]:.1f} at the end, {os.cpu_count()} cores")  # fmt: skip
    for name, runs in results.items():
        loop = statistics.median(x for x, _ in runs)
        put = statistics.median(p for _, p in runs)
        print(f"  {name:18s} stepping thread {loop * 1e3:7.1f} ms CPU, {loop / off:.3f} x not "
              f"publishing; the puts {put * 1e3:6.2f} ms ({put / off * 100:4.1f} %)")  # fmt: skip
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
