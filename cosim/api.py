"""The Python API of the co-simulation: ``simulate`` a scenario, get a ``Result`` back.

``simulate`` takes what ``cosim run`` takes (a shipped scenario's name, a TOML, SSP or SSD
file, one FMU, or a ``Scenario`` object — e.g. from ``cosim.scenario(...)``) and runs it
through the same session and master (``cosim.run.RunSession``), so its results are bitwise
those of ``cosim run`` with the same settings. Nothing is written unless ``out`` is given;
then the run folder is the one ``cosim run --out`` writes (results file, run.json,
summary.md, plots).

A run that does not complete raises ``SimulationError``: its message is the command line's
one line, its ``result`` the rows done until then. Bad arguments raise ``ValueError`` (a
``ScenarioError`` naming ``file:line`` for a scenario file) with the command line's message.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from cosim.fmi import DEFAULT_FMU_DIR
from cosim.fmi.variables import variable_unit
from cosim.results import RunRecord, metrics, write_results
from cosim.spec import Scenario, load_scenario
from cosim.spec.build import with_output_interval, with_record, with_settings
from cosim.spec.scenario import output_stride


class SimulationError(RuntimeError):
    """A run that did not complete: ``str(exc)`` is ``cosim run``'s one line; ``result`` the
    rows done until then (a ``Result``), ``status`` how it ended (run.json's status)."""

    def __init__(self, message: str, result: Result):
        super().__init__(message)
        self.result = result
        self.status = result.status


@dataclass
class Result:
    """The rows of one run and what ``run.json`` says of it.

    ``time`` (s) and ``result["component.variable"]`` are NumPy arrays of the rows done
    (``t_0`` .. the last communication point reached); ``signals`` maps each column to its
    unit ("" when the FMU declares none); ``metrics`` holds the summary's numbers (the keys of
    ``run.json``'s ``metrics``: tracking errors against the reference the scenario's
    ``[summary]`` names, energies, peaks, the real-time factor); ``status`` is ``"ok"``,
    ``"fmu-terminated"`` (a model ended the run: a normal end) or how it failed; ``events``
    lists what happened during the run as ``(time s, kind, text)``.
    """

    record: RunRecord
    signals: dict[str, str]
    metrics: dict[str, float] = field(default_factory=dict)
    events: list[tuple[float, str, str]] = field(default_factory=list)
    out_dir: Path | None = None

    @property
    def time(self) -> np.ndarray:
        return self.record.rows[:, 0]

    @property
    def status(self) -> str:
        return self.record.status

    @property
    def error(self) -> str:
        return self.record.error

    @property
    def ok(self) -> bool:
        """True when the run reached its stop time, a model ended it (FMI's terminate) or a
        scenario event stopped it."""
        return self.record.status in ("ok", "fmu-terminated", "stopped-by-event")

    @property
    def run_id(self) -> str:
        return self.record.run_id

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        if name in self.record.strings:  # a recorded String: one value per row
            return self.record.string_column(name)
        try:
            return self.record.column(name)
        except ValueError:
            raise KeyError(f"no signal {name!r} in this result (signals: "
                           f"{_shown(self.record.columns)})") from None  # fmt: skip

    def __contains__(self, name: object) -> bool:
        return name == "time" or name in self.record.columns or name in self.record.strings

    @property
    def names(self) -> list[str]:
        """Every signal: the numbers (``record.columns``), then the recorded Strings."""
        return [*self.record.columns, *self.record.strings]

    def __len__(self) -> int:
        return len(self.record.rows)

    def to_numpy(self) -> np.ndarray:
        """A structured array, one record per row: ``time`` then every signal (float64), as
        FMPy's ``simulate_fmu`` returns."""
        names = ["time", *self.record.columns]
        strings = list(self.record.strings)
        out = np.empty(len(self), dtype=[(n, "f8") for n in names] + [(n, "O") for n in strings])
        for i, n in enumerate(names):
            out[n] = self.record.rows[:, i]
        for n in strings:  # a recorded String: an object field
            out[n] = self.record.string_column(n)
        return out

    def to_pandas(self):
        """A ``pandas.DataFrame``: ``time`` first, one column per signal (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Result.to_pandas needs pandas: pip install pandas") from None
        rows = self.record.rows
        return pd.DataFrame({"time": rows[:, 0], **{c: rows[:, 1 + i] for i, c in
                                                    enumerate(self.record.columns)},
                             **{n: self.record.string_column(n)
                                for n in self.record.strings}})  # fmt: skip

    def to_arrow(self):
        """A ``pyarrow.Table``: ``time`` first, the units in each field's metadata."""
        from cosim._extras import need

        pa = need("pyarrow", "parquet")
        rows = self.record.rows
        fields = [pa.field("time", pa.float64(), metadata={"unit": "s"})] + [
            pa.field(c, pa.float64(), metadata={"unit": self.signals.get(c, "")})
            for c in self.record.columns
        ]
        arrays = [pa.array(rows[:, i]) for i in range(rows.shape[1])]
        for n in self.record.strings:
            fields.append(pa.field(n, pa.string()))
            arrays.append(pa.array(list(self.record.string_column(n)), pa.string()))
        return pa.Table.from_arrays(arrays, schema=pa.schema(fields))

    def plot(self, *signals: str):
        """A matplotlib figure: one panel per signal (default: every signal, at most 12)
        against time in s, each labelled with its name and unit."""
        import matplotlib.pyplot as plt

        names = list(signals) or self.record.columns[:12]
        for n in names:
            self[n]  # noqa: B018 (KeyError naming the signal)
        fig, axes = plt.subplots(len(names), 1, sharex=True, squeeze=False,
                                 figsize=(8, 1.8 + 1.6 * len(names)))  # fmt: skip
        for ax, n in zip(axes[:, 0], names, strict=True):
            ax.plot(self.time, self[n])
            unit = self.signals.get(n, "")
            ax.set_ylabel(f"{n} [{unit}]" if unit else n)
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel("time [s]")
        fig.suptitle(f"{self.record.scenario} ({self.record.run_id})")
        fig.tight_layout()
        return fig

    def save(self, folder: str | Path, plots: bool = False) -> Path:
        """The run folder ``cosim run`` writes (results.csv, run.json, summary.md; the PNG
        plots with ``plots=True``) in ``folder``; returns it. ``cosim report`` reads it."""
        folder = Path(folder)
        write_results(self.record, folder, plots=plots)
        self.out_dir = folder
        return folder


def export_ssp(sc: Scenario | str | Path, path: str | Path,
               fmu_dir: str | Path = DEFAULT_FMU_DIR) -> Path:  # fmt: skip
    """Write a scenario (a ``Scenario``, a shipped name or a file) as an SSP archive with its
    FMUs (``cosim export-ssp``); returns the path."""
    from cosim.fmi import resolve_fmus, validate_with_fmus
    from cosim.ssp import export_ssp as write

    sc = sc if isinstance(sc, Scenario) else load_scenario(sc)
    paths = resolve_fmus(sc, fmu_dir)
    return write(sc, paths, path, validate_with_fmus(sc, paths))


def _shown(names: Sequence[str], n: int = 20) -> str:
    return ", ".join(names[:n]) + (" ..." if len(names) > n else "")


def simulate(
    what: str | Path | Scenario,
    *,
    set: Mapping[str, object] | None = None,  # noqa: A002 (the CLI's --set)
    stop_time: float | None = None,
    step: float | None = None,
    start_time: float | None = None,
    coupling: str | None = None,
    record: Sequence[str] = (),
    output_interval: float | None = None,
    backend: str = "python",
    distributed: bool = False,
    out: str | Path | None = None,
    format: str = "csv",  # noqa: A002 (the CLI's --format)
    plots: bool = False,
    progress: bool = False,
    publish_every: int = 0,
    run_id: str | None = None,
    fmu_dir: str | Path = DEFAULT_FMU_DIR,
    step_timeout: float = 4.0,
    startup_timeout: float = 60.0,
    real_time: float | None = None,
) -> Result:
    """Run a co-simulation and return its ``Result``.

    Parameters
    ----------
    what
        A shipped scenario's name (``"quad_cube"``), a scenario file (TOML, SSP, SSD), one
        FMU (``"model.fmu"``: ``set`` then takes ``{"variable": value}``), or a ``Scenario``.
    set
        ``{"component.parameter": value}``; the component part may be a glob
        (``{"motor_*.R_e": 0.1}``), as ``cosim run --set``.
    stop_time, step, start_time, coupling
        Overrides of the scenario's (s; ``"jacobi"`` or ``"gauss-seidel"``).
    record
        More variables to record (``"component.variable"``: outputs, locals, inputs).
    output_interval
        s between the rows written to ``out`` (a whole number of steps); the result in
        memory keeps every step.
    backend, distributed
        ``"python"`` or ``"native"`` (the C loop); ``distributed=True``: one node process
        per component over zenoh (the scenario must then be a file the nodes can read).
    out
        A folder: the run folder of ``cosim run --out`` is written there (``format``:
        ``"csv"`` or ``"parquet"``; ``plots``: the PNG plots too). None: nothing is written.
    publish_every
        Publish the signals on the bus every N steps (0, the default: no bus at all).
    real_time
        Pace the communication points to this factor of the wall clock (1: real time; the
        lateness in ``result.record.stats["real_time"]``); None: as fast as it goes.

    Returns
    -------
    Result
        Raises ``SimulationError`` (with the partial ``result``) when the run did not
        complete, ``ValueError``/``ScenarioError`` for bad arguments.
    """
    from cosim.bus import check_key_chunk
    from cosim.run import RunSession, make_run_id
    from cosim.run.session import check_backend

    sc = _scenario(what, set, stop_time, step, start_time)
    if coupling is not None:
        sc = sc.with_overrides(coupling=coupling)
    sc = _with_record(sc, record, output_interval)
    check_backend(backend, distributed, "backend")
    if distributed and (str(sc.path).endswith(".fmu") or not Path(sc.path).is_file()):
        raise ValueError("distributed=True: the nodes read the scenario from its file; "
                         f"{sc.name!r} has none (write it with scenario.to_toml())")
    if distributed and set:
        raise ValueError("set= with distributed=True: the nodes read the scenario file "
                         "unchanged; write the changed scenario to a file first (to_toml)")
    if publish_every < 0:
        raise ValueError(f"publish_every must be >= 0 (steps; 0: no bus), got {publish_every}")
    run_id = check_key_chunk(run_id or make_run_id(sc.name), "run_id")
    sinks, stream = [], None
    if out is not None:
        from cosim.results import ResultsStream

        stream = ResultsStream(Path(out), format=format, every=output_stride(sc))
        sinks.append(stream)
    with RunSession(sc, fmu_dir=fmu_dir) as session:
        record = session.run(
            distributed=distributed, backend=backend, run_id=run_id,
            publish_every=publish_every, progress=progress, sinks=sinks,
            step_timeout=step_timeout, startup_timeout=startup_timeout, real_time=real_time,
            log_dir=Path(out) / "nodes" if out is not None and distributed else None,
        )  # fmt: skip
        units = _units(session, [*record.columns, *record.strings])
    result = Result(record, units)
    if stream is not None:
        stream.close(record)
        write_results(record, Path(out), plots=plots, csv=False)
        result.out_dir = Path(out)
        result.metrics = dict(record.metrics)
    else:
        result.metrics = metrics(record) if len(record.rows) else {}
        record.metrics = result.metrics
    result.events.extend((e["time"], e["event"], e["what"]) for e in record.events)
    if record.status == "fmu-terminated":
        result.events.append((float(record.rows[-1, 0]), "terminated", record.error))
    if not result.ok:
        t = float(record.rows[-1, 0]) if len(record.rows) else sc.start_time
        raise SimulationError(f"{record.error} at t = {t:.6g} s; partial results "
                              f"({record.steps_done} steps) in the exception's result", result)
    return result


def _scenario(what, settings, stop_time, step, start_time) -> Scenario:
    for name, v in (("stop_time", stop_time), ("step", step)):
        if v is not None and not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0 (s), got {v!r}")
    if isinstance(what, Scenario):
        sc = what
    elif str(what).endswith(".fmu"):
        from cosim.fmi.single import fmu_scenario

        sc, _ = fmu_scenario(what, start_values=dict(settings or {}), start_time=start_time,
                             stop_time=stop_time, step=step)  # fmt: skip
        return sc
    elif isinstance(what, str | Path):
        sc = load_scenario(what)
    else:
        raise TypeError(f"what must be a scenario name, a file path or a Scenario, got "
                        f"{type(what).__name__}")  # fmt: skip
    if settings:
        sc = with_settings(sc, settings, origin="set=")
    changes = {k: v for k, v in (("start_time", start_time), ("stop_time", stop_time),
                                 ("step", step)) if v is not None}  # fmt: skip
    return sc.with_overrides(**changes) if changes else sc


def _with_record(sc: Scenario, record: Sequence[str], interval: float | None) -> Scenario:
    return with_output_interval(with_record(sc, record), interval)


def _units(session, columns: list[str]) -> dict[str, str]:
    tables = {n: {v.name: v for v in md.modelVariables}
              for n, md in session.descriptions.items()}  # fmt: skip
    out = {}
    for col in columns:
        comp, _, var = col.partition(".")
        v = tables.get(comp, {}).get(var)
        out[col] = (variable_unit(v) or "") if v is not None else ""
    return out


@dataclass
class SweepResult:
    """A sweep's folder and what it holds (``cosim sweep``'s): ``status`` (``"ok"`` every
    case ok, ``"failed"`` some failed, or how it stopped), the counts, ``table`` (the case
    table as a ``pyarrow.Table``: the parameters, then the metrics, one row per case),
    ``to_pandas()``, ``report()`` (summary.md and the plots redrawn; their paths)."""

    folder: Path
    status: str
    cases: int
    ok: int
    failed: int

    @property
    def table(self):
        from cosim.sweep.store import read_cases

        return read_cases(self.folder)

    def to_pandas(self):
        try:
            import pandas  # noqa: F401
        except ImportError:
            raise ImportError("SweepResult.to_pandas needs pandas: pip install pandas") from None
        return self.table.to_pandas()

    def report(self, plots: bool = True) -> list[Path]:
        from cosim.sweep.report import write_report

        return write_report(self.folder, plots=plots)


def study(
    what: str | Path,
    *,
    vary: Mapping[str, object] | Sequence[str] | None = None,
    samples: int | None = None,
    seed: int = 0,
    method: str | None = None,
    stop_time: float | None = None,
    set: Mapping[str, object] | None = None,  # noqa: A002 (the CLI's --set)
    backend: str = "native",
    metrics: Sequence[str] | None = None,
    signals: Sequence[str] = (),
    out: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = False,
    plots: bool = False,
    resume: str | Path | None = None,
) -> SweepResult:
    """Run a scenario over a design of parameter values (``cosim sweep``), return a
    ``SweepResult``. (Named ``study``: ``cosim.sweep`` is the package of the sweep engine.)

    Parameters
    ----------
    what
        A sweep file (``.toml`` with ``[sweep]``), a shipped sweep's name, or a scenario (a
        shipped name or a file) with ``vary``.
    vary
        ``{"motor_*.R_e": (low, high, count)}`` (a grid axis; ``(low, high)`` with
        ``samples``: drawn at random) or the command line's ``"C.P=LOW:HIGH:COUNT"`` strings.
    samples, seed, method
        A random design of ``samples`` cases (``method``: ``grid``, ``random``, ``lhs``,
        ``sobol``), as ``cosim sweep --samples --seed --method``.
    set, stop_time, backend, metrics, signals
        Fixed parameters, the stop time (s), how each case is stepped, the metrics and the
        signals kept (as the flags).
    out, workers, scheduler, progress, plots, resume
        The sweep folder (default ``<output>/<sweep id>``), the local cluster's workers (1:
        this process), an existing Dask scheduler (``tls://``), the progress bar, the PNG
        plots, and a killed sweep's folder to resume.
    """
    from cosim.sweep.driver import run_sweep
    from cosim.sweep.spec import load_sweep, shipped_sweeps, spec_from_flags

    if resume is not None:
        r = run_sweep(resume=resume, workers=workers, scheduler=scheduler, progress=progress,
                      plots=plots)  # fmt: skip
        return SweepResult(r.folder, r.status, r.cases, r.ok, r.failed)
    shipped = shipped_sweeps()
    text = str(what)
    is_file = text in shipped or (text.endswith(".toml") and Path(text).is_file()
                                  and "[sweep" in Path(text).read_text("utf-8"))  # fmt: skip
    if is_file:
        if vary or samples is not None:
            raise ValueError("vary and samples are for a scenario; a sweep file has "
                             "[sweep.parameters]")  # fmt: skip
        spec = load_sweep(shipped.get(text, text))
        if stop_time is not None:
            spec = replace(spec, scenario=spec.scenario.with_overrides(stop_time=stop_time))
    else:
        if not vary:
            names = ", ".join(sorted(shipped))
            raise ValueError(f"{text!r} is not a sweep file nor a shipped sweep ({names}); "
                             "a scenario needs vary={...}")  # fmt: skip
        items = vary.items() if isinstance(vary, Mapping) else [(v, None) for v in vary]
        flags = []
        for key, spec_value in items:
            if spec_value is None:
                flags.append(str(key))
                continue
            values = list(spec_value)
            if not 2 <= len(values) <= 3:
                raise ValueError(f"vary {key!r}: (low, high[, count]), got {spec_value!r}")
            flags.append(f"{key}=" + ":".join(f"{v:g}" if isinstance(v, float) else str(v)
                                              for v in values))  # fmt: skip
        settings = [f"{k}={str(v).lower() if isinstance(v, bool) else v}"
                    for k, v in (set or {}).items()]  # fmt: skip
        spec = spec_from_flags(text, flags, samples=samples, seed=seed, method=method,
                               stop_time=stop_time, settings=settings, backend=backend,
                               metrics=list(metrics) if metrics is not None else None,
                               signals=list(signals))  # fmt: skip
    r = run_sweep(spec, out=out, workers=workers, scheduler=scheduler, progress=progress,
                  plots=plots)  # fmt: skip
    return SweepResult(r.folder, r.status, r.cases, r.ok, r.failed)
