"""Reference results beside each native FMU, in the FMI cross-check layout.

``python -m cosim.fmus.cross_check OUT`` builds the FMUs and writes, for each kind,

    OUT/2.0/cs/<platform>/cosim-smooth/<version>/<kind>/
        <kind>.fmu          the FMU
        <kind>_ref.opt      StartTime, StopTime, StepSize, RelTol
        <kind>_in.csv       the inputs (FMUs with inputs), time first
        <kind>_ref.csv      the reference results: every output, time first

so that another tool can check it reproduces them (the FMI cross-check rules: default
parameters, the inputs from ``_in.csv``, communication step ``StepSize``). The results are
those of FMPy's ``simulate_fmu`` here, which equal the project's own master bit for bit.
"""

from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path

import numpy as np

from cosim import _csources

TOOL, VERSION = "cosim-smooth", "0.1.0"


def _inputs(kind: str, t: np.ndarray) -> dict[str, np.ndarray] | None:
    """The input signals of a kind's reference experiment (None: no inputs)."""
    if kind == "bldc_motor":  # ESC speed steps from rest
        return {"omega_ref": np.where(t < 0.2, 400.0, 700.0), "voltage": np.zeros_like(t)}
    if kind == "multirotor_body":  # near hover, rotor 1 faster: a slow yaw and roll
        hover = 757.4823462630856
        return {f"omega_{i}": np.full_like(t, hover * (1.01 if i == 1 else 1.0))
                for i in range(1, 7)}  # fmt: skip
    if kind == "controller":  # a 1 m step of the reference height, body at rest at 0
        return {"z_ref": np.ones_like(t), "qw": np.ones_like(t)}
    if kind == "crane":  # a smooth back-and-forth acceleration of the rail
        return {"ax": 0.5 * np.sin(2.0 * math.pi * t / 2.0), "ay": np.zeros_like(t),
                "ar": np.zeros_like(t)}  # fmt: skip
    if kind == "gain":  # a unit sine through the default gain (y = u)
        return {"u": np.sin(2.0 * math.pi * t)}
    if kind == "sensors":  # level, at rest, then a climb at 1 m/s (seeded default noise)
        return {"qw": np.ones_like(t), "sfz": np.full_like(t, 9.81), "z": np.where(t < 0.5, 0.0,
                t - 0.5), "vz": np.where(t < 0.5, 0.0, 1.0)}  # fmt: skip
    return None


#: kind -> (stop time, step) of the reference experiment
EXPERIMENTS = {
    "trajectory": (17.0, 0.01),  # the first 17 s of the cube mission (the FMU's default)
    "bldc_motor": (0.5, 1e-3),
    "multirotor_body": (1.0, 1e-3),
    "controller": (0.2, 1e-3),
    "crane": (4.0, 1e-3),
    "gain": (1.0, 1e-2),
    "sensors": (1.0, 1e-3),
}
#: kinds without a reference experiment: px4_bridge needs a live PX4 peer (its results depend
#: on PX4's answers and the wall clock); table plays the CSV file its `file` parameter names,
#: and with the default parameters (no file) every output is 0; wind has no inputs and with
#: its default parameters (calm) every output is 0 too
NO_EXPERIMENT = ("px4_bridge", "table", "wind")


def write_cross_check(out, fmus: dict[str, Path]) -> dict[str, Path]:
    """Write the cross-check folders of ``fmus`` (``{kind: fmu path}``) under ``out``;
    returns ``{kind: folder}``."""
    from fmpy import read_model_description, simulate_fmu
    from fmpy.util import write_csv

    folders = {}
    for kind, fmu in fmus.items():
        if kind in NO_EXPERIMENT:
            continue
        stop, step = EXPERIMENTS[kind]
        folder = Path(out) / "2.0" / "cs" / _csources.fmi_platform() / TOOL / VERSION / kind
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copy(fmu, folder / f"{kind}.fmu")
        (folder / f"{kind}_ref.opt").write_text(
            f"StartTime, 0.0\nStopTime, {stop!r}\nStepSize, {step!r}\nRelTol, 1e-06\n"
        )
        t = np.arange(int(round(stop / step)) + 1) * step
        signals = _inputs(kind, t)
        inputs = None
        if signals is not None:
            inputs = np.rec.fromarrays([t, *signals.values()], names=["time", *signals])
            write_csv(folder / f"{kind}_in.csv", inputs)
        md = read_model_description(str(fmu))
        outputs = [v.name for v in md.modelVariables
                   if v.causality == "output" and v.type == "Real"]  # fmt: skip
        result = simulate_fmu(str(fmu), stop_time=stop, step_size=step, output_interval=step,
                              input=inputs, output=outputs)  # fmt: skip
        write_csv(folder / f"{kind}_ref.csv", result)
        folders[kind] = folder
    return folders


def main(argv: list[str] | None = None) -> int:
    """``python -m cosim.fmus.cross_check OUT``."""
    from .build import FmuBuildError, ensure_built

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m cosim.fmus.cross_check OUT", file=sys.stderr)
        return 2
    try:
        fmus = ensure_built(Path(args[0]) / ".fmus")
    except FmuBuildError as exc:
        print(f"cosim.fmus.cross_check: error: {exc}", file=sys.stderr)
        return 1
    for kind, folder in write_cross_check(args[0], fmus).items():
        print(f"{kind}: {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
