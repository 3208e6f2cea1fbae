"""One FMU run alone (``cosim run model.fmu``), as fmusim and ``fmpy simulate`` do: a scenario
of one component made from the FMU's model description.

- the experiment: the FMU's ``DefaultExperiment`` (start time, stop time, step size; no step
  size: (stop - start) / 500, fmusim's default output interval; no stop time: start + 1 s),
  each overridable (``--start-time``, ``--stop-time``, ``--step``);
- every output of the FMU recorded (scalars, Strings beside the numbers; arrays are left out, named
  on stderr by the caller), and whatever ``record`` adds;
- ``start_values``: variable name -> value, any variable FMI lets a master set before
  initialisation (``--set h=2``);
- ``interface`` and ``solver`` as a scenario's ``[components.X]`` says them;
- ``inputs``: a CSV file (time first, then one column per input, named in the header, as
  fmusim's ``--input-file``) played by a ``table`` FMU (``fmus/table``: linear interpolation,
  a repeated time is a step) connected to the inputs of the same names.

The component is named after the FMU's model identifier (made an identifier), so the results'
columns read ``BouncingBall.h``.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

from cosim.fmi.host import NUMERIC_TYPES, choose_interface, read_description
from cosim.spec import ComponentSpec, Connection, Scenario
from cosim.spec.bus import BusConfig
from cosim.spec.scenario import whole_steps

#: data columns a ``table`` FMU plays (its outputs y1 .. y16)
TABLE_COLUMNS = 16


def component_name(md) -> str:
    """An identifier for the component of an FMU: its model identifier (or name)."""
    ident = (md.coSimulation or md.modelExchange).modelIdentifier or md.modelName or "fmu"
    name = re.sub(r"\W", "_", ident)
    return name if re.match(r"[A-Za-z_]", name) else f"fmu_{name}"


def fmu_scenario(
    path: str | Path,
    *,
    interface: str | None = None,
    solver=None,
    start_values: dict | None = None,
    start_time: float | None = None,
    stop_time: float | None = None,
    step: float | None = None,
    inputs: str | Path | None = None,
    output: str | Path = "out",
) -> tuple[Scenario, list[str]]:
    """The scenario of one FMU (module docstring) and the outputs left out of the record
    (with why). ``ValueError`` in one line for a bad setting."""
    path = Path(path).resolve()
    md = read_description(path, path.stem)
    choose_interface(md, interface, path.stem)  # a missing interface, in one line
    name = component_name(md)
    ex = md.defaultExperiment
    t0 = float(start_time if start_time is not None else (ex and ex.startTime) or 0.0)
    t1 = stop_time if stop_time is not None else (ex and ex.stopTime)
    t1 = float(t1) if t1 is not None else t0 + 1.0
    h = step if step is not None else (ex and ex.stepSize)
    h = float(h) if h is not None else (t1 - t0) / 500
    if not t1 > t0:
        raise ValueError(f"stop time ({t1:g} s) must be after the start time ({t0:g} s)")
    if not h > 0:
        raise ValueError(f"step must be > 0 s, got {h:g}")
    if not whole_steps(t1 - t0, h):
        raise ValueError(f"stop time - start time ({t1 - t0:g} s) must be a whole number of "
                         f"steps ({h:g} s): give --step")  # fmt: skip
    if solver is not None and solver.name == "cvode" and ex and ex.tolerance and \
            solver.rtol == type(solver)().rtol:  # fmt: skip
        from dataclasses import replace

        solver = replace(solver, rtol=float(ex.tolerance))
    recorded, skipped = [], []
    for v in md.modelVariables:
        if v.causality != "output":
            continue
        if v.type not in (*NUMERIC_TYPES, "String") or getattr(v, "dimensions", None):
            what = "an array" if getattr(v, "dimensions", None) else f"of type {v.type}"
            skipped.append(f"{v.name} ({what})")
            continue
        recorded.append((name, v.name))
    components = [ComponentSpec(name, None, path, dict(start_values or {}), None, {},
                                interface, solver)]  # fmt: skip
    connections = []
    if inputs is not None:
        table, connections = _input_table(Path(inputs), md, name)
        components.insert(0, table)
    sc = Scenario(
        name=name,
        path=path,
        step=h,
        stop_time=t1,
        coupling="jacobi",
        output=Path(output),
        components=tuple(components),
        connections=tuple(connections),
        bus=BusConfig(),
        record=tuple(recorded),
        plots=False,
        description=md.description or f"{md.modelName} alone",
        start_time=t0,
    )
    return sc, skipped


def _input_table(path: Path, md, name: str):
    """The ``table`` component playing ``path`` and its connections to the FMU's inputs."""
    if not path.is_file():
        raise ValueError(f"--input: no file {str(path)!r}")
    with path.open(newline="", encoding="utf-8") as f:
        header = next(csv.reader(f), None)
    if not header or len(header) < 2:
        raise ValueError(f"--input {path}:1: a header 'time,<input>,...' is needed")
    columns = [c.strip() for c in header[1:]]
    if len(columns) > TABLE_COLUMNS:
        raise ValueError(f"--input {path}:1: at most {TABLE_COLUMNS} input columns, got "
                         f"{len(columns)}")  # fmt: skip
    inputs = {v.name: v for v in md.modelVariables if v.causality == "input"}
    conns = []
    for k, col in enumerate(columns, start=1):
        if col not in inputs:
            raise ValueError(
                f"--input {path}:1: column {col!r} is not an input of "
                f"{md.modelName} (inputs: {', '.join(sorted(inputs)) or 'none'})"
            )
        conns.append(Connection("input", f"y{k}", name, col))
    table = ComponentSpec("input", "table", None, {"file": str(path.resolve())})
    return table, conns
