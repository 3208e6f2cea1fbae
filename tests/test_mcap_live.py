"""`cosim watch --foxglove` (cosim.viewers.live): the bus bridged to the SDK's Foxglove WebSocket
server, checked with a WebSocket client speaking Foxglove's protocol: advertise, subscribe, N
messages in order with the bus's values; a viewer that connects late gets the history first
(the one already there gets it again: the SDK's server is one sink); several viewers at once;
a port in use and a topic filter that matches nothing in one line."""

from __future__ import annotations

import contextlib
import json
import struct

import numpy as np
import pytest
from conftest import wait_for

pytest.importorskip("foxglove", reason="the [mcap] extra (foxglove-sdk) is not installed")
ws_client = pytest.importorskip("websockets.sync.client", reason="websockets is not installed")

from cosim.bus import SignalPublisher, free_port, open_session  # noqa: E402
from cosim.spec.bus import BusConfig  # noqa: E402
from cosim.viewers.content import log_times  # noqa: E402
from cosim.viewers.live import Bridge  # noqa: E402

RUN = "live"
BODY = ("x", "y", "z", "qw", "qx", "qy", "qz")


def _values(k: int) -> dict[str, float]:
    q = np.array([1.0, 0.1 * np.sin(k), 0.2, 0.3 * np.cos(k)])
    q /= np.linalg.norm(q)
    return {"x": np.sin(k / 3.0), "y": k / 7.0, "z": 1.0 + k * 1e-3, "qw": q[0], "qx": q[1],
            "qy": q[2], "qz": q[3]}  # fmt: skip


def _publish(pubs, ks) -> None:
    for k in ks:
        t = k * 0.02
        pubs["body"].publish(t, {n: float(v) for n, v in _values(k).items()})
        pubs["trajectory"].publish(t, {"x": np.sin(k / 3.0), "y": k / 7.0, "z": 1.0, "psi": 0.0})


class Viewer:
    """A Foxglove WebSocket client: the advertised channels, subscriptions, binary messages."""

    def __init__(self, port: int):
        self.stack = contextlib.ExitStack()
        self.ws = self.stack.enter_context(ws_client.connect(
            f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
            open_timeout=30))  # fmt: skip
        self.channels: dict[str, dict] = {}
        self.subs: dict[int, str] = {}
        self.got: dict[str, list[tuple[int, bytes]]] = {}

    def read(self, timeout: float = 0.2) -> bool:
        try:
            m = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return False
        if isinstance(m, str):
            msg = json.loads(m)
            if msg.get("op") == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["topic"]] = ch
        elif m[0] == 1:  # message data: subscription id, log time, payload
            sid, t = struct.unpack_from("<IQ", m, 1)
            self.got.setdefault(self.subs[sid], []).append((t, m[13:]))
        return True

    def subscribe(self, *topics: str) -> None:
        wait_for(lambda: self.read() is not None and set(topics) <= set(self.channels), 30,
                 f"{topics} advertised")  # fmt: skip
        subs = []
        for topic in topics:
            sid = len(self.subs) + 1
            self.subs[sid] = topic
            subs.append({"id": sid, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def wait(self, topic: str, n: int) -> list[tuple[int, bytes]]:
        wait_for(lambda: self.read() is not None and len(self.got.get(topic, [])) >= n, 60,
                 f"{n} messages on {topic}")  # fmt: skip
        return self.got[topic]

    def close(self) -> None:
        self.stack.close()


@pytest.fixture
def bus():
    ep = f"tcp/127.0.0.1:{free_port()}"
    pub_session = open_session(BusConfig(listen=(ep,)))
    sub_session = open_session(BusConfig(connect=(ep,)))
    pubs = {c: SignalPublisher(pub_session, f"cosim/{RUN}/{c}", history=500)
            for c in ("body", "trajectory")}  # fmt: skip
    yield pubs, sub_session
    for p in pubs.values():
        p.close()
    sub_session.close()
    pub_session.close()


def test_viewers_get_the_history_then_the_live_rows_in_order(bus):
    pubs, session = bus
    _publish(pubs, range(30))  # before the bridge: it gets them from the publishers' history
    bridge = Bridge(session, f"cosim/{RUN}/**", port=0, run=RUN)
    viewers = []
    try:
        sent = [0]

        def pumped(n):
            """Pumped once all of the first ``n`` rows' samples are in (the bus may take a
            while under load: a row sent before all its samples came would hold NaN)."""
            with bridge.lock:
                rows = bridge.runs.get(RUN)
                whole = (
                    rows is not None
                    and len(rows.known) == len(BODY) + 4
                    and sum(len(r) == len(rows.known) for r in rows.pending.values()) >= n - sent[0]
                )
            if whole:
                sent[0] += bridge.pump(flush=True)
            return sent[0] >= n

        wait_for(lambda: pumped(30), 60, "the history's 30 rows")
        a = Viewer(bridge.port)
        viewers.append(a)
        a.subscribe("/body", "/tf", "/pose/reference")
        assert a.channels["/tf"]["schemaName"] == "foxglove.FrameTransform"
        assert a.channels["/body"]["encoding"] == "json"
        a.wait("/body", 30)
        _publish(pubs, range(30, 50))
        wait_for(lambda: pumped(50), 60, "50 rows")
        b = Viewer(bridge.port)  # late: the history first, then what comes
        viewers.append(b)
        b.subscribe("/body")
        times = log_times(np.arange(50) * 0.02).tolist()
        for v, late in ((a, False), (b, True)):
            body = v.wait("/body", 50)[:50]
            if not late:  # the late viewer's history reached the first one too: once more
                assert v.wait("/body", 100)[50:100] == body[:50]
            assert len(body) == 50 and [t for t, _ in body] == times
            for k, (_, raw) in enumerate(body):
                msg = json.loads(raw)
                assert msg["t"] == k * 0.02
                assert {n: msg[n] for n in BODY} == {n: float(x) for n, x in _values(k).items()}
        assert len(a.wait("/tf", 50)) == 50 and len(a.wait("/pose/reference", 50)) == 50
        _publish(pubs, range(50, 55))
        wait_for(lambda: pumped(55), 60, "55 rows")
        assert len(b.wait("/body", 55)) == 55 and len(a.wait("/body", 105)) == 105
        assert a.got["/body"][100:] == b.got["/body"][50:]  # the live rows, to both
        assert bridge.runs[RUN].dropped == 0
    finally:
        for v in viewers:
            v.close()
        bridge.close()


def test_a_port_in_use_and_a_filter_that_matches_nothing_are_one_line(bus):
    pubs, session = bus
    first = Bridge(session, f"cosim/{RUN}/**", port=0, run=RUN, topics=["/nothing"])
    try:
        with pytest.raises(ValueError, match=rf"^--port {first.port}: cannot serve on "
                           rf"127\.0\.0\.1:{first.port} \(.*in use.*\)$"):  # fmt: skip
            Bridge(session, f"cosim/{RUN}/**", port=first.port, run=RUN)
        _publish(pubs, range(3))
        wait_for(lambda: first.pump(flush=bool(first.runs)) is not None
                 and first.failure is not None, 60, "the run's signals")  # fmt: skip
        # the run's topics as far as they had come (a component's first samples, either one
        # first: the bridge settles on the columns it has when it is flushed)
        head = "--topics /nothing matches none of the topics of run live ("
        assert first.failure.startswith(head) and first.failure.endswith(")")
        topics = first.failure[len(head) : -1].split(", ")
        assert {"/body", "/trajectory"} & set(topics) and "/nothing" not in topics
        assert "\n" not in first.failure
    finally:
        first.close()


def test_under_certificates_the_live_server_reads_as_watch_and_may_not_publish(tmp_path):
    """Behind the certificates' router (TLS, access control, `cosim bus certs`): `cosim watch
    --foxglove` with the watch identity serves the master's signals to a viewer; the watch
    identity's own puts on the run's keys are dropped by the router (a subscriber sees the
    master's samples around them, never the watch's; the same put as master arrives)."""
    import os
    import subprocess

    from multihost_helpers import cosim, router_cmd, wait_line

    from cosim.buscerts import write_certs
    from cosim.spec import load_scenario
    from cosim.spec.bus import ENV_CONFIG

    run = "live-acl"
    certs = tmp_path / "certs"
    write_certs(certs, load_scenario("quad_cube"), router=f"127.0.0.1:{free_port()}",
                run_id=run)  # fmt: skip

    def identity(name: str):
        return open_session(BusConfig().with_config_file(str(certs / f"{name}.json5"), "test"))

    log, wlog = tmp_path / "router.log", tmp_path / "watch.log"
    procs, sessions = [], []
    with open(log, "wb") as f:
        procs.append(subprocess.Popen(router_cmd(certs / "router.json5"), stdout=f,
                                      stderr=subprocess.STDOUT))  # fmt: skip
    viewer = None
    try:
        wait_line(log, "listening on", procs[0])
        master, watch, reader = identity("master"), identity("watch"), identity("watch")
        sessions += [master, watch, reader]
        seen: list[tuple[float, float]] = []
        sub = reader.declare_subscriber(f"cosim/{run}/body/x",
                                        lambda s: seen.append(struct.unpack("<dd",
                                                              s.payload.to_bytes())))  # fmt: skip
        pubs = {c: SignalPublisher(master, f"cosim/{run}/{c}", history=500)
                for c in ("body", "trajectory")}  # fmt: skip
        env = {k: v for k, v in os.environ.items() if not k.startswith("COSIM_ZENOH_")}
        env[ENV_CONFIG] = str(certs / "watch.json5")
        port = free_port()
        with open(wlog, "wb") as f:
            procs.append(subprocess.Popen(
                cosim("watch", "--foxglove", "--run", run, "--port", str(port), "--duration",
                      "120"), stdout=f, stderr=subprocess.STDOUT, env=env))  # fmt: skip
        wait_line(wlog, f"foxglove: ws://127.0.0.1:{port}", procs[1])
        _publish(pubs, range(20))
        viewer = Viewer(port)
        viewer.subscribe("/body")
        body = [json.loads(raw) for _, raw in viewer.wait("/body", 20)]
        # the master's values (a row whose samples came later than the bridge's LAG under
        # load goes out with null for them)
        ys = {round(m["t"] / 0.02): m["y"] for m in body if m["y"] is not None}
        assert len(ys) >= 10 and all(y == k / 7.0 for k, y in ys.items()), body
        # the watch identity may not publish: its puts never reach a reader, the master's do
        forged = SignalPublisher(watch, f"cosim/{run}/body", history=1)
        for k in range(20, 30):
            forged.publish(-1.0 - k, {"x": -1e9})
            watch.put(f"cosim/{run}/body/x", struct.pack("<dd", -2.0 - k, -2e9))
            _publish(pubs, [k])
        master.put(f"cosim/{run}/body/x", struct.pack("<dd", 99.0, 7.5))  # the control
        wait_for(lambda: (99.0, 7.5) in seen, 60, "the master's put")
        assert [s for s in seen if s[0] < 0] == []  # none of the watch identity's
        assert any(round(t / 0.02) in range(20, 30) for t, _ in seen)  # the master's, between
        body = viewer.wait("/body", 30)
        assert all(json.loads(raw)["t"] >= 0 for _, raw in body)
        forged.close()
        sub.undeclare()
        for p in pubs.values():
            p.close()
    finally:
        if viewer is not None:
            viewer.close()
        for s in sessions:
            s.close()
        for p in reversed(procs):
            p.terminate()
        hung = []
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:  # killed, never left behind; then it fails
                p.kill()
                p.wait()
                hung.append(" ".join(map(str, p.args[1:4])))
        if hung:
            pytest.fail(f"{', '.join(hung)}: still running 30 s after SIGTERM")
