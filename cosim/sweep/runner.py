"""One case of a scenario sweep: the scenario with the case's parameters, run by the master on
the native (or python) backend in the worker's process, reduced to one table row — its
status, error line, the summary metrics of ``cosim run`` (``cosim.results.metrics``, the same
function) and, when asked, its signals decimated.

:func:`prepare` does everything that can fail before the first case, on the driver: the FMUs
resolved (built when stale) and checked against the scenario (``cosim.fmi``), every swept and
fixed parameter's name and type checked against the model descriptions, and each swept
parameter's smallest and largest value of the design tried on its FMU (instantiated and
initialised, not stepped), so a value the model rejects is one line naming the sweep file's
line before anything starts. It returns the :class:`ScenarioRunner` the workers get: the
scenario and the bytes of its FMUs (which a Dask worker writes once, named by their sha256,
into its own local directory — Dask removes it with the worker — and loads like any FMU file,
through the extraction cache ``cosim.fmi.cache``; run in the driver's process, the cases use
the driver's files).
"""

from __future__ import annotations

import hashlib
import math
import os
import threading
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from cosim.fmi.variables import value_fits
from cosim.spec import Scenario
from cosim.sweep.spec import WALL_METRICS, Parameter, SweepSpec

#: status of a case row
CASE_STATUSES = ("ok", "failed")


@dataclass
class ScenarioRunner:
    """What a worker needs to run any case of the sweep (picklable; FMUs as bytes)."""

    scenario: Scenario
    fmus: dict[str, tuple[str, bytes]]  # component -> (sha256, bytes)
    parameters: tuple[Parameter, ...]
    metrics: tuple[str, ...]
    signals: tuple[str, ...] = ()  # "component.output" columns
    stride: int = 0  # keep every stride-th row of the signals (0: none)
    backend: str = "native"
    step_timeout: float = 60.0
    local_paths: dict[str, str] = field(default_factory=dict)  # the driver's FMU files
    units: dict[str, str] = field(default_factory=dict)  # swept parameter -> its FMU's unit
    _state: dict | None = field(default=None, repr=False, compare=False)

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_state"] = None
        return d

    # ---- on the worker
    def _prepare(self) -> dict:
        if self._state is None:
            from cosim.fmi import describe

            folder = _worker_folder()
            if folder is None:  # in the driver's process: its own files
                paths = {comp: Path(p) for comp, p in self.local_paths.items()}
            else:
                folder.mkdir(exist_ok=True)
                paths = {}
                for comp, (digest, data) in self.fmus.items():
                    path = folder / f"{digest}.fmu"
                    if not (path.is_file() and path.stat().st_size == len(data)):
                        tmp = folder / f".{digest}.{os.getpid()}.tmp"
                        tmp.write_bytes(data)
                        os.replace(tmp, path)
                    paths[comp] = path
            from cosim.run.wiring import Wiring
            from cosim.sweep.instances import InstancePool

            # the wiring of every case: the parameters and events' values a case sets change
            # neither the connections nor their unit conversions (resolved by prepare)
            wiring = Wiring.from_scenario(self.scenario)
            self._state = {"paths": paths, "descriptions": describe(self.scenario, paths),
                           "pool": InstancePool(), "recorded": self.recorded_columns(),
                           "buffers": {}, "wiring": wiring}  # fmt: skip
        return self._state

    def recorded_columns(self) -> list[str] | None:
        """The columns a case records (see :meth:`__call__`): the kept signals, in the order
        of ``Wiring.columns`` (the metrics are reduced by the C loop as it steps: none of
        their columns is recorded); None (every column) on the python backend or with
        events."""
        from cosim.run.wiring import Wiring

        sc = self.scenario
        if self.backend != "native" or sc.events:
            return None
        wanted = set(self.signals)
        return [c for c in Wiring.from_scenario(sc).columns if c in wanted]

    def close(self) -> None:
        """Close the instances the pool keeps (``cosim.sweep.instances``); the next case makes
        new ones. Called when a sweep's cases are done in this process, and by the worker
        plugin's teardown on a Dask worker."""
        pool = (self._state or {}).get("pool")
        if pool is not None:
            pool.close()

    def case_scenario(self, values: tuple) -> Scenario:
        from cosim.spec.events import EVENT_TARGET, event_target, with_event_value

        settings: dict[str, dict[str, object]] = {}
        events = self.scenario.events
        for p, v in zip(self.parameters, values, strict=True):
            for comp, name in p.targets:
                if comp == EVENT_TARGET:  # an event's time or the value it sets
                    events = with_event_value(events, *event_target(events, name), _python(v))
                else:
                    settings.setdefault(comp, {})[name] = _python(v)
        sc = self.scenario.with_parameters(settings)
        return sc if events == sc.events else replace(sc, events=events)

    def __call__(self, case: tuple[int, tuple]) -> dict:
        """The case's row. On the native backend (no events) the case records only its kept
        signals (:meth:`recorded_columns`), column-major, in an array reused from case to
        case; the C loop checks every output finite and reduces the summary's roles as it
        steps (``NativeBackend(reduce=True)``, fmus/master/metrics.c); the metrics are those
        of the record of every column, bit for bit (``cosim.results.metrics`` reduces a record
        with the same C code; tests/test_sweep_record.py, tests/test_sweep_reuse.py)."""
        case_id, values = case
        row = self.empty_row(case_id, values)
        try:
            record, stepper = self._run(values, f"case-{case_id}", True, True)
        except Exception as exc:  # noqa: BLE001 - any failure of a case is its row
            from cosim.sweep.engine import one_line

            row["error"] = one_line(f"{type(exc).__name__}: {exc}" if not str(exc) else str(exc))
            return row
        return self.reduce(row, record, getattr(stepper, "nonfinite", False),
                           getattr(stepper, "reductions", None))  # fmt: skip

    def run_record(self, values: tuple, run_id: str = "case", keep: bool = True,
                   lean: bool = False):  # fmt: skip
        """The case run by the master (no bus, no files): its ``RunRecord``. ``keep``: with
        the instances of the worker's pool (``cosim.sweep.instances``: the previous case's,
        reset), else new ones (as ``cosim run``). ``lean``: recorded as :meth:`__call__`
        records it (its array is then reused by the next lean case; its metrics are the
        backend's reductions, which this record does not hold the columns of)."""
        return self._run(values, run_id, keep, lean)[0]

    def _run(self, values: tuple, run_id: str, keep: bool, lean: bool):
        from cosim.run.master import Master
        from cosim.run.session import BACKENDS
        from cosim.sweep.instances import KEPT_BACKENDS

        st = self._prepare()
        sc = self.case_scenario(values)
        lean = lean and st["recorded"] is not None
        # the record's array: one per thread (a worker of another cluster may run several
        # cases at once in one process, each in its own thread)
        more = ({"recorded": st["recorded"], "reduce": bool(self.metrics),
                 "buffers": st["buffers"].setdefault(threading.get_ident(), {})}
                if lean else {})  # fmt: skip
        if keep:
            stepper = KEPT_BACKENDS[self.backend](sc, st["paths"], st["descriptions"],
                                                  st["pool"], st["wiring"], **more)  # fmt: skip
        else:
            stepper = BACKENDS[self.backend](sc, st["paths"], st["descriptions"], st["wiring"],
                                             **more)  # fmt: skip
        master = Master(sc, stepper, run_id=run_id, publish_every=0,
                        step_timeout=self.step_timeout)  # fmt: skip
        return master.run(), stepper

    def empty_row(self, case_id: int, values: tuple) -> dict:
        row: dict = {"case": int(case_id), "status": "failed", "error": ""}
        for p, v in zip(self.parameters, values, strict=True):
            row[p.name] = _python(v)
        for m in self.metrics:
            row[m] = float("nan")
        row["wall_time_s"] = float("nan")
        return row

    def reduce(self, row: dict, record, nonfinite=False, reductions=None) -> dict:
        """``row`` with the case's status, error and metrics from ``record``; ``nonfinite``:
        the first non-finite output, (row, column) or None, when the backend checked them
        (``NativeBackend.nonfinite``), False to scan the record; ``reductions``: the
        summary's reductions the C loop made as it stepped (``NativeBackend.reductions``),
        None to reduce the record."""
        from cosim.results import metrics

        row["wall_time_s"] = float(record.wall_time)
        if not record.ok:
            from cosim.sweep.engine import one_line

            row["error"] = one_line(f"{record.status}: {record.error}")
            return row
        rows = record.rows
        if nonfinite is False:
            bad = ~np.isfinite(rows)
            if bad.any():
                k, j = (int(x) for x in np.argwhere(bad)[0])
                nonfinite = (k, record.columns[j - 1])
        if nonfinite:
            k, name = nonfinite
            row["error"] = f"non-finite value of {name} at t = {rows[k, 0]:.6g} s"
            return row
        m = metrics(record, reductions)
        for name in self.metrics:
            row[name] = float(m.get(name, float("nan")))
        row["status"] = "ok"
        if self.signals and self.stride:
            cols = [record.columns.index(s) + 1 for s in self.signals]
            keep = rows[:: self.stride]
            row["_signals"] = {"time": keep[:, 0].copy(),
                               **{s: keep[:, c].copy() for s, c in zip(self.signals, cols,
                                                                        strict=True)}}
        return row

    def failed(self, case: tuple[int, tuple], message: str) -> dict:
        row = self.empty_row(*case)
        row["error"] = message
        return row


def _worker_folder() -> Path | None:
    """``<the Dask worker's local directory>/cosim-fmus`` (Dask removes it with the worker),
    or None outside a Dask worker."""
    try:
        from distributed import get_worker

        return Path(get_worker().local_directory) / "cosim-fmus"
    except (ImportError, ValueError):
        return None


def _python(v):
    """numpy scalars -> Python scalars (the FMU host and the Parquet writer want them)."""
    return v.item() if isinstance(v, np.generic) else v


def available_metrics(sc: Scenario) -> tuple[str, ...]:
    """The summary metrics ``cosim run`` reports for ``sc`` (its summary roles), without the
    ones that measure this machine (``WALL_METRICS``) and the simulated time (the same for every
    case): ``cosim.results.metrics`` applied to a
    record of the scenario's columns, so the list is that function's, whatever it computes."""
    from cosim.results import RunRecord, metrics
    from cosim.run.wiring import Wiring

    columns = Wiring.from_scenario(sc).columns
    probe = RunRecord.for_scenario(replace(sc, stop_time=3 * sc.step), "probe", columns)
    probe.data[:, 1:] = 0.0
    probe.data[:, 1:] += np.arange(len(probe.data))[:, None]  # a moving reference
    probe.steps_done = len(probe.data) - 1
    return tuple(k for k in metrics(probe) if k not in WALL_METRICS and k != "simulated_time_s")


def prepare(spec: SweepSpec, fmu_dir: str | Path | None = None,
            values: list[tuple] | None = None) -> ScenarioRunner:  # fmt: skip
    """The runner of ``spec`` after every check that can be made before the first case (see
    the module docstring); ``values``: the design's cases (their extremes are tried)."""
    from cosim.fmi import DEFAULT_FMU_DIR, FmuError, FmuInstance, resolve_fmus, validate_with_fmus
    from cosim.fmi.variables import resolve_units
    from cosim.results import LABELS

    sc = spec.scenario
    missing = tuple(s for s in spec.signals if s not in set(sc.record))
    if missing:
        sc = replace(sc, record=(*sc.record, *missing))
    paths = resolve_fmus(sc, fmu_dir or DEFAULT_FMU_DIR)
    descriptions = validate_with_fmus(sc, paths)
    sc = resolve_units(sc, descriptions)  # the connections' unit conversions, once
    for p in spec.parameters:
        _check_parameter(spec, p, descriptions)
    metric_names = available_metrics(sc)
    if spec.metrics is not None:
        for i, name in enumerate(spec.metrics):
            if name not in metric_names:
                why = "not a summary metric" if name not in LABELS else (
                    f"not computed for scenario {sc.name!r} (its summary roles)")
                raise spec.error(("sweep", "outputs", "metrics", i), f"metric {name!r}: {why}; "
                                 f"accepted: {', '.join(metric_names)}")  # fmt: skip
        metric_names = spec.metrics
    for name in spec.limits:
        if name not in metric_names:
            raise spec.error(("sweep", "outputs", "limits", name), f"limit on {name!r}: not a "
                             f"metric of this sweep; accepted: {', '.join(metric_names)}")
    stride = 0
    if spec.signals:
        every = spec.every if spec.every is not None else sc.step
        stride = int(round(every / sc.step))
        if stride < 1 or abs(stride * sc.step - every) > 1e-9 * max(1.0, every):
            raise spec.error(("sweep", "outputs", "every"), f"sweep.outputs.every ({every:g} s) "
                             f"must be a whole number of communication steps ({sc.step:g} s)")
    if values:
        _probe(spec, sc, paths, descriptions, values, FmuInstance, FmuError)
    fmus = {}
    for comp, path in paths.items():
        data = Path(path).read_bytes()
        fmus[comp] = (hashlib.sha256(data).hexdigest(), data)
    signals = tuple(f"{c}.{v}" for c, v in spec.signals)
    units = {}
    for p in spec.parameters:
        comp, name = _variable_target(sc, *p.targets[0])
        if comp is None:  # an event's time
            units[p.name] = "s"
            continue
        v = {x.name: x for x in descriptions[comp].modelVariables}[name]
        dt = getattr(v, "declaredType", None)
        units[p.name] = v.unit or (getattr(dt, "unit", None) if dt is not None else None) or ""
    return ScenarioRunner(sc, fmus, spec.parameters, tuple(metric_names), signals, stride,
                          spec.backend, local_paths={c: str(p) for c, p in paths.items()},
                          units=units)  # fmt: skip


_TYPES = {"Real": "a number", "Integer": "an integer", "Enumeration": "an integer",
          "Boolean": "true or false", "String": "a string"}  # fmt: skip


def _variable_target(sc: Scenario, comp: str, name: str) -> tuple[str | None, str]:
    """The (component, variable) a sweep target sets: itself, or for an event's field the
    parameter the event sets (None for its time)."""
    from cosim.spec.events import EVENT_TARGET, event_target

    if comp != EVENT_TARGET:
        return comp, name
    _, field = event_target(sc.events, name)
    return (None, "at") if field == "at" else (field[1], field[2])


def _check_event_time(spec: SweepSpec, p: Parameter) -> None:
    """An event's time swept: numbers within the run."""
    sc, key = spec.scenario, spec.parameter_key(p)
    sample = p.values if p.values is not None else (p.low, p.high)
    for value in sample:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise spec.error(key, f"{p.name} is a time in s: its values must be numbers, got "
                                  f"{value!r}")  # fmt: skip
        if not sc.start_time <= value <= sc.stop_time:
            raise spec.error(key, f"{p.name} = {value!r} s is outside the run "
                                  f"[{sc.start_time:g}, {sc.stop_time:g}] s")  # fmt: skip


def _check_parameter(spec: SweepSpec, p: Parameter, descriptions: dict) -> None:
    key = spec.parameter_key(p)
    for target in p.targets:
        comp, name = _variable_target(spec.scenario, *target)
        if comp is None:
            _check_event_time(spec, p)
            continue
        table = {v.name: v for v in descriptions[comp].modelVariables}
        v = table.get(name)
        if v is None or v.causality not in ("parameter", "input"):
            names = sorted(n for n, x in table.items() if x.causality == "parameter")
            raise spec.error(key, f"unknown parameter {comp}.{name} (the FMU's parameters: "
                                  f"{', '.join(names[:40])})")  # fmt: skip
        if v.causality == "input":
            raise spec.error(key, f"{comp}.{name} is an input (driven by a connection), not a "
                                  "parameter")  # fmt: skip
        sample = p.values if p.values is not None else ((int(p.low), int(p.high)) if p.integer
                                                         else (p.low, p.high))  # fmt: skip
        for value in sample:
            if not value_fits(v.type, value):
                form = " (write range = [lo, hi] for integers)" if v.type == "Integer" else ""
                raise spec.error(key, f"{comp}.{name} is {v.type}: its values must be "
                                      f"{_TYPES.get(v.type, v.type)}, got {value!r}{form}")
            for bound, op, text in (("min", lambda a, b: a < b, ">="),
                                    ("max", lambda a, b: a > b, "<=")):  # fmt: skip
                limit = getattr(v, bound, None)
                if limit is not None and isinstance(value, int | float) and not isinstance(
                        value, bool):  # fmt: skip
                    lim = float(limit)
                    if math.isfinite(lim) and op(float(value), lim):
                        raise spec.error(key, f"{comp}.{name} = {value!r} is outside the FMU's "
                                              f"range: it must be {text} {lim:g}")  # fmt: skip


def _probe(spec, sc, paths, descriptions, values, FmuInstance, FmuError) -> None:
    """Instantiate and initialise each swept parameter's component at the design's smallest
    and largest value (the other parameters as the scenario has them)."""
    for j, p in enumerate(spec.parameters):
        column = [case[j] for case in values]
        try:
            extremes = sorted(set(column)) if p.values is not None else [min(column), max(column)]
        except TypeError:
            extremes = list(dict.fromkeys(column))
        if len(extremes) > 2 and p.values is None:
            extremes = [extremes[0], extremes[-1]]
        for value in extremes:
            for comp, name in p.targets:
                if _variable_target(sc, comp, name) != (comp, name):
                    continue  # an event's field: applied while the case runs
                params = {**sc.component(comp).parameters, name: _python(value)}
                try:
                    FmuInstance(paths[comp], comp, params, description=descriptions[comp]).close()
                except FmuError as exc:
                    raise spec.error(spec.parameter_key(p), f"{p.name} = {value!r}: the model "
                                     f"rejects it ({exc.reason})") from None  # fmt: skip
