"""`python -m cosim.bus router` ends on SIGTERM / SIGINT whichever of its threads the kernel
hands the signal to (cosim/bus.py, ``serve_router``).

A signal sent to a process goes to any thread that does not block it. zenoh's threads (app,
net, acceptor, tx, rx) block nothing; when one of them takes the signal, Python's handler is
only flagged, and it runs once the main thread executes bytecode again. A main thread
blocked in ``Event.wait()`` never did: under load (the suite on two workers) a test's
``terminate()`` then waited its 30 s for a router that never ended. Here the signal is sent
to one of zenoh's threads on purpose (``tgkill``), which made that router hang every time."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from multihost_helpers import wait_line

from cosim.bus import free_port

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="thread-directed signals (tgkill) are Linux's"
)

#: the tgkill system call's number on x86-64 and aarch64
SYS_TGKILL = {"x86_64": 234, "aarch64": 131}.get(os.uname().machine)


def _router(tmp_path: Path, *args: str) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / "router.log"
    cmd = [sys.executable, "-m", "cosim.bus", "router", "--listen",
           f"tcp/127.0.0.1:{free_port()}", *args]  # fmt: skip
    with open(log, "wb") as f:
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT)
    wait_line(log, "listening on", proc)
    return proc, log


def _ended(proc: subprocess.Popen, what: str, timeout: float = 30.0) -> int:
    """The exit code; a router still running after ``timeout`` s is killed and the test
    fails (no process is left behind)."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        pytest.fail(f"the router did not end within {timeout:g} s of {what}")


@pytest.mark.skipif(SYS_TGKILL is None, reason=f"no tgkill number known for {os.uname().machine}")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_taken_by_one_of_zenohs_threads_ends_the_router(tmp_path, sig):
    proc, log = _router(tmp_path)
    try:
        tasks = Path(f"/proc/{proc.pid}/task")
        threads = sorted(int(t) for t in os.listdir(tasks) if int(t) != proc.pid)
        assert threads, "the router runs zenoh's threads beside its main thread"
        tid = threads[0]
        name = (tasks / str(tid) / "comm").read_text().strip()
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.syscall(SYS_TGKILL, proc.pid, tid, int(sig)) != 0:
            pytest.fail(f"tgkill({proc.pid}, {tid}): {os.strerror(ctypes.get_errno())}")
        assert _ended(proc, f"{sig.name} to its thread {name!r}") == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_the_router_ends_after_seconds_and_on_a_plain_sigterm(tmp_path):
    proc, log = _router(tmp_path, "--seconds", "0.5")
    assert _ended(proc, "--seconds 0.5") == 0, log.read_text()
    proc, log = _router(tmp_path)
    proc.terminate()
    assert _ended(proc, "SIGTERM to the process") == 0, log.read_text()
