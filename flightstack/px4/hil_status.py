"""What PX4 says about itself during a ``flightstack hil`` flight with scenario events: a
listener on PX4's GCS link (PX4 SITL sends it to udp :data:`flightstack.px4.params.GCS_PORT` on
this host; the offboard flight uses the onboard link, 14540) that writes every message of
interest to a JSON-lines file, one object per line with the monotonic time it arrived
(``t_wall``, s: the clock the bridge records per co-simulated step, ``px4.wall_clock``):

- ``ESTIMATOR_STATUS`` (asked for at 5 Hz with MAV_CMD_SET_MESSAGE_INTERVAL): the EKF's
  ``flags`` (ESTIMATOR_STATUS_FLAGS: attitude, velocity, position solutions, GPS glitch,
  accelerometer error, ...) and its innovation test ratios;
- ``STATUSTEXT``: PX4's messages, among them its failure detector's and failsafe's;
- ``HEARTBEAT`` when the system status (MAV_STATE: standby, active, critical, emergency),
  the armed flag or the mode changes;
- ``SYS_STATUS`` when the sensors' health bits change.

:mod:`flightstack.report.hil_events` reads the file back.
"""

from __future__ import annotations

import json
import os
import pathlib
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

#: the rate ESTIMATOR_STATUS is asked for [Hz]
ESTIMATOR_RATE = 5.0
ESTIMATOR_STATUS_ID = 230


class StatusListener:
    """Listens on udp ``port`` of 127.0.0.1 (PX4's GCS link) until :meth:`stop`, writing to
    ``path`` (see the module docstring)."""

    def __init__(self, path: pathlib.Path, port: int | None = None):
        from flightstack.px4.params import GCS_PORT

        self.path = pathlib.Path(path)
        self.port = GCS_PORT if port is None else int(port)
        self.count = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._conn = None
        self._error: str | None = None

    def start(self) -> StatusListener:
        from cosim._extras import need

        mavutil = need("pymavlink.mavutil", "px4")
        self._conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{self.port}", source_system=254, source_component=191
        )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._thread = threading.Thread(target=self._run, name="px4-status", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> str | None:
        """Stop listening; the error that ended the listener early, if any."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self._conn is not None:
            self._conn.close()
        return self._error

    def __enter__(self) -> StatusListener:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        asked = False
        last: dict[str, tuple] = {}
        try:
            with open(self.path, "a", encoding="utf-8") as f:
                while not self._stop.is_set():
                    msg = self._conn.recv_match(blocking=True, timeout=0.2)
                    if msg is None:
                        continue
                    kind = msg.get_type()
                    if kind == "HEARTBEAT" and not asked:
                        self._ask(msg.get_srcSystem(), msg.get_srcComponent())
                        asked = True
                    row = _row(kind, msg)
                    if row is None:
                        continue
                    key = row.pop("_key", None)
                    if key is not None:  # only changes
                        if last.get(kind) == key:
                            continue
                        last[kind] = key
                    row = {"t_wall": time.monotonic(), "type": kind, **row}
                    f.write(json.dumps(row) + "\n")
                    f.flush()
                    self.count += 1
        except Exception as exc:  # noqa: BLE001 - named in hil.json, the flight goes on
            self._error = f"{type(exc).__name__}: {exc}"

    def _ask(self, system: int, component: int) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL (511) for ESTIMATOR_STATUS."""
        self._conn.mav.command_long_send(system, component, 511, 0, ESTIMATOR_STATUS_ID,
                                         1e6 / ESTIMATOR_RATE, 0, 0, 0, 0, 0)  # fmt: skip


def _row(kind: str, msg) -> dict | None:
    if kind == "ESTIMATOR_STATUS":
        return {"flags": int(msg.flags), "vel_ratio": msg.vel_ratio,
                "pos_horiz_ratio": msg.pos_horiz_ratio, "pos_vert_ratio": msg.pos_vert_ratio,
                "mag_ratio": msg.mag_ratio, "hagl_ratio": msg.hagl_ratio,
                "pos_horiz_accuracy": msg.pos_horiz_accuracy}  # fmt: skip
    if kind == "STATUSTEXT":
        text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode(errors="replace")
        return {"severity": int(msg.severity), "text": text.rstrip("\x00")}
    if kind == "HEARTBEAT":
        if msg.get_srcComponent() != 1:  # the autopilot's, not a camera's or gimbal's
            return None
        armed = bool(msg.base_mode & 128)
        key = (int(msg.system_status), armed, int(msg.custom_mode))
        return {"system_status": key[0], "armed": armed, "custom_mode": key[2], "_key": key}
    if kind == "SYS_STATUS":
        key = (int(msg.onboard_control_sensors_present), int(msg.onboard_control_sensors_enabled),
               int(msg.onboard_control_sensors_health))  # fmt: skip
        return {"present": key[0], "enabled": key[1], "health": key[2], "_key": key}
    return None
