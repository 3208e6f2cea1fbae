"""A sweep whose only worker is on another host: a Dask scheduler in one network namespace, a
worker in another, joined by a veth pair whose addresses exist only inside the two namespaces;
the driver (`cosim sweep --scheduler tls://… --dask-security FILE.yaml`) runs in the
scheduler's namespace. Every connection is TLS with certificates of a CA made for the test (the
scheduler's, the worker's, the driver's, as docs/sweep.md describes). The FMUs reach the worker
through Dask (the worker is started with nothing but this package's Python). The case table
must equal, bit for bit, the one a local cluster gives.

The namespaces are tests/multihost_helpers.py's ``Hosts``. Needs root and iproute2 (`ip
netns`); skipped with the reason otherwise — except under CI=true, where it must run (CI runs
as root with iproute2)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import wait_for
from multihost_helpers import Hosts, clean_leftovers, require_netns, wait_line

from cosim.sweep.store import RUN_COLUMNS, read_cases

VARY = ["--vary", "motor_*.R_e=0.08:0.12:3", "--vary", "body.mass=1.9,2.1"]
STOP = "0.5"


@pytest.fixture
def hosts():
    """Two namespaces on one bridge (``tests/multihost_helpers.Hosts``: addresses only inside
    them, names with this process's pid), removed at the end whatever happens — a SIGTERM of
    the test run included."""
    require_netns()
    clean_leftovers()

    def terminated(signum, frame):  # SIGTERM of the test run: the finally below still runs
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, terminated)
    lab = Hosts(["scheduler", "worker"], net=20, tag="sweep")
    try:
        yield lab
    finally:
        lab.close()
        signal.signal(signal.SIGTERM, previous)
        assert lab.leftovers() == []


def dask_ca(folder: Path) -> dict[str, list[str]]:
    """A CA and a certificate signed by it for each role (P-256, one day; keys 0600): the
    ``--tls-*`` flags of ``dask scheduler`` and ``dask worker``; ``folder/dask.yaml`` is the
    driver's Dask configuration (``--dask-security``)."""
    import datetime

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.UTC)

    def name(text):
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, text)])

    def write(stem, key, cert):
        (folder / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        key_path = folder / f"{stem}.key"
        key_path.touch(mode=0o600)
        key_path.write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                               serialization.PrivateFormat.PKCS8,
                                               serialization.NoEncryption()))  # fmt: skip

    def build(subject, key, issuer, issuer_key, ca, usages):
        b = (x509.CertificateBuilder().subject_name(name(subject)).issuer_name(name(issuer))
             .public_key(key.public_key()).serial_number(x509.random_serial_number())
             .not_valid_before(now - datetime.timedelta(minutes=5))
             .not_valid_after(now + datetime.timedelta(days=1))
             .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True))
        if usages:
            b = b.add_extension(x509.ExtendedKeyUsage(usages), critical=False)
        return b.sign(issuer_key, hashes.SHA256())  # fmt: skip

    folder.mkdir(mode=0o700)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    write("ca", ca_key, build("sweep test CA", ca_key, "sweep test CA", ca_key, True, None))
    both = [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
    for role, usages in (("scheduler", both), ("worker", both),
                         ("client", [ExtendedKeyUsageOID.CLIENT_AUTH])):  # fmt: skip
        key = ec.generate_private_key(ec.SECP256R1())
        write(role, key, build(f"sweep {role}", key, "sweep test CA", ca_key, False, usages))
    (folder / "dask.yaml").write_text(
        "distributed:\n  comm:\n    tls:\n      ca-file: ca.pem\n"
        "      client:\n        cert: client.pem\n        key: client.key\n")  # fmt: skip
    return {role: ["--protocol", "tls", "--tls-ca-file", str(folder / "ca.pem"), "--tls-cert",
                   str(folder / f"{role}.pem"), "--tls-key", str(folder / f"{role}.key")]
            for role in ("scheduler", "worker")}  # fmt: skip


def test_worker_in_another_namespace_gives_the_local_clusters_table(hosts, tmp_path):
    addr_s, addr_w = hosts.address("scheduler"), hosts.address("worker")
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False",
           "DASK_TEMPORARY_DIRECTORY": str(tmp_path / "dask")}
    tls = dask_ca(tmp_path / "tls")
    sched_file = tmp_path / "scheduler.json"
    scheduler = hosts.popen("scheduler", [
        sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", addr_s, "--port", "0",
        "--no-dashboard", *tls["scheduler"], "--scheduler-file", str(sched_file)],
        tmp_path / "scheduler.log", env=env, cwd=tmp_path)  # fmt: skip

    def address():
        try:
            return json.loads(sched_file.read_text())["address"]
        except (OSError, ValueError, KeyError):
            return None

    wait_for(lambda: address() or scheduler.poll() is not None, timeout=60,
             what="the scheduler's address file")  # fmt: skip
    assert scheduler.poll() is None, (tmp_path / "scheduler.log").read_text()
    addr = address()
    assert addr.startswith(f"tls://{addr_s}:")
    work = tmp_path / "worker"  # the worker's own folder: nothing of the checkout there
    work.mkdir()
    worker = hosts.popen("worker", [
        sys.executable, "-m", "distributed.cli.dask_worker", addr, "--host", addr_w,
        "--nthreads", "1", "--nworkers", "1", "--no-dashboard", *tls["worker"],
        "--local-directory", str(work)],
        tmp_path / "worker.log", env=env, cwd=work)  # fmt: skip
    wait_line(tmp_path / "worker.log", "Registered to", worker, timeout=90)

    remote = tmp_path / "remote"
    drive = hosts.run("scheduler", [
        sys.executable, "-m", "cosim.cli", "sweep", "quad_cube", *VARY, "--stop-time", STOP,
        "--scheduler", addr, "--dask-security", str(tmp_path / "tls" / "dask.yaml"), "--out",
        str(remote), "--no-progress", "--no-plots"], timeout=600,
        env=env)  # fmt: skip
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
    assert workers and all(w.startswith(f"tls://{addr_w}:") for w in workers), workers
    meta = json.loads((remote / "sweep.json").read_text())
    assert meta["cluster"]["kind"] == "scheduler" and meta["cluster"]["address"] == addr
    assert meta["cluster"]["security"].startswith("tls (--dask-security ")
    assert set(t_remote.column("status").to_pylist()) == {"ok"}
    assert Path(remote / "summary.md").is_file()
