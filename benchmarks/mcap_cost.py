"""What ``--format mcap`` costs a run against ``--format csv`` (and ``parquet``), and the files'
sizes: the quad_cube mission (default 34 s, 1 ms step, 54 signals, local mode, the Python or
native backend), run in this one process alternately with each format's ``ResultsStream``
(what ``cosim run`` does: rows handed to a writer thread; for MCAP that thread passes them
to the writer process, ``python -m cosim.viewers.mcapfile``, which logs every row's messages
on the SDK's channels and ends an MCAP chunk per batch). ``mcap-none`` is the same MCAP
stream with uncompressed chunks (for comparison; files are written with Zstandard level 1);
``mcap-pipe`` the run's side of it alone: the same stream and pipe, read by a process that
only reads (``cat``), no file (what the stepping pays for the transport). The order rotates
(csv mcap mcap-none mcap-pipe parquet, mcap mcap-none ... csv, ...) so that a drift of the
machine's load cancels out.

Prints per run the stepping wall time (``RunRecord.wall_time``: the run's start, its steps
and its end), the time until the file is complete and its size; then per format the median
stepping time and its ratio to CSV's (the goal for MCAP: <= 1.1), the writer's CPU time (the
writer thread's, and for MCAP its writer process's, start included: the work that competes
for the cores) and the size against Parquet's; the load average before and after.

Then where the MCAP writer's time goes, with no run beside it: its process's start (spawned,
given the columns, a batch of 1 000 rows and the end: wall and CPU time, the median of three),
and its CPU time per row for the last run's rows, in batches of 1 000 as the writer process
has them, by part:
the component messages made in C (``cosim.runfolder.format_json``), cut into one ``bytes``
each, logged on the SDK's channels with each compression (its MCAP writer: the message
records, indexes, CRCs and the compression of the chunks), and the 3D topics (transform,
poses, tracking error, scene, path: the SDK's message classes). Each part the median of
``--repeat`` passes. Last, ``cosim run`` itself with each of CSV and MCAP (``--cli-rounds``
times, alternately): run.json's stepping time and the command's wall time. A shared machine
varies by +-20 % and more from run to run.

    .venv/bin/python benchmarks/mcap_cost.py [--rounds 2] [--stop-time 34] [--backend native]
                                             [--repeat 3] [--cli-rounds 2]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections import deque
from pathlib import Path

FORMATS = ("csv", "mcap", "mcap-none", "mcap-pipe", "parquet")


def pipe_only(path):
    """The MCAP stream with its writer process replaced by one that only reads the pipe."""
    import weakref

    from cosim.viewers import mcapfile

    class PipeOnly(mcapfile.McapStream):
        def _spawn(self) -> None:
            if self.child is None:
                read_only = ["sh", "-c", "cat > /dev/null"]
                self.child = subprocess.Popen(read_only, stdin=subprocess.PIPE,
                                              stdout=subprocess.PIPE)  # fmt: skip
                self._pipe = self.child.stdin.fileno()
                mcapfile._widen(self._pipe)
                weakref.finalize(self, mcapfile._release, self.child)

    return PipeOnly(path)


def size(path: Path) -> int:
    if path.is_dir():
        return sum(f.stat().st_size for f in path.iterdir())
    return path.stat().st_size


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def process_start(rec) -> tuple[float, float]:
    """The writer process of ``cosim run --format mcap`` (:func:`child_main`, its
    environment), spawned and fed the columns, 1 000 rows and the end: (wall s, CPU s)."""
    from cosim.viewers.mcapfile import FRAME, child_env

    end = json.dumps({"meta": rec.meta, "end": 0.0, "times": [0.0], "strings": {},
                      "summary": None}, default=str).encode()  # fmt: skip
    rows = rec.rows[:1000].tobytes()
    with tempfile.TemporaryDirectory() as tmp:
        head = json.dumps({"path": str(Path(tmp) / "start.mcap"), "columns": rec.columns,
                           "meta": rec.meta}, default=str).encode()  # fmt: skip
        cpu, t0 = children_cpu(), time.perf_counter()
        child = subprocess.Popen([sys.executable, "-m", "cosim.viewers.mcapfile"],
                                 stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL, env=child_env())  # fmt: skip
        for kind, data in ((b"H", head), (b"R", rows), (b"E", end)):
            child.stdin.write(FRAME.pack(kind, len(data)) + data)
        child.stdin.close()
        if child.wait(timeout=120) != 0:
            raise SystemExit(f"the MCAP writer process failed ({child.returncode})")
        return time.perf_counter() - t0, children_cpu() - cpu


def end_to_end(args, rounds: int) -> None:
    """``cosim run`` itself, CSV and MCAP alternately (its own process: the writer process
    started before the scenario and the run's modules load, ``mcapfile.prestart``): run.json's
    stepping time and the whole command's wall time, medians."""
    got: dict[str, list[tuple[float, float]]] = {"csv": [], "mcap": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            for fmt in ("csv", "mcap") if r % 2 == 0 else ("mcap", "csv"):
                out = Path(tmp) / f"{fmt}{r}"
                cmd = [sys.executable, "-m", "cosim.cli", "run", args.scenario, "--backend",
                       args.backend, "--no-plots", "--publish-every", "0", "--no-progress",
                       "--format", fmt, "--out", str(out)]  # fmt: skip
                if args.stop_time:
                    cmd += ["--stop-time", str(args.stop_time)]
                t0 = time.perf_counter()
                done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                      text=True, timeout=600, check=False)  # fmt: skip
                wall = time.perf_counter() - t0
                if done.returncode != 0:
                    raise SystemExit(f"cosim run --format {fmt} failed: {done.stderr[-400:]}")
                meta = json.loads((out / "run.json").read_text())
                got[fmt].append((float(meta["wall_time"]), wall))
    med = {f: [statistics.median(x[k] for x in v) for k in (0, 1)] for f, v in got.items()}
    print(f"cosim run end to end (medians of {rounds}): stepping csv {med['csv'][0]:.3f} s, mcap "
          f"{med['mcap'][0]:.3f} s ({med['mcap'][0] / med['csv'][0]:.2f}x); the command csv "
          f"{med['csv'][1]:.3f} s, mcap {med['mcap'][1]:.3f} s")  # fmt: skip


def parts(rec, repeat: int) -> None:
    """The writer's CPU per row by part (see the module docstring)."""
    import foxglove
    import foxglove.mcap as fg_mcap
    import numpy as np

    from cosim.runfolder import format_json
    from cosim.viewers.channels import FoxgloveChannels
    from cosim.viewers.content import log_times
    from cosim.viewers.mcapfile import COMPRESSIONS, McapFile, write_options

    rows = rec.rows
    n = len(rows)
    blocks = [rows[k : k + 1000] for k in range(0, n, 1000)]
    cpu = time.process_time
    out: dict[str, list[float]] = {}
    sizes: dict[str, int] = {}

    def took(name: str, seconds: float) -> None:
        out.setdefault(name, []).append(seconds / n * 1e6)

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "parts.mcap"
        for _ in range(repeat):
            ch = FoxgloveChannels(foxglove.Context(), rec.columns, rec.meta)
            c = cpu()
            texts = [format_json(b, ch._program) for b in blocks]
            took("C formatter (component messages)", cpu() - c)
            c = cpu()
            msgs = [bytes(t).split(b"\n") for t in texts]
            took("cut into bytes, one a message", cpu() - c)
            for comp in COMPRESSIONS:
                context = foxglove.Context()
                ch = FoxgloveChannels(context, rec.columns, rec.meta)
                options = write_options(fg_mcap, compression=comp)
                writer = foxglove.open_mcap(path, allow_overwrite=True, context=context,
                                            writer_options=options)  # fmt: skip
                chans = [o.channel for o in ch._json_outs]
                log = type(chans[0]).log
                args = []
                for b, m in zip(blocks, msgs, strict=True):
                    ns = np.repeat(log_times(b[:, 0]), len(chans)).tolist()
                    args.append((chans * len(b), m, ns))
                c = cpu()
                for cs, m, ns in args:
                    deque(map(log, cs, m, ns), maxlen=0)
                    writer.flush()
                took(f"SDK log + MCAP writer, {comp} chunks", cpu() - c)
                if comp == "zstd":  # the 3D topics, on the same writer
                    ch._start(rows)
                    ch._first = False
                    c = cpu()
                    for b in blocks:
                        ch._vehicle_rows(b, log_times(b[:, 0]).tolist())
                    took("3D topics (tf, poses, error, scene, path)", cpu() - c)
                writer.close()
            for comp in COMPRESSIONS:  # the whole writer, as the writer process runs it
                f = McapFile(path, rec.columns, rec.meta, compression=comp)
                f.begin(rec.meta)
                c = cpu()
                for b in blocks:
                    f.rows(b, flush=True)
                took(f"the whole writer ({comp})", cpu() - c)
                f.close()
                sizes[comp] = path.stat().st_size
    print(f"where the MCAP writer's time goes ({n} rows, CPU us per row, median of {repeat}):")
    for name, v in out.items():
        print(f"  {name:44s} {statistics.median(v):6.2f}")
    print("  file: " + ", ".join(f"{c} {sizes[c] / 1e6:.2f} MB" for c in sizes))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="quad_cube")
    ap.add_argument("--rounds", type=int, default=2, help="runs of each format")
    ap.add_argument("--repeat", type=int, default=3, help="passes of each writer part")
    ap.add_argument("--cli-rounds", type=int, default=2, help="cosim run's of each format")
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
    load0 = os.getloadavg()
    print(f"{sc.name}: {sc.n_steps} steps of {sc.step:g} s, backend {args.backend}, load "
          f"average {load0[0]:.2f} on {os.cpu_count()} cores")  # fmt: skip
    results: dict[str, list[tuple[float, float, float, int]]] = {f: [] for f in FORMATS}
    with RunSession(sc) as session, tempfile.TemporaryDirectory() as tmp:
        session.run(backend=args.backend, publish_every=0, run_id="warm-up")
        for r in range(args.rounds):
            order = FORMATS[r % len(FORMATS) :] + FORMATS[: r % len(FORMATS)]
            for fmt in order:
                out = Path(tmp) / f"{fmt}{r}"
                kind = fmt.split("-")[0]
                sink = ResultsStream(out, format=kind)
                if fmt == "mcap-none":
                    sink.stream.compression = "none"
                elif fmt == "mcap-pipe":
                    sink.stream = pipe_only(sink.path)
                cpu0 = children_cpu()
                t0 = time.perf_counter()
                rec = session.run(backend=args.backend, publish_every=0, run_id=f"{fmt}{r}",
                                  sinks=[sink])  # fmt: skip
                sink.close(rec)
                done = time.perf_counter() - t0
                cpu = sink.stream.writer_cpu + children_cpu() - cpu0  # + the writer process
                n = size(out / NAMES[kind])  # (mcap-pipe: the empty file)
                results[fmt].append((rec.wall_time, done, cpu, n))
                print(f"  {fmt:9s} stepping {rec.wall_time:7.3f} s, file complete after "
                      f"{done:7.3f} s, writer CPU {cpu:6.3f} s, {n / 1e6:8.3f} MB")  # fmt: skip
    load1 = os.getloadavg()
    med = {f: statistics.median(x[0] for x in v) for f, v in results.items()}
    cpu = {f: statistics.median(x[2] for x in v) for f, v in results.items()}
    sizes = {f: v[-1][3] for f, v in results.items()}
    print(f"medians of {args.rounds} ({len(rec.rows)} rows; load average {load0[0]:.2f} before, "
          f"{load1[0]:.2f} after):")  # fmt: skip
    print("format     stepping  / csv   writer CPU   size      / parquet")
    for f in FORMATS:
        print(f"{f:9s}  {med[f]:7.3f} s  {med[f] / med['csv']:5.2f}x  {cpu[f]:7.3f} s  "
              f"{sizes[f] / 1e6:7.3f} MB  {sizes[f] / sizes['parquet']:5.2f}x")  # fmt: skip
    print("(mcap-pipe: the writer CPU is the run's writer thread and cat's)")
    starts = [process_start(rec) for _ in range(3)]
    wall, start_cpu = (statistics.median(x[k] for x in starts) for k in (0, 1))
    print(f"the MCAP writer process's start (spawned, the columns, 1 000 rows, the end; median "
          f"of 3): {wall:.3f} s wall, {start_cpu:.3f} s CPU")  # fmt: skip
    parts(rec, args.repeat)
    if args.cli_rounds > 0:
        end_to_end(args, args.cli_rounds)
    ratio = med["mcap"] / med["csv"]
    print(f"mcap stepping cost / csv: {ratio:.2f}x (goal <= 1.1x: "
          f"{'met' if ratio <= 1.1 else 'NOT met'}); load average now "
          f"{os.getloadavg()[0]:.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
