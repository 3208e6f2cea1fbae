"""The flight's run folder, written as the flight goes, so that a hard kill leaves a readable
prefix.

- ``flight.json`` is written before anything is armed, with ``"status": "running"``, the
  mission, the settings, the limits, the mission's peaks, the start time and the process id;
  it is rewritten (atomically: a temporary file renamed over it) when a run starts (its anchor
  frame) or ends, and when the flight ends (the final status).
- ``telemetry_<run>.csv`` (time first) is created with its header when the run starts, before
  its first setpoint; it is a :class:`cosim.runfolder.RowStream`, the writer of ``cosim
  run``'s results: the setpoint loop only hands each tick over, a thread of the stream
  formats the rows (the tick grid and the derived columns, :class:`_GridFormatter`) and
  writes them by that module's flush rule (at most :data:`FLUSH_INTERVAL` s of wall time or
  :data:`FLUSH_ROWS` rows behind, fsynced at most a second after a write). A hard kill loses
  at most that, and may leave one torn last line, which the reader ignores.
- A failed write (disk full, ...) is kept in :attr:`FolderRecorder.failure`: the flight checks
  it at every tick and lands.

The atomic JSON writes, the writer's identity and the torn-line-tolerant reader are also
those of :mod:`cosim.runfolder`.

Rows are written for every tick of the grid up to the latest one sent, skipped ticks as NaN,
so row k is always t = k / rate.
"""

from __future__ import annotations

import json
import pathlib
import time

import numpy as np

from cosim.runfolder import (
    FLUSH_INTERVAL,
    FLUSH_ROWS,
    RowStream,
    check_flush,
    now_iso,
    process_identity,
    write_json_atomic,
)
from cosim.runfolder import read_rows as read_rows  # the reader of the telemetry files
from flightstack.mission.frames import LocalFrame
from flightstack.mission.setpoints import NED_COLUMNS, REFERENCE_COLUMNS
from flightstack.mission.tracking import DERIVED_COLUMNS, ESTIMATE_COLUMNS, derived
from flightstack.offboard.outputs import Recorder

FLIGHT_FILE = "flight.json"
FORMAT = "flightstack-flight/1"

CSV_COLUMNS = (
    "t",
    *(f"{c}_ref" for c in REFERENCE_COLUMNS),
    *(f"sp_{c}" for c in NED_COLUMNS),
    *ESTIMATE_COLUMNS,
    *DERIVED_COLUMNS,
    "send_time",
)
_ROW_FORMAT = ",".join(["%.9g"] * len(CSV_COLUMNS)) + "\n"


def frame_dict(frame: LocalFrame) -> dict:
    return {
        "north": frame.north,
        "east": frame.east,
        "down": frame.down,
        "heading": frame.heading,
        "origin": list(frame.origin),
    }


def frame_from_dict(d: dict) -> LocalFrame:
    return LocalFrame(
        float(d["north"]),
        float(d["east"]),
        float(d["down"]),
        float(d["heading"]),
        tuple(float(v) for v in d["origin"]),
    )


class _GridFormatter:
    """The :class:`~cosim.runfolder.RowStream` formatter of one run's CSV: rows ``[k,
    send_time, *estimate]`` in tick order become every tick of the grid from the first not yet
    written to the last ``k`` (skipped ticks as NaN rows; a row whose send time is NaN only
    extends the grid), with the reference, the setpoint and the derived columns."""

    def __init__(self, frame: LocalFrame, table, stale_after: float):
        self.frame, self.table, self.stale_after = frame, table, float(stale_after)
        self.next = 0  # the first tick not yet written

    def __call__(self, rows: np.ndarray) -> bytes:
        table, first = self.table, self.next
        ks = rows[:, 0].astype(np.int64)
        last = min(int(ks.max()) if len(ks) else -1, len(table) - 1)
        if last < first:
            return b""
        grid = np.arange(first, last + 1)
        est = np.full((len(grid), len(ESTIMATE_COLUMNS)), np.nan)
        send = np.full(len(grid), np.nan)
        sent = (ks >= first) & (ks <= last) & np.isfinite(rows[:, 1])
        est[ks[sent] - first] = rows[sent, 2:]
        send[ks[sent] - first] = rows[sent, 1]
        d = derived(self.frame, table.reference[grid], est, self.stale_after, send_time=send,
                    table_t=table.t, table_reference=table.reference)  # fmt: skip
        data = np.column_stack(
            [
                table.t[grid],
                table.reference[grid],
                table.ned[grid],
                est,
                *(d[c] for c in DERIVED_COLUMNS),
                send,
            ]
        )
        self.next = last + 1
        return "".join(_ROW_FORMAT % tuple(row) for row in data.tolist()).encode()


class FolderRecorder(Recorder):
    """The run folder ``out`` (see the module docstring). Not reusable across flights."""

    def __init__(
        self,
        out,
        *,
        flush_interval: float = FLUSH_INTERVAL,
        flush_rows: int = FLUSH_ROWS,
        fsync: bool = True,
    ):
        check_flush(flush_interval, flush_rows)
        self.out = pathlib.Path(out)
        self.flush_interval = float(flush_interval)
        self.flush_rows = flush_rows
        self.fsync = fsync
        self.meta: dict = {}
        self.begun = False  # flight.json was written
        self._failure: str | None = None
        self._stream: RowStream | None = None  # the open run's CSV
        self._grid: _GridFormatter | None = None
        self._run: dict | None = None

    @property
    def failure(self) -> str | None:
        """The first failed write (``cannot write <file>: <why>``), or None; the flight checks
        it at every tick."""
        self._keep_failure(self._stream)
        return self._failure

    def _keep_failure(self, stream: RowStream | None) -> None:
        if self._failure is None and stream is not None and stream.failure is not None:
            self._failure = str(stream.failure)

    @failure.setter
    def failure(self, why: str | None) -> None:
        self._failure = why

    # -- flight ---------------------------------------------------------------------------------
    def begin(self, meta: dict) -> None:
        """Create the folder and ``flight.json`` (status running); OSError if that fails."""
        self.out.mkdir(parents=True, exist_ok=True)
        self.meta = {
            "format": FORMAT,
            "status": "running",
            "started": now_iso(),
            "started_unix": time.time(),
            **process_identity(),  # pid, host, start_ticks
            "flush": {"interval_s": self.flush_interval, "rows": self.flush_rows},
            **meta,
            "runs": [],
        }
        self._write_meta()
        self.begun = True

    def finish(self, status: str, **extra) -> None:
        """End the open run, write the final status; OSError if that cannot be written."""
        self.end_run(status="ended" if status == "completed" else "interrupted")
        self.meta.update(status=status, ended=now_iso(), **extra)
        self._write_meta()

    def _write_meta(self) -> None:
        write_json_atomic(self.out / FLIGHT_FILE, self.meta)

    # -- runs -----------------------------------------------------------------------------------
    def begin_run(self, label, mode, frame, table, stale_after) -> None:
        """Open the run's CSV with its header and note the run in flight.json; OSError if not."""
        if self._run is not None:
            self.end_run()
        path = self.out / f"telemetry_{label}.csv"
        run = {
            "label": label,
            "mode": mode,
            "file": path.name,
            "rate": float(table.rate),
            "duration": float(table.duration),
            "ticks": len(table),
            "frame": frame_dict(frame),
            "status": "running",
            "started": now_iso(),
        }
        grid = _GridFormatter(frame, table, stale_after)
        stream = RowStream(path, flush_interval=self.flush_interval, flush_rows=self.flush_rows,
                           fsync=self.fsync, formatter=grid)  # fmt: skip
        stream.open(",".join(CSV_COLUMNS))  # WriteFailure (an OSError) if it cannot
        self._stream, self._grid, self._run = stream, grid, run
        self.meta["runs"].append(run)
        self._write_meta()

    def annotate(self, **fields) -> None:
        """Keep ``fields`` in flight.json's top level (written when it is next rewritten: a
        run's start or end, the end of the flight)."""
        self.meta.update(fields)

    def annotate_run(self, **fields) -> None:
        """Keep ``fields`` in the current run's entry of flight.json (no I/O here: written when
        the run ends, or the flight file is next rewritten)."""
        if self._run is not None:
            self._run.update(fields)

    def tick(self, k: int, send_time: float, snapshot: tuple) -> None:
        """Hand one tick to the run's writer (cheap: no formatting, no I/O on the caller's
        thread); a failed write is kept in :attr:`failure`."""
        if self._stream is None or self.failure is not None:
            return
        try:
            self._stream.hand(np.array([(k, send_time, *snapshot)], dtype=np.float64))
        except OSError as exc:
            self._failure = self._failure or str(exc)

    def end_run(self, last_k: int | None = None, status: str = "done") -> None:
        """Write what is pending (and NaN rows for skipped ticks up to ``last_k``), close."""
        if self._run is None:
            return
        stream, grid, run = self._stream, self._grid, self._run
        last = None
        if last_k is not None:
            last = np.full((1, 2 + len(ESTIMATE_COLUMNS)), np.nan)
            last[0, 0] = last_k
        stream.close(last)
        self._keep_failure(stream)
        self._stream = self._grid = self._run = None
        run["status"] = status
        run["rows"] = grid.next
        self._write_meta()


# -- reading ------------------------------------------------------------------------------------
def read_flight(folder) -> dict:
    """``flight.json`` of a run folder; ValueError (one line) when missing or unreadable."""
    path = pathlib.Path(folder) / FLIGHT_FILE
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path} not found: not a flightstack run folder") from None
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: unreadable ({exc})") from None
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path}: format {meta.get('format')!r}, expected {FORMAT!r}")
    return meta
