"""``cosim watch --foxglove``: the zenoh bus bridged to a Foxglove WebSocket server (the SDK's
``foxglove.start_server``), with the channels of the MCAP file (:mod:`cosim.viewers.channels`).

The bridge subscribes to ``cosim/<run>/**`` (or every run, ``cosim/**``: then each run's topics
under ``/<run>``) with the bus's advanced subscriber, so it gets each run's history from its
first published sample (the master's publishers keep it: ``[bus] history``), then the live
samples. Each signal's samples (``t``, value: cosim/bus.py) are put together into rows by
their time: a row goes out when every signal known has its value at that time, or after
:data:`LAG` s of wall time (the missing values NaN); rows go out in time order, a sample for a
time already sent is dropped (counted in ``dropped``). A run's signals are those seen in its
first :data:`SETTLE` s of wall time; its 3D content is guessed from their names
(:func:`cosim.viewers.content.infer_meta`: the bus carries no run.json). String signals
(``@text`` keys) go on ``/<component>/text``.

Several viewers at once; a viewer that connects late gets every message sent so far on each
channel it subscribes to (the history kept in memory by :class:`History`), then the live ones;
the viewers already there get that history again (the SDK's server sends a message to every
viewer subscribed to its channel: see :class:`History`). Loopback (127.0.0.1) by default;
with the certificates of ``cosim bus certs`` give the watch identity's zenoh config and
``--run``: the bridge only subscribes (read-only).
"""

from __future__ import annotations

import math
import struct
import sys
import threading
import time
from urllib.parse import unquote

import numpy as np

from cosim.viewers import need

DEFAULT_PORT = 8765
#: s of wall time after a run's first sample during which its signals are gathered
SETTLE = 0.5
#: s of wall time a row waits for its missing values before it goes out with NaN
LAG = 0.5
#: messages a viewer's queue holds (the SDK drops the oldest beyond: a late viewer's history)
BACKLOG = 1 << 20


class History:
    """Every message sent on each channel (its encoded bytes and log time), sent again when a
    viewer subscribes to the channel (``replay``). The SDK's server is one sink for all its
    viewers (a message goes to every viewer subscribed to the channel: ``sink_id`` picks the
    server, not a viewer), so the viewers subscribed before get the history again too: the
    same messages at the same log times (plots draw them over themselves, the scene's
    entities are replaced by themselves, the log panel lists them twice)."""

    def __init__(self):
        self.by_id: dict[int, tuple[object, list[tuple[bytes, int]]]] = {}
        self.messages = 0

    def add(self, channel, data: bytes, log_time: int) -> None:
        entry = self.by_id.get(channel.id())
        if entry is None:
            entry = self.by_id[channel.id()] = (channel, [])
        entry[1].append((data, log_time))
        self.messages += 1

    def replay(self, channel_id: int) -> int:
        entry = self.by_id.get(channel_id)
        if entry is None:
            return 0
        channel, items = entry
        for data, t in items:
            channel.log(data, t)
        return len(items)


class RunRows:
    """One run's samples put together into rows (see the module docstring)."""

    def __init__(self, run: str, now: float):
        self.run = run
        self.columns: list[str] = []
        self.known: set[str] = set()
        self.pending: dict[float, dict[str, float]] = {}
        self.since: dict[float, float] = {}  # time -> wall time of its first sample
        self.first = self.changed = now
        self.sent = -math.inf  # the last time sent
        self.channels = None
        self.texts: list[tuple[str, str, float, str]] = []
        self.dropped = 0

    def add(self, column: str, t: float, value: float, now: float) -> None:
        if column not in self.known:
            if self.channels is not None:
                self.dropped += 1  # a signal that appeared after the channels were made
                return
            self.known.add(column)
            self.columns.append(column)
            self.changed = now
        if t <= self.sent:
            self.dropped += 1
            return
        row = self.pending.get(t)
        if row is None:
            row = self.pending[t] = {}
            self.since[t] = now
        row[column] = value

    def due(self, now: float, flush: bool = False) -> np.ndarray:
        """The rows that can go out now, in time order (time first, then ``columns``)."""
        out = []
        index = {c: i + 1 for i, c in enumerate(self.columns)}
        for t in sorted(self.pending):
            row = self.pending[t]
            if len(row) < len(self.columns) and now - self.since[t] < LAG and not flush:
                break
            vals = np.full(1 + len(self.columns), np.nan)
            vals[0] = t
            for c, v in row.items():
                vals[index[c]] = v
            out.append(vals)
            del self.pending[t], self.since[t]
            self.sent = t
        return np.array(out) if out else np.empty((0, 1 + len(self.columns)))


class Bridge:
    """The bus (``session``, ``keyexpr``) bridged to a Foxglove WebSocket server on
    ``host:port`` (0: a free port; :attr:`port` says which). ``run``: the one run bridged
    (topics without a prefix); ``topics``: glob patterns of the topics kept. ``session``
    None: no bus, the samples come from :meth:`add` (``flightstack offboard --foxglove``)."""

    def __init__(self, session, keyexpr: str, *, host: str = "127.0.0.1",
                 port: int = DEFAULT_PORT, run: str | None = None, topics=None):  # fmt: skip
        fg = need("foxglove", "foxglove-sdk")
        from cosim.bus import decode_samples, signal_subscriber

        self.fg, self.decode = fg, decode_samples
        self.run, self.topics = run, list(topics) if topics else None
        self.lock = threading.Lock()
        self.context = fg.Context()
        self.history = History()
        self.runs: dict[str, RunRows] = {}
        self.failure: str | None = None
        self.subscriptions = 0
        try:
            self.server = fg.start_server(name="cosim", host=host, port=port,
                                          context=self.context, server_listener=self,
                                          message_backlog_size=BACKLOG)  # fmt: skip
        except RuntimeError as exc:
            why = str(exc).split(": ", 1)[-1]
            raise ValueError(f"--port {port}: cannot serve on {host}:{port} ({why})") from None
        self.port = self.server.port
        self.subscriber = (None if session is None
                           else signal_subscriber(session, keyexpr, self.on_sample))  # fmt: skip

    def add(self, run: str, t: float, values: dict[str, float]) -> None:
        """One instant's samples of ``run`` given directly (``component.variable``: value)."""
        now = time.monotonic()
        with self.lock:
            rows = self.runs.get(run)
            if rows is None:
                rows = self.runs[run] = RunRows(run, now)
            for column, value in values.items():
                rows.add(column, t, value, now)

    # -- the bus's side (zenoh's threads)
    def on_sample(self, sample) -> None:
        parts = str(sample.key_expr).split("/")
        if len(parts) < 4 or parts[0] != "cosim" or parts[2].startswith("@"):
            return
        run, comp = parts[1], parts[2]
        data = sample.payload.to_bytes()
        now = time.monotonic()
        with self.lock:
            rows = self.runs.get(run)
            if rows is None:
                rows = self.runs[run] = RunRows(run, now)
            if len(parts) == 5 and parts[3] == "@text" and len(data) >= 8:
                (t,) = struct.unpack_from("<d", data)
                text = data[8:].decode("utf-8", errors="replace")
                rows.texts.append((comp, unquote(parts[4]), t, text))
                return
            if len(parts) != 4:
                return
            try:
                samples = self.decode(data)  # a batch, time ascending
            except ValueError:
                return
            column = f"{comp}.{unquote(parts[3])}"
            for t, value in samples:
                rows.add(column, t, value, now)

    # -- the viewers' side (the server's threads): a late viewer gets the history first
    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            self.subscriptions += 1
            self.history.replay(channel.id)

    def on_unsubscribe(self, client, channel) -> None:
        pass

    # -- the pump (the caller's thread)
    def pump(self, flush: bool = False) -> int:
        """Send the rows that are due (``flush``: every pending row); the rows sent."""
        from cosim.viewers.channels import FoxgloveChannels
        from cosim.viewers.content import infer_meta

        sent = 0
        now = time.monotonic()
        with self.lock:
            for run, rows in self.runs.items():
                if rows.channels is None:
                    if not rows.columns or (now - rows.changed < SETTLE and not flush):
                        continue
                    meta = {"run_id": run, "scenario": "?", **infer_meta(rows.columns)}
                    prefix = "" if self.run is not None else run
                    rows.channels = FoxgloveChannels(self.context, rows.columns, meta,
                                                     topics=self.topics, prefix=prefix,
                                                     history=self.history)  # fmt: skip
                    if rows.channels.empty:
                        self.failure = (f"--topics {' '.join(self.topics or [])} matches none "
                                        f"of the topics of run {run} "
                                        f"({', '.join(rows.channels.all_topics())})")  # fmt: skip
                        return sent
                block = rows.due(now, flush)
                if len(block):
                    rows.channels.rows(block)
                    sent += len(block)
                for comp, var, t, text in rows.texts:
                    rows.channels.text(comp, var, t, text)
                rows.texts.clear()
        return sent

    def close(self) -> None:
        try:
            if self.subscriber is not None:
                self.subscriber.undeclare()
        except Exception:  # noqa: BLE001 - the session may be closing
            pass
        self.server.stop()


def add_arguments(p) -> None:
    """``cosim watch``'s flags of the bridge."""
    g = p.add_argument_group("Foxglove (cosim watch --foxglove; the [mcap] extra)")
    g.add_argument("--foxglove", action="store_true",
                   help="serve the signals to Foxglove (its WebSocket protocol) instead of "
                   "printing them: the same channels as an MCAP file (docs/mcap.md)")  # fmt: skip
    g.add_argument(
        "--port",
        type=int,
        default=DEFAULT_PORT,
        help=f"the server's port (default {DEFAULT_PORT}; 0: any free one)",
    )
    g.add_argument(
        "--host",
        default="127.0.0.1",
        help="the address to serve on (default 127.0.0.1: this machine only)",
    )
    g.add_argument(
        "--topics",
        action="append",
        metavar="PATTERN",
        help="keep only the topics matching this glob (repeatable)",
    )


def main(args, cfg, keyexpr: str) -> int:
    """Serve until ``--duration`` or SIGINT (``--count``: rows)."""
    from cosim.bus import open_session

    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be 0..65535, got {args.port}")
    session = open_session(cfg)
    try:
        bridge = Bridge(session, keyexpr, host=args.host, port=args.port, run=args.run,
                        topics=args.topics)  # fmt: skip
    except BaseException:
        session.close()
        raise
    print(f"foxglove: ws://{args.host}:{bridge.port} serving {keyexpr}", file=sys.stderr,
          flush=True)  # fmt: skip
    deadline = None if args.duration is None else time.monotonic() + args.duration
    rows = 0
    try:
        while bridge.failure is None:
            rows += bridge.pump()
            if args.count is not None and rows >= args.count:
                break
            if deadline is not None and time.monotonic() > deadline:
                break
            time.sleep(0.05)
        else:
            raise ValueError(bridge.failure)
    except KeyboardInterrupt:
        pass
    finally:
        bridge.pump(flush=True) if bridge.failure is None else None
        bridge.close()
        session.close()
    return 0
