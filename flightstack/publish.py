"""Setpoints and telemetry on the zenoh bus: ``flightstack/<vehicle>/<signal>``.

Payload and session per ``cosim.bus`` (16 bytes: float64 time, float64 value), so ``cosim
watch`` shows a flight like a co-simulation. Signals, all in the mission frame (z up, m, rad):
the reference ``x_ref, y_ref, z_ref, psi_ref, vx_ref, vy_ref, vz_ref, vpsi_ref, ax_ref, ay_ref,
az_ref``; PX4's estimate ``x, y, z, psi, vx, vy, vz`` and ``roll, pitch, yaw`` (PX4's
attitude); the true position ``x_true, y_true, z_true`` (NaN without a ground truth);
``error_est`` (3-D position error against PX4's estimate, m), ``error_true`` (against the
simulator's true position, m), both NaN on a stale tick (see flightstack.mission.tracking),
and ``mode`` (0 = pva, 1 = pv, 2 = p, 3 = pvay, 4 = rates). The time is the run's time since
its first setpoint.
"""

from __future__ import annotations

import math

from flightstack.mission.frames import LocalFrame
from flightstack.mission.setpoints import REFERENCE_COLUMNS
from flightstack.mission.tracking import STALE_AFTER, derived
from flightstack.offboard.outputs import Sink

MODE_CODES = {"pva": 0.0, "pv": 1.0, "p": 2.0, "pvay": 3.0, "rates": 4.0}


def check_vehicle_name(name: str) -> str:
    if not isinstance(name, str) or not name or any(c in name for c in "/*$?# "):
        raise ValueError(
            f"vehicle must be a non-empty key chunk without / * $ ? # or spaces, got {name!r}"
        )
    return name


def tick_values(
    mode: str, frame: LocalFrame, reference, estimate, stale_after: float = STALE_AFTER
) -> dict[str, float]:
    """The signals of one tick (see the module docstring)."""
    values = {f"{c}_ref": float(v) for c, v in zip(REFERENCE_COLUMNS, reference, strict=True)}
    d = {k: float(v[0]) for k, v in derived(frame, reference, estimate, stale_after).items()}
    roll, pitch, yaw = (float(v) for v in estimate[6:9])
    values.update(
        x=d["x_est"],
        y=d["y_est"],
        z=d["z_est"],
        vx=d["vx_est"],
        vy=d["vy_est"],
        vz=d["vz_est"],
        roll=roll,
        pitch=pitch,
        yaw=yaw,
        psi=d["psi_est"] if math.isfinite(yaw) else math.nan,
        x_true=d["x_true"],
        y_true=d["y_true"],
        z_true=d["z_true"],
        error_est=d["error_est"],
        error_true=d["error_true"],
    )
    values["mode"] = MODE_CODES[mode]
    return values


class ZenohSink(Sink):
    """Publishes every tick through ``cosim.bus.SignalPublisher``."""

    def __init__(
        self, vehicle: str = "px4", session=None, config=None, stale_after: float = STALE_AFTER
    ):
        from cosim.bus import SignalPublisher, open_session

        self.prefix = f"flightstack/{check_vehicle_name(vehicle)}"
        self._own = session is None
        self.session = open_session(config) if session is None else session
        self.publisher = SignalPublisher(self.session, self.prefix)
        self.frame: LocalFrame | None = None
        self.stale_after = stale_after

    def start_run(self, mode, frame) -> None:
        self.frame = frame

    def tick(self, mode, t, reference, ned, estimate) -> None:
        if self.frame is None:
            return
        values = tick_values(mode, self.frame, reference, estimate, self.stale_after)
        self.publisher.publish(t, values)

    def close(self) -> None:
        self.publisher.close()
        if self._own:
            self.session.close()
