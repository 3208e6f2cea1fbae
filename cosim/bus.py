"""The zenoh signal bus: session configuration, key expressions and the payload encoding.

Keys
----
- signals of a co-simulation run: ``cosim/<run>/<component>/<signal>``
- the master's batches of them for its history process: ``cosim/<run>/@raw/batch`` (several
  signals' batches in one put: ``raw_header``, ``unpack_raw``),
  ``cosim/<run>/@raw/<component>/<signal>`` (one signal's) and ``cosim/<run>/@raw`` (the
  run's end; ``cosim.run.history``)
- the lockstep control namespace of a run: ``cosim/<run>/@ctl/...`` (see ``cosim.run.lockstep``)
- the flight stack: ``flightstack/<vehicle>/<signal>``

Signal payload
--------------
A batch of n >= 1 samples of one signal, time ascending: n x 16 bytes, each sample
``struct.pack("<dd", t, value)`` (the simulation time in seconds, then the value, both
IEEE-754 float64, little-endian); 16 bytes is a batch of one. ``decode_samples`` reads any
batch back (``struct.iter_unpack("<dd", payload)`` in a plain subscriber). The master puts a
signal's samples of ``BATCH`` publishing points at once (fewer at an event, at the run's end,
and in a run paced to real time: at least every ``BATCH_WALL`` s of wall time); the flight
stack puts one sample per tick.

Session defaults
----------------
Peer mode, multicast scouting off, and no network at all: the first process of a user on a
machine listens on the Unix socket ``bus.sock`` in the user's private bus folder
(``bus_dir``: ``COSIM_BUS_DIR``, else ``$XDG_RUNTIME_DIR/cosim-bus``, else
``/tmp/cosim-bus-<uid>``; created 0700, refused when it is a symlink, belongs to another user
or others may enter it), later ones find it taken, listen on a socket of their own there and
connect to it (gossip scouting then meshes the peers). No other local user can connect to a
socket in that folder, nor take the default endpoint first: the default bus is private to
the user. (It is not in ``TMPDIR``: every process of the user must find the same socket,
whatever its ``TMPDIR``; zenoh removes its sockets when a session closes.) The environment
overrides everything: ``COSIM_ZENOH_MODE`` (peer | client | router), ``COSIM_ZENOH_CONNECT`` and
``COSIM_ZENOH_LISTEN`` (comma-separated zenoh endpoints, e.g. ``tcp/router:7447``); the record
of these settings is ``cosim.spec.bus.BusConfig`` (plain data, re-exported here). A TCP
endpoint on loopback is open to every local user: give one only on a single-user machine,
or use the certificates below. ``describe`` records the endpoints a session listened on and
the ones it connected to (run.json).

zenoh's own configuration file
------------------------------
``[bus] config = "zenoh.json5"`` in a scenario (relative to the scenario file),
``COSIM_ZENOH_CONFIG`` or ``--zenoh-config FILE`` names a zenoh JSON5 configuration (TLS, access
control, anything zenoh reads), loaded with zenoh's own loader (``zenoh.Config.from_file``).
It is merged with the settings above: the file's mode counts unless ``COSIM_ZENOH_MODE`` (or a
flag) sets one; its listen/connect endpoints count unless the scenario (non-empty lists), the
environment or a flag give some; multicast scouting stays off unless the file sets it; what the
file leaves out keeps the defaults above; certificate and key paths
(``transport/link/tls``) relative to the file are taken from the file's folder. A file zenoh
rejects, or a certificate it names that is missing, is one ``BusError`` line naming the file and
zenoh's reason. ``describe`` is what a run records of it: the file and the endpoints, never key
material. ``cosim bus certs`` (``cosim.buscerts``) writes such files for a secure deployment.
A certificate the file names that expires within ``EXPIRY_WARNING_DAYS`` days is one warning
line on stderr when the file is first loaded (the days left and the date).

History for late joiners
------------------------
A run's signals go out through zenoh's *advanced* publishers (``zenoh.ext``) with a cache of
the run's samples; ``signal_subscriber`` declares an advanced subscriber that asks every
publisher it finds, also one that appears after it, for that cache. So a subscriber that starts
in the middle of a run gets the run's history so far, then the live samples, and one that
starts before the run misses none of its first samples. A plain zenoh subscriber (any language)
still gets the live samples. History replies go out droppable at a low priority
(``HISTORY_REPLIES``) and the lockstep's messages at the highest one (``cosim.run.lockstep``).
A run of ``cosim run`` (``cosim.run.session``) whose session connected to a router or to
peers does not answer history queries in the master's session (one that only listens, the
default, does: its watchers each have a transport of their own): the master puts its
batches without a cache on ``raw_batch_key``
(``cosim/<run>/@raw/batch``, several signals' batches a put, ``raw_header``; ``@raw`` is a
verbatim chunk no ``cosim/<run>/**`` matches) and its history process
(``cosim.run.history``: its own session and transport, niced) republishes each signal's
batch unchanged on ``signal_key`` with the cache. A subscriber asking for the
history over and over loads that process and can lose its replies, never stall a run; if the
process dies, the run goes on and the master publishes live without history.

zenoh's threads
---------------
Unless ``ZENOH_RUNTIME`` is set, every session of a process runs zenoh's network tasks on one
worker thread (``RUNTIME``: the receive, accept and network pools hand their tasks over to it)
instead of a pool per task kind: on a machine with few cores, a message then crosses fewer
threads on its way in. Measured here (2 cores): a pub/sub round trip between two processes
200 us instead of 400 us, the seven-node lockstep of the quad about a fifth faster
(benchmarks/cosim_speed.py). The transmit pool keeps its own thread: handed over too, a
message that may not be dropped (a query's final answer) waiting for room in a queue only
that thread drains stalled it until zenoh closed the session ("Unable to push non droppable
network message ... Closing transport": a watcher asking for the history of a run over and
over killed the run); without that handover the round trip measured the same (115-132 us
against 117-155 us, load average 6). ``ZENOH_RUNTIME="()"`` restores zenoh's own pools.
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
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import zenoh
import zenoh.ext

from cosim.spec.bus import ENV_CONFIG, MODES, BusConfig, add_config_argument

__all__ = ["ENV_CONFIG", "MODES", "BusConfig", "BusError", "SignalPublisher", "open_session"]

#: the user's private bus folder (see the module docstring), overriding the default
ENV_BUS_DIR = "COSIM_BUS_DIR"
#: certificates of a zenoh config that expire within this many days are warned about
EXPIRY_WARNING_DAYS = 30


def bus_dir() -> Path:
    """The user's private folder of the default bus (``COSIM_BUS_DIR``, else
    ``$XDG_RUNTIME_DIR/cosim-bus``, else ``/tmp/cosim-bus-<uid>``), created 0700; ``BusError``
    in one line when it is a symlink, not a folder, another user's, or open to others."""
    import stat

    uid = os.geteuid()
    if os.environ.get(ENV_BUS_DIR, "").strip():
        path = Path(os.environ[ENV_BUS_DIR].strip())
    elif os.environ.get("XDG_RUNTIME_DIR", "").strip():
        path = Path(os.environ["XDG_RUNTIME_DIR"].strip()) / "cosim-bus"
    else:
        path = Path("/tmp") / f"cosim-bus-{uid}"
    try:
        path.mkdir(mode=0o700)
    except FileExistsError:
        pass
    except OSError as exc:
        raise BusError(f"cannot create the bus folder {path}: {exc.strerror} "
                       f"(set {ENV_BUS_DIR} to a folder of your own)") from None  # fmt: skip
    st = os.lstat(path)
    why = ""
    if stat.S_ISLNK(st.st_mode):
        why = "is a symlink"
    elif not stat.S_ISDIR(st.st_mode):
        why = "is not a folder"
    elif st.st_uid != uid:
        why = f"belongs to uid {st.st_uid}, not to this user (uid {uid})"
    elif st.st_mode & 0o077:
        why = f"is open to others (mode {stat.S_IMODE(st.st_mode):o}, must be 700)"
    if why:
        raise BusError(f"the bus folder {path} {why}: another user may be listening there; "
                       f"remove it or set {ENV_BUS_DIR} to a folder of your own")  # fmt: skip
    return path


def default_endpoint() -> str:
    """The endpoint of the first process of this user on this machine: a Unix socket in
    ``bus_dir``."""
    return f"unixsock-stream/{bus_dir() / 'bus.sock'}"


def fallback_listen() -> str:
    """An endpoint of its own for a process when the default one is taken, or when it only
    connects: a fresh Unix socket in ``bus_dir``."""
    import secrets

    folder = bus_dir()
    _remove_stale_sockets(folder)
    return f"unixsock-stream/{folder / f'peer-{os.getpid()}-{secrets.token_hex(4)}.sock'}"


def _remove_stale_sockets(folder: Path) -> None:
    """Remove the sockets of ``fallback_listen`` that no process holds any more (a killed
    one leaves its socket and lock file): zenoh holds a lock on ``<socket>.lock`` while it
    listens, so a lock this process can take belongs to nobody."""
    import fcntl

    for lock in folder.glob("peer-*.sock.lock"):
        try:
            fd = os.open(lock, os.O_RDWR | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue  # held: a live session listens there
        try:
            Path(str(lock)[: -len(".lock")]).unlink(missing_ok=True)
            lock.unlink(missing_ok=True)
        finally:
            os.close(fd)


#: history replies of the advanced publishers: droppable, below the lockstep and the signals
HISTORY_REPLIES = {"priority": "DATA_LOW", "congestion_control": "DROP"}
#: how long a client retries to reach its router, s
CLIENT_CONNECT_TIMEOUT = 30.0
#: zenoh's runtime (``ZENOH_RUNTIME``) unless the environment sets one: see the module docstring
RUNTIME = (
    "(app: (worker_threads: 1), rx: (handover: app), acc: (handover: app), net: (handover: app))"
)

#: one sample of a signal payload: time, value (float64, little-endian)
SAMPLE = struct.Struct("<dd")
#: publishing points per put of the master: each signal's samples of this many points go out
#: in one payload (``BATCH`` x 16 bytes). Chosen by benchmarks/publish_batch.py (the quad,
#: native backend, publishing every 20 steps; the stepping thread's CPU against not
#: publishing: 1.80 x at one put per sample, 1.10 x at 16, 1.06 x at 64, 1.04 x at 128); larger
#: batches gain little more, and a viewer of an unpaced run sees the samples in steps of this
#: many points (docs/cosim.md, "Publishing in batches").
BATCH = 64
#: s of wall time: a run paced to real time puts its batches at least this often (a live
#: viewer lags by at most about this much)
BATCH_WALL = 0.05
#: the lockstep control sub-namespace of a run (``@`` keeps it apart from component names)
CONTROL = "@ctl"
#: the master's private signal namespace of a run, read by its history process
#: (``cosim.run.history``): a verbatim chunk, never matched by ``cosim/<run>/**``
RAW = "@raw"
#: bytes: the largest put of several signals' batches on ``cosim/<run>/@raw/batch`` (the
#: signals grouped up to it; well within the router's message size limit, 64 KiB)
RAW_MESSAGE = 32768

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


def raw_key(run: str, component: str, signal: str) -> str:
    """``cosim/<run>/@raw/<component>/<signal>``: where the master puts a signal's batches
    for its history process to republish on ``signal_key`` (``cosim.run.history``)."""
    return f"cosim/{run}/{RAW}/{component}/{signal}"


def raw_keyexpr(run: str) -> str:
    """Every raw key of one run: ``cosim/<run>/@raw/**`` (the history process's subscriber)."""
    return f"cosim/{run}/{RAW}/**"


def raw_batch_key(run: str) -> str:
    """``cosim/<run>/@raw/batch``: the master's puts of several signals' batches at once
    (``pack_raw``); one chunk after ``@raw``, so never a ``raw_key``."""
    return f"cosim/{run}/{RAW}/batch"


def raw_header(keys: Sequence[str]) -> bytes:
    """The head of a ``raw_batch_key`` payload naming its signals (``<component>/<signal>``,
    in the order of their batches): its length as ``<I``, then the names as JSON."""
    head = json.dumps(list(keys), separators=(",", ":")).encode()
    return struct.pack("<I", len(head)) + head


def unpack_raw(payload: bytes) -> list[tuple[str, bytes]]:
    """A ``raw_batch_key`` payload (``raw_header`` then the signals' batches, one after the
    other and all of one size) -> ``[(<component>/<signal>, batch)]``; ``ValueError`` in one
    line for a payload that is not one."""
    if len(payload) < 4:
        raise ValueError(f"raw batch: {len(payload)} bytes, no header")
    (n,) = struct.unpack_from("<I", payload)
    try:
        keys = json.loads(payload[4 : 4 + n])
    except ValueError as exc:
        raise ValueError(f"raw batch: its header is not JSON ({exc})") from None
    body = memoryview(payload)[4 + n :]
    if not isinstance(keys, list) or not keys or len(body) % (16 * len(keys)):
        raise ValueError(f"raw batch: {len(body)} bytes for {len(keys)} signals' batches of "
                         "16-byte samples")  # fmt: skip
    size = len(body) // len(keys)
    return [(k, bytes(body[i * size : (i + 1) * size])) for i, k in enumerate(keys)]


def end_key(run: str) -> str:
    """``cosim/<run>/@raw``: the master's last put on its raw keys (the run's end), matched
    by ``raw_keyexpr`` (``**`` matches no chunk too) and by no ``raw_key``."""
    return f"cosim/{run}/{RAW}"


def run_keyexpr(run: str) -> str:
    """Every signal of one run: ``cosim/<run>/**``."""
    return f"cosim/{run}/**"


def control_key(run: str, *parts: str) -> str:
    """A key in the lockstep control namespace of a run: ``cosim/<run>/@ctl/<parts...>``."""
    return "/".join(("cosim", run, CONTROL, *parts))


def done_name(components: Iterable[str]) -> str:
    """The last chunk of a node's answer key ``@ctl/done/<names>``: the components it hosts in
    one stepping level, in its order, comma-separated."""
    return ",".join(components)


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


def host_chunk(name: str | None = None) -> str:
    """This machine's host name (or ``name``) as one key chunk: what a key chunk cannot hold
    written ``_`` (a node's liveliness token names its host: ``node_token``)."""
    import socket

    text = socket.gethostname() if name is None else name
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", text) or "_"


def node_token(run: str, component: str, host: str | None = None, pid: int | None = None) -> str:
    """The liveliness token of a node serving ``component``:
    ``cosim/<run>/@ctl/alive/<component>/<host>/<pid>`` (its host name and process id, so
    that whoever sees it come or go can say where the node ran)."""
    return control_key(run, "alive", component, host_chunk(host),
                       str(os.getpid() if pid is None else pid))  # fmt: skip


def parse_token(key: str) -> tuple[str, str, int] | None:
    """(component, host, pid) of a node's token key (``node_token``); None for another key
    (the master's ``@master``)."""
    parts = str(key).split("/")
    try:
        at = parts.index("alive")
    except ValueError:
        return None
    rest = parts[at + 1 :]
    if len(rest) == 3 and rest[0] != MASTER_TOKEN and rest[2].isdigit():
        return rest[0], rest[1], int(rest[2])
    if len(rest) == 1 and rest[0] != MASTER_TOKEN:  # a node of an older version: no host
        return rest[0], "?", 0
    return None


class BusWatch:
    """What a session knows of the bus it is on, from zenoh's own transport and link events:
    the routers it is connected to (zenoh id -> the router's endpoint) and whether it lost
    them all (``lost``); and an active probe of the router (``probe``: a liveliness query of
    one of the session's own tokens, answered by the router when it is there and working; a
    frozen or cut-off router leaves it unanswered). Without a router (a mesh of peers) the bus
    is the peers themselves: never "lost", and the probe passes."""

    def __init__(self, session: zenoh.Session, endpoints: Iterable[str] = ()):
        import threading

        self.session = session
        self.endpoints = tuple(endpoints)  # the configured ones (named when no link says)
        self._mu = threading.Lock()
        self.routers: dict[str, str] = {}  # zenoh id -> its endpoint (link destination)
        self.seen: dict[str, str] = {}  # every router met during the session
        self._dst: dict[str, str] = {}  # zenoh id -> link destination, of every link
        self.lost_at: float | None = None  # monotonic time the last router went
        self._entities = [
            session.info.declare_transport_events_listener(self._on_transport, history=True),
            session.info.declare_link_events_listener(self._on_link, history=True),
        ]

    def _on_transport(self, event) -> None:
        if event.transport.whatami != zenoh.WhatAmI.ROUTER:
            return
        zid = str(event.transport.zid)
        with self._mu:
            if event.kind == zenoh.SampleKind.PUT:
                self.routers[zid] = self.seen[zid] = self._dst.get(zid, self.seen.get(zid, ""))
                self.lost_at = None
            else:
                self.routers.pop(zid, None)
                if not self.routers:
                    self.lost_at = time.monotonic()

    def _on_link(self, event) -> None:
        zid, dst = str(event.link.zid), str(event.link.dst)
        with self._mu:
            if event.kind == zenoh.SampleKind.PUT:
                self._dst[zid] = dst
                if zid in self.routers:
                    self.routers[zid] = self.seen[zid] = dst

    def endpoint(self) -> str:
        """The router's endpoint (the last one met), else the configured endpoints."""
        with self._mu:
            known = [e for e in (*self.routers.values(), *self.seen.values()) if e]
        return known[0] if known else (", ".join(self.endpoints) or "(no endpoint)")

    def had_router(self) -> bool:
        with self._mu:
            return bool(self.seen)

    def lost(self) -> bool:
        """The session had a router and has none now (zenoh closed the session to it)."""
        with self._mu:
            return bool(self.seen) and not self.routers

    def probe(self, key: str, timeout: float) -> bool:
        """Whether the router answers a liveliness query of ``key`` (a token of this session)
        within ``timeout`` s; True without a router."""
        if not self.had_router():
            return True
        if self.lost():
            return False
        try:
            replies = list(self.session.liveliness().get(key, timeout=timeout))
        except zenoh.ZError:
            return False
        return all(r.ok is not None for r in replies)

    def probe_async(self, key: str, timeout: float) -> Probe:
        """``probe`` without waiting: ``Probe.done`` / ``Probe.ok``."""
        return Probe(self, key, timeout)

    def close(self) -> None:
        undeclare_all(self._entities)


class Probe:
    """One ``BusWatch.probe`` in a thread of its own."""

    def __init__(self, watch: BusWatch, key: str, timeout: float):
        import threading

        self.ok: bool | None = None
        self._th = threading.Thread(target=self._run, args=(watch, key, timeout),
                                    name="cosim-bus-probe", daemon=True)  # fmt: skip
        self._th.start()

    def _run(self, watch: BusWatch, key: str, timeout: float) -> None:
        self.ok = watch.probe(key, timeout)

    @property
    def done(self) -> bool:
        return self.ok is not None


def encode_sample(t: float, value: float) -> bytes:
    """The 16-byte signal payload of one sample (a batch of one): float64 time, float64
    value, little-endian."""
    return SAMPLE.pack(t, value)


def encode_samples(samples: Iterable[tuple[float, float]]) -> bytes:
    """The payload of a batch: ``(t, value)`` pairs, time ascending, 16 bytes each."""
    pack = SAMPLE.pack
    return b"".join(pack(t, v) for t, v in samples)


def decode_samples(payload) -> list[tuple[float, float]]:
    """The ``(t, value)`` samples of a signal payload (bytes, bytearray, memoryview or
    ``zenoh.ZBytes``): a batch of n x 16 bytes, time ascending (16 bytes: one sample);
    ``ValueError`` in one line for a length that is not a positive multiple of 16."""
    if isinstance(payload, zenoh.ZBytes):
        payload = payload.to_bytes()
    n = len(payload)
    if n == 0 or n % SAMPLE.size:
        raise ValueError(f"a signal payload must be a positive multiple of {SAMPLE.size} bytes "
                         f"(<dd samples: time, value), got {n}")  # fmt: skip
    return list(SAMPLE.iter_unpack(payload))


def decode_sample(payload) -> tuple[float, float]:
    """The one sample of a 16-byte payload (a batch of one; ``decode_samples`` reads any
    batch); ``ValueError`` for any other length."""
    samples = decode_samples(payload)
    if len(samples) != 1:
        raise ValueError(f"payload must be {SAMPLE.size} bytes (one <dd sample: time, value), "
                         f"got {len(samples) * SAMPLE.size}: use decode_samples")  # fmt: skip
    return samples[0]


#: zenoh's TLS settings (under ``transport/link/tls``) that name a file
TLS_FILES = (
    "root_ca_certificate",
    "listen_private_key",
    "listen_certificate",
    "connect_private_key",
    "connect_certificate",
)
TLS_PATH = "transport/link/tls"


def load_config_file(path: str | Path, origin: str = "") -> zenoh.Config:
    """The zenoh configuration of the JSON5 file ``path`` (zenoh's own loader), its relative
    certificate and key paths taken from the file's folder; ``BusError`` in one line naming the
    file (and ``origin``, where it was set) with zenoh's reason, or the certificate missing."""
    where = f"zenoh config {path}" + (f" (from {origin})" if origin else "")
    p = Path(path)
    if not p.is_file():
        raise BusError(f"{where}: no such file")
    try:
        conf = zenoh.Config.from_file(str(p))
        tls = json.loads(conf.get_json(TLS_PATH))
    except zenoh.ZError as exc:
        at, reason = _file_reason(str(exc))
        raise BusError(f"zenoh config {path}{at}" + (f" (from {origin})" if origin else "")
                       + f": {reason}") from None  # fmt: skip
    for key in TLS_FILES:
        value = tls.get(key)
        if not value:
            continue
        full = Path(value) if os.path.isabs(value) else p.parent / value
        try:
            present = full.is_file()
        except (OSError, ValueError):  # a name too long, a NUL: no such file either
            present = False
        if not present:
            at = _key_line(p, key)
            raise BusError(f"zenoh config {path}{at}" + (f" (from {origin})" if origin else "")
                           + f": {TLS_PATH.replace('/', '.')}.{key}: {full}: no such file")
        conf.insert_json5(f"{TLS_PATH}/{key}", json.dumps(str(full)))
        if key.endswith("certificate"):
            _warn_expiry(full, where)
    return conf


_WARNED: set[str] = set()


def certificate_days_left(path: str | Path) -> tuple[str, float, str] | None:
    """(common name, days left, expiry date) of the first certificate of the PEM file
    ``path``; None when it cannot be read as one."""
    import datetime

    try:
        from cryptography import x509
        from cryptography.x509.oid import NameOID

        cert = x509.load_pem_x509_certificate(Path(path).read_bytes())
    except (OSError, ValueError, ImportError):
        return None
    cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    until = cert.not_valid_after_utc
    left = (until - datetime.datetime.now(datetime.UTC)).total_seconds() / 86400
    return (cn[0].value if cn else "?"), left, until.strftime("%Y-%m-%d")


def _warn_expiry(path: Path, where: str) -> None:
    """One warning line on stderr (once per file and process) for a certificate that
    expires within ``EXPIRY_WARNING_DAYS`` days, or has expired."""
    import sys

    key = str(path)
    if key in _WARNED:
        return
    _WARNED.add(key)
    got = certificate_days_left(path)
    if got is None or got[1] > EXPIRY_WARNING_DAYS:
        return
    cn, left, date = got
    state = f"expired on {date}" if left <= 0 else f"expires in {left:.0f} days ({date})"
    print(f"cosim: warning: certificate {path} ({cn}) of {where} {state}: re-issue it "
          "(cosim bus certs --ca-key, docs/multihost.md)", file=sys.stderr, flush=True)  # fmt: skip


def _key_line(path: Path, key: str) -> str:
    """``:line`` of the first line of the file naming ``key`` ("" when none does)."""
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return ""
    return next((f":{n}" for n, ln in enumerate(lines, 1) if key in ln), "")


def _file_reason(text: str) -> tuple[str, str]:
    """zenoh's reason for rejecting a config file on one line, and where (``:line:column``)."""
    text = re.sub(r" at \S+\.rs:\d+\.?", "", text)
    m = re.search(r"-->\s*(\d+):(\d+)", text)  # a JSON5 syntax error: the parser's " = why"
    if m:
        why = re.findall(r"^\s*=\s*(.+)$", text, re.M)
        reason = why[-1].strip() if why else "invalid"
        return f":{m.group(1)}:{m.group(2)}", f"JSON5 syntax: {reason}"
    if text.strip().startswith("Empty config file"):
        return ":1", "empty config file (no JSON5 object)"
    m = re.search(r'msg: "(.*?)", location: Some\(Location \{ line: (\d+), column: (\d+)', text)
    if m:  # a setting zenoh does not know or accept
        return f":{m.group(2)}:{m.group(3)}", m.group(1)
    return "", " ".join(text.split())


def _file_endpoints(conf: zenoh.Config, name: str, mode: str) -> tuple[str, ...]:
    """The ``name`` endpoints the file sets (none when it leaves zenoh's default)."""
    value = json.loads(conf.get_json(f"{name}/endpoints"))
    if value == json.loads(zenoh.Config().get_json(f"{name}/endpoints")):
        return ()
    if isinstance(value, dict):  # zenoh's per-mode form: {router: [...], peer: [...], ...}
        value = value.get(mode, [])
    return tuple(value or ())


def resolve_config(cfg: BusConfig) -> BusConfig:
    """``cfg`` with the mode and endpoints of its zenoh config file where ``cfg`` does not set
    them itself (see the module docstring); ``cfg`` itself without a file."""
    if not cfg.config:
        return cfg
    conf = load_config_file(cfg.config, cfg.origin("config"))
    changes: dict = {}
    origins = dict(cfg.origins)
    if not _from_env_or_flag(cfg, "mode"):
        mode = json.loads(conf.get_json("mode")) or cfg.mode  # null: the file sets none
        if mode not in MODES:
            raise BusError(f"zenoh config {cfg.config}: mode must be one of {MODES}, got {mode!r}")
        changes["mode"], origins["mode"] = mode, cfg.config
    mode = changes.get("mode", cfg.mode)
    for name in ("connect", "listen"):
        if getattr(cfg, name) or _from_env_or_flag(cfg, name):
            continue
        endpoints = _file_endpoints(conf, name, mode)
        if endpoints:
            changes[name], origins[name] = endpoints, cfg.config
    return replace(cfg, origins=origins, **changes) if changes else cfg


def _from_env_or_flag(cfg: BusConfig, name: str) -> bool:
    """Whether field ``name`` was set by the environment or a flag (not by a scenario, whose
    origins are ``file:line``)."""
    origin = cfg.origins.get(name)
    return origin is not None and not re.search(r":\d+$", origin)


def describe(cfg: BusConfig, endpoints: Iterable[str] = (), connected: Iterable[str] = ()) -> dict:
    """What a run records of its bus (run.json, summary.md): the mode, the zenoh config file
    (its path only, never the keys it names), the endpoints listened on and connected to
    (``connected``: those the session connected to, ``Opened.connect``; else ``cfg``'s)."""
    return {
        "mode": cfg.mode,
        "config": str(Path(cfg.config).resolve()) if cfg.config else None,
        "listen": list(endpoints) or list(cfg.listen),
        "connect": list(connected) or list(cfg.connect),
    }


def zenoh_config(cfg: BusConfig, listen: Iterable[str] | None = None, connect=None) -> zenoh.Config:
    """The zenoh configuration of ``cfg`` (``listen``/``connect`` replace its endpoints): its
    config file (``load_config_file``) with ``cfg``'s settings inserted, or zenoh's defaults
    with them."""
    conf = load_config_file(cfg.config, cfg.origin("config")) if cfg.config else zenoh.Config()
    conf.insert_json5("mode", json.dumps(cfg.mode))
    if json.loads(conf.get_json("scouting/multicast/enabled")) is None:  # the file sets none
        conf.insert_json5("scouting/multicast/enabled", json.dumps(cfg.multicast_scouting))
    listen = cfg.listen if listen is None else tuple(listen)
    connect = cfg.connect if connect is None else tuple(connect)
    if listen or cfg.config:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect or cfg.config:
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


_LOG_STARTED = []


def _zenoh_open(conf: zenoh.Config, mode: str) -> zenoh.Session:
    """``zenoh.open`` with the runtime of ``RUNTIME`` unless ``ZENOH_RUNTIME`` is set (read by
    zenoh when a process opens its first session); not for a router (see the module
    docstring). With ``RUST_LOG`` set (e.g. ``warn``), zenoh's own log goes to stderr."""
    if os.environ.get("RUST_LOG") and not _LOG_STARTED:
        zenoh.init_log_from_env_or("error")
        _LOG_STARTED.append(True)
    if mode == "router" or "ZENOH_RUNTIME" in os.environ:
        return zenoh.open(conf)
    # zenoh reads it once, while it opens the process's first session; not left in the
    # environment, where a child process (a router) would inherit it
    os.environ["ZENOH_RUNTIME"] = RUNTIME
    try:
        return zenoh.open(conf)
    finally:
        os.environ.pop("ZENOH_RUNTIME", None)


def _where(cfg: BusConfig) -> str:
    """`` with zenoh config FILE`` when the session has one (for the error lines)."""
    return f" with zenoh config {cfg.config}" if cfg.config else ""


def _open(cfg: BusConfig, listen, connect) -> zenoh.Session:
    try:
        return _zenoh_open(zenoh_config(cfg, listen=listen, connect=connect), cfg.mode)
    except zenoh.ZError as exc:
        where = ", ".join(listen or connect or ())
        field = "listen" if listen else "connect"
        raise BusError(
            f"cannot open a zenoh session ({cfg.mode}){_where(cfg)} on {field} endpoint "
            f"{where} (from {cfg.origin(field)}): {_reason(exc)}"
        ) from None


#: s a probe of a refusing endpoint waits for each answer
PROBE_TIMEOUT = 1.5


def diagnose(cfg: BusConfig, endpoint: str) -> str | None:
    """Why ``endpoint`` refused a zenoh session that failed to open, as one phrase, or None
    when nothing answers there (yet: a router still starting) or nothing tells why. zenoh
    says only that it could not connect; this asks the endpoint itself: a TLS listener met
    with plain TCP, a server certificate the configured CA does not sign, a client
    certificate the router rejects."""
    import socket
    import ssl

    proto, _, addr = endpoint.partition("/")
    addr = addr.split("#")[0].split("?")[0]
    host, _, port = addr.rpartition(":")
    host = host.strip("[]")
    if proto not in ("tcp", "tls") or not port.isdigit():
        return None
    try:
        sock = socket.create_connection((host, int(port)), timeout=PROBE_TIMEOUT)
    except OSError:
        return None
    tls: dict = {}
    if cfg.config:
        try:
            tls = json.loads(load_config_file(cfg.config).get_json(TLS_PATH))
        except BusError:
            tls = {}
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    if proto == "tcp":  # does a TLS server listen there?
        ctx.check_hostname, ctx.verify_mode = False, ssl.CERT_NONE
    else:
        ctx.check_hostname = tls.get("verify_name_on_connect") is not False
        try:
            if tls.get("root_ca_certificate"):
                ctx.load_verify_locations(tls["root_ca_certificate"])
            else:
                ctx.load_default_certs()
            if tls.get("connect_certificate") and tls.get("connect_private_key"):
                ctx.load_cert_chain(tls["connect_certificate"], tls["connect_private_key"])
        except (OSError, ssl.SSLError) as exc:
            return f"the TLS files of the config cannot be used: {exc}"
    with sock:
        try:
            with ctx.wrap_socket(sock, server_hostname=host) as conn:
                if proto == "tcp":
                    return ("the endpoint speaks TLS: a plain tcp/ session cannot join it (use "
                            "tls/ with a certificate of its CA: cosim bus certs)")  # fmt: skip
                conn.settimeout(PROBE_TIMEOUT)
                conn.recv(1)  # a rejected client certificate shows after the handshake
        except ssl.SSLCertVerificationError as exc:
            return (f"its TLS certificate is not accepted ({exc.verify_message}; "
                    f"root_ca_certificate {tls.get('root_ca_certificate')})")  # fmt: skip
        except ssl.SSLError as exc:
            if proto == "tcp":
                return None  # no TLS there: a plain zenoh router (a retry may do)
            alert = exc.reason or str(exc)
            if not tls.get("connect_certificate") and "CERTIFICATE_REQUIRED" in alert.upper():
                return ("it requires a client certificate (mutual TLS) and the config names "
                        "none (transport.link.tls.connect_certificate)")  # fmt: skip
            alert = alert.lower().replace("_", " ")
            if re.search(r"unknown ca|bad certificate|decrypt error|certificate unknown", alert):
                return f"it rejects this client's certificate, not one of its CA ({alert})"
            return f"the TLS handshake failed: {alert}"
        except OSError:  # TLS is fine (a timeout waiting for more), or the peer hung up
            pass
        return None  # nothing tells why: a retry may do


def _open_client(cfg: BusConfig) -> tuple[zenoh.Session, tuple[str, ...]]:
    """A client session and the endpoints it tried; retries for ``CLIENT_CONNECT_TIMEOUT`` s
    while the router may still be starting (containers start in any order), fails at once
    on any other reason."""
    connect = cfg.connect or (default_endpoint(),)
    conf = zenoh_config(cfg, listen=(), connect=connect)
    deadline = time.monotonic() + CLIENT_CONNECT_TIMEOUT
    while True:
        try:
            return _zenoh_open(conf, cfg.mode), connect
        except zenoh.ZError as exc:
            reason = _reason(exc)
            refused = [r for r in (diagnose(cfg, e) for e in connect) if r]
            if refused:  # it answers, and says no: no retry cures that
                raise BusError(
                    f"the zenoh router at {', '.join(connect)} (from {cfg.origin('connect')}) "
                    f"refused this session{_where(cfg)}: {refused[0]} (zenoh: {reason})"
                ) from None
            if time.monotonic() > deadline:
                raise BusError(
                    f"no zenoh router reachable at {', '.join(connect)} (from "
                    f"{cfg.origin('connect')}){_where(cfg)} within "
                    f"{CLIENT_CONNECT_TIMEOUT:g} s: {reason}"
                ) from None
            time.sleep(0.5)
            conf = zenoh_config(cfg, listen=(), connect=connect)


@dataclass(frozen=True)
class Opened:
    """A session and the endpoints it listens on and connected to (run.json records them)."""

    session: zenoh.Session
    listen: tuple[str, ...]
    connect: tuple[str, ...]


def open_bus(config: BusConfig | None = None) -> Opened:
    """Like ``open_session``; also the endpoints the session listens on (with concrete
    ports or socket paths, so children can connect) and those it connected to.
    ``BusError`` (one line naming the endpoint and where it was set, and the zenoh config
    file if any) when zenoh refuses."""
    cfg = resolve_config(BusConfig.from_env() if config is None else config)
    if cfg.mode == "client":
        session, connect = _open_client(cfg)
        return Opened(session, (), connect)
    if cfg.connect or cfg.listen:
        listen = cfg.listen or (fallback_listen(),)
        return Opened(_open(cfg, listen, cfg.connect), listen, cfg.connect)
    default = default_endpoint()
    try:
        conf = zenoh_config(cfg, listen=(default,))
        return Opened(_zenoh_open(conf, cfg.mode), (default,), ())
    except zenoh.ZError:
        listen = (fallback_listen(),)
        return Opened(_open(cfg, listen, (default,)), listen, (default,))


def open_session_with_endpoints(
    config: BusConfig | None = None,
) -> tuple[zenoh.Session, tuple[str, ...]]:
    """``open_bus`` without the endpoints connected to: the session and those it listens on."""
    opened = open_bus(config)
    return opened.session, opened.listen


def open_session(config: BusConfig | None = None) -> zenoh.Session:
    """Open a zenoh session for ``config`` (default: ``BusConfig.from_env()``).

    With neither ``connect`` nor ``listen`` given (the default), listen on the user's
    default Unix socket, or, when another process holds it, on a socket of its own and
    connect to it (see the module docstring). A peer given only ``connect`` endpoints
    listens on a socket of its own (never on a network interface); a client only connects.
    """
    return open_bus(config).session


@dataclass
class SignalPublisher:
    """Publishes values of one component on ``<prefix>/<name>`` (the signal payload of the
    module docstring).

    Publishers are declared once per signal name and reused; ``publish`` puts every value of
    ``values`` as a batch of one (16 bytes; use a decimation in the caller to keep the bus
    traffic in budget); a caller that batches (the master) puts its payloads through
    ``publisher(name).put``. With ``history`` > 0 they are advanced publishers keeping the
    last ``history`` puts of each signal for late subscribers (see the module docstring):
    puts, not samples, so a caller that batches divides its history by its batch.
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
                    cache=zenoh.ext.CacheConfig(
                        max_samples=self.history, replies_config=_history_replies()
                    ),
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


def _history_replies():
    """``HISTORY_REPLIES`` as zenoh's ``RepliesConfig``."""
    return zenoh.ext.RepliesConfig(
        priority=getattr(zenoh.Priority, HISTORY_REPLIES["priority"]),
        congestion_control=getattr(zenoh.CongestionControl, HISTORY_REPLIES["congestion_control"]),
    )


#: s a session's close may take before it is left to the end of the process
CLOSE_TIMEOUT = 2.0


def close_session(session: zenoh.Session, timeout: float = CLOSE_TIMEOUT) -> bool:
    """Close ``session``, waiting at most ``timeout`` s: with its router cut off, zenoh's own
    close waits some 10 s before it gives up ("close operation timed out"); a process that
    lost its bus ends without that wait. True when it closed in time."""
    import threading

    done = threading.Event()

    def close() -> None:
        try:
            session.close()
        except Exception:  # noqa: BLE001 - zenoh's timeout, or closed already
            pass
        done.set()

    threading.Thread(target=close, name="cosim-bus-close", daemon=True).start()
    return done.wait(timeout)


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


def serve_router(
    listen: Iterable[str] = (), seconds: float | None = None, config: str = ""
) -> None:
    """Run a zenoh router (a Python session in ``router`` mode) until Ctrl-C / SIGTERM.

    ``listen``: its endpoints (default: those of the zenoh config file ``config``, else
    the user's default Unix socket, ``default_endpoint``); ``config`` (default
    ``COSIM_ZENOH_CONFIG``): a zenoh JSON5 file, e.g.
    the ``router.json5`` of ``cosim bus certs`` (TLS, the access control it enforces).
    zenohd is not on PyPI; this is the router of the compose file.
    """
    import select
    import signal

    base = BusConfig.from_env(BusConfig(mode="router"))
    if config:
        base = base.with_config_file(config, "--zenoh-config")
    origins = {**base.origins, "mode": "python -m cosim.bus router"}
    cfg = replace(base, mode="router", origins=origins)
    if listen:
        cfg = replace(cfg, listen=tuple(listen), origins={**cfg.origins, "listen": "--listen"})
    cfg = resolve_config(cfg)
    if not cfg.listen:
        cfg = replace(cfg, listen=(default_endpoint(),))
    session = _open(cfg, cfg.listen, ())
    # SIGTERM / SIGINT end it. Any of zenoh's threads may take a signal sent to the process;
    # Python runs its handler only once the main thread executes bytecode again, and a main
    # thread blocked in a lock (Event.wait without a timeout) never does: the router ignored
    # a SIGTERM when one of zenoh's threads took it (under load). The handlers' C part writes
    # the signal's number to the wakeup fd on whichever thread it runs, so the main thread
    # waits on that pipe instead (tests/test_router_signals.py).
    stopped: list[int] = []
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_r, False)
    os.set_blocking(wake_w, False)
    previous_fd = signal.set_wakeup_fd(wake_w)
    previous = {sig: signal.signal(sig, lambda signum, _: stopped.append(signum))
                for sig in (signal.SIGTERM, signal.SIGINT)}  # fmt: skip
    with_file = f" (zenoh config {cfg.config})" if cfg.config else ""
    print(f"zenoh router {session.info.zid()} listening on {', '.join(cfg.listen)}{with_file}",
          flush=True)  # fmt: skip
    deadline = None if seconds is None else time.monotonic() + seconds
    try:
        while not stopped:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                break
            select.select([wake_r], [], [], left)
            try:
                os.read(wake_r, 64)  # drained; the handler has run (or runs next bytecode)
            except BlockingIOError:
                pass
    finally:
        signal.set_wakeup_fd(previous_fd)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        os.close(wake_r)
        os.close(wake_w)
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
        help="endpoint to listen on (repeatable; default: the user's Unix socket, "
        "unixsock-stream/<bus folder>/bus.sock)",
    )
    r.add_argument("--seconds", type=float, help="stop after this many seconds")
    add_config_argument(r)
    return p


def _main(argv: list[str] | None = None) -> int:
    import sys

    args = router_parser().parse_args(argv)
    try:
        serve_router(args.listen or (), args.seconds, args.zenoh_config or "")
    except (BusError, ValueError) as exc:
        print(f"python -m cosim.bus router: error: {exc}", file=sys.stderr)
        return 5
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
