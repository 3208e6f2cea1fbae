"""A sweep whose only worker is on another host: a Dask scheduler in one network namespace, a
worker in another, joined by a veth pair whose addresses exist only inside the two namespaces;
the driver (`cosim sweep --scheduler`) runs in the scheduler's namespace. The FMUs reach the
worker through Dask (the worker is started with nothing but this package's Python). The case
table must equal, bit for bit, the one a local cluster gives.

Needs root and iproute2 (`ip netns`); skipped with the reason otherwise — except under
CI=true, where it must run (CI runs as root with iproute2)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import wait_for

from cosim.sweep.store import RUN_COLUMNS, read_cases

VARY = ["--vary", "motor_*.R_e=0.08:0.12:3", "--vary", "body.mass=1.9,2.1"]
STOP = "0.5"


def _why_not() -> str | None:
    if shutil.which("ip") is None:
        return "iproute2 ('ip') is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    if probe.returncode != 0:
        return f"'ip netns' does not work here: {probe.stderr.strip()}"
    return None


@pytest.fixture
def namespaces():
    reason = _why_not()
    if reason:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but: {reason}")
        pytest.skip(reason)
    pid = os.getpid()
    a, b = f"cosim-sw{pid}-a", f"cosim-sw{pid}-b"
    va, vb = f"csa{pid}"[:15], f"csb{pid}"[:15]
    net = f"10.{100 + pid % 100}.{(pid // 100) % 250}"
    addr_a, addr_b = f"{net}.1", f"{net}.2"
    procs: list[subprocess.Popen] = []

    def ip(*args):
        subprocess.run(["ip", *args], check=True, capture_output=True, text=True)

    try:
        ip("netns", "add", a)
        ip("netns", "add", b)
        ip("link", "add", va, "type", "veth", "peer", "name", vb)
        ip("link", "set", va, "netns", a)
        ip("link", "set", vb, "netns", b)
        for ns, dev, addr in ((a, va, addr_a), (b, vb, addr_b)):
            ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            ip("-n", ns, "link", "set", dev, "up")
            ip("-n", ns, "link", "set", "lo", "up")
        yield {"a": a, "b": b, "addr_a": addr_a, "addr_b": addr_b, "procs": procs}
    finally:
        for p in procs:  # our own processes only, by their process group
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                    p.wait(timeout=20)
                except (ProcessLookupError, subprocess.TimeoutExpired):
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait(timeout=20)
        for ns in (a, b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        subprocess.run(["ip", "link", "del", va], capture_output=True)  # if never moved


def test_worker_in_another_namespace_gives_the_local_clusters_table(namespaces, tmp_path):
    ns = namespaces
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False",
           "DASK_TEMPORARY_DIRECTORY": str(tmp_path / "dask")}
    sched_file = tmp_path / "scheduler.json"
    log_s = open(tmp_path / "scheduler.log", "w")
    log_w = open(tmp_path / "worker.log", "w")
    scheduler = subprocess.Popen(
        ["ip", "netns", "exec", ns["a"], sys.executable, "-m", "distributed.cli.dask_scheduler",
         "--host", ns["addr_a"], "--port", "0", "--no-dashboard", "--scheduler-file",
         str(sched_file)], stdout=log_s, stderr=subprocess.STDOUT, start_new_session=True,
        env=env, cwd=tmp_path)  # fmt: skip
    ns["procs"].append(scheduler)

    def address():
        try:
            return json.loads(sched_file.read_text())["address"]
        except (OSError, ValueError, KeyError):
            return None

    wait_for(lambda: address() or scheduler.poll() is not None, timeout=60,
             what="the scheduler's address file")  # fmt: skip
    assert scheduler.poll() is None, (tmp_path / "scheduler.log").read_text()
    addr = address()
    assert addr.startswith(f"tcp://{ns['addr_a']}:")
    work = tmp_path / "worker"  # the worker's own folder: nothing of the checkout there
    work.mkdir()
    worker = subprocess.Popen(
        ["ip", "netns", "exec", ns["b"], sys.executable, "-m", "distributed.cli.dask_worker",
         addr, "--host", ns["addr_b"], "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
         "--local-directory", str(work)], stdout=log_w, stderr=subprocess.STDOUT,
        start_new_session=True, env=env, cwd=work)  # fmt: skip
    ns["procs"].append(worker)
    wait_for(lambda: f"tcp://{ns['addr_b']}:" in (tmp_path / "worker.log").read_text()
             and "Registered to" in (tmp_path / "worker.log").read_text()
             or worker.poll() is not None, timeout=90, what="the worker to register")  # fmt: skip
    assert worker.poll() is None, (tmp_path / "worker.log").read_text()

    remote = tmp_path / "remote"
    drive = subprocess.run(
        ["ip", "netns", "exec", ns["a"], sys.executable, "-m", "cosim.cli", "sweep", "quad_cube",
         *VARY, "--stop-time", STOP, "--scheduler", addr, "--out", str(remote), "--no-progress",
         "--no-plots"], capture_output=True, text=True, timeout=600, env=env)  # fmt: skip
    assert drive.returncode == 0, drive.stderr
    local = tmp_path / "local"
    subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", "quad_cube", *VARY, "--stop-time",
                    STOP, "--workers", "2", "--out", str(local), "--no-progress", "--no-plots"],
                   check=True, capture_output=True, timeout=600)  # fmt: skip
    t_remote, t_local = read_cases(remote), read_cases(local)
    assert t_remote.num_rows == t_local.num_rows == 6
    keep = [n for n in t_local.column_names if n not in RUN_COLUMNS]
    assert t_remote.select(keep).equals(t_local.select(keep))  # bitwise: float64 compared exactly
    workers = set(t_remote.column("worker").to_pylist())
    assert workers and all(w.startswith(f"tcp://{ns['addr_b']}:") for w in workers), workers
    meta = json.loads((remote / "sweep.json").read_text())
    assert meta["cluster"]["kind"] == "scheduler" and meta["cluster"]["address"] == addr
    assert set(t_remote.column("status").to_pylist()) == {"ok"}
    assert Path(remote / "summary.md").is_file()
