"""What failed, told truthfully, when the bus is a router (``python -m cosim.bus router`` on
loopback TCP, the master and the nodes its clients): the router frozen (SIGSTOP) mid-run with
the default timeouts (the issue's 5 s), a node killed over a router, a node hung in its FMU,
and no false alarm on a loaded machine. (The router killed, and the faults of links and
hosts: tests/test_faults_netns.py.)

Each run is the crane (two nodes, started here with ``--no-spawn``, so that they tell on
their own what went); each test ends every process it started (a frozen router is resumed,
then killed)."""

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
from test_master_fixtures import fixture_fmus, loop_scenario  # noqa: F401

from cosim.bus import free_port
from cosim.fmi import DEFAULT_FMU_DIR, resolve_fmus
from cosim.results import load_run
from cosim.run.faults import ExitCode
from cosim.run.session import run_distributed, run_local
from cosim.spec import load_scenario

SCENARIO = "crane_smooth"
#: the run under load: its stop time and step (s; 600 steps, paced to the wall clock)
STOP_LOADED, STEP_LOADED = "6.0", "0.01"


@functools.cache
def _fmus() -> dict[str, Path]:
    return resolve_fmus(load_scenario(SCENARIO), DEFAULT_FMU_DIR)


def _cosim(*args: str) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", *args]


class Deployment:
    """A router, two crane nodes and a master on loopback TCP; ``close`` ends all of it."""

    def __init__(self, tmp: Path, stop_time: str = "3000", more: tuple[str, ...] = (),
                 master: tuple[str, ...] = ()):  # fmt: skip
        self.tmp = tmp
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.env = dict(os.environ, COSIM_ZENOH_MODE="client", COSIM_ZENOH_CONNECT=self.endpoint,
                        COSIM_ZENOH_LISTEN="")  # fmt: skip
        self.procs: dict[str, subprocess.Popen] = {}
        self.router_log = tmp / "router.log"
        self.start_router()
        self.run_id = f"fb-{os.getpid()}-{time.monotonic_ns() % 10**6}"
        fmus = _fmus()
        for name in ("trajectory", "crane"):
            self._start(name, _cosim("node", "--scenario", SCENARIO, "--component", name,
                                     "--run-id", self.run_id, "--fmu", f"{name}={fmus[name]}",
                                     "--stop-time", stop_time, *more))  # fmt: skip
        self.out, self.ready = tmp / "out", tmp / "ready"
        self._start("master", _cosim(
            "run", SCENARIO, "--distributed", "--no-spawn", "--run-id", self.run_id,
            "--stop-time", stop_time, "--out", str(self.out), "--ready-file", str(self.ready),
            "--no-progress", "--no-plots", "--publish-every", "0", *more, *master))  # fmt: skip

    def start_router(self) -> None:
        self._start("router", [sys.executable, "-m", "cosim.bus", "router", "--listen",
                               self.endpoint])  # fmt: skip
        wait_for(lambda: "listening on" in self.router_log.read_text(), 60, "the router")

    def _start(self, name: str, cmd: list[str]) -> None:
        with open(self.tmp / f"{name}.log", "wb") as log:
            self.procs[name] = subprocess.Popen(cmd, env=self.env, stdout=log,
                                                stderr=subprocess.STDOUT)  # fmt: skip

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text(errors="replace")

    def stepping(self, rows: int = 50) -> None:
        """Until the run has written ``rows`` rows (the fault comes then)."""
        master, csv = self.procs["master"], self.out / "results.csv"

        def written() -> bool:
            if master.poll() is not None:
                return True
            return csv.exists() and csv.read_bytes().count(b"\n") > rows

        wait_for(written, 120, f"{rows} rows")
        assert master.poll() is None, self.log("master")

    def ended(self, names: list[str], timeout: float) -> dict[str, tuple[int, float]]:
        """Exit code and time (monotonic) of each of ``names``."""
        got: dict[str, tuple[int, float]] = {}
        deadline = time.monotonic() + timeout
        while len(got) < len(names):
            for n in names:
                if n not in got and self.procs[n].poll() is not None:
                    got[n] = (self.procs[n].returncode, time.monotonic())
            if time.monotonic() > deadline:
                pytest.fail(f"still running {timeout:g} s on: "
                            f"{sorted(set(names) - set(got))}")  # fmt: skip
            time.sleep(0.01)
        return got

    def close(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.kill()
            proc.wait(timeout=30)


@pytest.fixture
def deployment(tmp_path):
    made = []

    def make(**kw) -> Deployment:
        made.append(Deployment(tmp_path, **kw))
        return made[-1]

    yield make
    for d in made:
        d.close()


def _master_line(dep: Deployment) -> str:
    """The master's one line (Python warnings of the environment aside)."""
    log = dep.log("master")
    lines = [ln for ln in log.splitlines() if ln.startswith("cosim run")]
    assert len(lines) == 1 and "Traceback" not in log, log
    return lines[0]


def _kept(dep: Deployment, status: str) -> None:
    run = load_run(dep.out)
    assert run.meta["status"] == status
    assert len(run.data) >= 50 and np.isfinite(run.data).all()


def test_a_frozen_router_is_the_bus_within_5_s_by_default(deployment):
    """SIGSTOP on the router: the master names the router (not five stalled components)
    within 5 s with the default --step-timeout 4; each node says the bus is unreachable,
    within 3.5 + 1 s of its last message from the master (--master-timeout 3.5, a 1 s
    probe)."""
    dep = deployment()
    dep.stepping()
    t0 = time.monotonic()
    os.kill(dep.procs["router"].pid, signal.SIGSTOP)
    ends = dep.ended(["master", "trajectory", "crane"], 30)
    line = _master_line(dep)
    assert ends["master"][0] == ExitCode.BUS_LOST, line
    assert line.startswith(
        f"cosim run: error: the zenoh bus: the router at {dep.endpoint} "
        "does not answer (frozen, or this host cut off from it)"
    ), line
    silent = float(re.search(r"for (\d+\.\d) s and the router", line).group(1))
    assert silent < 5.0, line  # detected 3.6 s into the step that got no answer
    assert ends["master"][1] - t0 < 5.0 + 2.0  # and the rows written
    for node in ("trajectory", "crane"):
        assert ends[node][0] == ExitCode.BUS_LOST, dep.log(node)
        assert f"the bus is unreachable: the zenoh router at {dep.endpoint} does not answer" \
            in dep.log(node)  # fmt: skip
        assert ends[node][1] - t0 < 3.5 + 1.0 + 1.0
    _kept(dep, "bus-lost")


def test_a_killed_node_over_a_router(deployment):
    """Over a router, a node's death is the node's (its host and pid, the router answering:
    not the bus), exit 1; the other node gets stop."""
    dep = deployment()
    dep.stepping()
    crane = dep.procs["crane"]
    crane.kill()
    ends = dep.ended(["master", "crane"], 30)
    line = _master_line(dep)
    assert ends["master"][0] == ExitCode.FAILED, line
    assert re.search(rf"component 'crane': node died during step \d+ .*\(host \S+, pid "
                     rf"{crane.pid}: its liveliness token went while the router at "
                     rf"{re.escape(dep.endpoint)} answers\)", line), line  # fmt: skip
    _kept(dep, "failed")
    dep.ended(["trajectory"], 30)  # stopped by the master


def test_no_false_alarm_on_a_loaded_machine(deployment, tmp_path):
    """Eight CPU-burning processes (each bounded to 300 s, ended with the run), started once
    the run steps (the timeouts watch the stepping), with the default timeouts; the run paced
    to the wall clock (``--real-time``: it lasts its 6 s, longer than every timeout, however
    fast the machine): it completes, bitwise equal to a local run, and the load lasted until
    its end."""
    burn = "import time\nend = time.monotonic() + float(__import__('sys').argv[1])\n" \
        "while time.monotonic() < end: pass\n"  # fmt: skip
    burners: list[subprocess.Popen] = []
    try:
        dep = deployment(stop_time=STOP_LOADED, more=("--step", STEP_LOADED),
                         master=("--real-time", "1"))  # fmt: skip
        dep.stepping(rows=1)
        burners += [subprocess.Popen([sys.executable, "-c", burn, "300"]) for _ in range(8)]
        ends = dep.ended(["master", "trajectory", "crane"], 280)
        assert ends["master"][0] == 0, dep.log("master")
        assert all(ends[n][0] == 0 for n in ("trajectory", "crane")), dep.log("crane")
        assert all(b.poll() is None for b in burners)  # the load lasted the whole run
    finally:
        for b in burners:
            b.kill()
            b.wait()
    sc = load_scenario(SCENARIO).with_overrides(stop_time=float(STOP_LOADED),
                                                step=float(STEP_LOADED))  # fmt: skip
    local = run_local(sc, publish_every=0)
    assert local.ok, local.error
    np.testing.assert_array_equal(load_run(dep.out).data, local.data)


def test_a_node_hung_in_its_fmu_answers_its_hello(fixture_fmus, tmp_path, monkeypatch):  # noqa: F811
    """A node whose FMU hangs inside doStep still answers a hello: the master says it is
    stalled inside the step (not frozen, not cut off), naming its host and pid."""
    monkeypatch.setenv("COSIM_ZENOH_MODE", "peer")
    monkeypatch.setenv("COSIM_ZENOH_LISTEN", f"tcp/127.0.0.1:{free_port()}")
    monkeypatch.delenv("COSIM_ZENOH_CONNECT", raising=False)
    sc = loop_scenario(fixture_fmus, tmp_path, stop=1.0, hang_at=0.05)
    rec = run_distributed(sc, step_timeout=1.0)
    assert rec.status == "stalled" and rec.failed_component == "amp"
    assert re.fullmatch(r"component 'amp': no answer to step 5 \(t = 0\.05 s\) within 1 s; amp "
                        r"\(node on host \S+, pid \d+\) answers a hello: stalled inside the "
                        r"step", rec.error), rec.error  # fmt: skip
