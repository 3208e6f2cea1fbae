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
3. Beside it, FMPy's container FMU (``fmpy.container_fmu``: a configuration and its prebuilt
   binary) of the same FMUs, connections and parameters, with the same three outputs as an
   export of ours: steps per second in fmusim and of the loop alone. (FMPy writes the
   connections' type as "Real" where its binary expects "Float64", counts value reference 0 as
   time and writes no ModelStructure: fixed here as it is built.)
4. --threads: quad_cube as exported with 1 and 2 threads, with the motors' internal substep
   (``motor_*.max_substep``) from the shipped 0.25 ms down to make the FMUs heavier; steps per
   second of each and the ratio 2 threads / 1 thread (> 1: the threads pay).
5. --threads over heavier FMUs: quad_cube with the body and the four motors as model-exchange
   children integrated by the container's rk4 (fmus/master/container_me.c) with ``substeps``
   sub-steps per communication step (each sub-step: 4 derivative evaluations of each of the
   five models; the motors' ESC ticks are time events), substeps from 1 to 64: the weight of
   a communication step grows in proportion while the threads' hand-overs stay two per step.
   1 and 2 threads alternate run by run; the ratio is the median of the runs' ratios. Last,
   the same five integrated by CVODE (rtol 1e-8) instead.

    python benchmarks/export_fmu_speed.py [--runs 3] [--skip-threads] [--threads-only]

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

from cosim.archive import extract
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


def fmpy_container(sc, fmu_paths, descriptions, outputs: list[str], out: Path, tmp: Path) -> Path:
    """FMPy's container FMU of the scenario (Jacobi at its step, parameters as its start
    values, ``outputs`` exposed); see the module docstring for what is fixed."""
    import fmpy.container_fmu as cf
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import (
        CoSimulation,
        DefaultExperiment,
        ModelDescription,
        ModelVariable,
        Unknown,
        write_model_description,
    )

    comps = {c.name: Component(name=c.name, filename=Path(fmu_paths[c.name]),
                               modelDescription=descriptions[c.name])
             for c in sc.components}  # fmt: skip

    def var(comp: str, name: str):
        return next(v for v in descriptions[comp].modelVariables if v.name == name)

    conns = [Connection(startElement=comps[k.source], startConnectors=[var(k.source, k.output)],
                        endElement=comps[k.target], endConnectors=[var(k.target, k.input)])
             for k in sc.connections]  # fmt: skip
    md = ModelDescription(fmiVersion="2.0", modelName=sc.name,
                          instantiationToken="{5f3c2a1e-0000-4000-8000-000000000001}")  # fmt: skip
    md.coSimulation = CoSimulation(modelIdentifier="container_fmu")
    md.coSimulation.fixedInternalStepSize = sc.step
    md.defaultExperiment = DefaultExperiment(startTime="0", stopTime=str(sc.stop_time),
                                             stepSize=str(sc.step))  # fmt: skip
    md.modelVariables.append(ModelVariable(name="time", type="Real", causality="independent",
                                           variability="continuous"))  # fmt: skip
    mappings = {}
    for text in outputs:
        comp, _, name = text.partition(".")
        v = ModelVariable(name=text, type="Real", causality="output", variability="continuous",
                          initial="calculated")  # fmt: skip
        md.modelVariables.append(v)
        mappings[v] = [(comps[comp], var(comp, name))]
    for c in sc.components:
        for k, value in c.parameters.items():
            cv = var(c.name, k)
            v = ModelVariable(name=f"{c.name}.{k}", type=cv.type, causality="parameter",
                              variability="fixed", start=str(value))  # fmt: skip
            md.modelVariables.append(v)
            mappings[v] = [(comps[c.name], cv)]
    md.outputs = [Unknown(variable=v, dependencies=[]) for v in md.modelVariables
                  if v.causality == "output"]  # fmt: skip
    md.initialUnknowns = list(md.outputs)
    config = Configuration(parallelDoStep=False, modelDescription=md,
                           components=list(comps.values()), connections=conns,
                           variableMappings=mappings)  # fmt: skip
    unzip = tmp / "fmpy_container"
    (unzip / "resources").mkdir(parents=True)
    for c in config.components:
        extract(c.filename, unzip / "resources" / c.filename.stem)
    for i, v in enumerate(md.modelVariables):
        v.valueReference = i
    write_model_description(md, unzip / "modelDescription.xml")
    cf.write_configuration(config, unzip / "resources" / "container.json")
    cfg = json.loads((unzip / "resources" / "container.json").read_text())
    renamed = {"Real": "Float64", "Integer": "Int32"}
    for c in cfg["connections"]:
        c["variableType"] = renamed.get(c["variableType"], c["variableType"])
    (unzip / "resources" / "container.json").write_text(json.dumps(cfg, indent=1))
    (unzip / "binaries" / "linux64").mkdir(parents=True)
    shutil.copyfile(Path(cf.__file__).parent / "binaries" / "x86_64-linux" / "container_fmu.so",
                    unzip / "binaries" / "linux64" / "container_fmu.so")  # fmt: skip
    shutil.make_archive(str(tmp / "fmpy_container"), "zip", root_dir=unzip)
    shutil.move(str(tmp / "fmpy_container.zip"), out)
    return out


def threads_section(sc, tmp: Path, runs: int) -> None:
    """4: the shipped quad, its motors made heavier by their internal substep."""
    h = sc.step
    print("--threads (the first 2 s of quad_cube, doStep of 0.5 s), steps per second:")
    print("  motor max_substep   1 thread   2 threads   2/1")
    for sub in (2.5e-4, 2e-5, 5e-6, 2e-6):
        heavy = with_settings(sc, {"motor_*.max_substep": sub}, origin="benchmark")
        one = export(heavy, tmp / f"t1_{sub}.fmu", threads=1)
        two = export(heavy, tmp / f"t2_{sub}.fmu", threads=2)
        steps = 2000
        r1, r2 = [], []
        for _ in range(runs):
            r1.append(inner_rate(one, steps, 500, h))
            r2.append(inner_rate(two, steps, 500, h))
        ratio = statistics.median(b / a for a, b in zip(r1, r2, strict=True))
        print(f"  {sub:>12.2e} s   {statistics.median(r1):>9,.0f}  "
              f"{statistics.median(r2):>10,.0f}   {ratio:.2f}x")  # fmt: skip


#: rk4 sub-steps per communication step of the model-exchange quad, and the steps timed
ME_SUBSTEPS = ((1, 2000), (16, 1000), (64, 1000), (256, 500), (1024, 200), (4096, 100))


def me_threads_section(sc, tmp: Path, runs: int) -> None:
    """5: the body and the motors as model exchange, rk4 with more and more sub-steps."""
    from dataclasses import replace

    from cosim.spec.solver import SolverSpec

    h = sc.step
    print("--threads, quad_cube with the body and the motors as model exchange (rk4), the "
          "first steps, doStep of 0.1 s, steps per second (median):")  # fmt: skip
    print("  substeps   1 thread   2 threads   2/1     us per step (1 thread)")
    for substeps, steps in (*ME_SUBSTEPS, ("cvode", 500)):
        solver = (SolverSpec(rtol=1e-8) if substeps == "cvode" else
                  SolverSpec(name="rk4", substeps=substeps))  # fmt: skip
        comps = tuple(replace(c, interface="me", solver=solver)
                      if c.name == "body" or c.name.startswith("motor_") else c
                      for c in sc.components)  # fmt: skip
        heavy = replace(sc, components=comps)
        one = export(heavy, tmp / f"me1_{substeps}.fmu", threads=1)
        two = export(heavy, tmp / f"me2_{substeps}.fmu", threads=2)
        r1, r2 = [], []
        for _ in range(runs):
            r1.append(inner_rate(one, steps, 100, h))
            r2.append(inner_rate(two, steps, 100, h))
        ratio = statistics.median(b / a for a, b in zip(r1, r2, strict=True))
        print(f"  {substeps:>8}   {statistics.median(r1):>8,.0f}  {statistics.median(r2):>10,.0f}"
              f"   {ratio:.2f}x   {1e6 / statistics.median(r1):>8.1f}")  # fmt: skip


def med(xs: list[float]) -> str:
    return f"{statistics.median(xs):,.0f} (min {min(xs):,.0f}, max {max(xs):,.0f})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--skip-threads", action="store_true")
    ap.add_argument("--threads-only", action="store_true",
                    help="only the --threads measurements (4 and 5)")  # fmt: skip
    args = ap.parse_args(argv)
    if args.threads_only:
        print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
        with tempfile.TemporaryDirectory(prefix="export-bench-") as tmp:
            threads_section(load_scenario("quad_cube"), Path(tmp), args.runs)
            me_threads_section(load_scenario("quad_cube"), Path(tmp), args.runs)
        print(f"load average {os.getloadavg()[0]:.2f}")
        return 0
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
        three = ["body.x", "body.z", "motor_1.omega"]
        with RunSession(sc) as session:
            ours3 = export_fmu(session.sc, session.fmu_paths, session.descriptions,
                               tmp / "ours3.fmu", outputs=three)  # fmt: skip
            theirs = fmpy_container(session.sc, session.fmu_paths, session.descriptions, three,
                                    tmp / "fmpy_container.fmu", tmp)  # fmt: skip
        rows = {"ours": ([], []), "fmpy": ([], [])}
        for r in range(args.runs):
            for key, f in (("ours", ours3), ("fmpy", theirs)):
                if fmusim:
                    rows[key][0].append(n / fmusim_run(fmusim, f, tmp / f"{key}{r}.csv", h))
                rows[key][1].append(inner_rate(f, n, 1000, h))
        print(f"outputs {', '.join(three)} only, steps per second (median):")
        for key, label in (("ours", "cosim export-fmu"), ("fmpy", "FMPy's container FMU")):
            sim_rate = med(rows[key][0]) if rows[key][0] else "(no fmusim)"
            print(f"  {label:<22} fmusim {sim_rate}; its loop {med(rows[key][1])}")
        if rows["ours"][0]:
            ratio = statistics.median(a / b for a, b in zip(*(rows[k][0] for k in rows),
                                                               strict=True))  # fmt: skip
            print(f"  ours / FMPy's in fmusim: {ratio:.2f}x")
        ratio = statistics.median(a / b for a, b in zip(rows["ours"][1], rows["fmpy"][1],
                                                        strict=True))  # fmt: skip
        print(f"  ours / FMPy's, the loop alone: {ratio:.2f}x")
        if args.skip_threads:
            return 0
        threads_section(sc, tmp, args.runs)
        me_threads_section(sc, tmp, args.runs)
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
