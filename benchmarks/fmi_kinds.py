"""The host's cost per FMU kind, each against its anchor measured in the same run.

    .venv/bin/python benchmarks/fmi_kinds.py [--repeat 7] [--reference-fmus DIR]

1. Model exchange with CVODE (rtol 1e-6, output every 10 ms, 10 s): the host
   (``cosim.fmi.FmuInstance`` with ``interface="me"``: bind, one ``do_step`` per communication
   point) against FMPy's ``simulate_fmu(fmi_type="ModelExchange", solver="CVode")`` on the same
   FMU, tolerance and output interval (both include loading and instantiation). FMUs: the
   project's test models ``bouncing_ball`` and ``stiff`` (Van der Pol, mu = 1000), FMI 2.0
   and 3.0; with ``--reference-fmus DIR`` also ``DIR/fmi{2,3}/{BouncingBall,VanDerPol}.fmu``
   (the Modelica Reference-FMUs, built elsewhere). Goal: <= 0.5x.
2. One co-simulation step (set input, doStep, get output) of the project's ``gain`` FMU as
   FMI 3.0 against the same model as FMI 2.0 (goal <= 1.2x).

Medians of ``--repeat`` runs; ratios < 1 mean the host is faster. Numbers depend on the
machine's load: read the ratios, which are taken in one run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from cosim.fmi import FmuInstance  # noqa: E402
from cosim.fmi.catalogue import build_fmus  # noqa: E402
from cosim.fmus.testmodels.build import build_test_fmu  # noqa: E402
from cosim.spec.solver import SolverSpec  # noqa: E402

STOP, H, RTOL = 10.0, 0.01, 1e-6


def _median(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def host_me(path: Path, outputs: list[str]) -> None:
    with FmuInstance(path, "m", interface="me", solver=SolverSpec(rtol=RTOL),
                     stop_time=STOP) as f:  # fmt: skip
        f.bind([], outputs)
        for k in range(round(STOP / H)):
            f.do_step(k * H, H, [])


def fmpy_me(path: Path) -> None:
    from fmpy import simulate_fmu

    simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=RTOL,
                 output_interval=H, stop_time=STOP)  # fmt: skip


def cs_step_us(path: Path, steps: int = 20000) -> float:
    with FmuInstance(path, "g", {"k": 2.0}, logging=False) as f:
        f.bind(["u"], ["y"])
        do = f.do_step
        t0 = time.perf_counter()
        for k in range(steps):
            do(k * 1e-3, 1e-3, (1.0,))
        return (time.perf_counter() - t0) / steps * 1e6


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--reference-fmus", type=Path, help="folder with fmi2/ and fmi3/ FMUs")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        fmus = [(f"{m} (FMI {v})", build_test_fmu(m, v, out), outs)
                for m, outs in (("bouncing_ball", ["h", "v"]), ("stiff", ["x0", "x1"]))
                for v in (2, 3)]  # fmt: skip
        if args.reference_fmus:
            for v in (2, 3):
                for m, outs in (("BouncingBall", ["h", "v"]), ("VanDerPol", ["x0", "x1"])):
                    path = args.reference_fmus / f"fmi{v}" / f"{m}.fmu"
                    if path.is_file():
                        fmus.append((f"{m} (FMI {v}, Reference-FMUs)", path, outs))
        print(f"model exchange, CVODE rtol {RTOL:g}, {STOP:g} s, output every {H:g} s "
              f"(median of {args.repeat}):")  # fmt: skip
        print(f"  {'FMU':38s} {'host s':>9s} {'FMPy s':>9s} {'ratio':>7s}")
        for name, path, outs in fmus:
            ours = _median(lambda: host_me(path, outs), args.repeat)  # noqa: B023
            theirs = _median(lambda: fmpy_me(path), args.repeat)  # noqa: B023
            print(f"  {name:38s} {ours:9.4f} {theirs:9.4f} {ours / theirs:7.2f}")
        two = build_fmus(out / "fmus", ["gain"])["gain"]
        three = build_fmus(out / "fmus", ["gain"], fmi_version=3)["gain"]
        a = statistics.median(cs_step_us(two) for _ in range(args.repeat))
        b = statistics.median(cs_step_us(three) for _ in range(args.repeat))
        print(f"co-simulation step of gain: FMI 2.0 {a:.2f} us, FMI 3.0 {b:.2f} us, "
              f"ratio {b / a:.2f} (goal <= 1.2)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
