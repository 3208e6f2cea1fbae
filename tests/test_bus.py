"""The zenoh bus: payload encoding, configuration, publishing, run separation."""

from __future__ import annotations

import struct
import threading
import time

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


def test_default_session_falls_back_when_the_default_port_is_taken(monkeypatch):
    import cosim.bus as bus

    port = free_port()
    monkeypatch.setattr(bus, "DEFAULT_ENDPOINT", f"tcp/127.0.0.1:{port}")
    first, eps1 = bus.open_session_with_endpoints(BusConfig())
    second, eps2 = bus.open_session_with_endpoints(BusConfig())
    try:
        assert eps1 == (f"tcp/127.0.0.1:{port}",)
        assert eps2 != eps1 and eps2[0].startswith("tcp/127.0.0.1:")
        got = []
        sub = first.declare_subscriber("cosim/fallback/**", lambda s: got.append(1))

        def delivered():
            second.put("cosim/fallback/a/b", encode_sample(0.0, 1.0))
            return bool(got)

        wait_for(delivered, timeout=30, what="a sample from the second session to the first")
        sub.undeclare()
    finally:
        second.close()
        first.close()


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
