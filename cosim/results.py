"""Run results: ``results.csv`` (time first), ``summary.md``, ``run.json`` and PNG plots
(drawn by :mod:`cosim.plots`).

``cosim run`` streams them (:class:`ResultsStream`, a ``RowSink``): the folder, ``run.json``
(status ``running``) and ``results.csv`` (header and row 0; ``--format parquet``: the folder
``results.parquet``, a Parquet file per flush; ``--format mcap``: ``results.mcap``, an MCAP
chunk per flush, :mod:`cosim.viewers.mcapfile`) exist before the first step; rows are appended as
the run goes (the flush rule of :mod:`cosim.runfolder`: at most 1 s or 1 000
rows behind); at the end ``run.json`` gets the final status and the summary. A folder left by a
killed run is read back as the prefix on disk (:func:`load_run`; a torn last line ignored and
counted) and reported ``incomplete (process ended at t = … s)`` (:func:`run_status`).

The summary metrics come from the scenario's ``[summary]`` roles (see ``cosim.spec.scenario``):
tracking error (Euclidean norm of flown - reference over the pairs), tilt
``acos(cos(roll) cos(pitch))``, rotor acceleration (finite difference of the recorded rotor
speeds over one communication step), currents, electrical energy (sum of the final values of
the energy counters), swing (max and residual after the reference comes to rest), wall time and
real-time factor. The reductions are streaming accumulators in the C core
(``fmus/master/metrics.c``, :class:`Reductions`): :func:`metrics` feeds them a record's rows,
a sweep's case on the native backend feeds them from the C loop as it steps (the same code, so
the same bits).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from cosim.runfolder import (
    FLUSH_INTERVAL,
    FLUSH_ROWS,
    ParquetStream,
    RowStream,
    WriteFailure,
    format_rows,
    header_line,
    now_iso,
    process_identity,
    read_parts,
    read_rows,
    write_json_atomic,
    writer_alive,
)

CSV_NAME = "results.csv"
#: ``--format parquet``: a folder of Parquet files, one per flush (``runfolder.ParquetStream``)
PARQUET_NAME = "results.parquet"
#: ``--format mcap``: an MCAP file (Foxglove's SDK; ``cosim.viewers.mcapfile``, docs/mcap.md)
MCAP_NAME = "results.mcap"
#: the results formats of a streamed run -> the name of its results in the run folder
FORMATS = {"csv": CSV_NAME, "parquet": PARQUET_NAME, "mcap": MCAP_NAME}
SUMMARY_NAME = "summary.md"
#: the recorded String signals: time, signal, value — the value at t_0 and each change
STRINGS_NAME = "strings.csv"
META_NAME = "run.json"
#: how a run ended (``RunRecord.status``); ``running`` while a streamed run goes (and after a
#: hard kill: see ``run_status``)
STATUSES = ("ok", "failed", "stalled", "interrupted", "terminated", "write-failed",
            "bus-lost")


@dataclass
class RunRecord:
    """One run, complete or partial: its rows and everything ``run.json`` says of it.

    Made by the master as the run goes (``for_scenario``), read back by ``load_run``. Row k of
    ``data`` is time ``t_k`` then the outputs at ``t_k`` (``columns``); only the first
    ``steps_done + 1`` rows are results. ``components`` records every component's kind, FMU
    file and parameters as the scenario gave them.
    """

    run_id: str
    columns: list[str]
    data: np.ndarray  # (rows, 1 + n_columns): time first
    status: str = "ok"
    error: str = ""
    failed_component: str | None = None
    mode: str = "local"
    wall_time: float = 0.0  # s, elapsed
    steps_done: int = 0
    stats: dict = field(default_factory=dict)  # e.g. the lockstep statistics
    scenario: str = ""
    scenario_path: str = ""
    coupling: str = ""
    step: float = 0.0
    stop_time: float = 0.0
    summary_roles: dict[str, list[str]] = field(default_factory=dict)
    components: dict[str, dict] = field(default_factory=dict)
    metrics: dict[str, float] = field(default_factory=dict)
    output: str = "out"  # the scenario's output folder
    plots: bool = True  # the scenario's wish for PNG plots
    started: str = ""  # ISO 8601, UTC
    ended: str = ""
    process: dict = field(default_factory=dict)  # pid, host, start_ticks of the writing process
    #: the zenoh bus of the run (cosim.bus.describe): mode, config file, endpoints; {} = none
    bus: dict = field(default_factory=dict)
    out_dir: Path | None = None
    torn_lines: int = 0  # read back: a last line cut by a kill, ignored
    results: str = CSV_NAME  # the results in the run folder: results.csv or results.parquet
    #: recorded String signals: "component.variable" -> [(row, value)], the value at row 0
    #: and each change (``cosim.run.strings``); strings.csv in the run folder
    strings: dict[str, list[tuple[int, str]]] = field(default_factory=dict)
    #: the scenario events that fired: {"time" (s), "event", "what"} (``cosim.run.events``)
    events: list[dict] = field(default_factory=list)
    #: statistics of the master itself (the real-time pacing), merged into ``stats``
    stats_extra: dict = field(default_factory=dict, repr=False)

    @classmethod
    def for_scenario(cls, sc, run_id: str, columns: list[str], mode: str = "local") -> RunRecord:
        """An empty record for a run of ``sc``: the time column filled, the outputs NaN."""
        data = np.full((sc.n_steps + 1, 1 + len(columns)), np.nan)
        # sc.point(k) for every k, vectorised: start + k step (the same two roundings), the
        # last point exactly the stop time
        data[:, 0] = sc.start_time + np.arange(sc.n_steps + 1, dtype=np.float64) * sc.step
        data[-1, 0] = sc.stop_time
        components = {
            c.name: {
                "kind": c.kind,
                "fmu": str(c.fmu) if c.fmu is not None else None,
                "parameters": dict(c.parameters),
            }
            for c in sc.components
        }
        return cls(
            run_id, list(columns), data, mode=mode, scenario=sc.name,
            scenario_path=str(sc.path), coupling=sc.coupling, step=sc.step,
            stop_time=sc.stop_time, components=components, output=str(sc.output),
            plots=sc.plots,
            summary_roles={role: _signals(sigs) for role, sigs in sc.summary.items()},
        )  # fmt: skip

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def rows(self) -> np.ndarray:
        """The result rows: ``t_0`` .. ``t_steps_done``."""
        return self.data[: self.steps_done + 1]

    @property
    def simulated_time(self) -> float:
        return float(self.data[self.steps_done, 0]) if len(self.data) else 0.0

    @property
    def real_time_factor(self) -> float:
        return self.simulated_time / self.wall_time if self.wall_time > 0 else float("inf")

    def column(self, name: str) -> np.ndarray:
        return self.rows[:, 1 + self.columns.index(name)]

    def string_column(self, name: str) -> np.ndarray:
        """A recorded String signal, one value per row (an object array)."""
        changes = self.strings[name]
        out = np.empty(self.steps_done + 1, dtype=object)
        for (row, value), nxt in zip(changes, [*changes[1:], (len(out), None)], strict=True):
            out[row : nxt[0]] = value
        return out

    def finish(self, steps_done: int, wall_time: float) -> RunRecord:
        """Keep the rows done (partial results are complete rows) and the elapsed time."""
        self.steps_done = max(0, steps_done)
        self.data = self.data[: self.steps_done + 1]
        self.wall_time = wall_time
        return self

    @property
    def meta(self) -> dict:
        """What ``run.json`` holds."""
        keys = ("run_id", "scenario", "scenario_path", "mode", "status", "error",
                "failed_component", "coupling", "step", "stop_time", "steps_done", "wall_time",
                "started", "ended", "process", "bus", "results", "summary_roles",
                "components", "stats", "metrics", "events")  # fmt: skip
        return {k: getattr(self, k) for k in keys}

    @classmethod
    def from_meta(cls, columns: list[str], data: np.ndarray, meta: dict) -> RunRecord:
        known = {f for f in cls.__dataclass_fields__ if f not in ("columns", "data", "torn_lines")}
        fields = {k: v for k, v in meta.items() if k in known}
        fields.setdefault("run_id", "?")
        fields.setdefault("steps_done", max(0, len(data) - 1))
        return cls(columns=list(columns), data=data, **fields)


class RowSink(Protocol):
    """Receives a run's rows as the master produces them (a progress bar, a streaming
    writer): ``open`` before the first step (row 0 is final), ``rows(record, start, stop)``
    when rows ``start .. stop - 1`` of ``record.data`` are final, ``close`` at the end (the
    record's status and ``steps_done`` are final then; after a fault, the rows done since the
    last ``rows`` call, up to ``steps_done``, are final too)."""

    def open(self, record: RunRecord) -> None: ...

    def rows(self, record: RunRecord, start: int, stop: int) -> None: ...

    def close(self, record: RunRecord) -> None: ...


def _signals(role_signals) -> list[str]:
    return [f"{c}.{v}" for c, v in role_signals]


def csv_header(columns: list[str]) -> str:
    """``time,<column>,...``; a column name with a comma, a double quote or a line break in
    double quotes (RFC 4180, ``runfolder.csv_field``); ``read_csv`` parses it back."""
    return header_line(["time", *columns])


def write_csv(path: Path, columns: list[str], data: np.ndarray) -> None:
    """Time first; ``%.17g`` keeps every float64 exactly (so CSVs of two runs compare bitwise):
    the bytes of ``np.savetxt(path, data, fmt="%.17g", delimiter=",", header=..., comments="")``,
    written by the formatter the streamed runs use."""
    body = format_rows(data.reshape(-1, 1 + len(columns))) if len(data) else b""
    with _writing(path):
        Path(path).write_bytes((csv_header(columns) + "\n").encode() + body)


def read_csv(path: Path) -> tuple[list[str], np.ndarray, int]:
    """``(columns, rows, torn)``: the complete rows of a results file, a torn last line (cut by
    a kill) ignored and counted; ValueError naming ``file:line`` for a bad line elsewhere."""
    data, torn, header = read_rows(path)
    if not header or header[0] != "time":
        raise ValueError(f"{path}: first column must be 'time', got {header[:1]}")
    return header[1:], data, torn


def read_parquet(path: Path) -> tuple[list[str], np.ndarray, int]:
    """``(columns, rows, torn)`` of a ``results.parquet`` folder (``read_csv``'s contract: a
    file the writer did not finish ignored and counted)."""
    data, torn, header = read_parts(path)
    if not header or header[0] != "time":
        raise ValueError(f"{path}: first column must be 'time', got {header[:1]}")
    return header[1:], data, torn


def load_run(run_dir: str | Path) -> RunRecord:
    """A run folder read back (``results.csv`` or ``results.parquet``, and ``run.json``):
    complete, partial, or the prefix a killed run left on disk (then ``status`` is still
    ``running``: see ``run_status``)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir}: no such folder" if not run_dir.exists() else
                         f"{run_dir}: not a folder (a run folder holds run.json and "
                         f"{CSV_NAME} or {PARQUET_NAME})")  # fmt: skip
    meta_path = run_dir / META_NAME
    try:
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{meta_path}: unreadable ({exc})") from None
    csv, parquet, mcap = run_dir / CSV_NAME, run_dir / PARQUET_NAME, run_dir / MCAP_NAME
    if mcap.is_file() and (meta.get("results") == MCAP_NAME or not csv.is_file()):
        from cosim.viewers.mcapfile import read_mcap

        columns, data, torn, _ = read_mcap(mcap)
    elif parquet.is_dir() and (meta.get("results") == PARQUET_NAME or not csv.is_file()):
        columns, data, torn = read_parquet(parquet)
    elif csv.is_file():
        columns, data, torn = read_csv(csv)
    else:
        raise ValueError(f"run directory {str(run_dir)!r} has no {CSV_NAME}, {PARQUET_NAME} "
                         f"or {MCAP_NAME}")  # fmt: skip
    rec = RunRecord.from_meta(columns, data, meta)
    rec.steps_done = max(0, len(data) - 1)  # what is on disk
    rec.torn_lines = torn
    rec.out_dir = run_dir
    if (run_dir / STRINGS_NAME).is_file():
        rec.strings = read_strings(run_dir / STRINGS_NAME, rec)
    return rec


def write_strings(path: Path, rec: RunRecord) -> None:
    """``strings.csv``: ``time,signal,value`` (RFC 4180), the value of each recorded String
    at t_0 and at every row where it changed."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["time", "signal", "value"])
    times = rec.data[:, 0]
    for name, changes in rec.strings.items():
        for row, value in changes:
            if row < len(times):
                w.writerow([f"{times[row]:.17g}", name, value])
    with _writing(path):
        Path(path).write_text(buf.getvalue(), encoding="utf-8")


def read_strings(path: Path, rec: RunRecord) -> dict[str, list[tuple[int, str]]]:
    """``strings.csv`` back as ``RunRecord.strings`` (rows found by their time)."""
    import csv

    times = rec.data[: rec.steps_done + 1, 0]
    out: dict[str, list[tuple[int, str]]] = {}
    with open(path, encoding="utf-8", newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header != ["time", "signal", "value"]:
            raise ValueError(f"{path}:1: expected the header time,signal,value")
        for line, row in enumerate(reader, 2):
            if len(row) != 3:
                raise ValueError(f"{path}:{line}: expected 3 fields, got {len(row)}")
            t = float(row[0])
            k = int(np.searchsorted(times, t))
            if k < len(times) and times[k] == t:
                out.setdefault(row[1], []).append((k, row[2]))
    return out


def run_status(rec: RunRecord) -> str:
    """How the run ended; for a record still ``running`` whose process is gone, where its
    results end: ``incomplete (process ended at t = … s)``."""
    if rec.status != "running":
        return rec.status
    proc = rec.process or {}
    alive = writer_alive(proc)
    t = f"{rec.simulated_time:.6g}"
    if alive:
        return f"running (process {proc.get('pid')} is still running: partial, up to t = {t} s)"
    if alive is None:
        return (f"running on host {proc.get('host')} (process {proc.get('pid')}) or ended "
                f"there: partial, up to t = {t} s")  # fmt: skip
    if not len(rec.rows):
        return "incomplete (process ended before the first row was written)"
    return f"incomplete (process ended at t = {t} s)"


class ResultsStream:
    """A row sink that writes the run folder as the run goes (``cosim run`` uses one).

    ``open``: the folder, ``run.json`` (status ``running``, the scenario, every component's
    parameters, the start time, the process) and ``results.csv`` (header and row 0; with
    ``format="parquet"``, the folder ``results.parquet`` and its first file, row 0), before the
    first step. ``rows``: hands the new rows to a :class:`~cosim.runfolder.RowStream` (its
    writer thread formats and writes them, at most ``flush_interval`` s or ``flush_rows`` rows
    behind); raises its ``WriteFailure`` once a write failed, which stops the run. ``close``:
    the remaining rows, then the file is complete (``write_run(..., csv=False)`` adds the rest
    of the folder). The CSV file is byte-identical to what ``write_csv`` writes for the same
    rows; the Parquet files hold the same columns as float64, one file and row group per batch.
    ``every``: only every N-th row of the record goes to the file (``--output-interval``), and
    the last one (the stop time, or where the run ended); the record in memory, hence
    run.json's metrics and summary.md, keeps every step.
    """

    def __init__(
        self,
        out_dir,
        *,
        format: str = "csv",
        flush_interval: float = FLUSH_INTERVAL,
        flush_rows: int = FLUSH_ROWS,
        fsync: bool = True,
        formatter=None,
        every: int = 1,
    ):
        if format not in FORMATS:
            raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {format!r}")
        if every < 1:
            raise ValueError(f"every must be >= 1 (rows), got {every}")
        self.every = int(every)
        self._steps: list[int] = []  # the record's row of each row handed to the file
        self.out_dir = Path(out_dir)
        self.format = format
        self.path = self.out_dir / FORMATS[format]
        if format == "mcap":
            from cosim.viewers.mcapfile import McapStream as kind
        else:
            kind = RowStream if format == "csv" else ParquetStream
        own = {"formatter": formatter or format_rows} if format == "csv" else (
            {"formatter": formatter} if formatter else {})  # fmt: skip
        self.stream = kind(self.path, flush_interval=flush_interval, flush_rows=flush_rows,
                           fsync=fsync, **own)  # fmt: skip
        self.opened = False
        self._data: np.ndarray | None = None
        self._next = 0  # the first row not yet handed to the stream
        self._closed = False

    @property
    def failure(self) -> BaseException | None:
        return self.stream.failure

    @property
    def written(self) -> int:
        """Rows complete in the file (row 0 included)."""
        return self.stream.written

    @property
    def steps_written(self) -> int:
        """The step of the last row complete in the file (0: row 0 only, or none)."""
        n = self.stream.written
        return self._steps[n - 1] if 0 < n <= len(self._steps) else 0

    def _hand(self, start: int, stop: int, last: bool = False):
        """The record's rows ``start .. stop - 1`` that go to the file (every ``every``-th,
        and ``stop - 1`` when ``last``), as an array; their steps noted."""
        if self.every == 1:
            self._steps.extend(range(start, stop))
            return self._data[start:stop]
        steps = [k for k in range(start, stop) if k % self.every == 0]
        if last and stop > start and (not steps or steps[-1] != stop - 1):
            steps.append(stop - 1)
        self._steps.extend(steps)
        return self._data[steps]
    def open(self, record: RunRecord) -> None:
        with _writing(self.out_dir):
            self.out_dir.mkdir(parents=True, exist_ok=True)
        record.started = record.started or now_iso()
        record.process = process_identity()
        record.results = FORMATS[self.format]
        s = self.stream
        meta = {k: v for k, v in record.meta.items()
                if k not in ("steps_done", "wall_time", "ended", "stats", "metrics")}  # fmt: skip
        meta.update(status="running", error="", flush={
            "interval_s": s.flush_interval, "rows": s.flush_rows,
            "fsync_interval_s": s.fsync_interval if s.fsync else None})  # fmt: skip
        write_json_atomic(self.out_dir / META_NAME, meta)
        self._data = record.data
        if self.format == "mcap":
            s.record = record  # the file's channels and its end come from the record
        s.open(csv_header(record.columns), record.data[:1])
        self._steps = [0]
        self._next = 1
        self.opened = True

    def rows(self, record: RunRecord, start: int, stop: int) -> None:
        if stop > self._next:
            rows = self._hand(self._next, stop)
            if len(rows):
                self.stream.hand(rows)
            self._next = stop

    def close(self, record: RunRecord) -> None:
        if not self.opened or self._closed:
            return
        self._closed = True
        end = record.steps_done + 1
        tail = None
        if end > self._next:
            tail = self._hand(self._next, end, last=True)
        elif self.every > 1 and end > 1 and self._steps[-1] != end - 1:
            tail = self._hand(end - 1, end, last=True)  # the last row, not on the stride
        self.stream.close(tail if tail is not None and len(tail) else None)
        self._next = max(self._next, end)
        if self.stream.failure is not None:
            raise self.stream.failure


class _writing:
    """Turns an OSError while writing ``path`` into a ``WriteFailure`` naming it."""

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if exc is not None and isinstance(exc, OSError) and not isinstance(exc, WriteFailure):
            raise WriteFailure(self.path, exc) from None
        return False


# --------------------------------------------------------------------------- metrics
#: the reductions of the C core (fmus/master/metrics.h), in the summary's order: the name of
#: the metric its COSIM_METRIC_* slot holds
REDUCED = ("tracking_error_rms_m", "tracking_error_max_m", "final_error_m", "max_tilt_deg",
           "max_rotor_speed_rad_s", "max_rotor_acceleration_rad_s2", "max_current_A",
           "rms_current_A", "electrical_energy_J", "peak_power_W", "mean_power_W",
           "max_swing_deg", "reference_end_s", "residual_swing_deg")  # fmt: skip


class Reductions:
    """The summary's reductions of one run (every metric but the simulated and wall times) in
    the C core (``fmus/master/metrics.c``, formulas there): one accumulator set fed row by
    row, for the ``roles`` (role -> column names, ``RunRecord.summary_roles``) over
    ``columns`` (a row's values in this order; a role's names not among them are left out,
    as a record without those columns has them).

    :func:`metrics` feeds it a record's rows in one call (:meth:`feed`); the native loop
    feeds it each step's outputs as it goes (``cosim/run/native.py``: ``c`` is then its
    ``row_ctx``, ``times`` the record's time column), so a sweep's case, which records none
    of these columns, gets the numbers of the same case run alone bit for bit."""

    def __init__(self, roles: dict[str, list[str]], columns: list[str]):
        from cosim._native import ffi, lib

        index = {c: i for i, c in enumerate(columns)}

        def cols(role):
            return [index[n] for n in roles.get(role, []) if n in index]

        ref, flown = cols("reference"), cols("flown")
        pairs = len(ref) if ref and len(ref) == len(flown) else 0
        lists = {"reference": ref[:pairs], "flown": flown[:pairs], "moving": ref,
                 "tilt": cols("tilt"), "rotor": cols("rotor_speed"), "current": cols("current"),
                 "energy": cols("energy"), "power": cols("power"), "swing": cols("swing")}
        m = self.c = ffi.new("cosim_metrics *")
        self._keep = []
        for name, idx in lists.items():
            arr = ffi.new("size_t[]", idx or [0])
            self._keep.append(arr)
            setattr(m, name, arr)
        m.n_pairs, m.n_ref, m.n_tilt = pairs, len(ref), len(lists["tilt"])
        m.n_rotor, m.n_current = len(lists["rotor"]), len(lists["current"])
        m.n_energy, m.n_power, m.n_swing = len(lists["energy"]), len(lists["power"]), len(
            lists["swing"])  # fmt: skip
        m.state = state = ffi.new("double[]", max(1, m.n_rotor + m.n_ref + 2 * m.n_energy))
        self._keep.append(state)
        self._times = None
        lib.cosim_metrics_reset(m)

    @property
    def rows(self) -> int:
        """The rows fed so far."""
        return int(self.c.rows)

    @property
    def times(self):
        """The time column the native loop's row hook reads (``times[row]``), kept alive
        here: a float64 array."""
        return self._times

    @times.setter
    def times(self, t: np.ndarray) -> None:
        from cosim._native import ffi

        if t.dtype != np.float64 or not t.flags.c_contiguous:
            raise ValueError("times must be a contiguous float64 array")
        self._times = t
        self.c.times = ffi.cast("const double *", t.ctypes.data)

    def row(self, t: float, values) -> None:
        """One row: its time [s] and its values (every column, in ``columns``' order)."""
        from cosim._native import ffi, lib

        buf = ffi.new("double[]", [float(v) for v in values] or [0.0])
        lib.cosim_metrics_row(self.c, float(t), buf, 1)

    def feed(self, rows: np.ndarray) -> None:
        """Rows of a record, time first (``RunRecord.rows``'s layout, row- or column-major),
        in one C call."""
        from cosim._native import ffi, lib

        a = rows
        if not len(a):
            return
        if a.ndim != 2 or a.dtype != np.float64 or min(a.strides) <= 0 or any(
                s % 8 for s in a.strides):  # fmt: skip
            a = np.ascontiguousarray(a, dtype=np.float64).reshape(len(rows), -1)
        rs, cs = a.strides[0] // 8, a.strides[1] // 8
        p = ffi.cast("const double *", a.ctypes.data)
        lib.cosim_metrics_rows(self.c, p, rs, p + cs, rs, cs, len(a))

    def values(self) -> dict[str, float]:
        """The metrics of the rows fed, in the summary's order (those defined)."""
        from cosim._native import ffi, lib

        out = ffi.new("double[]", len(REDUCED))
        mask = lib.cosim_metrics_finish(self.c, out)
        return {name: float(out[k]) for k, name in enumerate(REDUCED) if mask >> k & 1}


def metrics(rd: RunRecord, reductions: Reductions | None = None) -> dict[str, float]:
    """Summary numbers (SI units; angles in degrees where the name says so): the reductions
    of the scenario's ``[summary]`` roles over the record's rows (:class:`Reductions`, one C
    call; ``reductions``: those a native loop made as it stepped this record's rows, which
    then need not hold their columns), then the simulated time, the wall time, the real-time
    factor and the macro steps per second."""
    t = rd.rows[:, 0]
    if reductions is None:
        reductions = Reductions(rd.meta.get("summary_roles", {}), rd.columns)
        reductions.feed(rd.rows)
    elif reductions.rows != len(t):
        raise ValueError(f"reductions of {reductions.rows} rows for a record of {len(t)}")
    out = reductions.values()
    wall = float(rd.meta.get("wall_time", 0.0) or 0.0)
    sim = float(t[-1] - t[0]) if len(t) else 0.0
    out["simulated_time_s"] = sim
    if wall > 0:  # unknown for the record of a killed run
        out["wall_time_s"] = wall
        out["real_time_factor"] = sim / wall
        if len(t) > 1:
            out["macro_steps_per_s"] = (len(t) - 1) / wall
    return out


LABELS = {
    "tracking_error_rms_m": ("tracking error RMS", "m"),
    "tracking_error_max_m": ("tracking error max", "m"),
    "final_error_m": ("final position error", "m"),
    "max_tilt_deg": ("max tilt", "deg"),
    "max_rotor_speed_rad_s": ("max rotor speed", "rad/s"),
    "max_rotor_acceleration_rad_s2": ("max rotor acceleration", "rad/s²"),
    "max_current_A": ("max motor current", "A"),
    "rms_current_A": ("RMS motor current", "A"),
    "electrical_energy_J": ("electrical energy", "J"),
    "peak_power_W": ("peak electrical power", "W"),
    "mean_power_W": ("mean electrical power", "W"),
    "max_swing_deg": ("max swing", "deg"),
    "reference_end_s": ("reference at rest from", "s"),
    "residual_swing_deg": ("residual swing", "deg"),
    "simulated_time_s": ("simulated time", "s"),
    "wall_time_s": ("wall time", "s"),
    "real_time_factor": ("real-time factor", "×"),
    "macro_steps_per_s": ("macro steps per second", "1/s"),
}


def bus_line(bus: dict) -> str:
    """The summary's line on the zenoh bus of a run (``RunRecord.bus``)."""
    parts = [f"- bus: zenoh {bus.get('mode', '?')}"]
    if bus.get("config"):
        parts.append(f"config `{bus['config']}`")
    for name in ("listen", "connect"):
        if bus.get(name):
            parts.append(f"{name} {', '.join(bus[name])}")
    return ", ".join(parts)


def summary_markdown(rd: RunRecord, m: dict[str, float]) -> str:
    meta = rd.meta
    torn = [f"- {rd.torn_lines} torn last line(s) (cut by the end of the process) ignored"]
    lines = [
        f"# Run {meta.get('run_id', '?')}",
        "",
        f"- scenario: `{meta.get('scenario', '?')}` ({meta.get('scenario_path', '')})",
        f"- mode: {meta.get('mode', '?')}, coupling: {meta.get('coupling', '?')}, "
        f"communication step: {meta.get('step', '?')} s, stop time: {meta.get('stop_time', '?')} s",
        f"- status: **{run_status(rd)}**" + (f" — {meta['error']}" if meta.get("error") else ""),
        f"- rows: {len(rd.rows)} (steps done: {meta.get('steps_done', len(rd.rows) - 1)})",
        *(torn if rd.torn_lines else []),
        *([bus_line(rd.bus)] if rd.bus else []),
        "",
        "| quantity | value | unit |",
        "|---|---:|---|",
    ]
    for key, value in m.items():
        label, unit = LABELS.get(key, (key, ""))
        lines.append(f"| {label} | {_fmt(value)} | {unit} |")
    lines.append("")
    if rd.events:
        lines += ["## Events", "", "| time (s) | event | what |", "|---:|---|---|"]
        lines += [f"| {e['time']:.6g} | {e['event']} | {e['what']} |" for e in rd.events]
        lines.append("")
    return "\n".join(lines)


def _fmt(x: float) -> str:
    if not math.isfinite(x):
        return str(x)
    if x != 0 and (abs(x) >= 1e5 or abs(x) < 1e-3):
        return f"{x:.4e}"
    return f"{x:.4f}"


# --------------------------------------------------------------------------- writing
def write_run(
    rec: RunRecord,
    out_dir: Path,
    plots: bool = True,
    *,
    csv: bool = True,
    meta: bool = True,
    plotter=None,
) -> dict[str, float]:
    """Write CSV (unless ``csv=False``: a streamed run's file is complete already, a report
    leaves the record as it is), run.json (unless ``meta=False``), summary.md and (optionally)
    the plots (drawn by ``plotter``, a ``cosim.plots.PlotWorkers``, when given, else in this
    process); returns the metrics. ``WriteFailure`` names the file that could not be written."""
    out_dir = Path(out_dir)
    with _writing(out_dir):
        out_dir.mkdir(parents=True, exist_ok=True)
    if csv:
        write_csv(out_dir / CSV_NAME, rec.columns, rec.rows)
        rec.results = CSV_NAME
    if rec.strings:
        write_strings(out_dir / STRINGS_NAME, rec)
    m = metrics(rec) if len(rec.rows) else {}
    rec.metrics = m
    if meta:
        write_json_atomic(out_dir / META_NAME, {**rec.meta, "metrics": m})
    with _writing(out_dir / SUMMARY_NAME):
        (out_dir / SUMMARY_NAME).write_text(summary_markdown(rec, m), encoding="utf-8")
    if plots and len(rec.rows) > 1:
        if plotter is not None:
            plotter.plot(rec, out_dir)
        else:
            from cosim.plots import plot_all

            plot_all(rec, out_dir)
    rec.out_dir = out_dir
    return m


def write_results(
    rec: RunRecord,
    out_dir: Path | None = None,
    plots: bool | None = None,
    *,
    csv: bool = True,
    plotter=None,
) -> Path:
    """``<output>/<run>/`` (or ``out_dir``) for a run, complete or partial."""
    out_dir = Path(out_dir) if out_dir is not None else Path(rec.output) / rec.run_id
    write_run(rec, out_dir, rec.plots if plots is None else plots, csv=csv, plotter=plotter)
    return out_dir
