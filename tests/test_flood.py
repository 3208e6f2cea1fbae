"""The router's size bound against an identity that may put on a key (so the access control
does not stop it): a 16 MiB put is dropped by the router as its fragments arrive, the link of
its sender stays open (zenoh 1.10 drops an over-size message, it never closes the transport
for one: docs/multihost.md, "Bounded clients") and its next messages pass. The whole flood
against a running co-simulation, across network namespaces, is in tests/test_multihost.py;
its cost in benchmarks/bus_tls.py --flood."""

from __future__ import annotations

import os
import subprocess
import threading
import time

from multihost_helpers import router_cmd, wait_exit, wait_line

from cosim.bus import BusConfig, close_session, control_key, free_port, open_session
from cosim.buscerts import SIZE_LIMIT, write_certs
from cosim.spec import load_scenario


def _session(certs, identity: str):
    return open_session(BusConfig().with_config_file(str(certs / f"{identity}.json5"), "test"))


def test_an_over_size_put_is_dropped_and_its_sender_keeps_its_link(tmp_path):
    run_id = f"flood-{os.getpid()}"
    certs = tmp_path / "certs"
    write_certs(certs, load_scenario("crane_smooth"), router=f"127.0.0.1:{free_port()}",
                run_id=run_id)  # fmt: skip
    log = tmp_path / "router.log"
    with open(log, "wb") as out:
        router = subprocess.Popen(router_cmd(certs / "router.json5"), stdout=out,
                                  stderr=subprocess.STDOUT)  # fmt: skip
    master = node = None
    try:
        wait_line(log, "listening on tls/", router)
        # the crane's node may hear @ctl/step, the master may put there: only size stops it
        node, master = _session(certs, "crane"), _session(certs, "master")
        got: list[int] = []
        arrived = threading.Event()

        def on_step(sample):
            got.append(len(sample.payload.to_bytes()))
            if len(got) >= 3:
                arrived.set()

        key = control_key(run_id, "step")
        sub = node.declare_subscriber(key, on_step)
        closed = []
        events = master.info.declare_transport_events_listener(
            lambda e: closed.append(str(e.kind)), history=False)  # fmt: skip
        transports = len(master.info.transports())
        pub = master.declare_publisher(key)
        sizes = (SIZE_LIMIT // 2, 16 << 20, SIZE_LIMIT + 1024, 64)
        deadline = time.monotonic() + 20
        while not arrived.is_set() and time.monotonic() < deadline:
            # the subscriber's declaration reaches the master through the router: repeat
            for n in sizes:
                pub.put(bytes(n))
            arrived.wait(0.3)
        assert arrived.is_set(), f"the messages within the limit never arrived: {got}"
        assert got and max(got) <= SIZE_LIMIT, got  # none over the limit passed
        assert SIZE_LIMIT // 2 in got and 64 in got
        # the sender's link stayed open: no transport event, the same transports
        assert closed == [] and len(master.info.transports()) == transports
        events.undeclare()
        sub.undeclare()
        pub.undeclare()
    finally:
        for s in (master, node):
            if s is not None:
                close_session(s)
        router.terminate()
        wait_exit(router, 30, "the router")
