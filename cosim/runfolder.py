"""A run folder that survives its process: rows streamed to a CSV file as they come, a JSON
record rewritten atomically, the identity of the process that writes them; read back with the
torn last line of a killed writer ignored.

Shared by ``cosim run`` (:mod:`cosim.results`) and the flight stack (:mod:`flightstack.record`);
numpy and the standard library only (no FMI, no bus).

The flush rule (:class:`RowStream`): the producer only hands over rows (a list append); a
writer thread formats and writes them once :data:`FLUSH_ROWS` rows are waiting, or
:data:`FLUSH_INTERVAL` s of wall time after the oldest waiting row was being computed,
whichever comes first. A process killed at any moment (SIGKILL, out of memory) leaves every
row older than that on disk (a written file outlives its process), and perhaps one torn last
line, which :func:`read_rows` ignores and counts. The writer also fsyncs, at most
:data:`FSYNC_INTERVAL` s after a write (not after each: an fsync makes the kernel commit its
journal, CPU time taken from the run on a small machine), so a power cut or a kernel crash
loses at most that much more. Should the writer fall a whole batch behind (``2 * flush_rows``
rows handed but not written: a disk slower than the run), the producer waits for it, so the
bound holds whatever the load. A failed write or fsync (disk full, an I/O error, a read-only
folder) is kept as a :class:`WriteFailure` naming the file and the OS error, the file is cut
back to its last complete row, and the next hand-over raises it.
"""

from __future__ import annotations

import csv
import datetime
import errno
import io
import json
import math
import os
import pathlib
import socket
import threading
import time

import numpy as np

#: at most this much wall time (s) between a row being computed and it being written
FLUSH_INTERVAL = 1.0
#: at most this many rows waiting before they are written
FLUSH_ROWS = 1000
#: at most this much wall time (s) between a write and its fsync
FSYNC_INTERVAL = 1.0


class WriteFailure(OSError):
    """A file of the run folder could not be written: ``cannot write <file>: <OS error>``."""

    def __init__(self, path, exc: BaseException):
        code = getattr(exc, "errno", None) or errno.EIO
        why = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        super().__init__(code, why, str(path))

    def __str__(self) -> str:
        return f"cannot write {self.filename}: {self.strerror}"


def now_iso() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds")


def write_json_atomic(path: pathlib.Path, data: dict) -> None:
    """Write ``data`` to ``path`` through a temporary file renamed over it (never half a file;
    a failure leaves the previous file). ``WriteFailure`` naming ``path`` when it cannot."""
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w") as f:
            f.write(json.dumps(data, indent=2, default=str) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise WriteFailure(path, exc) from None


def fsync_dir(path: pathlib.Path) -> None:
    """Make the folder's entries (a new file) durable; best effort (not every system can)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# -- who writes the folder ----------------------------------------------------------------------
def _start_ticks(pid: int) -> int | None:
    """The process's start time (clock ticks since boot, Linux), telling a reused pid apart."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return int(f.read().rsplit(b")", 1)[1].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def process_identity() -> dict:
    """What a record says of the process writing it: pid, host name, start ticks."""
    pid = os.getpid()
    return {"pid": pid, "host": socket.gethostname(), "start_ticks": _start_ticks(pid)}


def writer_alive(meta: dict) -> bool | None:
    """Whether the process a record names (``pid``; ``host`` and ``start_ticks`` when given)
    still runs: True, False, or None when it cannot be told from here (another host or
    container). This process is never alive for its own records: whoever reads a record it
    wrote itself has finished writing it."""
    try:
        pid = int(meta.get("pid"))
    except (TypeError, ValueError):
        return False
    if pid == os.getpid() or pid <= 0:
        return False
    host = meta.get("host")
    if host is not None and host != socket.gethostname():
        return None  # another machine or container: its pids mean nothing here
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists (another user's)
    except OSError:
        return False
    if _state(pid) == "Z":
        return False  # ended, not yet reaped by its parent
    ticks, now = meta.get("start_ticks"), _start_ticks(pid)
    if ticks is not None and now is not None and now != ticks:
        return False  # the pid now belongs to another process
    return True


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()[0].decode()
    except (OSError, IndexError):
        return ""


# -- formatting ---------------------------------------------------------------------------------
try:
    from cosim._rowformat import ffi as _ffi
    from cosim._rowformat import lib as _lib
except ImportError:  # not built (a source tree without pip install): the Python formatter
    _ffi = _lib = None

#: which formatter :func:`format_rows` uses: "c" (the GIL is released while it runs) or "python"
FORMATTER = "c" if _lib is not None else "python"


def format_rows_python(data: np.ndarray) -> bytes:
    """``data`` (rows x columns) as CSV lines, ``%.17g`` each (what ``np.savetxt`` writes)."""
    data = np.asarray(data, dtype=np.float64)
    if data.ndim != 2 or not data.shape[1]:
        raise ValueError(f"rows must be a 2-D array with columns, got shape {data.shape}")
    line = ",".join(["%.17g"] * data.shape[1]) + "\n"
    return "".join(line % tuple(row) for row in data.tolist()).encode()


def format_rows(data: np.ndarray) -> bytes | bytearray:
    """``data`` (rows x columns, float64) as CSV lines, each value ``%.17g`` (every float64
    reads back exactly; NaN as ``nan``, infinities as ``inf``/``-inf``): the bytes of
    ``np.savetxt(..., fmt="%.17g", delimiter=",")``. In C when built (``cosim._rowformat``,
    which runs without the interpreter lock), else in Python; both write the same bytes."""
    data = np.ascontiguousarray(data, dtype=np.float64)
    if data.ndim != 2 or not data.shape[1]:
        raise ValueError(f"rows must be a 2-D array with columns, got shape {data.shape}")
    rows, cols = data.shape
    if _lib is None or not rows:
        return format_rows_python(data) if rows else b""
    size = rows * cols * _lib.COSIM_ROWFORMAT_FIELD + 1
    out = bytearray(size)
    n = _lib.cosim_format_rows(
        _ffi.from_buffer("double[]", data), rows, cols, _ffi.from_buffer("char[]", out), size
    )
    if n < 0:  # -2: a locale with another decimal point (set by some library): stay exact
        return format_rows_python(data)
    del out[n:]
    return out


class JsonProgram:
    """How :func:`format_json` writes the JSON messages of a row: ``messages``, each a list of
    ``(key, column)`` (column: an index into the row, time first), become one message per row
    and entry, ``{"key":value,...}``, in that order. Compiled once into the C formatter's
    program (``cosim_format_json`` in ``cosim/csrc/rowformat.h``)."""

    def __init__(self, messages: list[list[tuple[str, int]]]):
        if not messages or not all(messages):
            raise ValueError("a JSON program needs at least one message of at least one key")
        self.count = len(messages)
        text = bytearray()
        steps: list[tuple[int, int, int]] = []
        for fields in messages:
            for k, (key, col) in enumerate(fields):
                piece = ("{" if k == 0 else ",").encode() + json.dumps(key).encode() + b":"
                steps.append((len(text), len(piece), int(col)))
                text += piece
            steps.append((len(text), 1, -1))
            text += b"}"
        self.text = bytes(text)
        self.program = np.ascontiguousarray(steps, dtype=np.int64).reshape(-1)
        self.steps = len(steps)
        self.width = max(col for fields in messages for _, col in fields) + 1
        #: output bytes one row needs at most (the C formatter's bound)
        self.per_row = sum(n + (JSON_FIELD if c >= 0 else 1) for _, n, c in steps)


#: the longest JSON number of :func:`format_json` plus one (``COSIM_ROWFORMAT_FIELD``)
JSON_FIELD = 25


def format_json(data: np.ndarray, program: JsonProgram) -> bytes | bytearray | None:
    """The JSON messages of ``data`` (rows x columns, float64) by ``program``: row after row,
    each row's messages in the program's order, each ended by ``\\n``; every value
    ``%.17g`` (exact, the digits :func:`format_rows` writes), ``-0.0`` for a negative zero,
    ``null`` for NaN, ``1e999``/``-1e999`` for the infinities. In C, without the interpreter
    lock; ``None`` when the C formatter is not built or declines (another locale's decimal
    point): the caller then formats in Python."""
    data = np.ascontiguousarray(data, dtype=np.float64)
    if data.ndim != 2 or data.shape[1] < program.width:
        raise ValueError(f"rows must be a 2-D array of at least {program.width} columns, got "
                         f"shape {data.shape}")  # fmt: skip
    if _lib is None:
        return None
    rows, cols = data.shape
    if not rows:
        return b""
    size = rows * program.per_row + 1
    out = bytearray(size)
    n = _lib.cosim_format_json(
        _ffi.from_buffer("double[]", data), rows, cols,
        _ffi.from_buffer("long[]", program.program), program.steps,
        program.text, len(program.text), _ffi.from_buffer("char[]", out), size,
    )  # fmt: skip
    if n < 0:
        if n == -2:
            return None
        raise ValueError(f"the JSON formatter refused its program or buffer ({n})")
    del out[n:]
    return out


# -- writing ------------------------------------------------------------------------------------
def check_flush(flush_interval, flush_rows, fsync_interval=FSYNC_INTERVAL) -> None:
    """ValueError naming the parameter and its range unless the flush rule's parameters are
    valid: ``flush_interval`` > 0 s, ``flush_rows`` an integer >= 1, ``fsync_interval`` >= 0 s."""
    for name, value in (("flush_interval", flush_interval), ("fsync_interval", fsync_interval)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0 (s), got {value!r}")
    if flush_interval <= 0:
        raise ValueError(f"flush_interval must be > 0 (s), got {flush_interval!r}")
    if not (isinstance(flush_rows, int) and flush_rows >= 1):
        raise ValueError(f"flush_rows must be an integer >= 1, got {flush_rows!r}")


class RowStream:
    """An append-only CSV file written by a thread of its own (see the module docstring).

    ``open(header, first)`` creates the file with its header line and the first rows,
    synchronously (``WriteFailure`` if it cannot); ``hand(rows)`` passes rows (a 2-D float64
    array the caller no longer changes; not copied) to the writer and raises the writer's
    ``WriteFailure`` once one happened; ``close(last)`` writes the rest and ends the thread.
    ``written`` counts the rows complete on disk (the header not counted)."""

    def __init__(
        self,
        path,
        *,
        flush_interval: float = FLUSH_INTERVAL,
        flush_rows: int = FLUSH_ROWS,
        fsync: bool = True,
        fsync_interval: float = FSYNC_INTERVAL,
        formatter=format_rows,
    ):
        check_flush(flush_interval, flush_rows, fsync_interval)
        self.path = pathlib.Path(path)
        self.flush_interval, self.flush_rows = float(flush_interval), flush_rows
        self.fsync, self.fsync_interval = fsync, float(fsync_interval)
        #: rows handed but not yet written beyond which ``hand`` waits for the writer
        self.max_behind = 2 * flush_rows
        self.formatter = formatter
        self.failure: BaseException | None = None
        self.written = 0
        self.batches = 0  # writes done (for the tests and the benchmark)
        self.fsyncs = 0
        self.writer_cpu = 0.0  # CPU time of the writer thread, s (for the benchmark)
        self._cond = threading.Condition()
        self._pending: list[np.ndarray] = []
        self._pending_rows = 0
        self._inflight_rows = 0
        self._oldest = math.inf  # monotonic time before which no waiting row existed
        self._last_hand = 0.0
        self._closing = False
        self._fd: int | None = None
        self._size = 0  # bytes of complete rows in the file (CSV)
        self._unsynced = False  # written since the last fsync
        self._synced_at = 0.0
        self._thread: threading.Thread | None = None

    # -- the producer's side
    def open(self, header: str, first: np.ndarray | None = None) -> None:
        try:
            self._create(header, first)
        except OSError as exc:
            self._close_output()
            raise WriteFailure(self.path, exc) from None
        self.written = 0 if first is None else len(first)
        self._last_hand = self._synced_at = time.monotonic()
        self._thread = threading.Thread(target=self._writer, name="cosim-row-writer", daemon=True)
        self._thread.start()

    def hand(self, rows: np.ndarray) -> None:
        """Pass ``rows`` to the writer (cheap: no formatting, no I/O here); waits only when the
        writer is ``max_behind`` rows behind; raises the writer's failure once it failed."""
        if self.failure is not None:
            raise self.failure
        n = len(rows)
        now = time.monotonic()
        with self._cond:
            if n:
                if not self._pending:
                    self._oldest = self._last_hand  # none of these rows existed before then
                    self._cond.notify()  # the writer starts its interval
                self._pending.append(rows)
                self._pending_rows += n
                if self._pending_rows >= self.flush_rows:
                    self._cond.notify()
            self._last_hand = now
            while self._pending_rows + self._inflight_rows > self.max_behind:
                if self.failure is not None or not self._thread.is_alive():
                    break
                self._cond.wait(0.5)
        if self.failure is not None:
            raise self.failure

    def close(self, last: np.ndarray | None = None, timeout: float = 60.0) -> None:
        """Write ``last`` and everything waiting, fsync, close the file. The failure (if any)
        stays in ``failure``; a writer still busy after ``timeout`` s is one too."""
        if self._thread is None:
            return
        with self._cond:
            if last is not None and len(last) and self.failure is None:
                self._pending.append(last)
                self._pending_rows += len(last)
            self._closing = True
            self._cond.notify_all()
        self._thread.join(timeout)
        if self._thread.is_alive() and self.failure is None:
            why = f"still writing after {timeout:g} s (a stalled disk?)"
            self.failure = WriteFailure(self.path, TimeoutError(errno.ETIMEDOUT, why))
        else:
            try:
                self._close_output()
            except OSError as exc:
                if self.failure is None:
                    self.failure = WriteFailure(self.path, exc)

    # -- the writer's side
    def _writer(self) -> None:
        cpu = time.thread_time()
        try:
            self._write_loop()
        finally:
            self.writer_cpu = time.thread_time() - cpu

    def _write_loop(self) -> None:
        while True:
            with self._cond:
                self._wait_for_work()
                block, self._pending = self._pending, []
                self._inflight_rows, self._pending_rows = self._pending_rows, 0
                closing = self._closing
            if block and self.failure is None:
                self._write_block(block)
            due = time.monotonic() - self._synced_at >= self.fsync_interval
            if self._unsynced and self.failure is None and (closing or due):
                self._sync()
            with self._cond:
                self._inflight_rows = 0
                self._cond.notify_all()  # a producer waiting for the writer to catch up
                if closing and not self._pending:
                    return

    def _wait_for_work(self) -> None:
        """Until rows are due (``flush_rows`` waiting, or ``flush_interval`` after the oldest),
        an fsync is due, or the stream closes (called holding the condition)."""
        while not self._closing:
            now = time.monotonic()
            timeout = None
            if self._pending:
                left = self._oldest + self.flush_interval - now
                if self._pending_rows >= self.flush_rows or left <= 0:
                    return
                timeout = left
            if self._unsynced and self.failure is None:
                left = self._synced_at + self.fsync_interval - now
                if left <= 0:
                    return
                timeout = left if timeout is None else min(timeout, left)
            self._cond.wait(timeout)

    def _write_block(self, block: list[np.ndarray]) -> None:
        rows = block[0] if len(block) == 1 else np.concatenate(block)
        try:
            self._append(rows)
            self.written += len(rows)
            self.batches += 1
            self._unsynced = self.fsync
        except Exception as exc:  # noqa: BLE001 - kept, raised to the producer
            self._fail(exc)

    def _sync(self) -> None:
        try:
            self._sync_output()
            self.fsyncs += 1
        except OSError as exc:
            self._fail(exc)
        self._unsynced = False
        self._synced_at = time.monotonic()

    def _fail(self, exc: BaseException) -> None:
        self.failure = exc if isinstance(exc, WriteFailure) else WriteFailure(self.path, exc)
        self._cut_back()

    # -- the output: one CSV file (``ParquetStream``: a folder of Parquet files)
    def _create(self, header: str, first: np.ndarray | None) -> None:
        """Create the output with its header and the first rows, durably (``OSError``)."""
        text = (header + "\n").encode() + (self.formatter(first) if first is not None else b"")
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._write_all(text)
        if self.fsync:
            os.fsync(self._fd)
        self._size = len(text)
        if self.fsync:
            fsync_dir(self.path.parent)

    def _append(self, rows: np.ndarray) -> None:
        """Append complete rows (raises what the formatter or the disk raised)."""
        text = self.formatter(rows)
        self._write_all(text)
        self._size += len(text)

    def _sync_output(self) -> None:
        os.fsync(self._fd)

    def _cut_back(self) -> None:
        """After a failed write: no torn last line from a write the disk refused half-way."""
        try:
            os.ftruncate(self._fd, self._size)
        except (OSError, TypeError):
            pass

    def _write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            if n <= 0:
                raise OSError(errno.EIO, "write returned 0 bytes")
            view = view[n:]

    def _close_output(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)


#: the Parquet files of a ``ParquetStream`` folder: ``part-<6 digits>.parquet``
PART_GLOB = "part-*.parquet"


def part_name(index: int) -> str:
    return f"part-{index:06d}.parquet"


class ParquetStream(RowStream):
    """The rows as a folder of Parquet files, one file per batch the writer writes (one flush
    of the flush rule), each a single row group: ``part-000000.parquet`` holds the first rows
    (written by ``open``, before the first step), then ``part-000001.parquet``, ... Every
    column is float64 and named by the header (time first). A file is written under a hidden
    temporary name and renamed, so a file a reader sees is whole: a run's folder is readable
    while it goes, and after a kill, up to the last complete file (``read_parts``); any
    Parquet reader reads the folder as one table (a dataset of files with one schema).
    Compression zstd with the byte-stream-split encoding (float64 compresses about 3x better
    so than as plain values). The flush rule, the writer thread and the failure handling are
    ``RowStream``'s; the files written since the last fsync are fsynced together, with the
    folder."""

    def __init__(self, path, **kwargs):
        kwargs.setdefault("formatter", self.parquet_bytes)
        super().__init__(path, **kwargs)
        self._names: list[str] = []
        self._parts = 0
        self._unsynced_parts: list[pathlib.Path] = []
        self._tmp: pathlib.Path | None = None

    def parquet_bytes(self, rows: np.ndarray) -> bytes:
        """``rows`` as the bytes of one Parquet file of one row group."""
        from cosim._extras import need

        pa = need("pyarrow", "parquet")
        pq = need("pyarrow.parquet", "parquet")

        cols = np.ascontiguousarray(np.asarray(rows, dtype=np.float64).T)
        if cols.shape[0] != len(self._names):
            raise ValueError(f"rows must have {len(self._names)} columns, got {cols.shape[0]}")
        table = pa.table({name: pa.array(c) for name, c in zip(self._names, cols, strict=True)})
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink, row_group_size=max(1, len(rows)), compression="zstd",
                       use_dictionary=False, use_byte_stream_split=True)  # fmt: skip
        return sink.getvalue().to_pybytes()

    def _create(self, header: str, first: np.ndarray | None) -> None:
        self._names = parse_header(header)
        self.path.mkdir(parents=True, exist_ok=True)
        for old in (*self.path.glob(PART_GLOB), *self.path.glob(".part-*")):
            old.unlink()  # a folder reused by a new run (as the CSV file is truncated)
        self._parts = 0
        rows = first if first is not None else np.empty((0, len(self._names)))
        self._append(rows)
        if self.fsync:
            self._sync_output()

    def _append(self, rows: np.ndarray) -> None:
        data = self.formatter(rows)
        final = self.path / part_name(self._parts)
        self._tmp = self.path / f".{final.name}.tmp"
        fd = os.open(self._tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._fd = fd
        try:
            self._write_all(data)
        finally:
            self._fd = None
            os.close(fd)
        os.replace(self._tmp, final)
        self._tmp = None
        self._parts += 1
        self._unsynced_parts.append(final)

    def _sync_output(self) -> None:
        for part in self._unsynced_parts:
            fd = os.open(part, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        self._unsynced_parts = []
        fsync_dir(self.path)

    def _cut_back(self) -> None:
        if self._tmp is not None:
            try:
                self._tmp.unlink(missing_ok=True)
            except OSError:
                pass
            self._tmp = None

    def _close_output(self) -> None:
        pass


# -- the header line ----------------------------------------------------------------------------
def csv_field(name: str) -> str:
    """A header field as RFC 4180 writes it: as it is, or in double quotes (a quote inside
    doubled) when it holds a comma, a double quote or a line break (FMI names may: ``m.x[1,2]``,
    ``der(x, y)``, names of the flat convention)."""
    if any(ch in name for ch in ',"\r\n'):
        return '"' + name.replace('"', '""') + '"'
    return name


def header_line(names) -> str:
    """The header line of ``names`` (without its line end): ``csv_field`` of each, joined by
    commas; the names the header of a CSV file written by this module parses back to."""
    return ",".join(csv_field(n) for n in names)


def parse_header(line: str) -> list[str]:
    """The names of a header line (RFC 4180: quoted fields with doubled quotes and line breaks
    inside; the csv module reads it); ``[]`` for an empty line."""
    if '"' not in line:
        return line.split(",") if line else []
    return next(csv.reader(io.StringIO(line, newline="")), [])


def split_header(text: str) -> tuple[str, str | None]:
    """``(header, rest)``: the header line of a CSV text (a line break inside a quoted field is
    part of it) and the text after its line end (None when the header has no line end)."""
    nl = text.find("\n")
    if '"' in (text[:nl] if nl >= 0 else text):
        quoted = False
        for i, ch in enumerate(text):
            if ch == '"':
                quoted = not quoted
            elif ch == "\n" and not quoted:
                nl = i
                break
        else:
            nl = -1
    if nl < 0:
        return text, None
    return text[:nl], text[nl + 1 :]


# -- reading ------------------------------------------------------------------------------------
def read_rows(path) -> tuple[np.ndarray, int, list[str]]:
    """``(rows, torn, header)`` of a CSV file of numbers with a header line: the complete rows;
    ``torn`` = 1 when a last line was cut by the end of its writer (ignored, never an error);
    ValueError naming ``file:line`` for a bad line elsewhere."""
    path = pathlib.Path(path)
    text = path.read_text(errors="replace")
    head, rest = split_header(text)
    header = parse_header(head)
    if not header:
        raise ValueError(f"{path}: empty (no header)")
    body = rest.split("\n") if rest is not None else []
    first = head.count("\n") + 2  # the file's line number of the first row
    torn = 0
    if body and body[-1] == "":
        body.pop()  # the file ends with a newline: nothing torn
    elif body:
        body.pop()  # the last line has no newline: cut while being written
        torn = 1
    width = len(header)
    if not body:
        return np.empty((0, width)), torn, header
    try:
        rows = np.loadtxt(io.StringIO("\n".join(body)), delimiter=",", ndmin=2)
        if rows.size and rows.shape[1] != width:
            raise ValueError("width")
        return rows.reshape(len(body), width), torn, header
    except ValueError:
        pass  # find the bad line
    rows = np.empty((len(body), width))
    for i, line in enumerate(body):
        parts = line.split(",")
        try:
            if len(parts) != width:
                raise ValueError(f"{len(parts)} fields, expected {width}")
            rows[i] = [float(p) for p in parts]
        except ValueError as exc:
            if i == len(body) - 1 and not torn:  # a partial last line that ends at a newline
                return rows[:i], 1, header
            raise ValueError(f"{path}:{i + first}: bad row ({exc})") from None
    return rows, torn, header


def read_parts(path) -> tuple[np.ndarray, int, list[str]]:
    """``(rows, torn, header)`` of a ``ParquetStream`` folder: the rows of its Parquet files in
    order (those of a run still going too: every file there is whole); ``torn`` = 1 when the
    writer ended while writing a file (its hidden temporary file, or a last file a power cut
    left unreadable, is ignored); ValueError naming the file for a missing or unreadable file
    before the last, or one whose columns differ from the first's."""
    from cosim._extras import need

    pq = need("pyarrow.parquet", "parquet")
    path = pathlib.Path(path)
    parts = sorted(path.glob(PART_GLOB))
    if not parts:
        raise ValueError(f"{path}: no Parquet files ({PART_GLOB})")
    torn = 1 if any(path.glob(".part-*.tmp")) else 0
    header: list[str] = []
    blocks = []
    for i, part in enumerate(parts):
        if part.name != part_name(i):
            raise ValueError(f"{path / part_name(i)}: missing (the files after it: {part.name}...)")
        try:
            table = pq.read_table(part)
        except Exception as exc:  # noqa: BLE001 - pyarrow's own errors (ArrowInvalid, OSError)
            if i == len(parts) - 1 and i > 0:
                torn = 1  # written but not yet on the disk when the machine stopped
                break
            raise ValueError(f"{part}: unreadable Parquet file ({exc})") from None
        names = table.column_names
        if not header:
            header = names
        elif names != header:
            raise ValueError(f"{part}: columns {names[:3]}... differ from {header[:3]}...")
        blocks.append(np.column_stack([table.column(n).to_numpy() for n in names])
                      if table.num_rows else np.empty((0, len(names))))  # fmt: skip
    rows = np.concatenate(blocks) if blocks else np.empty((0, len(header)))
    return rows.astype(np.float64, copy=False), torn, header
