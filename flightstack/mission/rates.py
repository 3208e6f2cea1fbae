"""The ``rates`` setpoint mode's law: collective thrust and body rates for PX4's rate loop from
the reference (position … snap, ψ, ψ̇, ψ̈) and PX4's estimate (position, velocity, attitude).

It is the project's geometric SE(3) controller with the flatness feed-forward
(``fmus/controller/controller.c``, through :class:`cosim.models.controller.GeometricController`),
evaluated once per tick in the mission frame (z up), and its torque handed to PX4's rate loop
as a rate: the controller's attitude law is

    M = −k_R e_R − k_Ω (Ω − Ω_b) + Ω × JΩ − J (Ω̂ Ω_b − Ω̇_b),   Ω_b = RᵀR_d Ω_d,  Ω̇_b = RᵀR_d Ω̇_d

with Ω_d from the reference's jerk and Ω̇_d from its snap (``ctrl_reference_attitude``). A rate
loop of gain k_Ω (M = −k_Ω (Ω − Ω_cmd)) applies exactly that torque when

    Ω_cmd = Ω + M / k_Ω.

The controller is evaluated at Ω = 0 (the flight stack sends no body-rate estimate), so

    Ω_cmd = Ω_b − k_Ω⁻¹ k_R e_R + k_Ω⁻¹ J Ω̇_b

— the feed-forward rate from jerk, the attitude error, and the angular-acceleration term from
snap folded in as the controller's torque does (its gyroscopic and Coriolis terms, quadratic
in the rate, are left to PX4's rate loop, which has the measured rate). The collective thrust
is the controller's ``f = F · R e₃`` (its tilt limit = ``max_tilt``), normalised as PX4
expects: ``T = T_hover · f / (m g)``, ``T_hover`` = PX4's MPC_THR_HOVER (what
flightstack/px4/params.py tells PX4 for the co-simulated x500: m g / (n k_T ω_max²), with the
bridge's thrust model THR_MDL_FAC), clipped to [0, 1].

The handover (:meth:`RatesLaw.ramp_weight`, ``handover_ramp``): over a run's first T s the
feedback enters with the weight w = (1 − cos(π t / T)) / 2, the command blended from the law at
zero error (the reference's own rates and thrust) to the full law, and the thrust's start offset
to PX4's own thrust at the switch fading out with it, so the switch from PX4's position hold
asks for no correction step.

Frames: PX4's attitude is FRD body → NED; the mission frame's map to NED is the rotation
``Q`` of :class:`~flightstack.mission.frames.LocalFrame` (symmetric, its own inverse), so the
body's FLU axes in the mission frame are ``Q R_px4 diag(1, −1, −1)`` and the rates go to PX4 as
FRD ``(p, −q, −r)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.models.controller import ControllerParams, GeometricController, reference_attitude
from cosim.models.multirotor import Airframe, x500
from cosim.models.rotation import matrix_to_quat
from flightstack.mission.frames import LocalFrame

#: FLU body ↔ FRD body
FLU_FRD = np.diag([1.0, -1.0, -1.0])
#: SET_ATTITUDE_TARGET type mask: ignore the attitude quaternion (rates + thrust only)
ATTITUDE_IGNORE = 1 << 7


@dataclass(frozen=True)
class RateCommand:
    """One tick's command: body rates (rad/s) in PX4's FRD body frame and the normalised
    collective thrust (0..1), with the controller's thrust (N) and FLU rates for the record."""

    roll_rate: float
    pitch_rate: float
    yaw_rate: float
    thrust: float  # normalised, 0..1, as SET_ATTITUDE_TARGET carries it
    thrust_newton: float
    rates_flu: tuple[float, float, float]


def ned_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """PX4's attitude (FRD body → NED) of its ZYX Euler angles (rad)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])  # fmt: skip


def frame_rotation(frame: LocalFrame) -> np.ndarray:
    """The rotation ``Q`` of mission-frame vectors to NED (:meth:`LocalFrame.rotate_to_ned`)."""
    return np.column_stack([np.asarray(frame.rotate_to_ned(*e), dtype=float)
                            for e in np.eye(3)])  # fmt: skip


def mission_attitude(frame: LocalFrame, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The body's FLU axes in the mission frame (columns) of PX4's attitude."""
    q = frame_rotation(frame)
    return q.T @ ned_rotation(roll, pitch, yaw) @ FLU_FRD


@dataclass(frozen=True)
class RatesSettings:
    """The law's parameters.

    hover_thrust   PX4's MPC_THR_HOVER (normalised thrust at hover), read from PX4 at connect
    max_tilt_deg   tilt limit of the commanded thrust direction (the safety limits' tilt)
    max_rate_deg   limit of each commanded body rate (deg/s; PX4 1.15's MC_ROLLRATE_MAX 220)
    max_yaw_rate_deg  limit of the commanded yaw rate (the safety limits' yaw rate)
    handover_ramp  s over which the feedback (attitude and position error terms) is ramped in
                   at the start of a run (:meth:`RatesLaw.ramp_weight`); 0 = at once
    """

    hover_thrust: float
    max_tilt_deg: float = 45.0
    max_rate_deg: float = 220.0
    max_yaw_rate_deg: float = 90.0
    handover_ramp: float = 0.5

    def __post_init__(self):
        if not (math.isfinite(self.hover_thrust) and 0.05 <= self.hover_thrust <= 0.95):
            raise ValueError(f"hover_thrust must be in [0.05, 0.95], got {self.hover_thrust!r}")
        if not (0.0 < self.max_tilt_deg < 90.0):
            raise ValueError(f"max_tilt_deg must be in (0, 90), got {self.max_tilt_deg!r}")
        for name in ("max_rate_deg", "max_yaw_rate_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not (math.isfinite(self.handover_ramp) and 0.0 <= self.handover_ramp <= 10.0):
            raise ValueError(f"handover_ramp must be in [0, 10] s, got {self.handover_ramp!r}")


class RatesLaw:
    """The law of one run (the controller holds no state between ticks: no integral gain)."""

    def __init__(
        self,
        frame: LocalFrame,
        settings: RatesSettings,
        airframe: Airframe | None = None,
        params: ControllerParams | None = None,
    ):
        self.frame = frame
        self.settings = settings
        self.airframe = airframe if airframe is not None else x500()
        base = params if params is not None else ControllerParams()
        changes = {"k_i": (0.0, 0.0, 0.0), "max_tilt": math.radians(settings.max_tilt_deg)}
        self.params = ControllerParams(**{**base.as_dict(), **changes})
        self.controller = GeometricController(self.params, self.airframe)
        self.q = frame_rotation(frame)
        self.k_R = np.asarray(self.params.k_R)
        self.k_Omega = np.asarray(self.params.k_Omega)
        self.weight = self.airframe.mass * self.airframe.gravity

    def command_mission(self, reference, position, velocity, attitude, weight: float = 1.0,
                        start_offset: float = 0.0) -> RateCommand:  # fmt: skip
        """The command for a reference row (:data:`RATES_REFERENCE`: x, y, z, ψ, v, ψ̇, a, j,
        s, ψ̈ in the mission frame) and the state in the mission frame (position, velocity,
        the FLU body axes as the columns of ``attitude``).

        ``weight`` < 1 (the handover, :meth:`ramp_weight`): the feedback enters with that
        weight, ``Ω = Ω_ff + w (Ω_law − Ω_ff)``, ``f = f_ff + w (f_law − f_ff)``, where the
        feed-forward (Ω_ff, f_ff) is the law at zero error (the state on the reference, the
        attitude the reference's flatness attitude R_d): at w = 0 the command is the
        reference's own rates and thrust — at a hold, no rate and the hover thrust, what PX4's
        position loop was commanding — so the switch asks for no correction step.
        ``start_offset`` (N): PX4's own thrust at the switch less the feed-forward's then
        (:meth:`start_offset`), fading out with the same weight, ``f += (1 − w) Δ₀``: the
        thrust then starts from PX4's exactly (its hover-thrust estimate may differ from
        MPC_THR_HOVER)."""
        rates, f = self._law(reference, position, velocity, attitude)
        if weight < 1.0:
            r = [float(v) for v in reference]
            w = max(0.0, float(weight))
            ff_rates, ff_f = self._law(reference, r[0:3], r[4:7], self.reference_attitude(r))
            rates = ff_rates + w * (rates - ff_rates)
            f = ff_f + w * (f - ff_f) + (1.0 - w) * float(start_offset)
        return self._finish(rates, f)

    def start_offset(self, reference, thrust_px4: float) -> float:
        """Δ₀ (N) of :meth:`command_mission`: PX4's normalised thrust ``thrust_px4`` in newtons
        (``f = T m g / T_hover``, the law's own normalisation inverted) less the feed-forward
        thrust of ``reference`` (the run's first row); 0 when PX4's thrust is not known."""
        if not (math.isfinite(thrust_px4) and 0.0 < thrust_px4 <= 1.0):
            return 0.0
        r = [float(v) for v in reference]
        _, ff_f = self._law(reference, r[0:3], r[4:7], self.reference_attitude(r))
        return thrust_px4 * self.weight / self.settings.hover_thrust - ff_f

    def reference_attitude(self, reference) -> np.ndarray:
        """R_d of a reference row: the FLU body axes (columns, mission frame) of the flatness
        map (thrust direction a + g e₃, its derivatives j and s, ψ, ψ̇, ψ̈:
        ``ctrl_reference_attitude``)."""
        r = [float(v) for v in reference]
        g = self.airframe.gravity
        cols, _, _ = reference_attitude((r[8], r[9], r[10] + g), r[11:14], r[14:17], r[3], r[7],
                                        r[17])  # fmt: skip
        return np.column_stack([np.asarray(c, dtype=float) for c in cols])

    def ramp_weight(self, t: float) -> float:
        """The feedback's weight at run time ``t`` (s): ``(1 − cos(π t / T)) / 2`` over the
        handover ramp T (``handover_ramp``), 1 after it (and always with T = 0); its slope is
        zero at both ends, so the command's rate of change has no step there."""
        ramp = self.settings.handover_ramp
        if ramp <= 0.0 or t >= ramp:
            return 1.0
        if t <= 0.0:
            return 0.0
        return 0.5 * (1.0 - math.cos(math.pi * t / ramp))

    def _law(self, reference, position, velocity, attitude) -> tuple[np.ndarray, float]:
        """The controller's rates (FLU, rad/s: Ω_cmd = M / k_Ω at Ω = 0) and thrust (N)."""
        r = [float(v) for v in reference]
        qw, qx, qy, qz = matrix_to_quat(np.asarray(attitude, dtype=float))
        c = self.controller
        c.step(1e-3, x_ref=r[0], y_ref=r[1], z_ref=r[2], psi_ref=r[3], vx_ref=r[4],
               vy_ref=r[5], vz_ref=r[6], vpsi_ref=r[7], ax_ref=r[8], ay_ref=r[9], az_ref=r[10],
               jx_ref=r[11], jy_ref=r[12], jz_ref=r[13], sx_ref=r[14], sy_ref=r[15],
               sz_ref=r[16], apsi_ref=r[17],
               x=float(position[0]), y=float(position[1]), z=float(position[2]),
               vx=float(velocity[0]), vy=float(velocity[1]), vz=float(velocity[2]),
               qw=qw, qx=qx, qy=qy, qz=qz, p=0.0, q=0.0, r=0.0)  # fmt: skip
        out = c.outputs()
        torque = np.array([out["torque_x"], out["torque_y"], out["torque_z"]])
        return torque / self.k_Omega, float(out["thrust"])  # Ω_cmd = Ω + M / k_Ω at Ω = 0

    def _finish(self, rates: np.ndarray, f: float) -> RateCommand:
        """The limits (each rate, the yaw rate), the thrust normalised (T_hover f / (m g),
        clipped to [0, 1]) and the rates to PX4's FRD body."""
        s = self.settings
        lim = math.radians(s.max_rate_deg)
        rates = np.clip(rates, -lim, lim)
        ylim = math.radians(s.max_yaw_rate_deg)
        rates[2] = min(max(rates[2], -ylim), ylim)
        thrust = min(max(s.hover_thrust * f / self.weight, 0.0), 1.0)
        frd = FLU_FRD @ rates
        return RateCommand(float(frd[0]), float(frd[1]), float(frd[2]), thrust, f,
                           (float(rates[0]), float(rates[1]), float(rates[2])))  # fmt: skip

    def command(self, reference, estimate, weight: float = 1.0,
                start_offset: float = 0.0) -> RateCommand:  # fmt: skip
        """The command for a reference row and one tick's estimate
        (:data:`flightstack.mission.tracking.ESTIMATE_COLUMNS`: NED position, velocity, roll,
        pitch, yaw); ``weight`` and ``start_offset``: the handover's (:meth:`command_mission`)."""
        e = [float(v) for v in estimate]
        position = self.frame.position_from_ned(e[0], e[1], e[2])
        velocity = self.frame.rotate_from_ned(e[3], e[4], e[5])
        attitude = mission_attitude(self.frame, e[6], e[7], e[8])
        return self.command_mission(reference, [float(v) for v in position],
                                    [float(v) for v in velocity], attitude, weight,
                                    start_offset)  # fmt: skip


#: the columns of a rates reference row (mission frame): what the controller's reference
#: inputs take, in this order
RATES_REFERENCE = ("x", "y", "z", "psi", "vx", "vy", "vz", "vpsi", "ax", "ay", "az",
                   "jx", "jy", "jz", "sx", "sy", "sz", "apsi")  # fmt: skip


def rates_reference(derivatives: np.ndarray) -> np.ndarray:
    """Rows :data:`RATES_REFERENCE` of mission derivatives ``(7, 4, n)`` (orders 0..6 of x, y,
    z, ψ)."""
    d = np.asarray(derivatives, dtype=float)
    p, v, a, j, s = d[0], d[1], d[2], d[3], d[4]
    return np.column_stack([p[0], p[1], p[2], p[3], v[0], v[1], v[2], v[3], a[0], a[1], a[2],
                            j[0], j[1], j[2], s[0], s[1], s[2], a[3]])  # fmt: skip


def attitude_target_fields(command: RateCommand, target_system: int, target_component: int,
                           time_boot_ms: int = 0) -> dict:  # fmt: skip
    """The SET_ATTITUDE_TARGET fields (MAVLink names) of a command: body rates (rad/s, FRD)
    and thrust (0..1), the attitude quaternion ignored."""
    return {
        "time_boot_ms": int(time_boot_ms) & 0xFFFFFFFF,
        "target_system": int(target_system),
        "target_component": int(target_component),
        "type_mask": ATTITUDE_IGNORE,
        "q": [1.0, 0.0, 0.0, 0.0],
        "body_roll_rate": command.roll_rate,
        "body_pitch_rate": command.pitch_rate,
        "body_yaw_rate": command.yaw_rate,
        "thrust": command.thrust,
        "thrust_body": [0.0, 0.0, 0.0],
    }
