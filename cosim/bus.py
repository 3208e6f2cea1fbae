"""The zenoh signal bus: session configuration, key expressions and the payload encoding.

Keys
----
- signals of a co-simulation run: ``cosim/<run>/<component>/<signal>``
- the lockstep control namespace of a run: ``cosim/<run>/@ctl/...`` (see ``cosim.run.lockstep``)
- the flight stack: ``flightstack/<vehicle>/<signal>``

Signal payload
--------------
16 bytes, ``struct.pack("<dd", t, value)``: the simulation time in seconds, then the value,
both IEEE-754 float64, little-endian. ``decode_sample`` reads it back.

Session defaults
----------------
Peer mode, multicast scouting off, explicit loopback endpoints: the first process on a machine
listens on ``tcp/127.0.0.1:7447``; later ones find that port taken, listen on a free loopback
port instead and connect to 7447 (gossip scouting then meshes the peers). The environment
overrides everything: ``COSIM_ZENOH_MODE`` (peer | client | router), ``COSIM_ZENOH_CONNECT`` and
``COSIM_ZENOH_LISTEN`` (comma-separated zenoh endpoints, e.g. ``tcp/router:7447``); the record
of these settings is ``cosim.spec.bus.BusConfig`` (plain data, re-exported here).

History for late joiners
------------------------
A run's signals go out through zenoh's *advanced* publishers (``zenoh.ext``) with a cache of
the run's samples; ``signal_subscriber`` declares an advanced subscriber that asks every
publisher it finds, also one that appears after it, for that cache. So a subscriber that starts
in the middle of a run gets the run's history so far, then the live samples, and one that
starts before the run misses none of its first samples. A plain zenoh subscriber (any language)
still gets the live samples.

zenoh's threads
---------------
Unless ``ZENOH_RUNTIME`` is set, every session of a process runs zenoh's network tasks on one
worker thread (``RUNTIME``: the receive, transmit, accept and network pools hand their tasks
over to it) instead of a pool per task kind: on a machine with few cores, a message then
crosses fewer threads on its way in and out. Measured here (2 cores): a pub/sub round trip
between two processes 200 us instead of 400 us, the seven-node lockstep of the quad about
a fifth faster (benchmarks/cosim_speed.py). ``ZENOH_RUNTIME="()"`` restores zenoh's own pools.
Callbacks stay in zenoh's Python callback threads (a ``put`` from a callback never waits for
the one network thread it runs on). A router keeps zenoh's pools: it forwards messages
between its clients inside the network tasks, and with one worker thread (or two) that
handover stalled it here (tests/test_compose.py runs the compose services as processes).
"""

from __future__ import annotations

import json
import os
import re
import struct
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field

import zenoh
import zenoh.ext

from cosim.spec.bus import MODES, BusConfig

__all__ = ["MODES", "BusConfig", "BusError", "SignalPublisher", "open_session"]

#: the default loopback endpoint of the first process on a machine
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: the endpoint a process falls back to listening on when DEFAULT_ENDPOINT is taken
FALLBACK_LISTEN = "tcp/127.0.0.1:0"
#: how long a client retries to reach its router, s
CLIENT_CONNECT_TIMEOUT = 30.0
#: zenoh's runtime (``ZENOH_RUNTIME``) unless the environment sets one: see the module docstring
RUNTIME = (
    "(app: (worker_threads: 1), rx: (handover: app), tx: (handover: app), "
    "acc: (handover: app), net: (handover: app))"
)

SAMPLE = struct.Struct("<dd")
#: the lockstep control sub-namespace of a run (``@`` keeps it apart from component names)
CONTROL = "@ctl"

_KEY_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")


def check_key_chunk(name: str, what: str) -> str:
    """A run id, component or signal name usable as one key-expression chunk."""
    if not isinstance(name, str) or not _KEY_CHUNK.match(name):
        raise ValueError(
            f"{what} must be a non-empty string of letters, digits, '_', '-', '.', got {name!r}"
        )
    return name


def signal_key(run: str, component: str, signal: str) -> str:
    """``cosim/<run>/<component>/<signal>``."""
    return f"cosim/{run}/{component}/{signal}"


def run_keyexpr(run: str) -> str:
    """Every signal of one run: ``cosim/<run>/**``."""
    return f"cosim/{run}/**"


def control_key(run: str, *parts: str) -> str:
    """A key in the lockstep control namespace of a run: ``cosim/<run>/@ctl/<parts...>``."""
    return "/".join(("cosim", run, CONTROL, *parts))


#: the liveliness token of the master of a run: ``cosim/<run>/@ctl/alive/@master``
MASTER_TOKEN = "@master"


def claim_run(session: zenoh.Session, run: str, timeout: float = 0.3):
    """Declare the master's liveliness token of ``run``; ``ValueError`` if another master holds
    it already (two runs with one id would mix their signals). Returns the token."""
    key = control_key(check_key_chunk(run, "run id"), "alive", MASTER_TOKEN)
    for reply in session.liveliness().get(key, timeout=timeout):
        if reply.ok is not None:
            raise ValueError(f"run id {run!r} is already in use by another master on this bus")
    return session.liveliness().declare_token(key)


def encode_sample(t: float, value: float) -> bytes:
    """The 16-byte signal payload: float64 time, float64 value, little-endian."""
    return SAMPLE.pack(t, value)


def decode_sample(payload) -> tuple[float, float]:
    """``(t, value)`` from a signal payload (bytes, bytearray, memoryview or ``zenoh.ZBytes``)."""
    if isinstance(payload, zenoh.ZBytes):
        payload = payload.to_bytes()
    data = bytes(payload)
    if len(data) != SAMPLE.size:
        raise ValueError(f"payload must be {SAMPLE.size} bytes (<dd: time, value), got {len(data)}")
    return SAMPLE.unpack(data)


def zenoh_config(cfg: BusConfig, listen: Iterable[str] | None = None, connect=None) -> zenoh.Config:
    """The zenoh configuration of ``cfg`` (``listen``/``connect`` replace its endpoints)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(cfg.mode))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    listen = cfg.listen if listen is None else tuple(listen)
    connect = cfg.connect if connect is None else tuple(connect)
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if cfg.low_latency:
        conf.insert_json5("transport/unicast/lowlatency", "true")
        conf.insert_json5("transport/unicast/qos/enabled", "false")
    return conf


class BusError(RuntimeError):
    """The zenoh session could not be opened; the message names the endpoint and its origin."""


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago on ``host``."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _reason(exc: Exception) -> str:
    """zenoh's error text without its source locations: ``Address already in use``."""
    text = re.sub(r" at \S+\.rs:\d+\.?", "", str(exc))
    m = re.search(r":\s*([^\[\]:]+?) \(os error \d+\)", text)
    return m.group(1) if m else text.strip().rstrip(".")


def _zenoh_open(conf: zenoh.Config, mode: str) -> zenoh.Session:
    """``zenoh.open`` with the runtime of ``RUNTIME`` unless ``ZENOH_RUNTIME`` is set (read by
    zenoh when a process opens its first session); not for a router (see the module
    docstring)."""
    if mode == "router" or "ZENOH_RUNTIME" in os.environ:
        return zenoh.open(conf)
    # zenoh reads it once, while it opens the process's first session; not left in the
    # environment, where a child process (a router) would inherit it
    os.environ["ZENOH_RUNTIME"] = RUNTIME
    try:
        return zenoh.open(conf)
    finally:
        os.environ.pop("ZENOH_RUNTIME", None)


def _open(cfg: BusConfig, listen, connect) -> zenoh.Session:
    try:
        return _zenoh_open(zenoh_config(cfg, listen=listen, connect=connect), cfg.mode)
    except zenoh.ZError as exc:
        where = ", ".join(listen or connect or ())
        field = "listen" if listen else "connect"
        raise BusError(
            f"cannot open a zenoh session ({cfg.mode}) on {field} endpoint {where} "
            f"(from {cfg.origin(field)}): {_reason(exc)}"
        ) from None


def open_session_with_endpoints(
    config: BusConfig | None = None,
) -> tuple[zenoh.Session, tuple[str, ...]]:
    """Like ``open_session``; also returns the endpoints the session listens on.

    The listen endpoints have concrete ports (when chosen here), so children can connect.
    ``BusError`` (one line naming the endpoint and where it was set) when zenoh refuses.
    """
    cfg = BusConfig.from_env() if config is None else config
    if cfg.mode == "client":
        # a client needs its router up; retry for a while (containers start in any order)
        connect = cfg.connect or (DEFAULT_ENDPOINT,)
        deadline = time.monotonic() + CLIENT_CONNECT_TIMEOUT
        while True:
            try:
                return _zenoh_open(zenoh_config(cfg, listen=(), connect=connect), cfg.mode), ()
            except zenoh.ZError as exc:
                if time.monotonic() > deadline:
                    raise BusError(
                        f"no zenoh router reachable at {', '.join(connect)} (from "
                        f"{cfg.origin('connect')}) within {CLIENT_CONNECT_TIMEOUT:g} s: "
                        f"{_reason(exc)}"
                    ) from None
                time.sleep(0.5)
    if cfg.connect or cfg.listen:
        listen = cfg.listen or (FALLBACK_LISTEN,)
        return _open(cfg, listen, cfg.connect), listen
    try:
        conf = zenoh_config(cfg, listen=(DEFAULT_ENDPOINT,))
        return _zenoh_open(conf, cfg.mode), (DEFAULT_ENDPOINT,)
    except zenoh.ZError:
        listen = (f"tcp/127.0.0.1:{free_port()}",)
        return _open(cfg, listen, (DEFAULT_ENDPOINT,)), listen


def open_session(config: BusConfig | None = None) -> zenoh.Session:
    """Open a zenoh session for ``config`` (default: ``BusConfig.from_env()``).

    With neither ``connect`` nor ``listen`` given (the default), listen on the loopback default
    endpoint, or, when another process holds it, listen on a free loopback port and connect to it.
    A peer given only ``connect`` endpoints listens on a random loopback port (never on all
    interfaces); a client only connects.
    """
    return open_session_with_endpoints(config)[0]


@dataclass
class SignalPublisher:
    """Publishes values of one component on ``<prefix>/<name>`` with the 16-byte payload.

    Publishers are declared once per signal name and reused; ``publish`` puts every value of
    ``values`` (use a decimation in the caller to keep the bus traffic in budget). With
    ``history`` > 0 they are advanced publishers keeping the last ``history`` samples of each
    signal for late subscribers (see the module docstring).
    """

    session: zenoh.Session
    prefix: str
    history: int = 0
    _publishers: dict[str, object] = field(default_factory=dict, init=False, repr=False)

    def publisher(self, name: str):
        pub = self._publishers.get(name)
        if pub is None:
            key = f"{self.prefix}/{name}"
            drop = zenoh.CongestionControl.DROP
            if self.history > 0:
                pub = zenoh.ext.declare_advanced_publisher(
                    self.session,
                    key,
                    congestion_control=drop,
                    cache=zenoh.ext.CacheConfig(max_samples=self.history),
                    # sequence numbers (no heartbeat): subscribers drop duplicates
                    sample_miss_detection=zenoh.ext.MissDetectionConfig(),
                    publisher_detection=True,
                )
            else:
                pub = self.session.declare_publisher(key, congestion_control=drop)
            self._publishers[name] = pub
        return pub

    def publish(self, t: float, values: Mapping[str, float]) -> None:
        pack = SAMPLE.pack
        for name, value in values.items():
            self.publisher(name).put(pack(t, value))

    def close(self) -> None:
        for pub in self._publishers.values():
            try:
                pub.undeclare()
            except Exception:  # noqa: BLE001 - session may already be closed
                pass
        self._publishers.clear()


def undeclare_all(entities: list) -> None:
    """Undeclare zenoh entities (publishers, subscribers, queryables, tokens), newest first,
    ignoring those already gone; empties the list."""
    for ent in reversed(entities):
        try:
            ent.undeclare()
        except Exception:  # noqa: BLE001 - the session may be closing
            pass
    entities.clear()


def signal_subscriber(session: zenoh.Session, keyexpr: str, callback: Callable):
    """A subscriber that also receives the history of every (advanced) publisher it meets,
    including publishers that start after it (late joiners and early birds alike)."""
    return zenoh.ext.declare_advanced_subscriber(
        session,
        keyexpr,
        callback,
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
    )


def echo(session: zenoh.Session, key: str, name: str = ""):
    """Echo every sample on ``<key>/ping`` back on ``<key>/pong`` (or ``<key>/pong/<name>``)
    for round-trip timing."""
    pong = f"{key}/pong/{name}" if name else f"{key}/pong"
    pub = session.declare_publisher(
        pong, congestion_control=zenoh.CongestionControl.BLOCK, express=True
    )
    sub = session.declare_subscriber(f"{key}/ping", lambda s: pub.put(s.payload))
    return pub, sub


def echo_main(key: str, connect: str, seconds: float = 600.0, name: str = "") -> None:
    """A process that echoes ``key`` (see ``echo``) until ``<key>/quit`` or ``seconds``."""
    import threading

    low = BusConfig.from_env().low_latency
    session = open_session(BusConfig(connect=(connect,), low_latency=low))
    quit_ = threading.Event()
    ents = [
        *echo(session, key, name),
        session.declare_subscriber(f"{key}/quit", lambda s: quit_.set()),
    ]
    quit_.wait(seconds)
    for e in ents:
        e.undeclare()
    session.close()


def round_trip(
    session: zenoh.Session, key: str, n: int = 1000, timeout: float = 5.0, answers: int = 1
) -> list[float]:
    """Round trips (s) of a 16-byte payload: put ``<key>/ping``, wait for ``answers`` replies
    on ``<key>/pong`` or ``<key>/pong/*`` (one echo process each)."""
    import threading

    lock = threading.Lock()
    wake = threading.Semaphore(0)
    count = [0]

    def on_pong(_sample):
        with lock:
            count[0] += 1
            last = count[0] == answers
        if last:
            wake.release()

    subs = [
        session.declare_subscriber(f"{key}/pong", on_pong),
        session.declare_subscriber(f"{key}/pong/*", on_pong),
    ]
    pub = session.declare_publisher(
        f"{key}/ping", congestion_control=zenoh.CongestionControl.BLOCK, express=True
    )
    payload = SAMPLE.pack(0.0, 0.0)
    times = []

    def once(wait: float) -> bool:
        with lock:
            count[0] = 0
        pub.put(payload)
        return wake.acquire(timeout=wait)

    try:
        # warm-up until every echo answers (their subscriptions may still be propagating)
        deadline = time.monotonic() + timeout
        while not once(0.3):
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {answers} echo(s) on {key}/pong within {timeout} s")
        time.sleep(0.3)
        while wake.acquire(blocking=False):
            pass
        for _ in range(n):
            t0 = time.perf_counter()
            if not once(timeout):
                raise TimeoutError(f"an echo on {key} stopped answering")
            times.append(time.perf_counter() - t0)
    finally:
        pub.undeclare()
        for sub in subs:
            sub.undeclare()
    return times


def serve_router(listen: Iterable[str], seconds: float | None = None) -> None:
    """Run a zenoh router (a Python session in ``router`` mode) until Ctrl-C / SIGTERM.

    zenohd is not on PyPI; this is the router of the compose file.
    """
    import signal
    import threading

    cfg = BusConfig(mode="router", listen=tuple(listen))
    session = _open(cfg, cfg.listen, ())
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    print(f"zenoh router {session.info.zid()} listening on {', '.join(cfg.listen)}", flush=True)
    try:
        stop.wait(seconds)
    except KeyboardInterrupt:
        pass
    finally:
        session.close()


def router_parser():
    """The command line of ``python -m cosim.bus``."""
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m cosim.bus", description="zenoh helpers of the co-simulation bus"
    )
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("router", help="run a zenoh router (Python session in router mode)")
    r.add_argument(
        "--listen",
        action="append",
        help=f"endpoint to listen on (repeatable; default {DEFAULT_ENDPOINT})",
    )
    r.add_argument("--seconds", type=float, help="stop after this many seconds")
    return p


def _main(argv: list[str] | None = None) -> int:
    args = router_parser().parse_args(argv)
    serve_router(args.listen or [DEFAULT_ENDPOINT], args.seconds)
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
