"""Inverse dynamics of the multirotor by differential flatness (Mellinger & Kumar 2011).

From the flat outputs x, y, z, ψ and their derivatives up to pop (order 6) to, exactly and
vectorised over time:

* thrust direction ``t = a + g e₃ (+ (d/m) v for an isotropic linear drag d)``, collective
  thrust ``f = m |t|`` and its first two derivatives;
* attitude ``R = [b₁ b₂ b₃]``: ``b₃ = t/|t|``, ``b₂ = b₃ × b₁c/|·|``, ``b₁ = b₂ × b₃`` with
  ``b₁c = (cos ψ, sin ψ, 0)`` (the construction the controller uses); quaternion, ZYX Euler;
* body rates ``Ω = vee(RᵀṘ)`` and their derivatives up to Ω⃛;
* body torques ``τ = J Ω̇ + Ω × J Ω`` with τ̇, τ̈;
* rotor speeds from the allocation ``ω_i² = M⁺ [f, τ]`` with ω̇_i, ω̈_i (this is why pop must
  be continuous: ω̈ depends on it);
* through the BLDC model (eqs. 4-6, 3): current ``i = (J ω̇ + γ ω + K_d ω²)/K_τ``,
  ``di/dt = (J ω̈ + (γ + 2 K_d ω) ω̇)/K_τ`` (eq. 6), voltage ``v = L di/dt + R i + K_b ω``.

All derivatives are computed with derivative jets (:mod:`cosim.models.jets`, Leibniz rule), so
there is no numerical differentiation. (The paper's eq. 2 has velocities where accelerations
belong; this is the standard map.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import jets
from .bldc import BldcParams
from .mixer import Mixer
from .multirotor import Airframe, x500
from .rotation import matrix_to_quat, quat_to_euler


@dataclass(frozen=True)
class FlatState:
    """Inverse-dynamics result; arrays over time (last axis N)."""

    #: collective thrust f [N] and its derivatives [N/s], [N/s²]
    thrust: np.ndarray
    thrust_dot: np.ndarray
    thrust_ddot: np.ndarray
    #: rotation matrices body-to-world, shape (N, 3, 3)
    rotation: np.ndarray
    #: quaternion (qw, qx, qy, qz), shape (4, N)
    quaternion: np.ndarray
    #: ZYX Euler angles [rad]
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    #: body rates Ω (3, N) [rad/s], Ω̇ [rad/s²], Ω̈ [rad/s³]
    body_rates: np.ndarray
    body_acceleration: np.ndarray
    body_jerk: np.ndarray
    #: body torques τ (3, N) [N m] and derivatives
    torque: np.ndarray
    torque_dot: np.ndarray
    torque_ddot: np.ndarray
    #: rotor speeds ω (n, N) [rad/s], ω̇ [rad/s²], ω̈ [rad/s³]
    rotor_speed: np.ndarray
    rotor_acceleration: np.ndarray
    rotor_jerk: np.ndarray
    #: motor current i [A], di/dt [A/s], voltage v [V], load torque τ_L [N m], power v·i [W]
    #: (None when no motor parameters were given)
    current: np.ndarray | None = None
    current_dot: np.ndarray | None = None
    voltage: np.ndarray | None = None
    load_torque: np.ndarray | None = None
    power: np.ndarray | None = None

    def feasible(self, airframe: Airframe, motor: BldcParams | None = None) -> np.ndarray:
        """Per-time boolean: every rotor inside [omega_min, omega_max] (and, with a motor,
        |voltage| within v_supply)."""
        w = self.rotor_speed
        ok = np.all((w >= airframe.omega_min) & (w <= airframe.omega_max), axis=0)
        if motor is not None and self.voltage is not None:
            ok &= np.all(np.abs(self.voltage) <= motor.v_supply, axis=0)
        return ok


def _check_derivs(derivs) -> np.ndarray:
    d = np.asarray(derivs, dtype=float)
    if d.ndim == 2:
        d = d[:, :, None]
    if d.ndim != 3 or d.shape[0] < 7 or d.shape[1] != 4:
        raise ValueError(
            "derivs must have shape (7, 4, N): orders 0..6 (position..pop) of the axes "
            f"(x, y, z, psi); got {d.shape}"
        )
    if not np.all(np.isfinite(d[:7])):
        raise ValueError("derivs must be finite")
    return d[:7]


def thrust_vector_jet(derivs, airframe: Airframe) -> np.ndarray:
    """Jet (5, 3, N) of ``t = a + g e₃ + (d/m) v`` (orders: acceleration ... pop)."""
    d = _check_derivs(derivs)
    drag = airframe.drag
    if not drag[0] == drag[1] == drag[2]:
        raise ValueError(
            f"flatness needs an isotropic drag (drag[0] == drag[1] == drag[2]); got {drag!r}"
        )
    t = d[2:7, :3].copy()
    t[0, 2] += airframe.gravity
    if drag[0]:
        t += drag[0] / airframe.mass * d[1:6, :3]
    return t


def attitude_jet(t_jet: np.ndarray, psi_jet: np.ndarray) -> np.ndarray:
    """Jet of R as columns: shape (K, 3 [column b1,b2,b3], 3 [component], N)."""
    b3, _ = jets.normalize(t_jet)
    s, c = jets.sin_cos(psi_jet)
    b1c = np.stack([c, s, np.zeros_like(c)], axis=1)
    b2, _ = jets.normalize(jets.cross(b3, b1c))
    b1 = jets.cross(b2, b3)
    return np.stack([b1, b2, b3], axis=1)


def body_rate_jet(r_jet: np.ndarray) -> np.ndarray:
    """Jet (K-1, 3, N) of Ω = (b₃·ḃ₂, b₁·ḃ₃, b₂·ḃ₁) from the jet of R (columns)."""
    b1, b2, b3 = r_jet[:, 0], r_jet[:, 1], r_jet[:, 2]
    db1, db2, db3 = jets.derivative(b1), jets.derivative(b2), jets.derivative(b3)
    return np.stack([jets.dot(b3, db2), jets.dot(b1, db3), jets.dot(b2, db1)], axis=1)


def inverse_dynamics(
    derivs, airframe: Airframe | None = None, motor: BldcParams | None = None
) -> FlatState:
    """The flatness map. ``derivs``: array (7, 4, N) — orders 0..6 (position, velocity, ...,
    pop) of the axes (x, y, z, ψ), exactly what
    ``MultiAxisTrajectory.derivatives(t)`` returns for axes (x, y, z, psi). ``motor``: BLDC
    parameters for the current/voltage outputs (default none)."""
    af = airframe if airframe is not None else x500()
    d = _check_derivs(derivs)
    t_jet = thrust_vector_jet(d, af)  # orders 0..4
    if np.any(np.linalg.norm(t_jet[0], axis=0) <= 1e-9):
        raise ValueError("trajectory demands zero thrust (free fall) somewhere: no attitude")
    psi_jet = d[0:5, 3]
    r_jet = attitude_jet(t_jet, psi_jet)  # orders 0..4
    om = body_rate_jet(r_jet)  # orders 0..3
    J = np.asarray(af.inertia)[:, None]
    dom = jets.derivative(om)  # orders 0..2
    Jom = om * J[None]
    tau = dom * J[None] + jets.cross(om[:3], Jom[:3])
    f = af.mass * jets.sqrt(jets.dot(t_jet[:3], t_jet[:3]))  # orders 0..2
    wrench = np.concatenate([f[:, None], tau], axis=1)  # (3, 4, N)
    mixer = Mixer(af)
    w2 = np.einsum("ij,kjn->kin", mixer.pinv, wrench)  # (3, n, N)
    if np.any(w2[0] <= 0.0):
        raise ValueError("trajectory demands a negative squared rotor speed somewhere")
    w = jets.sqrt(w2)
    R = np.moveaxis(r_jet[0], -1, 0).transpose(0, 2, 1)  # (N, comp, col)
    quat = np.array([matrix_to_quat(m) for m in R]).T
    eul = np.array([quat_to_euler(tuple(q)) for q in quat.T]).T
    extra = {}
    if motor is not None:
        Jm = motor.inertia
        i = (Jm * w[1] + motor.gamma_M * w[0] + motor.K_d * w[0] * np.abs(w[0])) / motor.K_tau
        di = (Jm * w[2] + (motor.gamma_M + 2.0 * motor.K_d * np.abs(w[0])) * w[1]) / motor.K_tau
        v = motor.L_e * di + motor.R_e * i + motor.K_b * w[0]
        extra = dict(
            current=i,
            current_dot=di,
            voltage=v,
            load_torque=motor.J_R * w[1] + motor.K_d * w[0] * np.abs(w[0]),
            power=v * i,
        )
    return FlatState(
        thrust=f[0],
        thrust_dot=f[1],
        thrust_ddot=f[2],
        rotation=R,
        quaternion=quat,
        roll=eul[0],
        pitch=eul[1],
        yaw=eul[2],
        body_rates=om[0],
        body_acceleration=om[1],
        body_jerk=om[2],
        torque=tau[0],
        torque_dot=tau[1],
        torque_ddot=tau[2],
        rotor_speed=w[0],
        rotor_acceleration=w[1],
        rotor_jerk=w[2],
        **extra,
    )


def from_trajectory(trajectory, t, airframe: Airframe | None = None,
                    motor: BldcParams | None = None) -> FlatState:  # fmt: skip
    """:func:`inverse_dynamics` of a ``MultiAxisTrajectory`` with axes (x, y, z, psi) at the
    times ``t``."""
    axes = tuple(trajectory.axes)
    if axes != ("x", "y", "z", "psi"):
        raise ValueError(f"trajectory axes must be ('x', 'y', 'z', 'psi'), got {axes!r}")
    return inverse_dynamics(trajectory.derivatives(np.asarray(t, dtype=float)), airframe, motor)
