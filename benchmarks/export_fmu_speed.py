"""Speed of the exported co-simulation FMU (`cosim export-fmu`) against `cosim run --backend
native` on the same machine, in one run (the runs alternate, so a drift of a shared machine's
speed hits both alike).

1. quad_cube exported, run in fmusim (``$FMUSIM`` or on PATH; the Modelica Reference-FMUs'
   simulator) at the scenario's step, every step written to its CSV as `cosim run` writes
   results.csv: its steps per second over its whole wall time, against `cosim run quad_cube
   --backend native`'s over its stepping time (run.json ``wall_time``: instantiating and
   stepping the FMUs) and over its whole command. Goal: fmusim >= 0.9x the native stepping.
2. The container's own stepping (one fmi2DoStep over the whole mission, called through
   ctypes) against the native run's stepping.
3. --threads: quad_cube as exported with 1 and 2 threads, with the motors' internal substep
   (``motor_*.max_substep``) from the shipped 0.25 ms down to make the FMUs heavier; steps per
   second of each and the ratio 2 threads / 1 thread (> 1: the threads pay).

    python benchmarks/export_fmu_speed.py [--runs 3] [--skip-threads]

The load average is printed beside the figures (the machine may be shared).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cosim.export_fmu import export_fmu
from cosim.fmi.cache import extracted
from cosim.run import RunSession
from cosim.spec import load_scenario
from cosim.spec.build import with_settings


def export(sc, out: Path, threads: int = 1) -> Path:
    with RunSession(sc) as session:
        return export_fmu(session.sc, session.fmu_paths, session.descriptions, out,
                          threads=threads)  # fmt: skip


def native_run(out: Path, scenario: str = "quad_cube") -> tuple[float, float]:
    """(whole command s, stepping s) of one `cosim run --backend native`."""
    cmd = [sys.executable, "-m", "cosim.cli", "run", scenario, "--backend", "native",
           "--out", str(out)]  # fmt: skip
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    whole = time.perf_counter() - start
    return whole, float(json.loads((out / "run.json").read_text())["wall_time"])


def fmusim_run(fmusim: str, fmu: Path, out: Path, step: float) -> float:
    cmd = [fmusim, "--interface-type", "cs", "--output-interval", repr(step),
           "--output-file", str(out), str(fmu)]  # fmt: skip
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - start


LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_char_p)  # fmt: skip


class Callbacks(ctypes.Structure):
    _fields_ = [("logger", LOGGER), ("allocate", ctypes.c_void_p), ("free", ctypes.c_void_p),
                ("step_finished", ctypes.c_void_p), ("env", ctypes.c_void_p)]  # fmt: skip


def inner_rate(fmu: Path, steps: int, chunk: int, h: float) -> float:
    """Communication steps per second of the container's own loop: fmi2DoStep of ``chunk``
    steps at a time, ``steps`` in all, called through ctypes."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    folder = extracted(fmu)
    lib = ctypes.CDLL(
        str(folder / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so")
    )
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2Instantiate.argtypes = [
        ctypes.c_char_p,
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_char_p,
        ctypes.c_void_p,
        ctypes.c_int,
        ctypes.c_int,
    ]
    lib.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    for f in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2FreeInstance"):
        getattr(lib, f).argtypes = [ctypes.c_void_p]
    lib.fmi2SetupExperiment.argtypes = [
        ctypes.c_void_p,
        ctypes.c_int,
        ctypes.c_double,
        ctypes.c_double,
        ctypes.c_int,
        ctypes.c_double,
    ]
    keep = LOGGER(lambda *a: None)
    cb = Callbacks(keep, None, None, None, None)
    c = lib.fmi2Instantiate(b"bench", 1, md.guid.encode(), (folder / "resources").as_uri().encode(),
                            ctypes.byref(cb), 0, 0)  # fmt: skip
    assert c, "fmi2Instantiate failed"
    assert lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == 0
    assert lib.fmi2EnterInitializationMode(c) == 0 and lib.fmi2ExitInitializationMode(c) == 0
    start = time.perf_counter()
    for k in range(0, steps, chunk):
        assert lib.fmi2DoStep(c, k * h, chunk * h, 1) == 0, k
    dt = time.perf_counter() - start
    lib.fmi2FreeInstance(c)
    return steps / dt


def med(xs: list[float]) -> str:
    return f"{statistics.median(xs):,.0f} (min {min(xs):,.0f}, max {max(xs):,.0f})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--skip-threads", action="store_true")
    args = ap.parse_args(argv)
    fmusim = os.environ.get("FMUSIM") or shutil.which("fmusim")
    sc = load_scenario("quad_cube")
    n, h = sc.n_steps, sc.step
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="export-bench-") as tmp:
        tmp = Path(tmp)
        fmu = export(sc, tmp / "quad_cube.fmu")
        whole, stepping, sim, inner = [], [], [], []
        for r in range(args.runs):
            w, s = native_run(tmp / f"native{r}")
            whole.append(n / w)
            stepping.append(n / s)
            if fmusim:
                sim.append(n / fmusim_run(fmusim, fmu, tmp / f"fmusim{r}.csv", h))
            inner.append(inner_rate(fmu, n, 1000, h))
        print(f"quad_cube, {n} steps of {h:g} s, {args.runs} runs, steps per second (median):")
        print(f"  cosim run --backend native, stepping:      {med(stepping)}")
        print(f"  cosim run --backend native, whole command: {med(whole)}")
        if sim:
            ratio = statistics.median(a / b for a, b in zip(sim, stepping, strict=True))
            print(f"  fmusim (exported, every step to CSV):      {med(sim)}")
            print(f"  fmusim / native stepping: {ratio:.2f}x (goal >= 0.9x: "
                  f"{'met' if ratio >= 0.9 else 'NOT met'})")  # fmt: skip
            ratio_w = statistics.median(a / b for a, b in zip(sim, whole, strict=True))
            print(f"  fmusim / native whole command: {ratio_w:.2f}x")
        else:
            print("  fmusim: not found (set FMUSIM or put it on PATH)")
        ratio_i = statistics.median(a / b for a, b in zip(inner, stepping, strict=True))
        print(f"  container's loop (doStep of 1 s):          {med(inner)} = "
              f"{ratio_i:.2f}x native stepping")  # fmt: skip
        if args.skip_threads:
            return 0
        print("--threads (the first 2 s of quad_cube, doStep of 0.5 s), steps per second:")
        print("  motor max_substep   1 thread   2 threads   2/1")
        for sub in (2.5e-4, 2e-5, 5e-6, 2e-6):
            heavy = with_settings(sc, {"motor_*.max_substep": sub}, origin="benchmark")
            one = export(heavy, tmp / f"t1_{sub}.fmu", threads=1)
            two = export(heavy, tmp / f"t2_{sub}.fmu", threads=2)
            steps = 2000
            r1, r2 = [], []
            for _ in range(args.runs):
                r1.append(inner_rate(one, steps, 500, h))
                r2.append(inner_rate(two, steps, 500, h))
            ratio = statistics.median(b / a for a, b in zip(r1, r2, strict=True))
            print(f"  {sub:>12.2e} s   {statistics.median(r1):>9,.0f}  "
                  f"{statistics.median(r2):>10,.0f}   {ratio:.2f}x")  # fmt: skip
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
