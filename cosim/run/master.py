"""The co-simulation master loop: steps a backend, records every row, publishes signals.

Coupling scheme
---------------
Fixed communication step ``h``, communication points ``t_k = t_0 + k h`` (computed so, never
accumulated; ``t_0`` the scenario's start time), the last step ending exactly at the stop time.
Every input is held constant over a step (zero-order hold).

- ``jacobi`` (the default of the shipped scenarios): every component steps from ``t_k`` to
  ``t_k+1`` with inputs = the outputs of its sources at ``t_k``. Every connection therefore
  carries a one-step delay ``h``; a chain of n components delays by n h. All components of a
  step are independent, so distributed nodes step in parallel (one lockstep round trip per
  step). This is also the scheme of FMPy's SSP master (``fmpy.ssp.simulation``).
- ``gauss-seidel``: components step in topological order of the direct (``->``) connections; a
  direct input sees its source's output at ``t_k+1`` (no delay), a delayed (``~>``) input the
  output at ``t_k`` (one step). A loop needs at least one ``~>`` (else: algebraic loop error).
  Distributed, one round trip per level.

Initial inputs: the sources' outputs after initialisation (``initial_inputs="outputs"``), or 0
(``"zero"``, what FMPy's SSP master does). Results: row 0 = outputs at ``t_0``, row k = outputs at
``t_k``. Local and distributed mode run this very algorithm (``cosim.run.backend``); only the
transport of inputs and outputs differs, so their numbers are bit-identical.

The loop advances the backend in chunks (at most ``CHUNK`` steps and about ``CHUNK_TIME`` s of
wall time; with String signals published, ending on every publishing point), and after each
chunk: publishes the signals (``SignalBatches``: each signal's samples of ``cosim.bus.BATCH``
publishing points in one put; the rest at an event, a pause and the run's end), hands
the new rows to the row sinks (``cosim.results.RowSink``: the results file streamed to disk, the
progress bar), checks for a stop request. A sink that cannot write its file
(``cosim.runfolder.WriteFailure``: disk full, an I/O error) stops the run: status
``write-failed``.
"""

from __future__ import annotations

import math
import os
import secrets
import sys
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

from cosim.results import RowSink, RunRecord
from cosim.run.backend import Backend
from cosim.run.events import EventRunner
from cosim.run.faults import ComponentFailure, ExitCode, Interrupted, StopRequest
from cosim.run.wiring import Wiring
from cosim.runfolder import WriteFailure, now_iso
from cosim.spec import Scenario

#: at most this many steps per chunk (rows reach the sinks, a stop request is seen, after each)
CHUNK = 250
#: wall time a chunk aims at (s): slow steps make smaller chunks, down to one step
CHUNK_TIME = 0.1


def make_run_id(scenario_name: str) -> str:
    """``<scenario>-<YYYYmmdd-HHMMSS>-<6 hex>``: unique per run, usable as a zenoh key chunk."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return f"{scenario_name}-{stamp}-{secrets.token_hex(3)}"


class Master:
    """Runs a scenario on a backend (see the module docstring for the scheme).

    ``session``: a zenoh session to publish the signals on (``cosim/<run>/<component>/<signal>``,
    every ``publish_every`` steps, in batches of ``cosim.bus.BATCH`` points, keeping the last
    ``bus.history`` samples of each signal, rounded up to whole batches, for subscribers that
    join late). ``stop``: a
    ``StopRequest`` (e.g. set by a signal handler) ends the run after the current chunk.
    ``on_stepping()`` is called once, right before the first step. ``on_stall(record)`` is
    called by the watchdog when a component hangs inside a step of this process for longer
    than ``step_timeout`` (default: print one line and end the process, exit code 3).
    """

    def __init__(
        self,
        sc: Scenario,
        backend: Backend,
        *,
        run_id: str | None = None,
        session=None,
        initial_inputs: str = "outputs",
        step_timeout: float = 4.0,
        publish_every: int | None = None,
        stop: StopRequest | None = None,
        sinks: Sequence[RowSink] = (),
        on_stepping: Callable[[], None] | None = None,
        on_stall: Callable[[RunRecord], None] | None = None,
        real_time: float | None = None,
        control_tables: dict[str, dict] | None = None,
        history_bus=None,
    ):
        if not (step_timeout > 0):
            raise ValueError(f"step_timeout must be > 0 s, got {step_timeout!r}")
        self.sc, self.backend = sc, backend
        self.run_id = run_id or make_run_id(sc.name)
        self.wiring = getattr(backend, "w", None) or Wiring.from_scenario(sc)
        self.session = session
        self.initial_inputs = initial_inputs
        self.step_timeout = step_timeout
        every = sc.bus.publish_every if publish_every is None else publish_every
        self.publish_every = every if session is not None else 0
        self.stop = stop or StopRequest()
        self.sinks = list(sinks)
        self.on_stepping = on_stepping
        self.on_stall = on_stall or _stall_exit
        #: the scenario's events (``cosim.run.events``), None without any
        self.events = EventRunner(sc, self.wiring.columns, backend) if sc.events else None
        if real_time is not None and not (math.isfinite(real_time) and real_time > 0):
            raise ValueError(f"real_time must be a factor > 0 (1: wall-clock pace), got "
                             f"{real_time!r}")  # fmt: skip
        #: pace the communication points to FACTOR x real time (None: as fast as it goes)
        self.real_time = real_time
        self._pacer: Pacer | None = None
        #: live control over the bus (``cosim.run.control``): the variables of each
        #: component, to check commands against; None: no live control
        self.control_tables = control_tables if session is not None else None
        self.control = None
        if self.control_tables is not None and self.events is None:
            self.events = EventRunner(sc, self.wiring.columns, backend)
        self._done = threading.Event()
        self._text_sent: dict[str, str] = {}  # key -> the last String published on it
        self._batches: SignalBatches | None = None
        #: where a history process joins the bus (``cosim.run.history.HistoryBus``); None:
        #: the advanced publishers (and their history) in this process's session
        self.history_bus = history_bus
        self._history = None  # the history process of the run, while it serves
        self._history_note = ""  # its stop, said at the end (it lost the router: see there)
        self._history_lock = threading.Lock()  # its stop is handled once (two threads see it)
        self._history_pubs: list = []  # the run's publishers, the live ones after its stop

    def run(self) -> RunRecord:
        """Run to ``stop_time``. Component faults, stalls and stop requests end the run with
        partial results (``RunRecord.status``); a failure to start raises
        (``StartupFailure``, ``Interrupted``) after closing the backend."""
        # a backend may make the record (cosim.run.native: a sweep's case, fewer columns)
        new_record = getattr(self.backend, "new_record", None)
        record = (new_record(self.run_id) if new_record is not None else
                  RunRecord.for_scenario(self.sc, self.run_id, self.wiring.columns,
                                         self.backend.mode))  # fmt: skip
        record.started = now_iso()
        t0 = time.perf_counter()
        try:
            pubs = self._start(record)
        except KeyboardInterrupt as exc:
            self._close(record, failed=True)
            raise exc if isinstance(exc, Interrupted) else Interrupted() from None
        except BaseException:
            self._close(record, failed=True)
            raise
        watchdog = self._watchdog(record, t0)
        try:
            self._loop(record)
        except ComponentFailure as exc:
            record.status, record.error = exc.status, str(exc)
            record.failed_component = exc.component
        except WriteFailure as exc:  # a sink could not write the results: stop, keep the rest
            record.status, record.error = "write-failed", str(exc)
        except KeyboardInterrupt as exc:  # a signal handler that raises instead of stop.set()
            status = exc.status if isinstance(exc, Interrupted) else "interrupted"
            record.status, record.error = status, str(exc) or "interrupted (SIGINT)"
        except Exception as exc:  # a master-side error: keep the rows done
            record.status, record.error = "failed", f"master: {type(exc).__name__}: {exc}"
            record.failed_component = "master"
        else:
            if self.stop.is_set() and record.steps_done < self.sc.n_steps:
                record.status, record.error = self.stop.status, self.stop.describe()
        finally:
            self._done.set()
            if self.control is not None:
                self.control.close()
            if self._batches is not None:  # what a failed or stopped run reached, too
                self._batches.flush(quiet=True)
            for p in pubs:
                p.close()
            if self._pacer is not None:
                record.stats_extra["real_time"] = self._pacer.stats()
        self._close(record, failed=record.status not in ("ok", "fmu-terminated",
                                                          "stopped-by-event"))
        watchdog.join(timeout=1.0)
        record.finish(record.steps_done, time.perf_counter() - t0)
        record.ended = now_iso()
        for sink in self.sinks:
            try:
                sink.close(record)
            except WriteFailure as exc:  # the last rows could not be written
                if record.status in ("ok", "write-failed"):
                    record.status, record.error = "write-failed", str(exc)
        return record

    def _start(self, record: RunRecord) -> list:
        sc = self.sc
        if self.history_bus is not None and self.publish_every and self._history_puts() > 0 \
                and any(self.wiring.outputs):  # fmt: skip
            from cosim.run.history import HistoryProcess

            # started first: its start-up overlaps the backend's
            self._history = HistoryProcess(self.history_bus, self.run_id, self._history_puts())
        if hasattr(self.backend, "time_grid"):  # SteppedBackend and its kin
            self.backend.time_grid = (sc.start_time, sc.n_steps, sc.stop_time)
        record.data[0, 1:] = self.backend.start(self.initial_inputs)
        pubs = self._publishers(record.data)
        if self._batches is not None:
            self._batches.reached(-1, 0)  # point 0, in the first batch
            strings = getattr(self.backend, "strings", None)
            if strings is not None:
                self._publish_strings(strings, sc.point(0))
        if self.control_tables is not None:
            from cosim.run.control import ControlServer

            self.control = ControlServer(self.session, self.run_id, sc, self.control_tables)
        for sink in self.sinks:
            sink.open(record)
        if self.on_stepping is not None:
            self.on_stepping()
        return pubs

    def _loop(self, record: RunRecord) -> None:
        backend, data = self.backend, record.data
        n, h = self.sc.n_steps, self.sc.step
        every = self.publish_every
        batches = self._batches
        # String signals are published with the values they have at each publishing point:
        # then the chunks end on those points (the numbers' samples come from the rows)
        cut = every and getattr(backend, "strings", None) is not None
        stop = self.stop.is_set
        k, size = 0, 1  # chunk size: grows to CHUNK, or to what CHUNK_TIME allows
        events = self.events
        pacer = self._pacer = Pacer(self.real_time) if self.real_time is not None else None
        while k < n and not stop():
            if events is not None:
                if self._fire(record, k):
                    return
                m = min(size, events.boundary(k) - k)
            else:
                m = min(size, n - k)
            if every and cut:
                m = min(m, every - k % every)  # end on the next publishing point
            if pacer is not None:
                m = 1  # every communication point on the clock
            t0 = time.perf_counter()
            try:
                backend.advance(k, m, h, data[k + 1 : k + 1 + m, 1:])
            finally:
                record.steps_done = backend.completed
                if batches is not None:  # the publishing points this chunk reached
                    batches.reached(k, record.steps_done)
            dt = time.perf_counter() - t0
            # the steps that fit in CHUNK_TIME at this rate (the slack: the rounding of the clock
            # differences, which made 2 steps of 0.05 s fit 1.999... times)
            fit = int(m * CHUNK_TIME / dt + 1e-9) if dt > 0 else CHUNK
            size = max(1, min(CHUNK, 2 * size, fit))
            k += m
            if pacer is not None:
                pacer.reached(k * h)
            if batches is not None:
                batches.due(k == n)
                if cut and k % every == 0:
                    self._publish_strings(backend.strings, self.sc.point(k))
            for sink in self.sinks:
                sink.rows(record, k - m + 1, k + 1)
        if events is not None and k == n:
            self._fire(record, k)  # what falls on the stop time is recorded too

    def _fire(self, record: RunRecord, k: int) -> bool:
        """The events due at point k (``cosim.run.events``), recorded and published; True
        when one stops the run (then the record says so)."""
        events, control = self.events, self.control
        before = len(events.fired)
        stop = events.fire(k, record.data[k, 1:])
        if control is not None:
            stop = control.apply(k, events) or stop
            if control.paused and self._batches is not None:
                self._batches.flush()  # a paused run has published what it reached
            paused = time.perf_counter()
            while control.paused and not stop and not self.stop.is_set():
                control.wait(0.2)
                stop = control.apply(k, events) or stop
            if self._pacer is not None:  # the pause is not late: the clock starts again
                self._pacer.wall0 += time.perf_counter() - paused
        record.events = list(events.fired)
        if self.session is not None:
            import json

            if self._batches is not None and len(events.fired) > before:
                self._batches.flush()  # the samples up to the event, then the event
            for e in events.fired[before:]:
                self.session.put(f"cosim/{self.run_id}/@event", json.dumps(e))
        if stop:
            t = self.sc.point(k)
            label = next(e["event"] for e in reversed(events.fired) if e["time"] == t)
            record.status = "stopped-by-event"
            record.error = f"stopped by {label} at t = {t:.6g} s"
        return stop

    def _close(self, record: RunRecord, failed: bool) -> None:
        if self._history is not None:  # after the last batch: the history process ends
            # (a run that lost its bus cannot reach the process: it is ended at once)
            record.stats_extra["history"] = self._history.end(
                self.session, reach=record.status != "bus-lost")
            self._history = None
            if self._history_note and record.status in ("ok", "fmu-terminated",
                                                        "stopped-by-event"):  # fmt: skip
                print(self._history_note, file=sys.stderr, flush=True)
        try:
            self.backend.close(failed=failed)
        except Exception:  # noqa: BLE001 - the run's outcome is already decided
            pass
        record.stats = {**self.backend.stats(), **record.stats_extra}
        strings = getattr(self.backend, "strings", None)  # the String signals, if any
        if strings is not None:
            record.strings = strings.table(record.steps_done)

    # ---- publishing
    def _publishers(self, data) -> list:
        """The run's publishers (one ``SignalPublisher`` per component) and its batches
        (``self._batches``); none without publishing."""
        if not self.publish_every:
            return []
        from cosim.bus import BATCH_WALL

        every = self.publish_every
        batch = self._batch()
        history = self._history_puts()
        hp = self._history
        columns = [1 + j for outs, lo in zip(self.wiring.outputs, self.wiring.offsets,
                                             strict=True) for j in range(lo, lo + len(outs))]
        wall = BATCH_WALL if self.real_time is not None else None
        if hp is not None:
            # with a history process: the signals' batches in a few puts on the raw batch
            # key (``_raw_puts``), which it republishes with the history on the public keys
            # (``cosim.run.history``)
            pubs, whole, zpubs = self._raw_puts(batch)
            self._batches = SignalBatches([None] * len(columns), columns, data, every, batch,
                                          wall, whole=whole)  # fmt: skip
        else:  # the public keys, here
            pubs, puts, zpubs = self._declare(f"cosim/{self.run_id}", history)
            self._batches = SignalBatches(puts, columns, data, every, batch, wall)
        if hp is not None:
            self._history_pubs = pubs
            if not zpubs:
                self._history_stopped("no signal to republish (before the first step)")
            else:
                # no wait here: the stepping goes on while the process starts, the batches
                # pending until it serves (``_history_gate``)
                self._batches.gate = self._history_gate
                hp.listen(zpubs[0], on_ready=self._history_ready)
                hp.watch(self._history_stopped)
        return pubs

    def _raw_puts(self, batch: int) -> tuple[list, Callable, list]:
        """The master's puts for its history process: the signals (in the rows' column order)
        grouped up to ``RAW_MESSAGE`` bytes a put of full batches, each group one put on
        ``cosim/<run>/@raw/batch`` (``cosim.bus.raw_header`` + its batches); -> (the
        publishers, ``whole(raw, points)`` for ``SignalBatches``, the zenoh publisher)."""
        from cosim.bus import RAW, RAW_MESSAGE, SignalPublisher, raw_header

        keys = [f"{name}/{key_chunk(o)}" for name, outs in
                zip(self.wiring.names, self.wiring.outputs, strict=True) for o in outs]  # fmt: skip
        per = max(1, RAW_MESSAGE // (16 * batch))  # signals a put
        groups = [(raw_header(keys[i : i + per]), i, min(i + per, len(keys)))
                  for i in range(0, len(keys), per)]  # fmt: skip
        pub = SignalPublisher(self.session, f"cosim/{self.run_id}/{RAW}")
        put = pub.publisher("batch").put

        def whole(raw: bytes, points: int) -> None:
            size = 16 * points
            for head, i0, i1 in groups:
                put(head + raw[i0 * size : i1 * size])

        return [pub], whole, [pub.publisher("batch")]

    def _history_ready(self) -> None:
        """The history process serves: the full batches pending so far go out now (also
        while the stepping thread is held in a sink or a pause)."""
        try:
            self._batches.due()
        except Exception:  # noqa: BLE001 - a put failed: the stepping thread's next due()
            pass  # meets the same failure and handles it as the run's

    def _history_gate(self, final: bool) -> bool:
        """``SignalBatches``' gate while the history process starts: whether the batches may
        go out now -- once it serves (its subscriber matched), or once it stopped (then on
        the public keys). At the run's end (``final``) and ``READY_TIMEOUT`` s after its spawn
        it is waited for, and given up if it still does not serve."""
        from cosim.run.history import READY_TIMEOUT

        hp = self._history
        if hp is None or hp.ready.is_set() or hp.state["stopped"] is not None:
            if hp is not None:
                hp.unlisten()
            return True
        if not (final or hp.overdue()):
            return False
        if not hp.wait_ready():
            why = hp.reason() if hp.proc.poll() is not None else \
                f"not ready within {READY_TIMEOUT:g} s"  # fmt: skip
            self._history_stopped(f"{why} (before its first batch)")
        hp.unlisten()
        return True

    def _batch(self) -> int:
        """Publishing points per put: ``BATCH``; paced: the points of ``BATCH_WALL`` s of wall
        time (at least 1)."""
        from cosim.bus import BATCH, BATCH_WALL

        if self.real_time is None:
            return BATCH
        every, step = self.publish_every, self.sc.step
        return max(1, min(BATCH, int(BATCH_WALL * self.real_time / (every * step))))

    def _history_puts(self) -> int:
        """The history of each signal in puts: the same seconds of signal as ``bus.history``
        single samples (whole batches, one more for a part-batch put at an event or a
        pause)."""
        if not self.publish_every:
            return 0
        points = self.sc.n_steps // self.publish_every + 1
        samples = min(self.sc.bus.history, points)
        return -(-samples // self._batch()) + (0 < samples < points)

    def _declare(self, prefix: str, history: int) -> tuple[list, list, list]:
        """One ``SignalPublisher`` per component on ``<prefix>/<component>``; each signal's
        zenoh publisher and its put (in the order of the rows' columns), looked up once."""
        from cosim.bus import SignalPublisher

        pubs, zpubs = [], []
        w = self.wiring
        for name, outs in zip(w.names, w.outputs, strict=True):
            p = SignalPublisher(self.session, f"{prefix}/{name}", history=history)
            zpubs.extend(p.publisher(key_chunk(o)) for o in outs)
            pubs.append(p)
        return pubs, [z.put for z in zpubs], zpubs

    def _history_stopped(self, why: str) -> None:
        """The history process stopped (or never served): the run goes on, the signals on
        their public keys from here, plain publishers (no history); said once, noted for
        run.json."""
        with self._history_lock:
            self._history_stop(why, self._history_pubs)

    def _history_stop(self, why: str, pubs: list) -> None:
        hp, batches = self._history, self._batches
        if hp is None or batches is None or hp.state["stopped"] is not None:
            return
        at = self.sc.point(getattr(self.backend, "completed", 0))
        hp.stopped(why, at)
        live, puts, _ = self._declare(f"cosim/{self.run_id}", 0)
        batches.swap(puts)
        pubs.extend(live)
        note = (f"cosim run: warning: the history of run {self.run_id} stopped at t = {at:.6g} "
                f"s (history process, pid {hp.proc.pid}: {why}): the run goes on, its signals "
                "published live without history from here (run.json: stats.history)")
        if hp.lost_router():  # said at the end, unless the run lost its bus too (its own line)
            self._history_note = note
        else:
            print(note, file=sys.stderr, flush=True)

    def _publish_strings(self, strings, t: float) -> None:
        """The String signals on ``cosim/<run>/<component>/@text/<signal>`` (a verbatim
        chunk: subscribers of the numbers' 16-byte samples never see them): payload the time
        as ``<d`` then the value in UTF-8; each signal when it changed since its last put."""
        import struct

        sent = self._text_sent
        names = [c.name for c in self.sc.components]
        for (i, var), value in strings.current().items():
            key = f"cosim/{self.run_id}/{names[i]}/@text/{key_chunk(var)}"
            if sent.get(key) != value:
                self.session.put(key, struct.pack("<d", t) + value.encode("utf-8"))
                sent[key] = value

    # ---- watchdog
    def _watchdog(self, record: RunRecord, t0: float) -> threading.Thread:
        """Names a component that hangs inside a step of this process (``backend.busy()``)."""
        timeout, backend = self.step_timeout, self.backend

        def watch():
            while not self._done.wait(0.1):
                busy = backend.busy()
                if busy is None or time.monotonic() - busy[1] <= timeout:
                    continue
                if self._done.is_set():
                    return
                name = busy[0]
                record.status = "stalled"
                record.error = (
                    f"component {name!r}: no answer from its step at t = "
                    f"{self.sc.point(backend.completed):.6g} s within {timeout:g} s"
                )
                record.failed_component = name
                record.finish(backend.completed, time.perf_counter() - t0)
                if self._batches is not None:  # what the run reached, before it ends
                    self._batches.stalled(backend.completed)
                self.on_stall(record)
                return

        th = threading.Thread(target=watch, name="cosim-watchdog", daemon=True)
        th.start()
        return th


class SignalBatches:
    """The signals of a run, published in batches (the payload of ``cosim.bus``): each
    signal's samples of up to ``batch`` publishing points (every ``every``-th row of
    ``data``: the time column, then the signal's ``columns``) in one put, time ascending.

    ``reached(k0, k1)`` notes the publishing points in (k0, k1] (rows the backend has
    written); ``due(last)`` puts the full batches, the rest too when ``last`` (the run's last
    point) or when ``wall`` s of wall time have passed since the last put (a run paced to
    real time); ``flush()`` puts whatever is pending (at an event, a pause, the run's end);
    ``stalled(completed)`` (the watchdog's thread, while the stepping thread hangs in a step)
    puts the points up to the last completed step. Every point goes out once, in order; the
    values are the rows' own float64 bits.
    """

    def __init__(self, puts, columns, data, every: int, batch: int, wall=None, whole=None):
        self.puts, self.data = puts, data
        #: ``whole(raw, points)``: every signal's batch in one call (the block, signal-major)
        #: instead of ``puts`` (the master's puts for its history process), until ``swap``
        self.whole = whole
        # the signals' columns, a slice when they are one run of columns (the master's are)
        c0 = columns[0] if columns else 0
        run = list(columns) == list(range(c0, c0 + len(columns)))
        self.columns = slice(c0, c0 + len(columns)) if run else np.asarray(columns, np.intp)
        self.n = len(columns)
        self.every, self.batch, self.wall = every, batch, wall
        self.pending: list[int] = []
        self.noted = -1  # the last row noted
        self.last = time.perf_counter()
        self.lock = threading.Lock()  # the stepping thread, and the watchdog's at a stall
        #: while set, ``gate(final)`` says whether the batches may go out yet (the master's
        #: history process starting); the points stay pending until it does, ``final`` at
        #: the run's end or a flush (the gate may wait then); once it says yes it is gone
        self.gate = None

    def _open(self, final: bool) -> bool:
        gate = self.gate
        if gate is None:
            return True
        if not gate(final):
            return False
        self.gate = None
        return True

    def reached(self, k0: int, k1: int) -> None:
        with self.lock:
            self._reached(k0, k1)

    def _reached(self, k0: int, k1: int) -> None:
        every = self.every
        first = (max(k0, self.noted) // every + 1) * every
        if first <= k1:
            self.pending.extend(range(first, k1 + 1, every))
        self.noted = max(self.noted, k1)

    def due(self, last: bool = False) -> None:
        if self.gate is not None and not self._open(last):
            return
        with self.lock:
            pending, batch = self.pending, self.batch
            while len(pending) >= batch:
                self._put(pending[:batch])
                del pending[:batch]
            late = self.wall is not None and time.perf_counter() - self.last >= self.wall
            if pending and (last or late):
                self._flush(False)

    def flush(self, quiet: bool = False) -> None:
        """Put every pending point (``quiet``: at the end of a run that failed, a put that
        fails changes nothing)."""
        if self.gate is not None:
            self._open(True)
        with self.lock:
            self._flush(quiet)

    def swap(self, puts) -> None:
        """Put through ``puts`` from the next batch on (one per signal, in order)."""
        with self.lock:
            if len(puts) != len(self.puts):
                raise ValueError(f"swap: {len(puts)} puts for {len(self.puts)} signals")
            self.puts, self.whole = list(puts), None

    def stalled(self, completed: int) -> None:
        """The points up to row ``completed`` (the steps done before the hang), put."""
        with self.lock:
            self._reached(self.noted, completed)
        if self.gate is not None and not self._open(False):
            return  # pending until the history process serves, or the run's end
        with self.lock:
            self._flush(True)

    def _flush(self, quiet: bool) -> None:
        try:
            while self.pending:
                part = self.pending[: self.batch]
                self._put(part)
                del self.pending[: len(part)]
        except Exception:
            if not quiet:
                raise
            self.pending.clear()

    def _put(self, points: list[int]) -> None:
        # consecutive publishing points (``reached`` notes them in order): rows k0, k0 + every..
        rows = self.data[points[0] : points[-1] + 1 : self.every]
        block = np.empty((self.n, len(points), 2), dtype="<f8")  # signal, point, (t, value)
        block[:, :, 0] = rows[:, 0]  # sc.point(k), as the record has it
        block[:, :, 1] = rows[:, self.columns].T
        raw, size = block.tobytes(), 16 * len(points)
        if self.whole is not None:
            self.whole(raw, len(points))
        else:
            for put, lo in zip(self.puts, range(0, len(raw), size), strict=True):
                put(raw[lo : lo + size])
        self.last = time.perf_counter()


def _stall_exit(record: RunRecord) -> None:
    """The default reaction to a hung FMU: its thread cannot be stopped, so end the process."""
    print(f"cosim: error: {record.error}", file=sys.__stderr__, flush=True)
    os._exit(ExitCode.STALLED)


#: characters a zenoh key chunk cannot hold as themselves (wildcards, the separator, the
#: verbatim and escape marks, white space): percent-encoded in a signal's key
_KEY_UNSAFE = frozenset("*$?#/%@ \t\n\r")


def key_chunk(name: str) -> str:
    """A variable name as one key chunk: any FMI name (``der(x)``, ``m.x[1,2]``, ``a b``) is
    kept but the characters zenoh reserves (``* $ ? # / % @``, white space), written
    ``%XX`` (their UTF-8 bytes); ``cosim/<run>/<component>/<chunk>``."""
    if not any(ch in _KEY_UNSAFE for ch in name):
        return name
    return "".join("".join(f"%{b:02X}" for b in ch.encode("utf-8")) if ch in _KEY_UNSAFE
                   else ch for ch in name)  # fmt: skip


class Pacer:
    """Paces communication points to ``factor`` x wall clock (``cosim run --real-time``):
    ``reached(t)`` after the step that reached simulated time ``t`` (from the first point)
    sleeps until ``t / factor`` s of wall time have passed since the first call's start
    (never busy-waiting); a point reached after that is late by the difference. ``stats``:
    the steps, how many were late, the worst lateness, the longest run of late steps, the
    median and 99th percentile lateness (on-time steps count 0)."""

    def __init__(self, factor: float):
        self.factor = float(factor)
        self.wall0 = time.perf_counter()
        self.late: list[float] = []
        self.run = self.longest = 0

    def reached(self, t: float) -> None:
        target = self.wall0 + t / self.factor
        now = time.perf_counter()
        late = now - target
        if late < 0:
            time.sleep(-late)
            late = 0.0
        self.late.append(late)
        self.run = self.run + 1 if late > 0 else 0
        self.longest = max(self.longest, self.run)

    def stats(self) -> dict:
        late = np.asarray(self.late)
        return {"factor": self.factor, "steps": int(late.size),
                "late_steps": int(np.count_nonzero(late > 0)),
                "worst_lateness_s": float(late.max()) if late.size else 0.0,
                "longest_late_run": int(self.longest),
                "p50_lateness_s": float(np.percentile(late, 50)) if late.size else 0.0,
                "p99_lateness_s": float(np.percentile(late, 99)) if late.size else 0.0}
