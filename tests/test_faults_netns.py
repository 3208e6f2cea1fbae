"""Faults that only exist across hosts, in network namespaces (router, master and two node
hosts on one bridge, ``multihost_helpers.Hosts``; addresses only inside the namespaces): a node
host's link cut and restored, the router's host cut, the router killed and restarted, the
master's host cut, a slow link (``delay_relay.py``: 2 ms and 20 ms per hop). For each: the line
the user sees, what is kept (the rows, run.json's status), and that nothing is left running
(every process ended, the namespaces removed: ``Hosts.close`` in the fixture, whatever happens).

The crane runs as two nodes (trajectory on n1, crane on n2) and a master, zenoh clients of one
plain-TCP router (the certificates' access control is the concern of tests/test_multihost.py).
Marked ``netns``: CI (root, iproute2) runs them, elsewhere they skip saying why."""

from __future__ import annotations

import functools
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import wait_for
from multihost_helpers import Hosts, clean_leftovers, cosim, require_netns, wait_line

from cosim.fmi import DEFAULT_FMU_DIR, resolve_fmus
from cosim.results import load_run
from cosim.run.faults import ExitCode
from cosim.run.session import run_local
from cosim.spec import load_scenario

pytestmark = pytest.mark.netns

SCENARIO = "crane_smooth"
PORT = 7447
NODES = {"trajectory": "n1", "crane": "n2"}
RELAY = Path(__file__).with_name("delay_relay.py")
#: short timeouts for the runs that fail (the defaults are those of tests/test_faults_bus.py)
SHORT = ("--step-timeout", "1")
NODE_SHORT = ("--master-timeout", "1")


@functools.cache
def _fmus() -> dict[str, Path]:
    return resolve_fmus(load_scenario(SCENARIO), DEFAULT_FMU_DIR)


def _link(hosts: Hosts, host: str, state: str) -> None:
    subprocess.run(["ip", "-n", hosts.ns(host), "link", "set", "eth0", state], check=True)


class Lab:
    """The namespaces and the router; ``run`` deploys a crane run over them."""

    def __init__(self, hosts: Hosts, tmp: Path):
        self.hosts, self.tmp = hosts, tmp
        self.router_addr = hosts.address("router")
        self.endpoint = f"tcp/{self.router_addr}:{PORT}"
        self.router = None
        self.start_router()

    def start_router(self) -> None:
        log = self.tmp / f"router-{time.monotonic_ns()}.log"
        self.router = self.hosts.popen("router", [sys.executable, "-m", "cosim.bus", "router",
                                                  "--listen", self.endpoint], log)  # fmt: skip
        wait_line(log, "listening on", self.router)

    def env(self, endpoint: str | None = None) -> dict[str, str]:
        return dict(os.environ, COSIM_ZENOH_MODE="client", COSIM_ZENOH_LISTEN="",
                    COSIM_ZENOH_CONNECT=endpoint or self.endpoint)  # fmt: skip

    def run(self, name: str, stop: str, master=(), node=(), endpoints=None) -> Run:
        return Run(self, name, stop, master, node, endpoints or {})


class Run:
    """A master on ``master`` and the two nodes on their hosts (``endpoints``: host -> the
    endpoint it connects to, default the router's)."""

    def __init__(self, lab: Lab, name: str, stop: str, master, node, endpoints):
        self.lab, self.dir = lab, lab.tmp / name
        self.dir.mkdir()
        hosts, run_id = lab.hosts, f"{name}-{os.getpid()}"
        self.procs: dict[str, subprocess.Popen] = {}
        for comp, host in NODES.items():
            self.procs[comp] = hosts.popen(host, cosim(
                "node", "--scenario", SCENARIO, "--component", comp, "--run-id", run_id,
                "--fmu", f"{comp}={_fmus()[comp]}", "--stop-time", stop, *node,
            ), self.dir / f"{comp}.log", env=lab.env(endpoints.get(host)))  # fmt: skip
        self.out = self.dir / "out"
        self.procs["master"] = hosts.popen("master", cosim(
            "run", SCENARIO, "--distributed", "--no-spawn", "--run-id", run_id, "--stop-time",
            stop, "--out", str(self.out), "--no-progress", "--no-plots", "--publish-every", "0",
            *master,
        ), self.dir / "master.log", env=lab.env(endpoints.get("master")))  # fmt: skip

    def log(self, name: str) -> str:
        return (self.dir / f"{name}.log").read_text(errors="replace")

    def rows(self, n: int = 50) -> None:
        """Until the run has written ``n`` rows."""
        csv, master = self.out / "results.csv", self.procs["master"]

        def written() -> bool:
            return master.poll() is not None or (csv.exists() and csv.read_bytes().count(b"\n") > n)

        wait_for(written, 120, f"{n} rows")
        assert master.poll() is None, self.log("master")

    def ended(self, timeout: float) -> dict[str, tuple[int, float]]:
        """Exit code and time (monotonic) of each process; fails after ``timeout`` s."""
        got: dict[str, tuple[int, float]] = {}
        deadline = time.monotonic() + timeout
        while len(got) < len(self.procs):
            for n, p in self.procs.items():
                if n not in got and p.poll() is not None:
                    got[n] = (p.returncode, time.monotonic())
            if time.monotonic() > deadline:
                pytest.fail(f"still running after {timeout:g} s: "
                            f"{sorted(set(self.procs) - set(got))}")  # fmt: skip
            time.sleep(0.01)
        return got

    def line(self) -> str:
        """The master's one line (Python warnings of the environment aside)."""
        log = self.log("master")
        lines = [ln for ln in log.splitlines() if ln.startswith("cosim run")]
        assert len(lines) == 1 and "Traceback" not in log, log
        return lines[0]

    def kept(self, status: str, at_least: int = 50) -> None:
        run = load_run(self.out)
        assert run.meta["status"] == status, run.meta["status"]
        assert len(run.data) > at_least and np.isfinite(run.data).all()


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    require_netns()
    clean_leftovers()

    def terminated(signum, frame):  # SIGTERM of the test run: the finally below still runs
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, terminated)
    hosts = Hosts(["router", "master", "n1", "n2"], net=3, tag="faults")
    try:
        yield Lab(hosts, tmp_path_factory.mktemp("faults"))
    finally:
        hosts.close()
        signal.signal(signal.SIGTERM, previous)
        assert hosts.leftovers() == []


def _local(stop: float) -> np.ndarray:
    rec = run_local(load_scenario(SCENARIO).with_overrides(stop_time=stop), publish_every=0)
    assert rec.ok, rec.error
    return rec.data


def test_node_host_cut_and_restored(lab):
    """n2's link down 0.5 s mid-run (the fault's duration), with the default timeouts: the
    run waits and completes, bitwise equal to local. Then down until the master gives up
    (--step-timeout 1): the master names crane's node and its host (no answer, not even to a
    hello, while the router answers: exit 3); the cut node says the bus is unreachable (exit
    7); trajectory's gets stop (0); the link restored, nothing is left."""
    run = lab.run("cut-short", "1.0")
    run.rows()
    _link(lab.hosts, "n2", "down")
    try:
        time.sleep(0.5)  # the fault's duration
    finally:
        _link(lab.hosts, "n2", "up")
    ends = run.ended(120)
    assert all(code == 0 for code, _ in ends.values()), run.log("master")
    np.testing.assert_array_equal(load_run(run.out).data, _local(1.0))

    run = lab.run("cut-long", "3000", master=SHORT, node=NODE_SHORT)
    run.rows()
    t0 = time.monotonic()
    _link(lab.hosts, "n2", "down")
    try:
        wait_for(lambda: run.procs["master"].poll() is not None, 30, "the master's end")
        t_master = time.monotonic() - t0
        wait_for(lambda: run.procs["crane"].poll() is not None, 30, "the cut node's end")
    finally:
        _link(lab.hosts, "n2", "up")
    ends = run.ended(30)
    line = run.line()
    assert ends["master"][0] == ExitCode.STALLED, line
    assert re.search(r"component 'crane': no answer to step \d+ .* within 1 s; crane \(node "
                     rf"on host \S+, pid \d+\) answers nothing, not even a hello within "
                     rf"0.25 s, while the router at {re.escape(lab.endpoint)} answers: frozen, "
                     r"or the host cut off", line), line  # fmt: skip
    assert t_master < 1.0 + 1.5, t_master
    assert ends["crane"][0] == ExitCode.BUS_LOST, run.log("crane")
    assert f"the bus is unreachable: the zenoh router at {lab.endpoint}" in run.log("crane")
    assert ends["trajectory"][0] == 0, run.log("trajectory")
    run.kept("stalled")


def test_router_host_cut(lab):
    """The router's link down: the master names the router's endpoint (exit 7), each node
    too (exit 7); the rows are kept."""
    run = lab.run("router-cut", "3000", master=SHORT, node=NODE_SHORT)
    run.rows()
    t0 = time.monotonic()
    _link(lab.hosts, "router", "down")
    try:
        ends = run.ended(30)
    finally:
        _link(lab.hosts, "router", "up")
    line = run.line()
    assert ends["master"][0] == ExitCode.BUS_LOST, line
    assert f"the zenoh bus: the router at {lab.endpoint} does not answer (frozen, or this " \
        "host cut off from it)" in line  # fmt: skip
    for comp in NODES:
        assert ends[comp][0] == ExitCode.BUS_LOST, run.log(comp)
        assert f"the bus is unreachable: the zenoh router at {lab.endpoint}" in run.log(comp)
        assert ends[comp][1] - t0 < 1.0 + 1.0 + 2.0
    assert ends["master"][1] - t0 < 1.0 + 2.0
    run.kept("bus-lost")


def test_router_killed_and_restarted(lab):
    """The router killed mid-run: the master and the nodes name it at once (exit 7), the rows
    kept; restarted on the same endpoint, the next run completes, bitwise equal to local."""
    run = lab.run("router-kill", "3000")
    run.rows()
    t0 = time.monotonic()
    os.killpg(lab.router.pid, signal.SIGKILL)
    ends = run.ended(30)
    line = run.line()
    assert ends["master"][0] == ExitCode.BUS_LOST, line
    assert f"the zenoh bus: the router at {lab.endpoint} closed the session" in line
    for comp in NODES:
        assert ends[comp][0] == ExitCode.BUS_LOST, run.log(comp)
        assert f"the bus went away: the zenoh router at {lab.endpoint} closed the session" in \
            run.log(comp)  # fmt: skip
        assert ends[comp][1] - t0 < 2.0
    run.kept("bus-lost")
    lab.start_router()
    again = lab.run("router-restarted", "0.2")
    assert all(code == 0 for code, _ in again.ended(120).values()), again.log("master")
    np.testing.assert_array_equal(load_run(again.out).data, _local(0.2))


def test_master_host_cut(lab):
    """The master's link down, default timeouts: each node stops by itself within 10 s
    saying the master is unreachable while the router answers (exit 8); the master, cut off,
    names the router it cannot reach (exit 7) and keeps its rows."""
    run = lab.run("master-cut", "3000")
    run.rows()
    t0 = time.monotonic()
    _link(lab.hosts, "master", "down")
    try:
        ends = run.ended(30)
    finally:
        _link(lab.hosts, "master", "up")
    for comp in NODES:
        log = run.log(comp)
        assert ends[comp][0] == ExitCode.MASTER_LOST, log
        assert re.search(rf"the master is unreachable: nothing from it for \d\.\d s while the "
                         rf"router at {re.escape(lab.endpoint)} answers", log), log  # fmt: skip
        assert ends[comp][1] - t0 < 10.0
    line = run.line()
    assert ends["master"][0] == ExitCode.BUS_LOST, line
    assert "does not answer (frozen, or this host cut off from it)" in line
    run.kept("bus-lost")


@pytest.mark.parametrize("delay_ms, stop", [(2, "0.2"), (20, "0.03")])
def test_slow_links_complete_bitwise_equal(lab, delay_ms, stop):
    """Every client's link through a relay that delays each way by ``delay_ms`` (a hop: a
    step's round trip crosses four): the run completes, bitwise equal to local; the step
    rate it got is printed (docs/multihost.md has the measured ones)."""
    endpoints, relays = {}, []
    for i, host in enumerate(("master", *NODES.values())):
        port = PORT + 10 + i
        log = lab.tmp / f"relay-{delay_ms}-{host}.log"
        relays.append(lab.hosts.popen("router", [
            sys.executable, str(RELAY), f"{lab.router_addr}:{port}",
            f"{lab.router_addr}:{PORT}", str(delay_ms / 1000)], log))  # fmt: skip
        wait_line(log, "relay ready", relays[-1])
        endpoints[host] = f"tcp/{lab.router_addr}:{port}"
    try:
        run = lab.run(f"slow-{delay_ms}", stop, endpoints=endpoints)
        ends = run.ended(180)
    finally:
        for r in relays:
            r.terminate()
            r.wait(timeout=10)
    assert all(code == 0 for code, _ in ends.values()), run.log("master")
    rec = load_run(run.out)
    np.testing.assert_array_equal(rec.data, _local(float(stop)))
    rate = 1 / rec.meta["stats"]["lockstep_per_level_s"]  # one level per step (Jacobi)
    print(f"{delay_ms} ms per hop: {rate:.1f} steps/s")
    assert rate < 1000 / (4 * delay_ms)  # the relay did delay: four hops per step
