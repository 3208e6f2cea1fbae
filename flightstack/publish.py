"""Setpoints and telemetry on the zenoh bus (``flightstack/<vehicle>/<signal>``) and live to
Foxglove (:class:`FoxgloveSink`).

Payload and session per ``cosim.bus`` (a batch of one: float64 time, float64 value), so ``cosim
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
import threading
import time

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


class Sinks(Sink):
    """Every tick to each of several sinks (zenoh and Foxglove at once)."""

    def __init__(self, sinks):
        self.sinks = list(sinks)

    def start_run(self, mode, frame) -> None:
        for s in self.sinks:
            s.start_run(mode, frame)

    def tick(self, mode, t, reference, ned, estimate) -> None:
        for s in self.sinks:
            s.tick(mode, t, reference, ned, estimate)

    def close(self) -> None:
        for s in self.sinks:
            s.close()


#: s of wall time between two pumps of the Foxglove server (the flight's loop only queues)
FOXGLOVE_PUMP = 0.05


def foxglove_values(mode: str, frame: LocalFrame, reference, estimate,
                    stale_after: float = STALE_AFTER) -> dict[str, float]:  # fmt: skip
    """One tick as the Foxglove server's columns (``component.variable``, mission frame, z up):
    ``reference.*`` (x, y, z, psi, velocities, accelerations), ``estimate.*`` (PX4's estimate:
    x, y, z, vx, vy, vz, psi, roll, pitch, yaw and the attitude as qw, qx, qy, qz: FLU body →
    mission frame, so the 3D view draws the vehicle there), ``truth.*`` (x, y, z: NaN without
    a truth), ``tracking.*`` (error_est, error_true) and ``flight.mode``
    (:data:`MODE_CODES`)."""
    from cosim.models.rotation import matrix_to_quat
    from flightstack.mission.rates import mission_attitude

    v = tick_values(mode, frame, reference, estimate, stale_after)
    out = {f"reference.{c}": v[f"{c}_ref"] for c in REFERENCE_COLUMNS}
    for c in ("x", "y", "z", "vx", "vy", "vz", "psi", "roll", "pitch", "yaw"):
        out[f"estimate.{c}"] = v[c]
    angles = (v["roll"], v["pitch"], v["yaw"])
    if all(math.isfinite(a) for a in angles):
        q = matrix_to_quat(mission_attitude(frame, *angles))
    else:
        q = (math.nan,) * 4
    for c, value in zip(("qw", "qx", "qy", "qz"), q, strict=True):
        out[f"estimate.{c}"] = float(value)
    for c in ("x", "y", "z"):
        out[f"truth.{c}"] = v[f"{c}_true"]
    out["tracking.error_est"], out["tracking.error_true"] = v["error_est"], v["error_true"]
    out["flight.mode"] = v["mode"]
    return out


class FoxgloveSink(Sink):
    """The flight served live to Foxglove: the server of ``cosim watch --foxglove``
    (:class:`cosim.viewers.live.Bridge`, fed directly, no bus), so the same channels —
    component topics (``/reference``, ``/estimate``, ``/truth``, ``/tracking``, ``/flight``),
    the vehicle's transform and 3D scene at PX4's estimate, the reference as a pose. Log time:
    s since the flight's first tick (monotonic; runs follow each other on it). Loopback by
    default; several viewers; a late viewer gets the history first."""

    def __init__(self, port: int = 8765, host: str = "127.0.0.1", vehicle: str = "px4",
                 stale_after: float = STALE_AFTER):  # fmt: skip
        from cosim.viewers.live import Bridge

        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ValueError(f"--port must be 0..65535, got {port!r}")
        self.run = check_vehicle_name(vehicle)
        self.bridge = Bridge(None, "", host=host, port=port, run=self.run)
        self.port, self.host = self.bridge.port, host
        self.frame: LocalFrame | None = None
        self.stale_after = stale_after
        self.t0: float | None = None
        self.last = -math.inf
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, name="flightstack-foxglove",
                                        daemon=True)  # fmt: skip
        self._thread.start()

    def _pump(self) -> None:
        while not self._stop.wait(FOXGLOVE_PUMP):
            self.bridge.pump()

    def start_run(self, mode, frame) -> None:
        self.frame = frame

    def tick(self, mode, t, reference, ned, estimate) -> None:
        if self.frame is None:
            return
        now = time.monotonic()
        if self.t0 is None:
            self.t0 = now
        ft = now - self.t0
        if ft <= self.last:  # the server's rows go out in time order
            return
        self.last = ft
        self.bridge.add(self.run, ft, foxglove_values(mode, self.frame, reference, estimate,
                                                      self.stale_after))  # fmt: skip

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.bridge.pump(flush=True)
        self.bridge.close()
