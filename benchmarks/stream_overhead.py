"""What streaming the results to disk costs a quiet run: the quad_cube mission (34 s, 1 ms
step, 34 000 rows of 54 signals, local mode, the FMUs as the catalogue builds them), run in
this one process alternately without streaming (the rows kept in memory, ``results.csv``
written at the end, as ``cosim run`` did before) and with :class:`cosim.results.ResultsStream`
(what ``cosim run`` does: rows handed to a writer thread, written and fsynced at most 1 s or
1 000 rows behind). The order is A B B A A B ... so that a drift of the machine's load
cancels out.

Prints per run the stepping wall time (``RunRecord.wall_time``) and the time until
``results.csv`` is complete; for the streamed runs also the time the stepping thread spent
handing rows over (the only streaming work on that thread) and the writer thread's CPU time
(on the other core). Then the ratios streamed / not streamed of the stepping wall time: the
median of the ratios of neighbouring runs (robust to a drift of the machine's load) and of the
medians; the goal is <= 1.05. A shared machine varies by +-20 % from run to run: read the
hand-over share as the floor of the overhead and the ratio with that spread in mind. Also
checks that every file is byte-identical. ``--formatter python`` measures the pure-Python row
formatter instead of the C one (``cosim._rowformat``, which runs without the interpreter lock).

    .venv/bin/python benchmarks/stream_overhead.py [--pairs 3] [--stop-time 34]
        [--publish-every N] [--formatter c|python]
"""

from __future__ import annotations

import argparse
import filecmp
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="quad_cube")
    ap.add_argument("--pairs", type=int, default=3, help="runs of each kind")
    ap.add_argument("--stop-time", type=float)
    ap.add_argument("--publish-every", type=int, help="default: the scenario's (as cosim run)")
    ap.add_argument("--formatter", choices=("c", "python"), default="c")
    args = ap.parse_args()

    import cosim.runfolder as rf
    from cosim.results import CSV_NAME, ResultsStream, write_csv
    from cosim.run import RunSession
    from cosim.spec import load_scenario

    formatter = rf.format_rows_python if args.formatter == "python" else rf.format_rows
    if args.formatter == "c" and rf.FORMATTER != "c":
        print("the C formatter (cosim._rowformat) is not built: pip install -e . first")
        return 1
    sc = load_scenario(args.scenario)
    if args.stop_time:
        sc = sc.with_overrides(stop_time=args.stop_time)
    print(f"{sc.name}: {sc.n_steps} steps of {sc.step:g} s, formatter {args.formatter}, "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")  # fmt: skip
    order = "".join("AB" if i % 2 == 0 else "BA" for i in range(args.pairs))
    times: dict[str, list[tuple[float, float]]] = {"A": [], "B": []}
    with RunSession(sc) as session, tempfile.TemporaryDirectory() as tmp:
        session.run(publish_every=args.publish_every, run_id="warm-up")  # imports, caches
        for i, kind in enumerate(order):
            out = Path(tmp) / f"{kind}{i}"
            sinks = [ResultsStream(out, formatter=formatter)] if kind == "B" else []
            handing = [0.0, 0]
            if sinks:
                stream, hand = sinks[0].stream, sinks[0].stream.hand

                def timed(rows, hand=hand, handing=handing):
                    t = time.perf_counter()
                    try:
                        hand(rows)
                    finally:
                        handing[0] += time.perf_counter() - t
                        handing[1] += 1

                stream.hand = timed
            t0 = time.perf_counter()
            rec = session.run(publish_every=args.publish_every, run_id=f"r{i}", sinks=sinks)
            if kind == "A":
                write_csv((out.mkdir(), out / CSV_NAME)[1], rec.columns, rec.rows)
            done = time.perf_counter() - t0
            assert rec.ok, rec.error
            times[kind].append((rec.wall_time, done))
            if sinks:
                share = 100 * handing[0] / rec.wall_time
                print(f"  streamed:  stepping {rec.wall_time:.3f} s, results.csv complete after "
                      f"{done:.3f} s; hand-over {handing[1]} calls, {1e3 * handing[0]:.1f} ms "
                      f"({share:.2f} % of the stepping); writer thread {stream.batches} writes, "
                      f"{stream.writer_cpu:.3f} s CPU")  # fmt: skip
            else:
                print(f"  in memory: stepping {rec.wall_time:.3f} s, results.csv complete after "
                      f"{done:.3f} s")  # fmt: skip
        a_files = sorted(Path(tmp).glob(f"A*/{CSV_NAME}"))
        b_files = sorted(Path(tmp).glob(f"B*/{CSV_NAME}"))
        same = all(filecmp.cmp(a_files[0], f, shallow=False) for f in [*a_files, *b_files])
    med = statistics.median
    (step_a, done_a), (step_b, done_b) = (list(zip(*times[k], strict=True)) for k in "AB")
    neighbours = [b / a for a, b in zip(step_a, step_b, strict=True)]
    print(f"stepping ratio streamed / in memory: median of neighbouring pairs "
          f"{med(neighbours):.3f} (pairs {min(neighbours):.3f} .. {max(neighbours):.3f}), "
          f"of the medians {med(step_b) / med(step_a):.3f} (goal <= 1.05)")  # fmt: skip
    print(f"results complete, ratio of the medians: {med(done_b) / med(done_a):.3f}")
    print(f"results.csv byte-identical across all {len(order)} runs: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
