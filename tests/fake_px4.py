"""A stand-in for PX4 SITL's simulator side (simulator_mavlink), written with pymavlink, to test
the px4_bridge FMU without PX4.

Like PX4 it connects as a TCP client to the bridge's port (retrying until the bridge
listens), sends one HEARTBEAT and MAV_CMD_SET_MESSAGE_INTERVAL for HIL_STATE_QUATERNION, and
answers every HIL_SENSOR (id 0) with one HIL_ACTUATOR_CONTROLS whose time_usec is that
HIL_SENSOR's, except for the first ``boot`` messages (PX4's controllers are not running yet).
The motor outputs come from ``policy(time_s, sensor) -> (controls, armed)``. ``stop_after``
replies: it stays connected but answers no more (a stalled PX4); ``close_after``: it closes the
connection (a PX4 that stopped). Everything received is kept for the test to check.
"""

from __future__ import annotations

import os
import socket
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

#: what PX4 1.15 asks for on connecting: HIL_STATE_QUATERNION every 5 ms
TRUTH_INTERVAL_US = 5000


class _Sink:
    def __init__(self, sock: socket.socket):
        self.sock = sock

    def write(self, data: bytes) -> None:
        self.sock.sendall(data)


def hover(u: float = 0.0, arm_at: float = 0.0):
    """A policy: disarmed until ``arm_at`` s of PX4 time, then all four motors at ``u``."""

    def policy(t: float, sensor) -> tuple[list[float], bool]:
        armed = t >= arm_at
        return ([u] * 4 if armed else [0.0] * 4), armed

    return policy


class FakePx4:
    def __init__(
        self,
        port: int,
        policy=None,
        boot: int = 5,
        stop_after: int | None = None,
        close_after: int | None = None,
        connect_timeout: float = 60.0,
    ):
        self.port, self.policy = port, policy or hover()
        self.boot, self.stop_after, self.close_after = boot, stop_after, close_after
        self.connect_timeout = connect_timeout
        self.sensors: list = []  # HIL_SENSOR messages
        self.gps: list = []
        self.truth: list = []
        self.heartbeats = 0
        self.replies = 0
        self.error: BaseException | None = None
        self.connected = threading.Event()
        self.done = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-px4", daemon=True)

    def start(self) -> FakePx4:
        self._thread.start()
        return self

    def stop(self, timeout: float = 10.0) -> None:
        self._stop.set()
        self._thread.join(timeout)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _connect(self) -> socket.socket:
        deadline = time.monotonic() + self.connect_timeout
        while not self._stop.is_set():
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            try:
                s.connect(("127.0.0.1", self.port))
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                return s
            except OSError:
                s.close()
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.01)  # PX4 retries its connect, too
        raise RuntimeError("stopped before connecting")

    def _run(self) -> None:
        try:
            sock = self._connect()
        except BaseException as exc:  # noqa: BLE001 - reported to the test
            self.error = exc
            self.done.set()
            return
        self.connected.set()
        mav = mavlink.MAVLink(_Sink(sock), srcSystem=1, srcComponent=1)
        mav.robust_parsing = True
        try:
            mav.heartbeat_send(2, 12, 0, 0, 3)
            mav.command_long_send(0, 0, 511, 0, 115, TRUTH_INTERVAL_US, 0, 0, 0, 0, 0)
            sock.settimeout(0.2)
            answered = 0
            while not self._stop.is_set():
                try:
                    data = sock.recv(65536)
                except TimeoutError:
                    continue
                if not data:
                    break  # the bridge went away
                for m in mav.parse_buffer(data) or []:
                    kind = m.get_type()
                    if kind == "HEARTBEAT":
                        self.heartbeats += 1
                    elif kind == "HIL_GPS":
                        self.gps.append(m)
                    elif kind == "HIL_STATE_QUATERNION":
                        self.truth.append(m)
                    elif kind == "HIL_SENSOR":
                        self.sensors.append(m)
                        if len(self.sensors) <= self.boot:
                            continue
                        if self.close_after is not None and answered >= self.close_after:
                            sock.close()
                            return
                        if self.stop_after is not None and answered >= self.stop_after:
                            continue
                        controls, armed = self.policy(m.time_usec * 1e-6, m)
                        mav.hil_actuator_controls_send(
                            m.time_usec, list(controls) + [0.0] * (16 - len(controls)),
                            1 | (128 if armed else 0), 1,
                        )  # fmt: skip
                        answered += 1
                        self.replies = answered
        except BaseException as exc:  # noqa: BLE001
            self.error = exc
        finally:
            try:
                sock.close()
            except OSError:
                pass
            self.done.set()


def free_port() -> int:
    """A TCP port free on the loopback right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
