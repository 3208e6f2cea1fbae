"""The crane FMU against the model it packages: Figure 6's bang-bang run, once through
``simulate_feedforward`` and once through the ``crane`` FMU (FMI 2.0 co-simulation, built from
the current sources when missing or stale, into the folder ``cosim run`` builds its FMUs in,
loaded from the FMU extraction cache and stepped by fmpy with the same held inputs).

The two must agree to rounding: the FMU is the same model behind the FMI interface, so any
difference would be a packaging error (parameters, input timing, outputs).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim.crane_table import drive_inputs, sample_grid
from cosim.fmi.catalogue import DEFAULT_FMU_DIR, build_fmus

from .cranecases import trajectory_case
from .document import Table, Text, num

TITLE = "The crane FMU against the crane model (Figure 6's bang-bang run)"
NEEDS: tuple[str, ...] = ()
OUTPUTS = ("x_rail", "y_cart", "theta", "payload_x", "payload_y")


def _case(ctx):
    return trajectory_case(ctx.setup, "bang_bang", 1.0, series=True)


def cases(ctx):
    return [_case(ctx)]


@dataclass
class Data:
    steps: int
    differences: dict[str, tuple[float, float]]  # output -> (max |FMU − model|, max |model|)
    fmi: str


def run_fmu(case, fmu_dir: str | Path = DEFAULT_FMU_DIR) -> tuple[np.ndarray, dict, str]:
    """Step the crane FMU (built into ``fmu_dir`` when missing or stale) over the case's grid
    with the inputs simulate_feedforward holds."""
    from cosim.fmi import FmuInstance

    path = build_fmus(fmu_dir, ["crane"])["crane"]
    n_move, t = sample_grid(case.profile.duration, case.dt, case.settle, case.dt_settle)
    u = drive_inputs(case.profile, t[:n_move], t.size)
    held = 0.5 * (u[1:] + u[:-1])
    p = case.params
    parameters = {"mode": 0, "length0": p.length, "max_substep": p.max_substep,
                  "gravity": p.gravity}  # fmt: skip
    out = {k: np.empty(t.size) for k in OUTPUTS}
    with FmuInstance(path, "crane", parameters, start_time=float(t[0])) as fmu:
        for k, v in zip(OUTPUTS, fmu.get(OUTPUTS), strict=True):
            out[k][0] = v
        for i in range(t.size - 1):
            fmu.step(float(t[i + 1] - t[i]), {"ax": case.dx * held[i], "ay": case.dy * held[i]})
            for k, v in zip(OUTPUTS, fmu.get(OUTPUTS), strict=True):
                out[k][i + 1] = v
        fmi = f"FMI {fmu.md.fmiVersion}, {fmu.md.modelName}"
    return t, out, fmi


def compute(ctx) -> Data:
    case = _case(ctx)
    model = ctx.result(case).series
    t, fmu, fmi = run_fmu(case)
    if t.size != model["t"].size:
        raise RuntimeError(f"FMU run has {t.size} samples, the model run {model['t'].size}")
    diffs = {k: (float(np.max(np.abs(fmu[k] - model[k]))), float(np.max(np.abs(model[k]))))
             for k in OUTPUTS}  # fmt: skip
    return Data(t.size - 1, diffs, fmi)


def render(ctx, data: Data) -> list:
    rows = tuple((k, num(d), num(m)) for k, (d, m) in data.differences.items())
    return [
        Text(
            f"{data.fmi}: {data.steps} communication steps, the drive accelerations of "
            "Figure 6's bang-bang move held over each step exactly as `simulate_feedforward` "
            "holds them."
        ),  # fmt: skip
        Table(
            ("output", "max |FMU − model|", "max |model|"),
            rows,
            "The crane FMU reproduces the model API",
        ),  # fmt: skip
    ]
