"""A run as an MCAP file, written with Foxglove's SDK (``foxglove.open_mcap``, its channels and
messages), and read back (the ``mcap`` reader).

- :class:`McapStream` (``cosim run --format mcap``): ``results.mcap`` written as the run goes,
  by :class:`cosim.runfolder.RowStream`'s flush rule and writer thread: each batch is logged
  on the channels (:class:`cosim.viewers.channels.FoxgloveChannels`) and ends its MCAP chunk
  (``MCAPWriter.flush``), so the file on disk holds every complete chunk; the summary section
  (statistics, chunk indexes) is written at the end. A killed run's file has no summary: the
  ``mcap`` stream reader (and Foxglove, PlotJuggler) read its chunks up to the cut.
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

import json
import math
import os
import pathlib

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


def write_options(fg_mcap, profile: str = ""):
    """Zstandard chunks, compressed in the writer's thread (no thread pool of its own: the
    run's cores are the run's)."""
    return fg_mcap.MCAPWriteOptions(compression=fg_mcap.MCAPCompression.Zstd,
                                    compression_threads=0, profile=profile or None)  # fmt: skip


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

    def __init__(self, path, columns: list[str], meta: dict, *, topics=None, overwrite=True):
        fg = need("foxglove", "foxglove-sdk")
        import foxglove.mcap as fg_mcap

        self.path = pathlib.Path(path)
        self.context = fg.Context()
        self.channels = FoxgloveChannels(self.context, columns, meta, topics=topics)
        if self.channels.empty:
            raise ValueError(f"--topics {' '.join(topics or [])} matches none of the topics "
                             f"({', '.join(self.channels.all_topics())})")  # fmt: skip
        self.writer = fg.open_mcap(self.path, allow_overwrite=overwrite, context=self.context,
                                   writer_options=write_options(fg_mcap))  # fmt: skip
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


class McapStream(RowStream):
    """``results.mcap`` as the run goes (see the module docstring): the ``RowStream`` writer
    thread and flush rule, each batch one MCAP chunk. Set ``record`` (the run's
    ``RunRecord``) before ``open``: its columns and run.json say what the file holds, and at
    ``close`` its final status, String signals and summary end the file."""

    def __init__(self, path, **kwargs):
        kwargs.pop("formatter", None)
        super().__init__(path, formatter=None, **kwargs)
        self.record = None
        self.file: McapFile | None = None

    def _create(self, header: str, first) -> None:
        rec = self.record
        columns = parse_header(header)[1:]
        meta = dict(rec.meta) if rec is not None else {}
        meta.update(status="running", results=MCAP_NAME)
        if self.path.exists():
            self.path.unlink()  # a folder reused by a new run (as the CSV file is truncated)
        self.file = McapFile(self.path, columns, meta)
        self.file.begin(meta)
        if first is not None and len(first):
            self.file.rows(first, flush=True)
        if self.fsync:
            self._sync_output()

    def _append(self, rows) -> None:
        self.file.rows(rows, flush=True)

    def _sync_output(self) -> None:
        fd = os.open(self.path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    def _cut_back(self) -> None:
        pass  # a chunk is written whole by the SDK or not at all; the reader stops at a cut

    def _close_output(self) -> None:
        f, self.file = self.file, None
        if f is None:
            return
        rec = self.record
        if rec is None or self.failure is not None:
            f.close()
            return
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
        f.end(meta, end, times=rec.data[:, 0], strings=rec.strings, summary=summary)
        if self.fsync:
            self._sync_output()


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
