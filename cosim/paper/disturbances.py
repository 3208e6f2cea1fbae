"""The cube mission under wind and a motor fault: the paper's smooth crackle legs against minimum
snap and minimum jerk legs of equal duration, flown in closed loop (issue "Runs that change
while they go", item 5; the table in docs/physics.md comes from here, through
docs/disturbances.py).

The closed loop is the co-simulation's: each flight is the shipped quad scenario
``quad_cube_wind`` (the trajectory FMU, the geometric controller, four BLDC motors under
their ESC speed loops, the x500 body with its air — rotor drag, rolling moments, body drag —
and the wind FMU, fmus/wind/wind.c) with its Jacobi coupling at 1 ms, run by the native
backend (``cosim.run.native``: the FMUs stepped by the C loop, 0.15 s of CPU for a flight's
35 000 steps, about 4 µs a step), see :func:`scenario`. Three references over the same path
(0, 0, 0) -> (64 s, 64 s, 64 s) m and back, 16 s per leg, yaw 0 -> 2 pi -> 0
(``cosim.trajectory.missions.cube_mission``, ``s`` its scale): smooth (P = 1 s: the
trajectory FMU's cube, fmus/trajectory), minimum snap and minimum jerk
(``cosim.trajectory.baselines`` sampled at the step and played by the table FMU, fmus/table,
at each step exactly the sample of its time).

Disturbances, both read from the shipped scenarios (one place for their numbers):
calm air; the wind of ``cosim/scenarios/quad_cube_wind.toml`` (a 3 m/s mean wind towards
+x +y, Dryden turbulence at 30 m with seed 1 — the same field for every reference —, a 4 m/s
1-cos gust towards -x from t = 20 s for 2 s) at each turbulence level; in calm air, the motor
and time of the event of ``cosim/scenarios/quad_cube_motor_fault.toml`` (motor 3 at t = 17 s,
mid-mission) with its propeller losing 20, 40 or 60 % of its efficiency (thrust and drag
torque: the tunable ``efficiency`` of fmus/bldc_motor, its ``thrust_efficiency`` wired to the
body as in ``quad_cube_motor_fault``), set by that scenario's event. The body keeps the
x500's air in every flight (``quad_cube_motor_fault`` flies it in a vacuum), so that calm
air is the zero of the wind rows and the faults are flown in the same air.

Measured per flight (:data:`METRICS`): the position error's RMS and maximum [m] against the
reference, the peak tilt [deg] (the angle between the body's z axis and the vertical), the
rotor accelerations' RMS and peak over the four motors [rad/s²] (the motors' ``omega_dot``),
the current roughness (the RMS over the four motors of di/dt [A/s], differences of the 1 ms
samples), the mixer's saturated steps [ms] (the controller's ``saturated`` output) and, for a
fault, the recovery time [s]: from the fault until the error stays below the tolerance
(0.5 m; ∞ when it does not come back, 0 when it never left).

Each flight is one case of the sweep layer (``cosim.sweep.engine``), counted on the report's
progress bar: in the report's process by default (:data:`JOB_WORKERS`), on a local Dask
cluster with ``cosim paper --workers N``.
"""

from __future__ import annotations

import io
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import figures
from .document import Figure, Table, Text, num

TITLE = "Disturbances: the cube mission in wind and with a weak motor"
NEEDS: tuple[str, ...] = ()

#: the closed loop's step [s] (the controller and ESC rate of the quad scenarios, 1 kHz)
DT = 1e-3
#: reference name (``cube_mission``) -> label
REFERENCES = {"smooth": "smooth crackle", "min_snap": "minimum snap", "min_jerk": "minimum jerk"}
LEVELS = ("light", "moderate", "severe")
#: the plots' samples: every PLOT_EVERY-th 1 ms step (10 ms)
PLOT_EVERY = 10
#: metric -> (column label, unit)
METRICS = {
    "rms": ("error RMS", "m"),
    "max": ("error max", "m"),
    "tilt": ("peak tilt", "deg"),
    "wdot_rms": ("rotor accel. RMS", "rad/s²"),
    "wdot_max": ("rotor accel. peak", "rad/s²"),
    "didt_rms": ("di/dt RMS", "A/s"),
    "saturated": ("mixer saturated", "ms"),
    "recovery": ("recovery", "s"),
}
WIND_SCENARIO, FAULT_SCENARIO = "quad_cube_wind", "quad_cube_motor_fault"
#: the flights' processes unless ``cosim paper --workers`` says (``cosim.paper.report.prepare``):
#: one, this one. A flight is 0.24-0.39 s of CPU (0.15 s of it the C loop); ``cosim paper --only
#: disturbances`` took 16 s wall (10.7 s CPU) in one process and 30 s (20 s CPU) on a local
#: cluster of two workers, whose start and imports cost more than the second core gives back
#: (measured 2026-12-25, load 3-4; docs/paper.md, "Cost and speed")
JOB_WORKERS = 1


def shipped_wind() -> dict:
    """The wind component's parameters of the shipped ``quad_cube_wind`` (its turbulence
    level is what the table varies)."""
    from cosim.spec.scenario import load_scenario

    sc = load_scenario(WIND_SCENARIO)
    [wind] = [c for c in sc.components if c.kind == "wind"]
    return dict(wind.parameters)


def shipped_fault() -> tuple[float, int]:
    """(time [s], motor number) of the shipped ``quad_cube_motor_fault``'s first event."""
    from cosim.spec.scenario import load_scenario

    sc = load_scenario(FAULT_SCENARIO)
    event = sc.events[0]
    [(component, _)] = event.set
    return float(event.at), int(component.rsplit("_", 1)[1])


@dataclass(frozen=True)
class DisturbanceSetup:
    """What the section flies. ``scale``: of the cube's 64 m edge (1: the paper's mission);
    ``duration``: s flown (None: the whole 34 s mission + 1 s); ``levels``: turbulence levels
    of the wind rows (beside calm air); ``losses``: efficiency losses (0–1) of the fault rows;
    ``tolerance``: the recovery's error bound [m]; ``series``: keep every 1 ms sample of every
    flight (for checks; the report needs only the plots' 10 ms samples)."""

    scale: float = 1.0
    duration: float | None = None
    levels: tuple[str, ...] = LEVELS
    losses: tuple[float, ...] = (0.2, 0.4, 0.6)
    tolerance: float = 0.5
    series: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.scale, int | float) and math.isfinite(self.scale)
                and self.scale > 0):  # fmt: skip
            raise ValueError(f"disturbances: scale must be a finite number > 0, got {self.scale!r}")
        d = self.duration
        if d is not None and not (isinstance(d, int | float) and math.isfinite(d) and d > 0):
            raise ValueError(f"disturbances: duration must be a finite number > 0 (s), got {d!r}")
        for level in self.levels:
            if level not in LEVELS:
                raise ValueError(f"disturbances: turbulence level must be one of "
                                 f"{', '.join(LEVELS)}, got {level!r}")  # fmt: skip
        for loss in self.losses:
            if not (isinstance(loss, int | float) and 0 < loss <= 1):
                raise ValueError(f"disturbances: an efficiency loss must be in (0, 1], "
                                 f"got {loss!r}")  # fmt: skip
        if not (math.isfinite(self.tolerance) and self.tolerance > 0):
            raise ValueError(f"disturbances: tolerance must be > 0 (m), got {self.tolerance!r}")


#: ``cosim paper --disturbances``: full (every row: calm, three wind levels, three losses: 21
#: flights) or short (calm, light and severe wind, a 40 % loss: 12 flights)
PRESETS = {
    "full": DisturbanceSetup(),
    "short": DisturbanceSetup(levels=("light", "severe"), losses=(0.4,)),
}


@dataclass(frozen=True)
class Flight:
    """One closed-loop flight: ``reference`` (:data:`REFERENCES`), ``level`` (a turbulence
    level of the shipped wind, None: calm air), ``loss`` (motor ``motor``'s efficiency loss
    at ``fault_time``, 0: none)."""

    reference: str
    level: str | None = None
    loss: float = 0.0
    scale: float = 1.0
    duration: float | None = None
    fault_time: float = 17.0
    motor: int = 3
    tolerance: float = 0.5
    series: bool = False
    coupling: str | None = None

    @property
    def row(self) -> str:
        """The disturbance this flight is a row of (the table's first column)."""
        if self.loss:
            return f"motor {self.motor} −{round(100 * self.loss)} % at {self.fault_time:g} s"
        return "calm" if self.level is None else f"wind, {self.level}"


@dataclass
class FlightResult:
    flight: Flight
    metrics: dict[str, float] = field(default_factory=dict)
    #: the plots' samples (every 10 ms): t [s], error [m], tilt [deg], the fault motor's
    #: current [A]
    plot: dict[str, np.ndarray] = field(default_factory=dict)
    #: every 1 ms sample when the flight asked for it: t, position (3, n) [m], current (4, n)
    #: [A], omega_dot (4, n) [rad/s²], tilt [rad]
    series: dict[str, np.ndarray] | None = None
    error: str | None = None


#: the reference's signals the controller reads (trajectory FMU output -> (derivative order,
#: axis) of ``MultiAxisTrajectory.derivatives``: axes x, y, z, psi)
REFERENCE_SIGNALS = {
    "x": (0, 0), "y": (0, 1), "z": (0, 2), "psi": (0, 3),
    "vx": (1, 0), "vy": (1, 1), "vz": (1, 2), "vpsi": (1, 3),
    "ax": (2, 0), "ay": (2, 1), "az": (2, 2), "apsi": (2, 3),
    "jx": (3, 0), "jy": (3, 1), "jz": (3, 2), "sx": (4, 0), "sy": (4, 1), "sz": (4, 2),
}  # fmt: skip
#: the table FMU's data columns (fmus/table/table.c, TABLE_MAX_COLUMNS)
TABLE_COLUMNS = 16
#: what each flight records (component, variable)
RECORDED = (
    *(("body", s) for s in ("x", "y", "z", "qx", "qy")),
    *((f"motor_{i}", s) for i in range(1, 5) for s in ("omega_dot", "current")),
    ("controller", "saturated"),
)
#: recorded for a flight's ``series``: the position reference the controller received
REFERENCE_RECORDED = (("controller", "x_ref"), ("controller", "y_ref"), ("controller", "z_ref"))

_tables: dict[tuple, list[tuple[str, dict[str, int]]]] = {}


def reference_tables(reference: str, scale: float, n: int) -> list[tuple[str, dict[str, int]]]:
    """The baseline ``reference`` of ``cube_mission(scale)`` sampled at the n + 1 steps
    t_k = k DT, as CSV time tables for the table FMU (played with ``interpolation = "hold"``:
    at t_k exactly the sample of t_k, written with 17 significant digits):
    [(CSV text, {trajectory output: data column from 1})]. A signal equal to another one
    sample for sample shares its column (the cube's x, y and z are one profile), so the 18
    signals fit one table of 8 columns; more than :data:`TABLE_COLUMNS` distinct ones go into
    further tables. Made once per process and reused by every flight (about 0.3 s each)."""
    from cosim.trajectory.missions import cube_mission

    key = (reference, scale, n)
    if key in _tables:
        return _tables[key]
    t = np.arange(n + 1) * DT
    D = cube_mission(scale, reference=reference).derivatives(t)
    columns: list[np.ndarray] = []
    where: dict[str, int] = {}
    for name, (order, axis) in REFERENCE_SIGNALS.items():
        y = D[order, axis]
        same = [i for i, c in enumerate(columns) if np.array_equal(c, y)]
        where[name] = same[0] if same else len(columns)
        if not same:
            columns.append(y)
    out = []
    for first in range(0, len(columns), TABLE_COLUMNS):
        part = columns[first : first + TABLE_COLUMNS]
        text = io.StringIO()
        np.savetxt(text, np.column_stack([t, *part]), delimiter=",", fmt="%.17g",
                   header=",".join(["t", *(f"c{first + i + 1}" for i in range(len(part)))]),
                   comments="")  # fmt: skip
        out.append((text.getvalue(), {name: i - first + 1 for name, i in where.items()
                                      if first <= i < first + TABLE_COLUMNS}))  # fmt: skip
    _tables[key] = out
    return out


def scenario(f: Flight, folder: Path | None = None):
    """The co-simulation scenario of ``f``: the shipped ``quad_cube_wind`` (its trajectory
    FMU's cube at ``f.scale``, controller, motors, the body with the x500's air, the wind at
    turbulence ``f.level``; calm air: without the wind component, the body's wind inputs at
    their 0 default) with the motors' ``thrust_efficiency`` wired to the body as in
    ``quad_cube_motor_fault``, whose event (at ``f.fault_time``) sets motor ``f.motor``'s
    ``efficiency`` to 1 - ``f.loss``; for a baseline reference the trajectory FMU is replaced
    by table FMUs playing it (:func:`reference_tables`, their files written into ``folder``,
    which must then be given and outlive the run). ``f.coupling``: None, the shipped
    scenario's (Jacobi: every connection one step late); ``"gauss-seidel"``: the order
    controller -> motors -> body within a step, the controller's inputs and the wind taken
    at the step's start (``~>``), the order of the in-process loop of the models
    (``cosim.models``) the section was first flown with."""
    from dataclasses import replace

    from cosim.spec.scenario import ComponentSpec, load_scenario

    wind, fault = load_scenario(WIND_SCENARIO), load_scenario(FAULT_SCENARIO)
    duration = f.duration if f.duration is not None else _mission_duration(f) + 1.0
    n = int(round(duration / DT))
    components, connections = [], list(wind.connections)
    if f.level is None:
        connections = [c for c in connections if c.source != "wind"]
    wired = {(c.target, c.input) for c in connections}
    connections += [c for c in fault.connections if (c.target, c.input) not in wired]
    tables = [] if f.reference == "smooth" else reference_tables(f.reference, f.scale, n)
    if tables and folder is None:
        raise ValueError(f"disturbances: the {f.reference} reference is played from table "
                         "files: give the folder they go into")  # fmt: skip
    for c in wind.components:
        if c.kind == "wind":
            if f.level is None:
                continue
            c = replace(c, parameters={**c.parameters, "turbulence": f.level})
        elif c.kind == "trajectory":
            if tables:
                for i, (text, _) in enumerate(tables):
                    path = folder / f"{f.reference}_{i + 1}.csv"
                    path.write_text(text)
                    components.append(ComponentSpec(f"reference_{i + 1}", "table", None, {
                        "file": str(path), "interpolation": "hold"}))  # fmt: skip
                continue
            c = replace(c, parameters={**c.parameters, "mission_scale": f.scale})
        components.append(c)
    if tables:  # the trajectory's outputs from the tables' columns
        trajectory = next(c.name for c in wind.components if c.kind == "trajectory")
        played = []
        for c in connections:
            if c.source == trajectory:
                [(i, col)] = [(i, cols[c.output]) for i, (_, cols) in enumerate(tables)
                              if c.output in cols]  # fmt: skip
                c = replace(c, source=f"reference_{i + 1}", output=f"y{col}")
            played.append(c)
        connections = played
    if f.coupling == "gauss-seidel":
        controller = next(c.name for c in wind.components if c.kind == "controller")
        connections = [replace(c, delayed=c.target == controller or c.source == "wind")
                       for c in connections]  # fmt: skip
    events = ()
    if f.loss:
        [event] = [e for e in fault.events if e.set]
        events = (replace(event, at=f.fault_time, name=f"motor {f.motor} -{f.loss:.0%}",
                          set={(f"motor_{f.motor}", "efficiency"): 1.0 - f.loss}),)  # fmt: skip
    record = RECORDED + (REFERENCE_RECORDED if f.series else ())
    sc = replace(wind, name=f"disturbances_{f.reference}", components=tuple(components),
                 connections=tuple(connections), events=events, record=tuple(record),
                 summary={}, stop_time=n * DT, step=DT)  # fmt: skip
    return sc.with_overrides(coupling=f.coupling) if f.coupling else sc


_fmus: dict[str, Path] = {}


def _fmu_paths(sc) -> dict[str, Path]:
    """Component -> FMU file of ``sc``: resolved (built when missing or stale, which hashes
    the C sources: 0.2 s) once per process and kind, then reused by every flight."""
    from cosim.fmi.catalogue import resolve_fmus

    if any(c.kind not in _fmus for c in sc.components):
        paths = resolve_fmus(sc)
        _fmus.update({c.kind: paths[c.name] for c in sc.components})
    return {c.name: _fmus[c.kind] for c in sc.components}


def _mission_duration(f: Flight) -> float:
    from cosim.trajectory.missions import cube_mission

    return cube_mission(f.scale, reference=f.reference).duration


def fly(f: Flight) -> FlightResult:
    """Fly ``f`` (:func:`scenario`, through the native backend's C loop) and measure it
    (:data:`METRICS`)."""
    from cosim.run import RunSession
    from cosim.trajectory.missions import cube_mission

    with tempfile.TemporaryDirectory(prefix="cosim-disturbances-") as folder:
        sc = scenario(f, Path(folder))
        with RunSession(sc, fmu_paths=_fmu_paths(sc)) as session:
            record = session.run(backend="native")
    if not record.ok:
        raise RuntimeError(f"{record.error} ({record.status} after {record.steps_done} steps)")

    def r(name: str) -> np.ndarray:
        return record.column(name)

    t = record.rows[:, 0]
    pos = np.array([r("body.x"), r("body.y"), r("body.z")])
    # the angle between the body's z axis and the vertical: cos = 1 - 2 (qx² + qy²)
    qx, qy = r("body.qx"), r("body.qy")
    tilt = np.arccos(np.clip(1.0 - 2.0 * (qx**2 + qy**2), -1.0, 1.0))
    wdot = np.array([r(f"motor_{i}.omega_dot") for i in range(1, 5)])
    cur = np.array([r(f"motor_{i}.current") for i in range(1, 5)])
    ref = cube_mission(f.scale, reference=f.reference).derivatives(t)[0, :3, :]
    err = np.linalg.norm(pos - ref, axis=0)
    metrics = measure(t, err, tilt, wdot, cur, f)
    # the controller's output of each step (row 0 is its initial output, before any step)
    metrics["saturated"] = float(np.count_nonzero(r("controller.saturated")[1:] > 0.5))
    plot = {"t": t[::PLOT_EVERY], "error": err[::PLOT_EVERY],
            "tilt": np.degrees(tilt[::PLOT_EVERY]),
            "current": cur[f.motor - 1, ::PLOT_EVERY]}  # fmt: skip
    series = None
    if f.series:
        ref_in = np.array([r(f"{c}.{v}") for c, v in REFERENCE_RECORDED])
        series = {"t": t, "position": pos, "current": cur, "omega_dot": wdot, "tilt": tilt,
                  "reference": ref_in}  # fmt: skip
    return FlightResult(f, metrics, plot, series)


def measure(t, err, tilt, wdot, cur, f: Flight) -> dict[str, float]:
    """The metrics of one flight from its 1 ms samples: ``err`` [m] and ``tilt`` [rad] (n,),
    ``wdot`` [rad/s²] and ``cur`` [A] (4, n)."""
    didt = np.diff(cur, axis=1) / DT
    out = {
        "rms": float(np.sqrt(np.mean(err**2))), "max": float(np.max(err)),
        "tilt": math.degrees(float(np.max(tilt))),
        "wdot_rms": float(np.sqrt(np.mean(wdot**2))), "wdot_max": float(np.max(np.abs(wdot))),
        "didt_rms": float(np.sqrt(np.mean(didt**2))),
    }  # fmt: skip
    if f.loss:
        out["recovery"] = recovery(t, err, f.fault_time, f.tolerance)
    return out


def recovery(t, err, start: float, tolerance: float) -> float:
    """From ``start`` until ``err`` stays below ``tolerance`` [s]: 0 when it never left, ∞
    when it is not below at the last sample."""
    bad = np.nonzero((t >= start) & (err >= tolerance))[0]
    if bad.size == 0:
        return 0.0
    if bad[-1] == t.size - 1:
        return math.inf
    return float(t[bad[-1] + 1] - start)


@dataclass(frozen=True)
class FlightRunner:
    """The sweep layer's runner of :class:`Flight` cases (``cosim.sweep.engine``): a flight
    that raises is a result with its error, the others still fly."""

    def __call__(self, f: Flight) -> FlightResult:
        try:
            return fly(f)
        except Exception as exc:  # noqa: BLE001 - one row says it, the table goes on
            return FlightResult(f, error=f"{type(exc).__name__}: {exc}")

    def failed(self, f: Flight, message: str) -> FlightResult:
        return FlightResult(f, error=message)


def flights(setup: DisturbanceSetup) -> list[Flight]:
    """Every flight of ``setup``, in table order (row by row, the three references each)."""
    fault_time, motor = shipped_fault()
    if setup.losses and setup.duration is not None and setup.duration <= fault_time:
        raise ValueError(f"disturbances: a duration of {setup.duration:g} s ends before the "
                         f"fault at {fault_time:g} s; fly longer or without losses")  # fmt: skip
    rows: list[tuple[str | None, float]] = [(None, 0.0)]
    rows += [(level, 0.0) for level in setup.levels]
    rows += [(None, loss) for loss in setup.losses]
    return [Flight(ref, level, loss, setup.scale, setup.duration, fault_time, motor,
                   setup.tolerance, setup.series)
            for level, loss in rows for ref in REFERENCES]  # fmt: skip


def jobs(ctx):
    """(runner, cases) for :func:`cosim.paper.report.prepare`."""
    return FlightRunner(), flights(ctx.disturbances or PRESETS["full"])


@dataclass
class Data:
    setup: DisturbanceSetup
    results: list[FlightResult]

    def rows(self) -> dict[str, dict[str, FlightResult]]:
        """disturbance -> reference -> result, in table order."""
        out: dict[str, dict[str, FlightResult]] = {}
        for r in self.results:
            out.setdefault(r.flight.row, {})[r.flight.reference] = r
        return out


def compute(ctx) -> Data:
    results = ctx.jobs.get("disturbances")
    if results is None:
        raise RuntimeError("the disturbance flights were not run (cosim.paper.report.prepare)")
    failed = [r for r in results if r.error]
    if failed:
        f = failed[0]
        raise RuntimeError(f"{len(failed)} of {len(results)} flights failed; first: "
                           f"{f.flight.row}, {f.flight.reference}: {f.error}")  # fmt: skip
    return Data(ctx.disturbances or PRESETS["full"], list(results))


def _cell(r: FlightResult, name: str) -> str:
    x = r.metrics.get(name)
    if x is None:
        return ""
    if name == "saturated":
        return str(int(x))
    return num(x)


def tally(data: Data) -> dict[str, tuple[int, int]]:
    """For the rotor acceleration RMS (``wdot_rms``), di/dt RMS (``didt_rms``) and the error
    RMS (``rms``): (rows where smooth crackle is the lowest of the three, rows with every
    reference flown), over the disturbed rows (not calm air)."""
    out = {}
    for m in ("wdot_rms", "didt_rms", "rms"):
        wins = total = 0
        for row, refs in data.rows().items():
            if row == "calm" or len(refs) < len(REFERENCES):
                continue
            total += 1
            wins += min(refs, key=lambda k: refs[k].metrics[m]) == "smooth"
        out[m] = (wins, total)
    return out


def verdict(data: Data) -> list[str]:
    """Per disturbance row: which reference had the calmest rotors and currents (rotor
    acceleration RMS, di/dt RMS) and the smallest error RMS — the paper's claim where the
    vehicle is disturbed."""
    lines = []
    for row, refs in data.rows().items():
        best = {m: min(refs, key=lambda k, m=m: refs[k].metrics[m])
                for m in ("wdot_rms", "didt_rms", "rms")}  # fmt: skip
        sat = {k: int(refs[k].metrics["saturated"]) for k in refs}
        smooth = refs.get("smooth")
        if smooth is None:
            continue
        s = smooth.metrics
        vs = "; ".join(
            f"{REFERENCES[k]} {num(refs[k].metrics['wdot_rms'])} rad/s², "
            f"{num(refs[k].metrics['didt_rms'])} A/s" for k in refs if k != "smooth")  # fmt: skip
        lines.append(
            f"{row}: calmest rotors {REFERENCES[best['wdot_rms']]}, calmest currents "
            f"{REFERENCES[best['didt_rms']]}, smallest error {REFERENCES[best['rms']]} "
            f"(smooth crackle {num(s['wdot_rms'])} rad/s², {num(s['didt_rms'])} A/s; {vs}); "
            f"mixer saturated " + ", ".join(f"{REFERENCES[k]} {v} ms" for k, v in sat.items())
        )
    return lines


def _figure(ctx, data: Data, rows: list[str], name: str, title: str, fault: bool) -> str:
    table = data.rows()
    fig, axes = figures.stacked(len(rows), width=12, height=1.9, sharex="col", cols=2)
    for i, row in enumerate(rows):
        for ref, r in table[row].items():
            colour = figures.COLOURS[ref]
            axes[i, 0].plot(r.plot["t"], r.plot["error"], color=colour, lw=0.9,
                            label=REFERENCES[ref])  # fmt: skip
            axes[i, 1].plot(r.plot["t"], r.plot["current"], color=colour, lw=0.8)
        motor = next(iter(table[row].values())).flight.motor
        axes[i, 0].set_ylabel(f"{row}\n|error| [m]", fontsize=8)
        axes[i, 1].set_ylabel(f"motor {motor}\ncurrent i [A]", fontsize=8)
        for ax in axes[i]:
            ax.grid(alpha=0.3)
            if fault:
                f = next(iter(table[row].values())).flight
                ax.axvline(f.fault_time, color="k", lw=0.8, ls="--")
        if fault:
            axes[i, 0].axhline(data.setup.tolerance, color="#555", lw=0.6, ls=":")
    for ax in axes[-1]:
        ax.set_xlabel("time t [s]")
    axes[0, 0].set_title(title)
    axes[0, 1].set_title("current of the motor that fails (10 ms samples)")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return figures.save(fig, ctx.out, name)


def render(ctx, data: Data) -> list:
    table = data.rows()
    header = ("disturbance", "reference") + tuple(
        f"{label} [{unit}]" for label, unit in METRICS.values()
    )
    rows, csv_rows = [], []
    for row, refs in table.items():
        for ref, r in refs.items():
            rows.append((row, REFERENCES[ref]) + tuple(_cell(r, m) for m in METRICS))
            csv_rows.append((row, ref) + tuple(r.metrics.get(m, "") for m in METRICS))
    ctx.write_csv("disturbances.csv", ("disturbance", "reference") + tuple(METRICS), csv_rows)
    wind_rows = [row for row in table if not next(iter(table[row].values())).flight.loss]
    fault_rows = [row for row in table if row not in wind_rows]
    blocks = []
    s = data.setup
    edge = 64 * s.scale
    span = "the whole 34 s mission and 1 s after" if s.duration is None else f"{s.duration:g} s"
    fault_time, motor = shipped_fault()
    blocks.append(Text(
        f"The cube mission ({num(edge)} m edge, 16 s legs) flown in closed loop: the "
        "co-simulation of `quad_cube_wind` (trajectory, geometric controller, four BLDC motors "
        "under their ESC loops, the x500 body with its air, the wind FMU), Jacobi at 1 ms, "
        "native backend (`cosim/paper/disturbances.py`), with the paper's smooth crackle legs "
        "(P = 1 s, the trajectory FMU) and minimum snap and minimum jerk legs of equal duration "
        f"(played by the table FMU), over {span}. Wind: `quad_cube_wind`'s mean wind, gust "
        "and Dryden turbulence (one seed: the same field for every reference) at each level; "
        "faults: in calm air, "
        f"motor {motor}'s propeller losing a share of its efficiency at t = {fault_time:g} s "
        "(`quad_cube_motor_fault`'s event). Error: distance of the body from the reference; "
        "rotor acceleration and di/dt over the four motors; recovery: from the fault until the "
        f"error stays below {num(s.tolerance)} m (0: it never left, ∞: it did not come back). "
        "Where the mixer saturates, the rotor accelerations and currents are the saturation's, "
        "not the reference's."
    ))  # fmt: skip
    blocks.append(Table(header, tuple(rows), "Tracking and actuators under disturbances "
                                             "(disturbances.csv)"))  # fmt: skip
    if wind_rows:
        blocks.append(Figure(_figure(ctx, data, wind_rows, "disturbances_wind.png",
                                     "Position error in calm air and in wind", False),
                             "Position error [m] and one motor's current [A] in calm air and at "
                             "each turbulence level"))  # fmt: skip
    if fault_rows:
        blocks.append(Figure(_figure(ctx, data, fault_rows, "disturbances_faults.png",
                                     "Position error with a weak motor", True),
                             "Position error [m] and the weak motor's current [A]; dashed: the "
                             "fault, dotted: the recovery's tolerance"))  # fmt: skip
    from .document import Bullets

    blocks.append(Text("The paper's claim (a smooth reference keeps the motors calm), row by "
                       "row, from the numbers above:"))  # fmt: skip
    blocks.append(Bullets(tuple(verdict(data))))
    t = tally(data)
    if t["wdot_rms"][1]:
        blocks.append(Text(
            "Over the disturbed rows, smooth crackle had the calmest rotors (lowest rotor "
            f"acceleration RMS) in {t['wdot_rms'][0]} of {t['wdot_rms'][1]}, the calmest "
            f"currents (lowest di/dt RMS) in {t['didt_rms'][0]} of {t['didt_rms'][1]} and the "
            f"smallest error RMS in {t['rms'][0]} of {t['rms'][1]}."
        ))  # fmt: skip
    return blocks
