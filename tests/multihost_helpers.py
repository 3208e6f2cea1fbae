"""Network namespaces as hosts, and a deployment of a scenario over them with the identities
of ``cosim bus certs`` (tests/test_multihost.py, tests/test_buscerts.py).

``Hosts``: one namespace per host, each with a veth into a bridge namespace, addresses only
inside those namespaces (nothing on the machine's own interfaces), every name under the
prefix ``cosimmh<pid>``; ``close`` (also on any failure while making them) ends every process
left inside and removes the namespaces, which takes their veths and the bridge with them.
Namespaces of an earlier run whose process is gone are removed first."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

PREFIX = "cosimmh"
#: the hosts' network: inside the namespaces only
SUBNET = "10.251.{}.{}"


def netns_unavailable() -> str | None:
    """Why this machine cannot make network namespaces here (None: it can)."""
    if shutil.which("ip") is None:
        return "no `ip` (iproute2) on PATH"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = f"{PREFIX}{os.getpid()}probe"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"`ip netns add` fails here: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def require_netns() -> None:
    """Skip (saying why) without namespaces, except under CI=true, where CI (root, iproute2
    installed by .ci/run) must run these tests: there it fails."""
    reason = netns_unavailable()
    if reason is None:
        return
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"CI=true but the network-namespace tests cannot run: {reason}")
    pytest.skip(reason)


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run(["ip", *args], capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {proc.stderr.strip()}")
    return proc


def _namespaces() -> list[str]:
    out = _ip("netns", "list", check=False).stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def _remove_namespace(name: str) -> None:
    pids = _ip("netns", "pids", name, check=False).stdout.split()
    for pid in pids:
        try:
            os.kill(int(pid), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass
    _ip("netns", "del", name, check=False)


def clean_leftovers() -> list[str]:
    """Remove the namespaces of earlier runs of these tests whose process is gone."""
    removed = []
    for name in _namespaces():
        m = re.match(rf"^{PREFIX}(\d+)-", name)
        if not m:
            continue
        pid = int(m.group(1))
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)
            continue  # that run is still going
        except ProcessLookupError:
            pass
        except PermissionError:
            continue
        _remove_namespace(name)
        removed.append(name)
    return removed


class Hosts:
    """Namespaces ``<prefix>-<host>`` on one bridge; ``address(host)`` inside them."""

    def __init__(self, names: list[str], net: int = 0, tag: str = "lab"):
        self.prefix = f"{PREFIX}{os.getpid()}-{tag}"
        self.bridge = f"{self.prefix}-br"
        self.names = list(names)
        self.net = net
        self.procs: list[subprocess.Popen] = []
        self.made: list[str] = []
        try:
            self._make()
        except BaseException:
            self.close()
            raise

    def ns(self, host: str) -> str:
        return f"{self.prefix}-{host}"

    def address(self, host: str) -> str:
        return SUBNET.format(self.net, 1 + self.names.index(host))

    def _make(self) -> None:
        _ip("netns", "add", self.bridge)
        self.made.append(self.bridge)
        _ip("-n", self.bridge, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.bridge, "link", "set", "br0", "up")
        for i, host in enumerate(self.names):
            ns = self.ns(host)
            _ip("netns", "add", ns)
            self.made.append(ns)
            # the pair is made inside the namespaces: it never exists on the host's side
            _ip("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name", f"p{i}",
                "netns", self.bridge)  # fmt: skip
            _ip("-n", self.bridge, "link", "set", f"p{i}", "master", "br0", "up")
            _ip("-n", ns, "addr", "add", f"{self.address(host)}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "link", "set", "lo", "up")

    def popen(self, host: str, cmd: list[str], log: Path, **kw) -> subprocess.Popen:
        """``cmd`` in the namespace of ``host``, stdout and stderr into ``log``."""
        with open(log, "wb") as out:
            proc = subprocess.Popen(
                ["ip", "netns", "exec", self.ns(host), *cmd],
                stdout=out, stderr=subprocess.STDOUT, start_new_session=True, **kw,
            )  # fmt: skip
        self.procs.append(proc)
        return proc

    def run(self, host: str, cmd: list[str], timeout: float, **kw) -> subprocess.CompletedProcess:
        return subprocess.run(["ip", "netns", "exec", self.ns(host), *cmd], capture_output=True,
                              text=True, timeout=timeout, **kw)  # fmt: skip

    def close(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
        for name in reversed(self.made):
            _remove_namespace(name)
        self.made.clear()

    def leftovers(self) -> list[str]:
        return [n for n in _namespaces() if n.startswith(self.prefix + "-")]


def cosim(*args: str) -> list[str]:
    return [sys.executable, "-m", "cosim.cli", *args]


def router_cmd(config: Path) -> list[str]:
    return [sys.executable, "-m", "cosim.bus", "router", "--zenoh-config", str(config)]


def intruder_cmd(*args: str) -> list[str]:
    return [sys.executable, str(Path(__file__).with_name("bus_intruder.py")), *args]


def wait_line(log: Path, pattern: str, proc: subprocess.Popen, timeout: float = 60.0) -> str:
    """The first line of ``log`` matching ``pattern``; fails when ``proc`` ends first or after
    ``timeout`` s."""
    deadline = time.monotonic() + timeout
    rx = re.compile(pattern)
    while time.monotonic() < deadline:
        text = log.read_text(errors="replace") if log.exists() else ""
        for line in text.splitlines():
            if rx.search(line):
                return line
        if proc.poll() is not None:
            pytest.fail(f"{proc.args[-3:]} ended ({proc.returncode}) before {pattern!r}: {text}")
        time.sleep(0.05)
    pytest.fail(f"no line matching {pattern!r} in {log} within {timeout:g} s")


def wait_exit(proc: subprocess.Popen, timeout: float, what: str) -> int:
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{what} did not end within {timeout:g} s")


def counts(log: Path) -> dict:
    """The JSON line an intruder prints at its end."""
    for line in reversed(log.read_text().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise AssertionError(f"no counts in {log}: {log.read_text()}")
