"""Sweeps across hosts when a host fails: the Dask scheduler killed mid-sweep (the driver says so
in one line within 10 s and exits, the cases done are in the table, `--resume` with a new
scheduler completes it to the table an uninterrupted sweep gives), a worker host's link cut
mid-sweep (its tasks go to the other worker, the table is complete), and a worker whose
`cosim` is another version refused as it joins, in one line.

Hosts are network namespaces on one bridge (tests/multihost_helpers.py's ``Hosts``, as
tests/test_multihost.py uses them), every connection TLS with the certificates of
tests/test_sweep_netns.py's ``dask_ca``. Marked ``netns``: needs root and iproute2, skipped
with the reason otherwise (under CI=true it must run)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import wait_for
from multihost_helpers import Hosts, clean_leftovers, cosim, require_netns, wait_exit, wait_line
from test_sweep_netns import dask_ca

from cosim.sweep.store import RUN_COLUMNS, read_cases

pytestmark = pytest.mark.netns

#: how long the scheduler waits for a silent worker (Dask's default is 5 minutes; a cut host
#: says nothing, so this is how long its tasks wait before they go to another worker)
WORKER_TTL = "6s"
#: Dask's connect timeout (default 30 s): the scheduler's attempt to restart the silent worker
#: through its nanny, on the cut host too, waits this long before it removes the worker
CONNECT_TIMEOUT = "5s"


@pytest.fixture
def lab(request, tmp_path):
    """Namespaces ``scheduler`` (the scheduler and the driver), ``a`` and ``b`` (workers),
    removed at the end whatever happens (a SIGTERM of the test run included), and the test's
    TLS material."""
    require_netns()
    clean_leftovers()

    def terminated(signum, frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, terminated)
    hosts = Hosts(["scheduler", "a", "b"], net=21, tag="sweeph")
    try:
        yield Lab(hosts, tmp_path)
    finally:
        hosts.close()
        signal.signal(signal.SIGTERM, previous)
        assert hosts.leftovers() == []


class Lab:
    def __init__(self, hosts: Hosts, tmp: Path):
        self.hosts, self.tmp = hosts, tmp
        self.tls = dask_ca(tmp / "tls")
        self.security = str(tmp / "tls" / "dask.yaml")
        self.env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False",
                    "DASK_TEMPORARY_DIRECTORY": str(tmp / "dask"),
                    "DASK_DISTRIBUTED__SCHEDULER__WORKER_TTL": WORKER_TTL,
                    "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": CONNECT_TIMEOUT}  # fmt: skip
        self.n = 0

    def scheduler(self) -> tuple[subprocess.Popen, str]:
        self.n += 1
        file, log = self.tmp / f"scheduler-{self.n}.json", self.tmp / f"scheduler-{self.n}.log"
        proc = self.hosts.popen("scheduler", [
            sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
            self.hosts.address("scheduler"), "--port", "0", "--no-dashboard",
            *self.tls["scheduler"], "--scheduler-file", str(file)], log, env=self.env,
            cwd=self.tmp)  # fmt: skip

        def address():
            try:
                return json.loads(file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                return None

        wait_for(lambda: address() or proc.poll() is not None, timeout=60,
                 what="the scheduler's address file")  # fmt: skip
        assert proc.poll() is None, log.read_text()
        return proc, address()

    def worker(self, host: str, address: str, name: str, env: dict | None = None,
               ready: str | None = "Registered to") -> subprocess.Popen:  # fmt: skip
        work = self.tmp / f"worker-{name}"  # the worker's own folder, nothing of the checkout
        work.mkdir()
        log = self.tmp / f"worker-{name}.log"
        proc = self.hosts.popen(host, [
            sys.executable, "-m", "distributed.cli.dask_worker", address, "--host",
            self.hosts.address(host), "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
            *self.tls["worker"], "--local-directory", str(work)], log, env=env or self.env,
            cwd=work)  # fmt: skip
        if ready:
            wait_line(log, ready, proc, timeout=90)
        return proc

    def sweep(self, address: str, *args: str, log: str = "driver") -> subprocess.Popen:
        return self.hosts.popen("scheduler", cosim(
            "sweep", *args, "--scheduler", address, "--dask-security", self.security,
            "--no-progress", "--no-plots"), self.tmp / f"{log}.log", env=self.env)  # fmt: skip

    def local(self, *args: str) -> Path:
        """The same sweep on a local cluster of this host: the uninterrupted table."""
        out = self.tmp / "local"
        subprocess.run(cosim("sweep", *args, "--workers", "2", "--out", str(out),
                             "--no-progress", "--no-plots"),
                       check=True, capture_output=True, timeout=600)  # fmt: skip
        return out


def same_table(a: Path, b: Path) -> None:
    ta, tb = read_cases(a), read_cases(b)
    keep = [n for n in tb.column_names if n not in RUN_COLUMNS]
    assert ta.num_rows == tb.num_rows
    assert ta.select(keep).equals(tb.select(keep))  # bitwise: float64 compared exactly


def rows_on_disk(folder: Path) -> int:
    import pyarrow.parquet as pq

    parts = sorted((folder / "cases.parquet").glob("part-*.parquet"))
    return sum(pq.read_metadata(p).num_rows for p in parts)


def test_scheduler_killed_mid_sweep_then_resumed_with_a_new_scheduler(lab):
    sweep = ["quad_cube", "--vary", "motor_*.R_e=0.08:0.12", "--samples", "200",
             "--seed", "3", "--stop-time", "2"]  # fmt: skip
    sched, address = lab.scheduler()
    lab.worker("a", address, "a1")
    out = lab.tmp / "remote"
    driver = lab.sweep(address, *sweep, "--out", str(out))
    wait_for(
        lambda: (
            (out / "cases.parquet").is_dir() and rows_on_disk(out) > 0 or driver.poll() is not None
        ),
        timeout=120,
        what="the first rows on disk",
    )
    assert driver.poll() is None, "the sweep ended before the scheduler was killed"
    os.killpg(sched.pid, signal.SIGKILL)
    killed = time.monotonic()
    code = wait_exit(driver, 10.0, "the driver after its scheduler was killed")
    took = time.monotonic() - killed
    text = (lab.tmp / "driver.log").read_text()
    assert code == 1, text
    lines = [ln for ln in text.splitlines() if "went away" in ln]
    assert len(lines) == 1 and f"the scheduler at {address} went away" in lines[0], text
    assert "Traceback" not in text
    done = read_cases(out)
    assert 0 < done.num_rows < 200 and set(done.column("status").to_pylist()) == {"ok"}
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["status"] == "failed" and "went away" in meta["error"]

    _, address2 = lab.scheduler()  # a new scheduler, a new worker
    lab.worker("b", address2, "b1")
    resumed = lab.sweep(address2, "--resume", str(out), log="resume")
    assert wait_exit(resumed, 300, "the resumed sweep") == 0, (lab.tmp / "resume.log").read_text()
    same_table(out, lab.local(*sweep))
    print(f"driver ended {took:.2f} s after the scheduler's kill, {done.num_rows} rows kept")


def test_a_cut_worker_host_and_a_worker_of_another_version(lab):
    sweep = ["quad_cube", "--vary", "motor_*.R_e=0.08:0.12", "--samples", "150",
             "--seed", "5", "--stop-time", "2"]  # fmt: skip
    _, address = lab.scheduler()
    lab.worker("a", address, "a1")
    lab.worker("b", address, "b1")
    # a third worker whose cosim is another version: the installed one with another number
    other = lab.tmp / "other"
    other.mkdir()
    (other / "sitecustomize.py").write_text(
        "import cosim\ncosim.__version__ = '0.0.0+another'\n")  # fmt: skip
    env = {**lab.env, "PYTHONPATH": os.pathsep.join(
        [str(other), *filter(None, [os.environ.get("PYTHONPATH")])])}  # fmt: skip
    out = lab.tmp / "remote"
    driver = lab.sweep(address, *sweep, "--out", str(out))
    wait_for(
        lambda: (
            (out / "cases.parquet").is_dir() and rows_on_disk(out) > 0 or driver.poll() is not None
        ),
        timeout=120,
        what="the first rows on disk",
    )
    odd = lab.worker("a", address, "odd", env=env, ready=None)
    assert driver.poll() is None, "the sweep ended before the host was cut"
    subprocess.run(["ip", "-n", lab.hosts.ns("b"), "link", "set", "eth0", "down"], check=True)
    try:
        code = wait_exit(driver, 300, "the sweep with worker b's host cut")
    finally:
        subprocess.run(["ip", "-n", lab.hosts.ns("b"), "link", "set", "eth0", "up"], check=True)
    text = (lab.tmp / "driver.log").read_text()
    assert code == 0, text
    refused = [ln for ln in text.splitlines() if "refused" in ln]
    assert len(refused) == 1, text
    assert "it runs cosim 0.0.0+another, the driver " in refused[0], refused
    assert refused[0].startswith(f"worker tls://{lab.hosts.address('a')}:")
    assert wait_exit(odd, 30, "the refused worker") is not None  # it closed itself
    table = read_cases(out)
    assert table.num_rows == 150 and set(table.column("status").to_pylist()) == {"ok"}
    workers = table.column("worker").to_pylist()
    a_host, b_host = (f"tls://{lab.hosts.address(h)}:" for h in ("a", "b"))
    assert all(w.startswith((a_host, b_host)) for w in workers), set(workers)
    assert any(w.startswith(a_host) for w in workers)
    assert refused[0].split()[1] not in workers  # the refused worker ran nothing
    same_table(out, lab.local(*sweep))
