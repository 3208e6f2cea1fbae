"""Setpoints and telemetry on the zenoh bus: ``flightstack/<vehicle>/<signal>``.

Payload and session per ``cosim.bus`` (16 bytes: float64 time, float64 value), so ``cosim
watch`` shows a flight like a co-simulation. Signals, all in the mission frame (z up, m, rad):
the reference ``x_ref, y_ref, z_ref, psi_ref, vx_ref, vy_ref, vz_ref, vpsi_ref, ax_ref, ay_ref,
az_ref``; the estimate ``x, y, z, psi, vx, vy, vz`` and ``roll, pitch, yaw`` (PX4's attitude);
``error`` (3-D position error, m) and ``mode`` (0 = pva, 1 = pv, 2 = p, 3 = pvay). The time is
the run's time since its first setpoint.
"""

from __future__ import annotations

import math

from flightstack.adapter import Sink
from flightstack.frames import LocalFrame
from flightstack.setpoints import REFERENCE_COLUMNS

MODE_CODES = {"pva": 0.0, "pv": 1.0, "p": 2.0, "pvay": 3.0}


def check_vehicle_name(name: str) -> str:
    if not isinstance(name, str) or not name or any(c in name for c in "/*$?# "):
        raise ValueError(
            f"vehicle must be a non-empty key chunk without / * $ ? # or spaces, got {name!r}"
        )
    return name


def tick_values(mode: str, frame: LocalFrame, reference, estimate) -> dict[str, float]:
    """The signals of one tick (see the module docstring)."""
    values = {f"{c}_ref": float(v) for c, v in zip(REFERENCE_COLUMNS, reference, strict=True)}
    n, e, d, vn, ve, vd, roll, pitch, yaw = (float(v) for v in estimate[:9])
    x, y, z = (float(v) for v in frame.position_from_ned(n, e, d))
    vx, vy, vz = (float(v) for v in frame.rotate_from_ned(vn, ve, vd))
    values.update(
        x=x,
        y=y,
        z=z,
        vx=vx,
        vy=vy,
        vz=vz,
        roll=roll,
        pitch=pitch,
        yaw=yaw,
        psi=float(frame.yaw_from_ned(yaw)) if math.isfinite(yaw) else math.nan,
    )
    values["error"] = math.sqrt(
        (x - values["x_ref"]) ** 2 + (y - values["y_ref"]) ** 2 + (z - values["z_ref"]) ** 2
    )
    values["mode"] = MODE_CODES[mode]
    return values


class ZenohSink(Sink):
    """Publishes every tick through ``cosim.bus.SignalPublisher``."""

    def __init__(self, vehicle: str = "px4", session=None, config=None):
        from cosim.bus import SignalPublisher, open_session

        self.prefix = f"flightstack/{check_vehicle_name(vehicle)}"
        self._own = session is None
        self.session = open_session(config) if session is None else session
        self.publisher = SignalPublisher(self.session, self.prefix)
        self.frame: LocalFrame | None = None

    def start_run(self, mode, frame) -> None:
        self.frame = frame

    def tick(self, mode, t, reference, ned, estimate) -> None:
        if self.frame is None:
            return
        self.publisher.publish(t, tick_values(mode, self.frame, reference, estimate))

    def close(self) -> None:
        self.publisher.close()
        if self._own:
            self.session.close()
