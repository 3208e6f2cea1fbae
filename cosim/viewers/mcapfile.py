"""A run as an MCAP file, written with Foxglove's SDK (``foxglove.open_mcap``, its channels and
messages), and read back (the ``mcap`` reader).

- :class:`McapStream` (``cosim run --format mcap``): ``results.mcap`` written as the run goes,
  by :class:`cosim.runfolder.RowStream`'s flush rule and writer thread, which passes each
  batch to a writer process (:func:`child_main`): it logs the batch on the channels
  (:class:`cosim.viewers.channels.FoxgloveChannels`) and ends its MCAP chunk
  (``MCAPWriter.flush``), so the file on disk holds every complete chunk; the summary section
  (statistics, chunk indexes) is written at the end, also when the run's process is killed
  (the writer process ends the file when its pipe closes). A file cut short (both processes
  killed) has no summary: the ``mcap`` stream reader (and Foxglove, PlotJuggler) read its
  chunks up to the cut.
- :func:`write_mcap`: a run record (a run folder read back, CSV or Parquet; a flight; a sweep
  case) as one file.
- :func:`read_mcap`: the columns and rows back (``load_run`` reads ``results.mcap`` with it),
  exactly: every value of the component topics is the float64 that was written.

Inside (docs/mcap.md): the channels of :mod:`cosim.viewers.channels`; metadata ``cosim``
(format, the columns in order, the frames) and ``run.json`` (each key of run.json, its value as
JSON; written at the start and, final, at the end: the last one holds); attachments: the
scenario file (TOML or SSP) at the start, ``summary.md`` at the end.
"""

from __future__ import annotations

import errno
import json
import math
import os
import pathlib
import struct
import sys

import numpy as np

from cosim.runfolder import RowStream, parse_header
from cosim.viewers import need
from cosim.viewers.channels import FoxgloveChannels
from cosim.viewers.content import FRAMES_NOTE

MCAP_NAME = "results.mcap"
#: the ``format`` of the ``cosim`` metadata record
FORMAT = "cosim-mcap/1"
MEDIA = {".toml": "application/toml", ".ssp": "application/zip", ".ssd": "application/xml",
         ".md": "text/markdown", ".json": "application/json"}  # fmt: skip


#: the Zstandard level of the chunks: 1, the fastest (the messages of 10 s of the quad mission,
#: 10 001 rows, logged alone: 7.8 us a row and 5.9 MB, against 11.9 us and 6.9 MB at the SDK's
#: default level; measured 2026-12-25 on a loaded 2-core machine; docs/mcap.md)
ZSTD_LEVEL = 1
#: the chunk compressions of the SDK's MCAP writer: ``zstd`` (level :data:`ZSTD_LEVEL`, what
#: the files are written with), ``lz4`` and ``none`` (compared in benchmarks/mcap_cost.py)
COMPRESSIONS = ("zstd", "lz4", "none")


def write_options(fg_mcap, profile: str = "", compression: str = "zstd"):
    """The SDK writer's options: chunks compressed by ``compression`` (one of
    :data:`COMPRESSIONS`; Zstandard at level :data:`ZSTD_LEVEL`) in the writer's thread (no
    thread pool of its own: the run's cores are the run's)."""
    if compression not in COMPRESSIONS:
        raise ValueError(f"compression must be one of {', '.join(COMPRESSIONS)}, got "
                         f"{compression!r}")  # fmt: skip
    kinds = {"zstd": fg_mcap.MCAPCompression.Zstd, "lz4": fg_mcap.MCAPCompression.Lz4,
             "none": None}  # fmt: skip
    level = {"compression_level": ZSTD_LEVEL} if compression == "zstd" else {}
    return fg_mcap.MCAPWriteOptions(compression=kinds[compression], compression_threads=0,
                                    profile=profile or None, **level)  # fmt: skip


def meta_strings(meta: dict) -> dict[str, str]:
    """run.json as MCAP metadata (string to string): each value as JSON."""
    return {str(k): json.dumps(v, default=str) for k, v in meta.items()}


def ns_of(t: float) -> int:
    return int(round(t * 1e9)) if math.isfinite(t) else 0


class McapFile:
    """One MCAP file being written: the SDK's writer on its own ``foxglove.Context`` and the
    run's channels. ``begin`` (metadata, scenario), ``rows`` (a block; ``flush``: end the
    chunk), ``end`` (strings, the end's log, summary.md, the final run.json, the summary
    section). ``topics``: glob patterns of the topics kept (``None``: all)."""

    def __init__(self, path, columns: list[str], meta: dict, *, topics=None, overwrite=True,
                 compression: str = "zstd"):  # fmt: skip
        fg = need("foxglove", "foxglove-sdk")
        import foxglove.mcap as fg_mcap

        self.path = pathlib.Path(path)
        self.context = fg.Context()
        self.channels = FoxgloveChannels(self.context, columns, meta, topics=topics)
        if self.channels.empty:
            raise ValueError(f"--topics {' '.join(topics or [])} matches none of the topics "
                             f"({', '.join(self.channels.all_topics())})")  # fmt: skip
        options = write_options(fg_mcap, compression=compression)
        self.writer = fg.open_mcap(self.path, allow_overwrite=overwrite, context=self.context,
                                   writer_options=options)  # fmt: skip
        self.columns = list(columns)

    def begin(self, meta: dict) -> None:
        w = self.writer
        w.write_metadata("cosim", {"format": FORMAT, "columns": json.dumps(self.columns),
                                   "frames": FRAMES_NOTE})  # fmt: skip
        w.write_metadata("run.json", meta_strings(meta))
        path = pathlib.Path(meta.get("scenario_path") or "")
        if path.suffix and path.is_file():
            self.attach(path.name, path.read_bytes(), 0)

    def attach(self, name: str, data: bytes, ns: int) -> None:
        media = MEDIA.get(pathlib.Path(name).suffix, "application/octet-stream")
        self.writer.attach(log_time=ns, create_time=ns, name=name, media_type=media, data=data)

    def rows(self, block: np.ndarray, flush: bool = False) -> None:
        self.channels.rows(block)
        if flush:
            self.writer.flush()

    def end(self, meta: dict, end_time: float, *, times=None, strings=None,
            summary: str | None = None) -> None:  # fmt: skip
        if strings and times is not None:
            self.channels.strings(times, strings)
        self.channels.finish(meta, end_time)
        if summary is not None:
            self.attach("summary.md", summary.encode(), ns_of(end_time))
        self.writer.write_metadata("run.json", meta_strings(meta))
        self.close()

    def close(self) -> None:
        w, self.writer = self.writer, None
        if w is not None:
            w.close()


#: the frames of the pipe to the writer process (:func:`child_main`): a kind byte, a length
FRAME = struct.Struct("<cQ")
#: s to wait for the writer process to finish the file
CHILD_TIMEOUT = 120.0
#: bytes the pipe to the writer process holds (Linux: ``F_SETPIPE_SZ``, up to
#: /proc/sys/fs/pipe-max-size, 1 MiB by default): about 2 400 rows of the quad's 55 columns,
#: so the run's writer thread does not wait for the writer process's start
PIPE_SIZE = 1 << 20


def _widen(fd: int) -> None:
    """The pipe ``fd`` to :data:`PIPE_SIZE` bytes where the system allows (else as it is)."""
    import fcntl

    try:
        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), PIPE_SIZE)
    except OSError:
        pass


class McapStream(RowStream):
    """``results.mcap`` as the run goes (see the module docstring): the ``RowStream`` writer
    thread and flush rule, each batch one MCAP chunk. Set ``record`` (the run's
    ``RunRecord``) before ``open``: its columns and run.json say what the file holds, and at
    ``close`` its final status, String signals and summary end the file.

    The messages are made and written by a process of its own (``python -m
    cosim.viewers.mcapfile``, :func:`child_main`), fed through a pipe with the rows as raw
    float64 (the writer thread here only copies bytes into the pipe, without the interpreter
    lock): making a dozen SDK messages a row in this process would take the interpreter lock
    from the run's stepping thread. ``open`` creates the (empty) file, so a folder it cannot
    write in fails before the first step, and does not wait for the writer process: its start
    (0.2-0.3 s of CPU, mostly imports) overlaps what comes before (:func:`prestart`: ``cosim
    run`` starts one before it loads the scenario and the run's modules; else the stream
    starts its own at construction) and the run's first steps, the pipe (:data:`PIPE_SIZE`)
    holding the rows meanwhile. The writer process ignores SIGINT and
    SIGTERM (a Ctrl-C reaches the whole process group) and ends the file when the pipe
    closes: at ``close`` with the final status, or when this process dies (the status then
    stays ``running`` in the file's metadata, as in run.json). Its failure (disk full) is the
    stream's ``WriteFailure``, naming the file and its one-line reason."""

    def __init__(self, path, **kwargs):
        kwargs.pop("formatter", None)
        super().__init__(path, formatter=None, **kwargs)
        self.record = None
        #: the chunks' compression (:data:`COMPRESSIONS`; set before ``open``)
        self.compression = "zstd"
        self.child = None  # the writer process (subprocess.Popen)
        self._reported = False  # the writer process's failure was raised already
        self._begun = False  # the H frame was sent (the writer process has a file to end)
        self._spawn()  # its imports overlap what comes before ``open`` (the FMUs' loading)

    def _spawn(self) -> None:
        """The writer process (the one :func:`prestart` started, else a new one), waiting
        for its first frame (at ``open``). A stream dropped without ``open`` or ``close``
        closes the pipe when it is collected: the process then ends without writing anything."""
        import weakref

        if self.child is not None:
            return
        need("foxglove", "foxglove-sdk")
        self.child = _take_spare() or _start_child()
        self._pipe = self.child.stdin.fileno()
        weakref.finalize(self, _release, self.child)

    def close(self, last=None, timeout: float = 60.0) -> None:
        super().close(last, timeout)
        if self._thread is None:  # never opened: the waiting writer process ends here
            self._close_output()

    def _send(self, kind: bytes, data: bytes) -> None:
        try:
            os.write(self._pipe, FRAME.pack(kind, len(data)))
            view = memoryview(data)
            while view:
                view = view[os.write(self._pipe, view) :]
        except (BrokenPipeError, OSError) as exc:
            why = self._child_error() or f"the MCAP writer process: {exc}"
            self._reported = True
            raise OSError(errno.EIO, why) from None

    def _child_error(self) -> str:
        import subprocess

        child = self.child
        if child is None:
            return ""
        try:
            child.wait(timeout=10)
        except subprocess.TimeoutExpired:
            return ""
        said = (child.stdout.read() or b"").decode(errors="replace")
        lines = [ln[1:] for ln in said.splitlines() if ln.startswith("X")]
        return lines[-1] if lines else f"the MCAP writer process ended ({child.returncode})"

    def _create(self, header: str, first) -> None:
        rec = self.record
        columns = parse_header(header)[1:]
        meta = dict(rec.meta) if rec is not None else {}
        meta.update(status="running", results=MCAP_NAME)
        if self.path.exists():
            self.path.unlink()  # a folder reused by a new run (as the CSV file is truncated)
        # the file created here, so that a folder it cannot be written in fails at once, before
        # the first step (the writer process replaces it with the MCAP file)
        os.close(os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644))
        self._spawn()  # (started at construction; again for a stream opened twice)
        self._width = 1 + len(columns)
        self._begun = True
        # not waited for: the writer process starts (its imports, 0.2 s) while the run steps;
        # what is in the pipe reaches the file also if this process dies now
        # the path absolute: a prestarted writer process has the working folder of its start
        head = {"path": os.path.abspath(self.path), "columns": columns, "meta": meta,
                "compression": self.compression}  # fmt: skip
        self._send(b"H", json.dumps(head, default=str).encode())
        if first is not None and len(first):
            self._send(b"R", np.ascontiguousarray(first, dtype="<f8").tobytes())
        if self.fsync:
            self._send(b"S", b"")  # the file's start durable once the writer process is up

    def _append(self, rows) -> None:
        self._send(b"R", np.ascontiguousarray(rows, dtype="<f8").tobytes())

    def _sync_output(self) -> None:
        if self.child is not None:
            self._send(b"S", b"")  # the writer process fsyncs once the rows before are written

    def _cut_back(self) -> None:
        pass  # a chunk is written whole by the SDK or not at all; the reader stops at a cut

    def _close_output(self) -> None:
        import subprocess

        child, self.child = self.child, None
        if child is None:
            return
        self.child = child
        try:
            rec = self.record
            if rec is not None and self.failure is None and self._begun:
                from cosim.results import metrics, summary_markdown

                rows = rec.rows
                end = float(rows[-1, 0]) if len(rows) else 0.0
                meta = {**rec.meta, "results": MCAP_NAME}
                try:
                    m = metrics(rec) if len(rows) else {}
                    summary = summary_markdown(rec, m)
                    meta["metrics"] = m
                except (ValueError, KeyError, IndexError):
                    summary = None
                times = rec.data[: rec.steps_done + 1, 0].tolist()
                self._send(b"E", json.dumps({"meta": meta, "end": end, "times": times,
                                             "strings": rec.strings, "summary": summary},
                                            default=str).encode())  # fmt: skip
            child.stdin.close()
            try:
                code = child.wait(timeout=CHILD_TIMEOUT)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
                raise OSError(errno.ETIMEDOUT, f"the MCAP writer process did not finish "
                              f"within {CHILD_TIMEOUT:g} s") from None  # fmt: skip
            if code != 0 and not self._reported:  # (a failure already raised: said once)
                raise OSError(errno.EIO, self._child_error())
        finally:
            child.stdout.close()
            self.child = None


#: the writer process :func:`prestart` started, not yet taken by a stream (one at most)
_SPARE: list = []


def _start_child():
    """A writer process (:func:`child_main`) waiting for its first frame; its pipe widened."""
    import subprocess

    pipe = subprocess.PIPE
    child = subprocess.Popen([sys.executable, "-m", "cosim.viewers.mcapfile"], stdin=pipe,
                             stdout=pipe, stderr=subprocess.DEVNULL, close_fds=True,
                             env=child_env())  # fmt: skip
    _widen(child.stdin.fileno())
    return child


def _take_spare():
    """The writer process :func:`prestart` started, if it is still running (else None)."""
    while _SPARE:
        child = _SPARE.pop()
        if child.poll() is None:
            return child
        _release(child)  # it ended (a Ctrl-C during its start): a new one is started
    return None


def prestart() -> None:
    """Start the writer process of the next :class:`McapStream` now, so that its start
    (0.2-0.3 s of CPU) overlaps this process's own (``cosim run --format mcap`` calls it
    before it loads the scenario and the run's modules: about 0.2 s). One at most waits; one
    no stream takes ends without a file when this process exits (its pipe closes)."""
    import atexit

    need("foxglove", "foxglove-sdk")
    if not _SPARE:
        child = _start_child()
        _SPARE.append(child)
        atexit.register(_release, child)


def child_env() -> dict[str, str]:
    """The writer process's environment: this one, with numpy's BLAS on one thread (it does
    no linear algebra; OpenBLAS otherwise starts a thread per core as numpy loads, 0.05-0.09 s
    of CPU measured on the 2-core machine of docs/mcap.md)."""
    return {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


def _release(child) -> None:
    """A writer process whose stream was dropped: its pipe closed (it ends at end of file)."""
    for f in (child.stdin, child.stdout):
        try:
            if f is not None:
                f.close()
        except OSError:
            pass


def _fsync(path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def child_main() -> int:
    """The writer process of :class:`McapStream`: frames on stdin (``H`` the file's path,
    the columns, run.json and the compression, ``R`` rows as float64, each batch one chunk,
    ``S`` fsync what came before, ``E`` the end). The pipe's end without ``E`` (the run's
    process died) ends the file as it is; before ``H``, without a file. A failure: one line
    ``X<why>`` on stdout, exit 1."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    f: McapFile | None = None
    width, path = 0, ""

    def read(n: int) -> bytes:
        data = inp.read(n)
        if data is None or len(data) < n:
            raise EOFError
        return data

    try:
        while True:
            try:
                kind, n = FRAME.unpack(read(FRAME.size))
                data = read(n) if n else b""
            except EOFError:
                if f is not None:
                    f.close()  # the run's process is gone: the summary of what came
                return 0
            if kind == b"H":
                head = json.loads(data)
                path, width = head["path"], 1 + len(head["columns"])
                f = McapFile(path, head["columns"], head["meta"],
                             compression=head.get("compression", "zstd"))  # fmt: skip
                f.begin(head["meta"])
            elif kind == b"R":
                f.rows(np.frombuffer(data, dtype="<f8").reshape(-1, width), flush=True)
            elif kind == b"S":
                _fsync(path)
            elif kind == b"E":
                end = json.loads(data)
                strings = {k: [tuple(x) for x in v] for k, v in end["strings"].items()}
                f.end(end["meta"], end["end"], times=np.asarray(end["times"]),
                      strings=strings, summary=end["summary"])  # fmt: skip
                _fsync(path)
                f = None
    except Exception as exc:  # noqa: BLE001 - one line for the run's process
        why = " ".join(str(exc).split()) or type(exc).__name__
        try:
            out.write(f"\nX{why}\n".encode())  # its stdout: stderr goes nowhere (never full)
            out.flush()
        except OSError:
            pass
        if f is not None:
            try:
                f.close()
            except Exception:  # noqa: BLE001
                pass
        return 1


def write_mcap(rec, path, *, topics=None, block: int = 1000) -> pathlib.Path:
    """A run record (``cosim.results.RunRecord``) as an MCAP file at ``path`` (replaced): the
    messages ``cosim run --format mcap`` writes for the same rows (:func:`write_sources`)."""
    from cosim.results import metrics, summary_markdown
    from cosim.viewers.sources import Source

    out_dir = getattr(rec, "out_dir", None)
    summary_path = pathlib.Path(out_dir) / "summary.md" if out_dir else None
    if summary_path is not None and summary_path.is_file():
        summary = summary_path.read_text(encoding="utf-8")
    else:
        summary = summary_markdown(rec, metrics(rec)) if len(rec.rows) else None
    src = Source(rec.columns, rec.rows, rec.meta, rec.strings, summary)
    scenario = pathlib.Path(rec.scenario_path or "")
    if scenario.suffix and scenario.is_file():
        src.attachments.append(scenario)
    return write_sources([src], path, topics=topics, block=block)


def write_sources(sources, path, *, topics=None, block: int = 1000) -> pathlib.Path:
    """``sources`` (:class:`cosim.viewers.sources.Source`: a run folder, a flight, the two
    records of a HIL folder, a sweep's cases) as one MCAP file at ``path`` (replaced), each
    in blocks of ``block`` rows as a streamed run writes them; ``topics``: glob patterns of
    the topics kept (ValueError when they match none)."""
    fg = need("foxglove", "foxglove-sdk")
    import foxglove.mcap as fg_mcap

    path = pathlib.Path(path)
    context = fg.Context()
    sets = [FoxgloveChannels(context, s.columns, s.meta, topics=topics, prefix=s.prefix)
            for s in sources]  # fmt: skip
    if all(c.empty for c in sets):
        every = [t for c in sets for t in c.all_topics()]
        raise ValueError(f"--topics {' '.join(topics or [])} matches none of the topics "
                         f"({', '.join(every)})")  # fmt: skip
    first = sources[0]
    writer = fg.open_mcap(path, allow_overwrite=True, context=context,
                          writer_options=write_options(fg_mcap))  # fmt: skip
    try:
        writer.write_metadata("cosim", {"format": FORMAT, "columns": json.dumps(first.columns),
                                        "frames": FRAMES_NOTE})  # fmt: skip
        writer.write_metadata("run.json", meta_strings(first.meta))
        for s in sources:
            for a in s.attachments:
                media = MEDIA.get(a.suffix, "application/octet-stream")
                writer.attach(log_time=0, create_time=0, name=a.name, media_type=media,
                              data=a.read_bytes())  # fmt: skip
        for s, ch in zip(sources, sets, strict=True):
            for t, text in s.notes:
                ch.note(t, text)
            for start in range(0, len(s.rows), block):
                ch.rows(s.rows[start : start + block])
            end = float(np.nanmax(s.rows[:, 0])) if len(s.rows) else 0.0
            if s.strings:
                ch.strings(s.rows[:, 0], s.strings)
            ch.finish(s.meta, end)
            if s.summary is not None:
                name = f"{s.prefix}-summary.md" if s.prefix else "summary.md"
                writer.attach(log_time=ns_of(end), create_time=ns_of(end), name=name,
                              media_type=MEDIA[".md"], data=s.summary.encode())  # fmt: skip
    finally:
        writer.close()
    return path


def read_mcap(path) -> tuple[list[str], np.ndarray, int, dict]:
    """``(columns, rows, torn, meta)`` of a run's MCAP file: the rows every component topic
    holds (a killed run: those of its complete chunks), ``torn`` = 1 when the file ends
    without its summary section (cut by the end of its writer), ``meta`` the last
    ``run.json`` metadata (nested values parsed back). ValueError (one line) when the file
    is not a run's MCAP."""
    need("mcap", "mcap")
    from mcap.exceptions import McapError
    from mcap.records import Channel, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader

    path = pathlib.Path(path)
    if path.is_file() and path.stat().st_size == 0:
        raise ValueError(f"{path}: empty (a run just started: its MCAP writer process has not "
                         f"written the file's start yet)")  # fmt: skip
    cosim_meta: dict | None = None
    run_meta: dict = {}
    topics: dict[int, dict] = {}  # channel id -> {"names": [...], "key": time key}
    messages: dict[int, list[bytes]] = {}
    torn, ended = 0, False
    try:
        with open(path, "rb") as f:
            for record in StreamReader(f, record_size_limit=None).records:
                if isinstance(record, Message):
                    if record.channel_id in topics:
                        messages[record.channel_id].append(record.data)
                elif isinstance(record, Channel):
                    md = record.metadata or {}
                    if "columns" in md and "time_key" in md:
                        topics[record.id] = {"columns": json.loads(md["columns"]),
                                             "key": md["time_key"]}  # fmt: skip
                        messages.setdefault(record.id, [])
                elif isinstance(record, Metadata):
                    if record.name == "cosim":
                        cosim_meta = dict(record.metadata)
                    elif record.name == "run.json":
                        run_meta = dict(record.metadata)
                elif isinstance(record, Footer):
                    ended = True
    except (McapError, EOFError, ValueError, OSError) as exc:
        if isinstance(exc, OSError) and not isinstance(exc, EOFError):
            raise
        torn = 1
    except Exception:  # noqa: BLE001 - a torn chunk: zstd or struct errors of the cut bytes
        torn = 1
    if not ended:
        torn = 1
    if cosim_meta is None or cosim_meta.get("format") != FORMAT:
        raise ValueError(f"{path}: not a run's MCAP file (no 'cosim' metadata of format "
                         f"{FORMAT})")  # fmt: skip
    columns = json.loads(cosim_meta["columns"])
    where = {name: i + 1 for i, name in enumerate(columns)}
    n = min((len(m) for m in messages.values()), default=0)
    data = np.full((n, 1 + len(columns)), np.nan)
    for cid, info in topics.items():
        key = info["key"]
        idx = [where[c] for c in info["columns"]]
        names = [c.split(".", 1)[1] for c in info["columns"]]
        for k, raw in enumerate(messages[cid][:n]):
            msg = json.loads(raw)
            data[k, 0] = msg[key]
            data[k, idx] = [np.nan if msg[v] is None else msg[v] for v in names]
    meta = {}
    for k, v in run_meta.items():
        try:
            meta[k] = json.loads(v)
        except ValueError:
            meta[k] = v
    return columns, data, torn, meta


if __name__ == "__main__":
    sys.exit(child_main())
