"""In-process closed loop: reference trajectory → geometric controller → (BLDC motors) → body.

The reference implementation of the chain the co-simulation builds from FMUs; used by the
tests and reports to measure tracking. Every component is stepped with the same fixed step
``dt`` and zero-order-held signals, in the order controller, motors, body (the controller sees
the body state at the start of the step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .bldc import BldcMotor, BldcParams
from .controller import ControllerParams, GeometricController
from .multirotor import Airframe, MultirotorBody, x500


@dataclass(frozen=True)
class TrackingResult:
    #: sample times [s] (start of each step) and body state there
    t: np.ndarray
    position: np.ndarray  # (3, N)
    reference: np.ndarray  # (3, N)
    yaw: np.ndarray
    yaw_reference: np.ndarray
    rotor_speed: np.ndarray  # (n, N) applied to the body
    saturated_steps: int

    @property
    def position_error(self) -> np.ndarray:
        return np.linalg.norm(self.position - self.reference, axis=0)

    @property
    def rms_position_error(self) -> float:
        return float(math.sqrt(np.mean(self.position_error**2)))

    @property
    def max_position_error(self) -> float:
        return float(np.max(self.position_error))


def reference_inputs(d: np.ndarray) -> dict[str, float]:
    """Controller reference inputs from one column (7, 4) of trajectory derivatives."""
    names = {"x": 0, "y": 1, "z": 2}
    out = {}
    for a, i in names.items():
        out[f"{a}_ref"] = float(d[0, i])
        out[f"v{a}_ref"] = float(d[1, i])
        out[f"a{a}_ref"] = float(d[2, i])
        out[f"j{a}_ref"] = float(d[3, i])
        out[f"s{a}_ref"] = float(d[4, i])
    out["psi_ref"] = float(d[0, 3])
    out["vpsi_ref"] = float(d[1, 3])
    out["apsi_ref"] = float(d[2, 3])
    return out


def simulate_tracking(
    trajectory,
    dt: float = 2e-3,
    *,
    airframe: Airframe | None = None,
    controller: ControllerParams | None = None,
    motor: BldcParams | None = None,
    body_airframe: Airframe | None = None,
    duration: float | None = None,
) -> TrackingResult:
    """Fly ``trajectory`` (axes x, y, z, psi) closed loop. ``motor``: BLDC parameters in ESC
    mode for every rotor (None = ideal rotors, ω = ω_ref). ``body_airframe``: the simulated
    body when it differs from the controller's model ``airframe`` (model mismatch)."""
    if tuple(trajectory.axes) != ("x", "y", "z", "psi"):
        raise ValueError(f"trajectory axes must be ('x', 'y', 'z', 'psi'), got {trajectory.axes}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    af = airframe if airframe is not None else x500()
    body = MultirotorBody(body_airframe if body_airframe is not None else af)
    ctl = GeometricController(controller, af)
    n_rot = af.n_rotors
    motors = None
    if motor is not None:
        if motor.mode != 1:
            raise ValueError("motor.mode must be 1 (ESC speed loop) in the closed loop")
        motors = [BldcMotor(motor.with_(omega0=af.hover_omega())) for _ in range(n_rot)]
    T = trajectory.duration + 1.0 if duration is None else duration
    n = int(round(T / dt))
    t = np.arange(n) * dt
    D = trajectory.derivatives(t)
    d0 = D[:, :, 0]
    body.set_state(x=d0[0, 0], y=d0[0, 1], z=d0[0, 2])
    q0 = math.cos(d0[0, 3] / 2), math.sin(d0[0, 3] / 2)
    body.set_state(qw=q0[0], qz=q0[1])
    pos = np.empty((3, n))
    yaw = np.empty(n)
    rot = np.empty((n_rot, n))
    sat = 0
    names = ctl.state_names
    for k in range(n):
        o = body.outputs()
        pos[:, k] = (o["x"], o["y"], o["z"])
        yaw[k] = o["yaw"]
        ctl.step(dt, **reference_inputs(D[:, :, k]), **{s: o[s] for s in names})
        co = ctl.outputs()
        sat += co["saturated"] > 0.5
        if motors is not None:
            w = []
            for i, m in enumerate(motors):
                m.step(dt, omega_ref=co[f"omega_ref_{i + 1}"])
                w.append(m.omega)
        else:
            w = [co[f"omega_ref_{i + 1}"] for i in range(n_rot)]
        rot[:, k] = w
        body.step(dt, **{f"omega_{i + 1}": w[i] for i in range(n_rot)})
    return TrackingResult(t, pos, D[0, :3].copy(), yaw, D[0, 3].copy(), rot, int(sat))
