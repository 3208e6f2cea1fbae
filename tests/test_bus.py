"""The zenoh bus: payload encoding, configuration, publishing, run separation."""

from __future__ import annotations

import os
import shutil
import stat
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from conftest import wait_for

from cosim.bus import (
    BusConfig,
    SignalPublisher,
    check_key_chunk,
    control_key,
    decode_sample,
    encode_sample,
    free_port,
    open_session,
    run_keyexpr,
    signal_key,
)


def test_payload_is_little_endian_time_then_value():
    payload = encode_sample(1.25, -3.5)
    assert payload == struct.pack("<dd", 1.25, -3.5) and len(payload) == 16
    assert payload[:8] == struct.pack("<d", 1.25)
    assert decode_sample(payload) == (1.25, -3.5)
    assert decode_sample(zenoh.ZBytes(payload)) == (1.25, -3.5)
    with pytest.raises(ValueError, match="16 bytes"):
        decode_sample(b"\0" * 8)


def test_keys():
    assert signal_key("r1", "body", "x") == "cosim/r1/body/x"
    assert run_keyexpr("r1") == "cosim/r1/**"
    assert control_key("r1", "done", "body") == "cosim/r1/@ctl/done/body"
    assert check_key_chunk("quad_cube-20260101-000000-abc123", "run").startswith("quad")
    for bad in ("", "a/b", "a*", "a b", "$x"):
        with pytest.raises(ValueError, match="run"):
            check_key_chunk(bad, "run")


def test_config_defaults_and_environment_overrides():
    cfg = BusConfig()
    assert cfg.mode == "peer" and not cfg.multicast_scouting
    assert cfg.connect == () and cfg.listen == ()
    env = {
        "COSIM_ZENOH_MODE": "client",
        "COSIM_ZENOH_CONNECT": "tcp/router:7447, tcp/10.0.0.2:7448",
        "COSIM_ZENOH_LISTEN": "",
    }
    over = BusConfig.from_env(cfg, env)
    assert over.mode == "client"
    assert over.connect == ("tcp/router:7447", "tcp/10.0.0.2:7448")
    assert over.listen == ()
    assert BusConfig.from_env(over, over.to_env()) == over
    fast = BusConfig.from_env(cfg, {"COSIM_ZENOH_LOWLATENCY": "1"})
    assert fast.low_latency and not cfg.low_latency
    assert BusConfig.from_env(fast, fast.to_env()) == fast
    with pytest.raises(ValueError, match="bus mode must be one of"):
        BusConfig(mode="mesh")
    with pytest.raises(ValueError, match="endpoint"):
        BusConfig(connect=("localhost",))


def _routed(sender, receiver, key: str = "probe/route") -> tuple[zenoh.Subscriber, list]:
    """Once this returns, what ``receiver`` declared before reached ``sender``: a subscriber on
    ``key``, declared last, gets one of the probes ``sender`` keeps putting (declarations
    travel in order on the link). Returns that subscriber and what it got: a probe put after
    a burst of samples arrives after them, so waiting for it flushes the link."""
    got = []
    sub = receiver.declare_subscriber(key, lambda s: got.append(bytes(s.payload.to_bytes())))

    def arrived():
        sender.put(key, b"route")
        return bool(got)

    wait_for(arrived, timeout=30, what=f"a put on {key} reaching the other session")
    return sub, got


def _flushed(sender, got: list, key: str = "probe/route") -> None:
    """Every sample ``sender`` put before this call has arrived: a marker put now arrives
    after them."""
    got.clear()
    sender.put(key, b"marker")
    wait_for(lambda: b"marker" in got, timeout=30, what="the marker behind the samples")


def _collect(session, keyexpr, out, lock):
    def cb(sample):
        with lock:
            out.append((str(sample.key_expr), decode_sample(sample.payload)))

    return session.declare_subscriber(keyexpr, cb)


def test_publisher_reaches_a_subscriber_in_another_session_and_runs_stay_apart():
    ep = f"tcp/127.0.0.1:{free_port()}"
    a = open_session(BusConfig(listen=(ep,)))
    b = open_session(BusConfig(connect=(ep,)))
    lock = threading.Lock()
    got_1, got_2, ctl = [], [], []
    subs = [
        _collect(b, run_keyexpr("run1"), got_1, lock),
        _collect(b, run_keyexpr("run2"), got_2, lock),
        b.declare_subscriber("cosim/**", lambda s: ctl.append(str(s.key_expr))),
    ]
    try:
        probe, probed = _routed(a, b)
        subs.append(probe)
        p1 = SignalPublisher(a, "cosim/run1/body")
        p2 = SignalPublisher(a, "cosim/run2/body")
        for k in range(5):
            p1.publish(k * 0.1, {"x": float(k), "y": -float(k)})
            p2.publish(k * 0.1, {"x": 100.0 + k})
        a.put(control_key("run1", "step"), b"\0" * 32)  # control traffic: verbatim chunk
        _flushed(a, probed)  # all 15 samples and the control message have arrived
        with lock:
            assert sorted(got_1) == sorted(
                [("cosim/run1/body/x", (k * 0.1, float(k))) for k in range(5)]
                + [("cosim/run1/body/y", (k * 0.1, -float(k))) for k in range(5)]
            )
            assert got_2 == [("cosim/run2/body/x", (k * 0.1, 100.0 + k)) for k in range(5)]
        # cosim/** sees signals of every run but never the @ctl control namespace
        assert all("@ctl" not in k for k in ctl) and len(ctl) == 15
        p1.close()
        p2.close()
    finally:
        for s in subs:
            s.undeclare()
        b.close()
        a.close()


@pytest.fixture
def private_bus(monkeypatch):
    """A bus folder of this test's own (COSIM_BUS_DIR), in TMPDIR, removed afterwards."""
    import shutil
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="bus-"))
    folder.chmod(0o1777)  # like /tmp: a second uid may make a folder there first
    monkeypatch.setenv("COSIM_BUS_DIR", str(folder / "bus"))
    yield folder / "bus"
    shutil.rmtree(folder, ignore_errors=True)


def test_default_session_falls_back_when_the_default_endpoint_is_taken(private_bus):
    import cosim.bus as bus

    first = bus.open_bus(BusConfig())
    second = bus.open_bus(BusConfig())
    try:
        default = f"unixsock-stream/{private_bus / 'bus.sock'}"
        assert first.listen == (default,) and first.connect == ()
        assert second.connect == (default,)  # what run.json records (it said [] before)
        assert second.listen[0].startswith(f"unixsock-stream/{private_bus}/peer-")
        assert stat.S_IMODE(private_bus.stat().st_mode) == 0o700
        got = []
        sub = first.session.declare_subscriber("cosim/fallback/**", lambda s: got.append(1))

        def delivered():
            second.session.put("cosim/fallback/a/b", encode_sample(0.0, 1.0))
            return bool(got)

        wait_for(delivered, timeout=30, what="a sample from the second session to the first")
        sub.undeclare()
    finally:
        second.session.close()
        first.session.close()
    assert list(private_bus.iterdir()) == []  # zenoh removes its sockets
    # a killed process leaves its sockets: the default one is taken over, its own removed
    killed = subprocess.run(
        [sys.executable, "-c", "import os; from cosim.bus import BusConfig, open_bus; "
         "a = open_bus(BusConfig()); b = open_bus(BusConfig()); os.kill(os.getpid(), 9)"],
        timeout=60,
    )  # fmt: skip
    assert killed.returncode == -9 and any(private_bus.glob("peer-*.sock"))
    again = bus.open_bus(BusConfig())
    other = bus.open_bus(BusConfig())
    try:
        assert again.listen == (default,)
        assert sorted(p.name for p in private_bus.glob("peer-*.sock")) == [
            other.listen[0].rsplit("/", 1)[1]]  # fmt: skip
    finally:
        other.session.close()
        again.session.close()


#: a Python any uid may run (the project's virtual environment may be closed to others)
_SYSTEM_PYTHON = shutil.which("python3", path="/usr/bin:/bin") or sys.executable


def _as_nobody(code: str, timeout: float = 30) -> subprocess.CompletedProcess:
    """``code`` in a Python of uid/gid 65534 (root drops to it), no project on its path."""
    def drop():
        os.setgid(65534)
        os.setuid(65534)

    return subprocess.run([_SYSTEM_PYTHON, "-I", "-c", code], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=drop, cwd="/")  # fmt: skip


@pytest.mark.skipif(os.geteuid() != 0, reason="a second local uid needs root (to drop to 65534)")
def test_default_bus_is_closed_to_other_local_users(private_bus):
    """Another local user can neither reach the default bus of this one (its socket is in a
    0700 folder) nor take it first (a folder it made there is refused in one line)."""
    import cosim.bus as bus

    holder = bus.open_bus(BusConfig())
    try:
        path = holder.listen[0].split("/", 1)[1]
        probe = _as_nobody(
            "import socket, sys\n"
            "s = socket.socket(socket.AF_UNIX)\n"
            f"try: s.connect({path!r}); print('connected')\n"
            "except OSError as e: print(type(e).__name__)\n"
        )  # fmt: skip
        assert probe.stdout.strip() == "PermissionError", probe.stdout + probe.stderr
    finally:
        holder.session.close()
    private_bus.rmdir()
    # another user squats the folder first: refused, naming it and its owner
    made = _as_nobody(f"import os; os.mkdir({str(private_bus)!r}, 0o777); "
                      f"os.chmod({str(private_bus)!r}, 0o777)")  # fmt: skip
    assert made.returncode == 0, made.stderr
    with pytest.raises(bus.BusError, match=r"bus folder .* belongs to uid 65534"):
        bus.open_bus(BusConfig())
    os.rmdir(private_bus)
    private_bus.symlink_to(private_bus.parent)
    with pytest.raises(bus.BusError, match="is a symlink"):
        bus.open_bus(BusConfig())
    private_bus.unlink()
    private_bus.mkdir(mode=0o755)
    private_bus.chmod(0o755)
    with pytest.raises(bus.BusError, match=r"open to others \(mode 755"):
        bus.open_bus(BusConfig())


def test_a_run_id_can_be_claimed_once_on_a_bus():
    from cosim.bus import claim_run

    ep = f"tcp/127.0.0.1:{free_port()}"
    a = open_session(BusConfig(listen=(ep,)))
    b = open_session(BusConfig(connect=(ep,)))
    try:
        token = claim_run(a, "run-x")
        refused: list[str] = []

        def refused_by_b():
            try:
                claim_run(b, "run-x").undeclare()  # the token has not reached b yet
            except ValueError as exc:
                refused.append(str(exc))
            return bool(refused)

        wait_for(refused_by_b, timeout=30, what="b refusing the run id a claimed")
        assert "run id 'run-x' is already in use" in refused[0]
        other = claim_run(b, "run-y")  # another id is free
        token.undeclare()
        claimed = []

        def claimed_by_b():
            try:
                claimed.append(claim_run(b, "run-x"))  # released with the first master
            except ValueError:
                return False
            return True

        wait_for(claimed_by_b, timeout=30, what="b claiming the run id a released")
        claimed[0].undeclare()
        other.undeclare()
    finally:
        b.close()
        a.close()


def test_client_without_router_fails_after_its_timeout(monkeypatch):
    import cosim.bus as bus

    monkeypatch.setattr(bus, "CLIENT_CONNECT_TIMEOUT", 1.0)
    t0 = time.monotonic()
    with pytest.raises(bus.BusError, match="no zenoh router reachable"):
        bus.open_session(BusConfig(mode="client", connect=(f"tcp/127.0.0.1:{free_port()}",)))
    assert 1.0 <= time.monotonic() - t0 < 5.0
