"""Wall time of the whole `cosim run` command on the default mission (quad_cube, plots on)
against its goal: at most 1.5 times its stepping time plus 0.5 s, the stepping time being the
master's own wall time of the same run (``wall_time`` in run.json: instantiating the FMUs and
stepping them). Several runs; with ``--against DIR`` (the source tree of another revision of
this project, e.g. ``git archive <commit> | tar -x -C DIR`` with the built extension modules
``cosim/_core.abi3.so`` and ``cosim/_rowformat.abi3.so`` copied in) the runs of both are taken
in turn, so that a drift of the machine's speed hits both alike. Each tree uses the FMUs of its
own ``build/fmus`` (built by its first, uncounted run when missing or out of date).

    python benchmarks/run_speed.py [--runs 5] [--against DIR] [--format csv|parquet]
                                   [--backend python|native] [--publishing]

Printed per command: the median (min, max) of the whole command's wall time, of the stepping
time, of the time outside stepping (start-up before it, the summary and the plots after it),
of the CPU time of all its processes, and the median of the per-run ratio whole / goal (<= 1
meets the goal); with ``--against``, the pairwise ratio of this checkout's whole time to the
other's. The machine may be shared: the load average is printed beside the figures. The CPU
time counts the processes the command does not wait for as well (the plot worker, which ends
by itself once it has answered): on Linux this process is made their reaper
(``PR_SET_CHILD_SUBREAPER``) and waits for them after each run; elsewhere only the processes
the command waited for are counted.

``--publishing``: the cost of publishing the signals on the bus instead. Each round runs the
command (plots off, so that the plot worker does not share the cores with the stepping) with
the scenario's publishing and with ``--publish-every 0``, in turn, of this checkout (and of
``--against DIR``); printed: the stepping times and the pairwise ratio publishing / not
publishing of the stepping (goal for the native backend: <= 1.10, publishing at most 10 % of
the stepping).

The interpreter writes its bytecode caches into a temporary folder (``PYTHONPYCACHEPREFIX``)
during the first, uncounted run of each command: what an installed package has, even when the
environment sets ``PYTHONDONTWRITEBYTECODE``. The runs publish on a bus of their own (a
temporary ``COSIM_BUS_DIR``): no other process of the user on this machine receives them.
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
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOAL_FACTOR, GOAL_OFFSET = 1.5, 0.5  # whole <= 1.5 * stepping + 0.5 s


def subreaper() -> bool:
    """This process made the reaper of its descendants' orphans (Linux's
    ``PR_SET_CHILD_SUBREAPER``): a process the command does not wait for becomes a child of
    this one when the command ends, and ``reap`` waits for it (its CPU time counted then)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(36, 1, 0, 0, 0) == 0  # 36: PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        return False


def reap(timeout: float = 30.0) -> None:
    """Wait for every child left (the orphans of the command just run), for ``timeout`` s at
    most (a process that stays longer is left to run, its CPU time not counted)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:  # children left, none ended yet
            time.sleep(0.002)


def one_run(tree: Path, out: Path, extra: list[str], tmp: Path) -> tuple[float, float, float]:
    """(whole command s, stepping s, CPU s of the command and all its processes: those it did
    not wait for too where ``subreaper`` took effect) of one `cosim run` of the source tree
    ``tree``."""
    env = dict(os.environ, TMPDIR=str(tmp), PYTHONPATH=str(tree), COSIM_BUS_DIR=str(tmp / "bus"),
               PYTHONPYCACHEPREFIX=str(tmp / "pycache"))  # fmt: skip
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    cmd = [sys.executable, "-m", "cosim.cli", "run", "--out", str(out),
           "--fmu-dir", str(tree / "build" / "fmus"), *extra]  # fmt: skip
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    r = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    whole = time.perf_counter() - start
    reap()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} (in {tree}) failed ({r.returncode}): "
                         f"{r.stderr.strip()[-500:]}")  # fmt: skip
    stepping = float(json.loads((out / "run.json").read_text())["wall_time"])
    return whole, stepping, cpu


def spread(xs: list[float], unit: str = " s") -> str:
    return f"{statistics.median(xs):.3f}{unit} (min {min(xs):.3f}, max {max(xs):.3f})"


def report(name: str, runs: list[tuple[float, float, float]]) -> list[float]:
    whole = [w for w, _, _ in runs]
    stepping = [s for _, s, _ in runs]
    goal = [GOAL_FACTOR * s + GOAL_OFFSET for s in stepping]
    ratio = [w / g for w, g in zip(whole, goal, strict=True)]
    print(f"  {name}:")
    print(f"    whole command   {spread(whole)}")
    print(f"    stepping        {spread(stepping)}")
    print(f"    outside it      {spread([w - s for w, s, _ in runs])}")
    print(f"    CPU (all processes) {spread([c for _, _, c in runs])}")
    print(f"    goal 1.5 x stepping + 0.5 s: {spread(goal)}; whole / goal "
          f"{spread(ratio, '')} ({'meets' if statistics.median(ratio) <= 1 else 'misses'} "
          "it at the median)")  # fmt: skip
    return whole


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="runs of each command (default 5)")
    ap.add_argument("--against", type=Path, metavar="DIR", help="another revision's source tree")
    ap.add_argument("--format", choices=("csv", "parquet"), default=None,
                    help="--format of this checkout's runs (default: its default)")  # fmt: skip
    ap.add_argument("--backend", choices=("python", "native"), default=None,
                    help="--backend of every run (default: cosim run's default)")  # fmt: skip
    ap.add_argument("--publishing", action="store_true",
                    help="the stepping with the scenario's publishing against --publish-every "
                    "0, plots off (see the module docstring)")  # fmt: skip
    args = ap.parse_args()
    if args.runs < 1:
        raise SystemExit(f"--runs must be >= 1, got {args.runs}")
    if args.against is not None and not (args.against / "cosim" / "cli.py").is_file():
        raise SystemExit(f"--against {args.against}: not a source tree of this project")
    backend = ["--backend", args.backend] if args.backend else []
    extra = [*(["--format", args.format] if args.format else []), *backend]
    trees = [("this checkout", ROOT, extra)]
    if args.against is not None:
        trees.append((f"against {args.against}", args.against.resolve(), backend))
    if args.publishing:  # each command publishing, then not publishing
        off = ["--publish-every", "0"]
        trees = [(f"{name}, {what}", tree, [*flags, "--no-plots", *more])
                 for name, tree, flags in trees
                 for what, more in (("publishing", []), ("--publish-every 0", off))]  # fmt: skip
    results: dict[str, list[tuple[float, float, float]]] = {name: [] for name, _, _ in trees}
    all_cpu = subreaper()
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="cosim-run-speed-") as tmp:
        for _, tree, flags in trees:  # one run each not counted: the FMUs built, caches warm
            one_run(tree, Path(tmp) / "warm", flags, Path(tmp))
        for i in range(args.runs):  # in turn, every other round in the reverse order
            for j, (name, tree, flags) in enumerate(trees if i % 2 == 0 else trees[::-1]):
                out = Path(tmp) / f"run{i}-{j}-{tree.name}"
                results[name].append(one_run(tree, out, flags, Path(tmp)))
    backend_note = f", --backend {args.backend}" if args.backend else ""
    plots = "plots off" if args.publishing else "plots on"
    print(
        f"cosim run (quad_cube, {plots}{backend_note}), "
        f"{args.runs} runs each; load "
        f"{load_start:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, "
        f"{os.cpu_count()} cores"
        + ("" if all_cpu else "; CPU: the processes each command waited for only")
    )
    wholes = [report(name, results[name]) for name, _, _ in trees]
    if args.publishing:
        for i in range(0, len(trees), 2):
            on, off = results[trees[i][0]], results[trees[i + 1][0]]
            pairs = [a[1] / b[1] for a, b in zip(on, off, strict=True)]
            print(f"  {trees[i][0].rsplit(', ', 1)[0]}: stepping publishing / not publishing, "
                  f"pairwise: {spread(pairs, '')} (goal <= 1.10: publishing at most 10 % of "
                  f"the stepping; {'met' if statistics.median(pairs) <= 1.10 else 'missed'} "
                  "at the median)")  # fmt: skip
    elif len(wholes) == 2:
        pairs = [a / b for a, b in zip(wholes[0], wholes[1], strict=True)]
        print(f"  this checkout / the other, whole command, pairwise: {spread(pairs, '')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
