"""The history server of a run: a process beside the master that answers the history queries
of late joiners, so that no query is ever answered in the master's own session.

Layout
------
The master puts its signals' batches once, without a cache, on the private key
``cosim/<run>/@raw/batch``: the batches of up to ``cosim.bus.RAW_MESSAGE`` bytes of signals
in one put, named in its head (``cosim.bus.raw_header``; a quad's 54 signals in 2 puts a
batch instead of 54, which is what keeps the master's publishing cost as it was without the
process). ``@raw`` is a verbatim chunk, so no ``cosim/<run>/**`` subscriber ever matches it;
the access control of ``cosim bus certs`` lets only the master identity put there and read
it. This process -- spawned by the master when the run publishes with a history on a bus
its session connected to (a router, peers: ``cosim.run.session.RunSession._history_bus``),
niced
(``NICE``), with a zenoh session of its own (its own transport to the router, the master's
identity files) -- subscribes to ``cosim/<run>/@raw/**`` and republishes each signal's batch
unchanged on the public key ``cosim/<run>/<component>/<signal>`` (one signal's batch put on
``cosim/<run>/@raw/<component>/<signal>``, ``cosim.bus.raw_key``, the same way) through
zenoh's advanced publishers with the cache
(``cosim.bus.SignalPublisher``): watchers, late joiners and viewers see the same keys, the
same payloads and the same history as when the master published them itself. A history
answer that waits in a transmit queue waits in this process's transport; when zenoh closes
that transport ("Unable to push non droppable network message ... Closing transport"), it
closes this process's session, never the master's.

The master does not wait for the process: it steps on while the process starts, and its
batches stay pending (their rows are in the run's record) until its raw publishers match the
process's subscriber, then go out in order; at the run's end, or ``READY_TIMEOUT`` s after
the spawn, it waits for that match, and a process still not serving then is given up (below:
the pending batches go out live on the public keys). At the run's end
it puts ``cosim/<run>/@raw`` (``end_key``: after its last batch, in order on the same
transport) and goes on without waiting: the process republishes what it has, keeps serving
for ``LINGER`` s and closes its session (zenoh writes out its queues as it closes) -- a
precaution: zenoh sends declarations at its control priority, ahead of queued data, so the
undeclaration of its publishers could overtake their last samples. The master's liveliness
token of the run going (``claim_run``) ends it too.

When the process is gone -- killed, crashed, its session closed, never ready -- the run goes
on: the master says so once on stderr, notes it in ``run.json`` (``stats.history``) and
publishes the signals from then on itself on the public keys with plain publishers (live
samples, no history: a late joiner gets none; nothing is answered in the master's session).
The process ends itself when its session loses the router (``EXIT_LOST``: in client mode
zenoh would reconnect, with a gap in the history nobody would see) and when the master is
gone (``--parent``).

    python -m cosim.run.history --run-id RUN --history PUTS --parent PID

(the bus from the environment, as a node's: ``COSIM_ZENOH_*``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

#: the niceness the history process adds to its own: a flood of history queries competes
#: below the lockstep for the CPU
NICE = 10
#: s the master waits for the history process's subscriber before its first put
READY_TIMEOUT = 15.0
#: s the process keeps serving after the master's end key, before it closes: its last
#: samples under way go out before its publishers' undeclarations (a precaution)
LINGER = 0.5
#: s the process's session may take to close at the run's end (its queues written out)
CLOSE_TIMEOUT = 4.0
#: the module name the process gives this file (in its command line: how to find it)
PROCESS_NAME = "cosim_history_process"
#: the process's command: this file loaded by its path, not ``cosim.run.history``, whose
#: package imports the whole master (numpy, the FMU host: 0.22 s more before it is ready, a
#: delay of the run's first step); its own imports are the standard library and
#: ``cosim.bus``
SPAWN = ("import importlib.util, sys; "
         f"spec = importlib.util.spec_from_file_location('{PROCESS_NAME}', sys.argv[1]); "
         "m = sys.modules[spec.name] = importlib.util.module_from_spec(spec); "
         "spec.loader.exec_module(m); sys.exit(m._main(sys.argv[2:]))")  # fmt: skip
#: exit codes of the process: its session lost the router; its master is gone
EXIT_LOST, EXIT_ORPHAN = 3, 4
PROG = "cosim history"


@dataclass(frozen=True)
class HistoryBus:
    """Where the history process joins the bus: the master's settings (``cosim.spec.bus.
    BusConfig``: mode, zenoh config file, low latency) and the endpoints it connects to --
    the master's own concrete listen endpoints, else the master's connect endpoints (a
    router), as a spawned node does (``cosim.run.session.RunSession._spawn``)."""

    mode: str
    connect: tuple[str, ...]
    config: str = ""
    low_latency: bool = False

    @classmethod
    def of(cls, cfg, listen: Iterable[str] = ()) -> HistoryBus:
        """The history bus of a master with settings ``cfg`` listening on ``listen``."""
        concrete = tuple(e for e in listen if not e.endswith(":0"))
        return cls("client" if cfg.mode == "client" else "peer", concrete or tuple(cfg.connect),
                   cfg.config, cfg.low_latency)  # fmt: skip

    def env(self) -> dict[str, str]:
        env = dict(os.environ)
        env.update(COSIM_ZENOH_MODE=self.mode, COSIM_ZENOH_CONNECT=",".join(self.connect),
                   COSIM_ZENOH_LISTEN="", COSIM_ZENOH_CONFIG=self.config,
                   COSIM_ZENOH_LOWLATENCY="1" if self.low_latency else "0")  # fmt: skip
        return env


# --------------------------------------------------------------------------- the master's side
class HistoryProcess:
    """The master's handle on its history process: ``listen`` / ``ready`` / ``wait_ready``
    (its subscriber matches a raw publisher), ``watch`` (a callback, once, when it stops
    before the run's end), ``end`` (the end of the run: the end key put; the process ends by
    itself). ``state`` is what ``run.json`` records (``stats.history``)."""

    def __init__(self, bus: HistoryBus, run: str, history: int):
        self.run = run
        self._err = tempfile.TemporaryFile()  # its stderr: the reason it gives when it stops
        self.spawned = time.monotonic()
        self.proc = subprocess.Popen(
            [sys.executable, "-c", SPAWN, os.path.abspath(__file__), "--run-id", run,
             "--history", str(history), "--parent", str(os.getpid())],
            env=bus.env(), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=self._err, start_new_session=True,
        )  # fmt: skip
        self.state: dict = {"served_by": "history process", "pid": self.proc.pid,
                            "history_puts": history, "stopped": None}  # fmt: skip
        self._ending = False
        self._stopped = threading.Event()
        self.ready = threading.Event()  # its subscriber matched the master's raw publisher
        self._listener = None
        self._on_ready: Callable[[], object] | None = None

    def listen(self, publisher, on_ready: Callable[[], object] | None = None) -> None:
        """Watch, without waiting, for the process's subscriber to match ``publisher`` (a raw
        one): ``ready`` is set when it does (a zenoh thread's callback), and ``on_ready`` is
        called then in a thread of its own (the batches pending so far go out even while the
        stepping is held)."""
        if self._listener is not None:
            return
        self._on_ready = on_ready

        def on_status(status) -> None:
            if status.matching:
                self._mark_ready()

        self._listener = publisher.declare_matching_listener(on_status)
        if publisher.matching_status.matching:
            self._mark_ready()

    def _mark_ready(self) -> None:
        if not self.ready.is_set():
            # from the spawn: how long the process took to serve
            self.state["ready_s"] = round(time.monotonic() - self.spawned, 3)
            self.ready.set()
            if self._on_ready is not None:
                threading.Thread(target=self._on_ready, name="cosim-history-ready",
                                 daemon=True).start()  # fmt: skip

    def wait_ready(self, publisher=None, timeout: float | None = None) -> bool:
        """Whether the process's subscriber matches (``listen``'s ``publisher``) within
        ``timeout`` s (default: what is left of ``READY_TIMEOUT`` from the spawn); False at
        once when the process ends."""
        if publisher is not None:
            self.listen(publisher)
        if timeout is None:
            timeout = READY_TIMEOUT - (time.monotonic() - self.spawned)
        deadline = time.monotonic() + timeout
        while not self.ready.wait(0.05):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                return False
        return True

    def overdue(self) -> bool:
        """Not ready, and either ended or past ``READY_TIMEOUT`` from the spawn."""
        return not self.ready.is_set() and (
            self.proc.poll() is not None or time.monotonic() - self.spawned > READY_TIMEOUT)

    def unlisten(self) -> None:
        """The matching listener undeclared (ready, given up, or the run's end)."""
        if self._listener is not None:
            try:
                self._listener.undeclare()
            except Exception:  # noqa: BLE001 - a session closed: nothing left to undeclare
                pass
            self._listener = None

    def reason(self) -> str:
        """Why the process ended, in one phrase (its last line on stderr, or its exit)."""
        rc = self.proc.poll()
        if rc is None:
            return "running"
        try:
            self._err.seek(0, os.SEEK_END)
            size = self._err.tell()
            self._err.seek(max(0, size - 4096))
            lines = [ln.strip() for ln in self._err.read().decode("utf-8", "replace")
                     .splitlines() if ln.strip()]  # fmt: skip
        except (OSError, ValueError):  # (closed: the process was reaped)
            lines = []
        if rc < 0:
            import signal

            try:
                name = signal.Signals(-rc).name
            except ValueError:
                name = f"signal {-rc}"
            return f"killed by {name}"
        last = lines[-1] if lines else ""
        return f"exit code {rc}" + (f": {last}" if last else "")

    def watch(self, on_stop: Callable[[str], None]) -> threading.Thread:
        """Call ``on_stop(reason)`` once when the process ends before ``end``."""

        def wait() -> None:
            self.proc.wait()
            if not self._ending:
                on_stop(self.reason())
            self._err.close()

        th = threading.Thread(target=wait, name="cosim-history-watch", daemon=True)
        th.start()
        return th

    def lost_router(self) -> bool:
        """The process ended because its session lost the router (``EXIT_LOST``): the
        master's session may have lost it too, and says so itself."""
        return self.proc.poll() == EXIT_LOST

    def stopped(self, reason: str, at: float) -> None:
        """Note that the history stopped (at simulated time ``at`` s) for ``reason``."""
        self._stopped.set()
        if self.state["stopped"] is None:
            self.state.update(stopped=reason, stopped_at_s=at)

    def end(self, session, reach: bool = True) -> dict:
        """The run's end: put the end key (after the last batch, on the same transport); the
        process ends by itself (``LINGER``), reaped by ``watch``'s thread. Ended at once when
        the master cannot ``reach`` it (its bus lost). Returns ``state``."""
        from cosim.bus import end_key

        self._ending = True
        self.unlisten()
        if reach and self.proc.poll() is None and not self._stopped.is_set():
            try:
                import zenoh

                session.put(end_key(self.run), b"",
                            congestion_control=zenoh.CongestionControl.BLOCK)  # fmt: skip
                self.state["ended"] = "told to end after the last batch"
                return self.state
            except Exception:  # noqa: BLE001 - a session closed: ended here
                pass
        if self.proc.poll() is None and self.state["stopped"] is None:
            self.state["ended"] = "ended by the master (its bus lost)"
        self.kill()
        return self.state

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


# --------------------------------------------------------------------------- the process
class HistoryServer:
    """In the history process: republishes every put on ``cosim/<run>/@raw/<component>/
    <signal>``, and each signal's batch of a put on ``cosim/<run>/@raw/batch``, unchanged on
    ``cosim/<run>/<component>/<signal>`` through advanced publishers
    keeping ``history`` puts each (``cosim.bus.SignalPublisher``); ``ended`` is set by the
    master's end key."""

    def __init__(self, session, run: str, history: int):
        from cosim.bus import raw_keyexpr

        self.session, self.run, self.history = session, run, history
        self.prefix = raw_keyexpr(run)[: -len("**")]  # cosim/<run>/@raw/
        self.ended = threading.Event()
        self.components: dict = {}  # component -> its SignalPublisher
        self.puts: dict[str, Callable] = {}  # component/signal -> its public publisher's put
        self.republished = 0
        self.sub = session.declare_subscriber(raw_keyexpr(run), self.on_raw)

    def on_raw(self, sample) -> None:
        key = str(sample.key_expr)
        rest = key[len(self.prefix) :] if key.startswith(self.prefix) else ""
        if rest == "batch":  # several signals' batches (cosim.bus.unpack_raw)
            from cosim.bus import unpack_raw

            try:
                parts = unpack_raw(sample.payload.to_bytes())
            except ValueError as exc:  # not the master's (only its identity may put here)
                print(f"{PROG}: warning: {key}: {exc}: ignored", file=sys.stderr, flush=True)
                return
            for signal, batch in parts:
                self._put(signal, batch)
            return
        if "/" not in rest:  # the end key (cosim/<run>/@raw): the run's end
            self.ended.set()
            return
        self._put(rest, sample.payload)

    def _put(self, name: str, payload) -> None:
        """``payload`` republished on ``cosim/<run>/<name>`` (``name``: component/signal)."""
        put = self.puts.get(name)
        if put is None:
            component, _, signal = name.partition("/")
            if not component or not signal:
                print(f"{PROG}: warning: {name!r} is not <component>/<signal>: ignored",
                      file=sys.stderr, flush=True)  # fmt: skip
                return
            from cosim.bus import SignalPublisher

            pub = self.components.get(component)
            if pub is None:
                pub = self.components[component] = SignalPublisher(
                    self.session, f"cosim/{self.run}/{component}", history=self.history
                )
            put = self.puts[name] = pub.publisher(signal).put
        put(payload)
        self.republished += 1

    def close(self) -> None:
        try:
            self.sub.undeclare()
        except Exception:  # noqa: BLE001 - the session may be closing
            pass
        for pub in self.components.values():
            pub.close()


def serve(run: str, history: int, parent: int) -> int:
    """The history process: until the master's end key, the loss of the router or of the
    master (``parent`` no longer this process's parent). Returns the exit code."""
    import zenoh

    from cosim.bus import (
        MASTER_TOKEN,
        BusConfig,
        BusError,
        check_key_chunk,
        close_session,
        control_key,
        open_session,
        undeclare_all,
    )

    try:
        os.nice(NICE)
    except OSError:
        pass
    check_key_chunk(run, "--run-id")
    try:
        session = open_session(BusConfig.from_env())
    except (BusError, ValueError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return 5
    lost = threading.Event()

    def on_transport(event) -> None:
        if event.transport.whatami == zenoh.WhatAmI.ROUTER and event.kind != zenoh.SampleKind.PUT:
            lost.set()

    server = HistoryServer(session, run, history)

    def on_master(sample) -> None:  # the master's token of the run gone: the run is over
        if sample.kind == zenoh.SampleKind.DELETE:
            server.ended.set()

    listeners = [
        session.info.declare_transport_events_listener(on_transport, history=True),
        session.liveliness().declare_subscriber(control_key(run, "alive", MASTER_TOKEN),
                                                on_master),
    ]  # fmt: skip
    code = 0
    try:
        while not server.ended.wait(0.2):
            if lost.is_set():
                print(f"{PROG}: error: its session lost the router (zenoh closed the "
                      f"transport) after {server.republished} puts: the history of run "
                      f"{run} stops here", file=sys.stderr, flush=True)  # fmt: skip
                code = EXIT_LOST
                break
            if os.getppid() != parent:
                print(f"{PROG}: error: the master (pid {parent}) is gone", file=sys.stderr,
                      flush=True)  # fmt: skip
                code = EXIT_ORPHAN
                break
        if code == 0:  # its last samples under way, ahead of the undeclarations
            lost.wait(LINGER)
    except KeyboardInterrupt:
        code = 130
    finally:
        t0 = time.monotonic()
        server.close()
        undeclare_all(listeners)
        # zenoh writes what its transmit queues hold before the session closes
        closed = close_session(session, 0.1 if code == EXIT_LOST else CLOSE_TIMEOUT)
    if code == 0:
        how = f"closed in {time.monotonic() - t0:.2f} s" if closed else \
            f"its close cut after {CLOSE_TIMEOUT:g} s"  # fmt: skip
        print(f"{PROG}: ended with the run: {server.republished} puts republished on "
              f"{len(server.puts)} signals, {how}", file=sys.stderr, flush=True)  # fmt: skip
    return code


def _main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m cosim.run.history", description=__doc__
                                .split("\n\n")[0])  # fmt: skip
    p.add_argument("--run-id", required=True)
    p.add_argument("--history", type=int, required=True, help="puts kept per signal (> 0)")
    p.add_argument("--parent", type=int, required=True, help="the master's process id")
    args = p.parse_args(argv)
    if args.history <= 0:
        p.error(f"--history must be an integer > 0 (puts per signal), got {args.history}")
    try:
        return serve(args.run_id, args.history, args.parent)
    except ValueError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return 2


if __name__ == "__main__":
    raise SystemExit(_main())
