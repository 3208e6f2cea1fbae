"""The flight's run folder, written as the flight goes, so that a hard kill leaves a readable
prefix.

- ``flight.json`` is written before anything is armed, with ``"status": "running"``, the
  mission, the settings, the limits, the mission's peaks, the start time and the process id;
  it is rewritten (atomically: a temporary file renamed over it) when a run starts (its anchor
  frame) or ends, and when the flight ends (the final status).
- ``telemetry_<run>.csv`` (time first) is created with its header when the run starts, before
  its first setpoint; rows are appended by a writer thread, off the setpoint loop: the loop
  only appends a tuple to a list; the thread formats and writes them, flushes and fsyncs at
  most :data:`FLUSH_INTERVAL` s of wall time or :data:`FLUSH_ROWS` rows after the oldest row
  it holds, whichever comes first. A hard kill loses at most that, and may leave one torn last
  line, which the reader ignores.
- A failed write (disk full, ...) is kept in :attr:`FolderRecorder.failure`: the flight checks
  it at every tick and lands.

The flush rule, the atomic JSON writes, the writer's identity and the torn-line-tolerant reader
are those of ``cosim run``'s results (:mod:`cosim.runfolder`).

Rows are written for every tick of the grid up to the latest one sent, skipped ticks as NaN,
so row k is always t = k / rate.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import threading
import time

import numpy as np

from cosim.runfolder import FLUSH_INTERVAL, FLUSH_ROWS, now_iso, process_identity, write_json_atomic
from cosim.runfolder import read_rows as read_rows  # the reader of the telemetry files
from flightstack.frames import LocalFrame
from flightstack.setpoints import NED_COLUMNS, REFERENCE_COLUMNS
from flightstack.telemetry import ESTIMATE_COLUMNS
from flightstack.tracking import DERIVED_COLUMNS, derived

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


def run_labels(modes) -> list[str]:
    """File labels: the mode, numbered (``pva1``, ``pva2``) when a mode is flown more than once."""
    modes = list(modes)
    seen: dict[str, int] = {}
    labels = []
    for m in modes:
        seen[m] = seen.get(m, 0) + 1
        labels.append(m if modes.count(m) == 1 else f"{m}{seen[m]}")
    return labels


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


class Recorder:
    """What the flight tells its record; this one keeps nothing (see :class:`FolderRecorder`)."""

    failure: str | None = None

    def begin(self, meta: dict) -> None:
        pass

    def begin_run(self, label: str, mode: str, frame: LocalFrame, table, stale_after: float):
        pass

    def annotate_run(self, **fields) -> None:
        """Facts about the current run for flight.json (written with the run's next update)."""

    def tick(self, k: int, send_time: float, snapshot: tuple) -> None:
        pass

    def end_run(self, last_k: int | None = None, status: str = "done") -> None:
        pass

    def finish(self, status: str, **extra) -> None:
        pass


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
        if not (math.isfinite(flush_interval) and flush_interval > 0):
            raise ValueError(f"flush_interval (s) must be > 0, got {flush_interval!r}")
        if not (isinstance(flush_rows, int) and flush_rows >= 1):
            raise ValueError(f"flush_rows must be an integer >= 1, got {flush_rows!r}")
        self.out = pathlib.Path(out)
        self.flush_interval = float(flush_interval)
        self.flush_rows = flush_rows
        self.fsync = fsync
        self.meta: dict = {}
        self.begun = False  # flight.json was written
        self.failure = None
        self._cond = threading.Condition()
        self._io = threading.Lock()  # held while a block is taken and written (keeps order)
        self._pending: list[tuple] = []
        self._oldest = math.inf  # monotonic time of the oldest pending row
        self._closing = False
        self._file = None
        self._run: dict | None = None
        self._thread: threading.Thread | None = None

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
        self._thread = threading.Thread(target=self._writer, name="flight-recorder", daemon=True)
        self._thread.start()

    def finish(self, status: str, **extra) -> None:
        """End the open run, write the final status; OSError if that cannot be written."""
        try:
            self.end_run(status="ended" if status == "completed" else "interrupted")
        finally:
            with self._cond:
                self._closing = True
                self._cond.notify_all()
            if self._thread is not None:
                self._thread.join(timeout=10.0)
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
        f = open(path, "w")  # noqa: SIM115 - closed in end_run
        try:
            f.write(",".join(CSV_COLUMNS) + "\n")
            f.flush()
        except OSError:
            f.close()
            raise
        with self._io:
            self._file = f
            self._run = {
                **run,
                "_frame": frame,
                "_table": table,
                "_stale_after": float(stale_after),
                "_next": 0,
            }
        self.meta["runs"].append(run)
        self._write_meta()

    def annotate_run(self, **fields) -> None:
        """Keep ``fields`` in the current run's entry of flight.json (no I/O here: written when
        the run ends, or the flight file is next rewritten)."""
        with self._io:
            if self._run is None:
                return
            label = self._run["label"]
        for r in self.meta["runs"]:
            if r["label"] == label:
                r.update(fields)

    def tick(self, k: int, send_time: float, snapshot: tuple) -> None:
        """Hand one tick to the writer (cheap: no formatting, no I/O on the caller's thread)."""
        with self._cond:
            first = not self._pending
            if first:
                self._oldest = time.monotonic()
            self._pending.append((k, send_time, snapshot))
            if first or len(self._pending) >= self.flush_rows:
                self._cond.notify()  # the writer starts its interval / writes now

    def end_run(self, last_k: int | None = None, status: str = "done") -> None:
        """Write what is pending (and NaN rows for skipped ticks up to ``last_k``), close."""
        if self._run is None:
            return
        try:
            self._drain(last_k)
        finally:
            with self._io:
                run, f = self._run, self._file
                self._run, self._file = None, None
            if f is not None:
                try:
                    f.close()
                except OSError as exc:
                    self._fail(run["file"], exc)
        for r in self.meta["runs"]:
            if r["label"] == run["label"]:
                r["status"] = status
                r["rows"] = run["_next"]
        self._write_meta()

    # -- writing --------------------------------------------------------------------------------
    def _fail(self, name: str, exc: OSError) -> None:
        if self.failure is None:
            why = exc.strerror or str(exc)
            self.failure = f"cannot write {self.out / name}: {why}"

    def _writer(self) -> None:
        while True:
            with self._cond:
                while not self._pending and not self._closing:
                    self._cond.wait()
                if self._closing and not self._pending:
                    return
                while len(self._pending) < self.flush_rows and not self._closing:
                    left = self._oldest + self.flush_interval - time.monotonic()
                    if left <= 0:
                        break
                    self._cond.wait(left)
            self._drain()

    def _drain(self, last_k: int | None = None) -> None:
        """Take every pending row and write it (in order: under the I/O lock)."""
        with self._io:
            with self._cond:
                block, self._pending = self._pending, []
            run, f = self._run, self._file
            if run is None or f is None or self.failure is not None:
                return
            try:
                text = self._format(run, block, last_k)
                if text:
                    f.write(text)
                    f.flush()
                    if self.fsync:
                        os.fsync(f.fileno())
            except OSError as exc:
                self._fail(run["file"], exc)

    @staticmethod
    def _format(run: dict, block: list[tuple], last_k: int | None) -> str:
        table = run["_table"]
        first = run["_next"]
        last = max([k for k, _, _ in block] + ([last_k] if last_k is not None else []), default=-1)
        last = min(last, len(table) - 1)
        if last < first:
            return ""
        ks = np.arange(first, last + 1)
        est = np.full((len(ks), len(ESTIMATE_COLUMNS)), np.nan)
        send = np.full(len(ks), np.nan)
        for k, s, snap in block:
            if first <= k <= last:
                est[k - first] = snap
                send[k - first] = s
        d = derived(run["_frame"], table.reference[ks], est, run["_stale_after"])
        data = np.column_stack(
            [
                table.t[ks],
                table.reference[ks],
                table.ned[ks],
                est,
                *(d[c] for c in DERIVED_COLUMNS),
                send,
            ]
        )
        run["_next"] = last + 1
        return "".join(_ROW_FORMAT % tuple(row) for row in data.tolist())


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
