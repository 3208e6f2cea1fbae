"""6-DOF multirotor rigid body (quaternion attitude), quad-X and hexa-X airframes.

World frame x, y horizontal, z up; body frame x forward, y left, z up along the thrust.
Equations (rotor speeds ω_i held over a step, rotor dynamics in :mod:`cosim.models.bldc`):

    ṗ = v
    m v̇ = R e₃ k_T Σ ω_i|ω_i| - m g e₃ - R D Rᵀ v          (D = diag(drag), linear drag)
    q̇ = ½ q ⊗ (0, Ω)
    J Ω̇ = τ - Ω × J Ω,   τ = (Σ k_T y_i ω_i², -Σ k_T x_i ω_i², -Σ s_i k_Q ω_i²)

Integration: classical RK4 with sub-steps of at most ``max_substep`` (default 1 ms), the
quaternion renormalised after every sub-step. Gyroscopic rotor effects and blade flapping are
neglected. The default airframe is PX4's x500 (Gazebo model).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from math import isfinite

import numpy as np

from . import _validate as V
from .bldc import X500_MOMENT_CONSTANT, X500_MOTOR_CONSTANT
from .mixer import Mixer
from .rotation import euler_to_quat, quat_to_euler, quat_to_matrix

GRAVITY = 9.81

#: rotor azimuths (deg, counter-clockwise from body x, body frame FLU) and spins (+1 = CCW
#: seen from above) in PX4's motor order
LAYOUTS: dict[str, tuple[tuple[float, ...], tuple[int, ...]]] = {
    # PX4 quad X: 1 front-right CCW, 2 back-left CCW, 3 front-left CW, 4 back-right CW
    "quad_x": ((-45.0, 135.0, 45.0, -135.0), (1, 1, -1, -1)),
    # PX4 hexa X: 1 right CW, 2 left CCW, 3 front-left CW, 4 back-right CCW,
    # 5 front-right CCW, 6 back-left CW
    "hexa_x": ((-90.0, 90.0, 30.0, -150.0, -30.0, 150.0), (-1, 1, -1, 1, 1, -1)),
}


@dataclass(frozen=True)
class Airframe:
    """Multirotor airframe parameters (SI). Defaults: PX4's x500 Gazebo model
    (PX4-gazebo-models, ``models/x500_base/model.sdf`` and ``models/x500/model.sdf``)."""

    #: total mass [kg]; x500 base_link mass 2.0
    mass: float = 2.0
    #: principal inertia (Ixx, Iyy, Izz) [kg m²]; x500 base_link 0.02167, 0.02167, 0.04
    inertia: tuple[float, float, float] = (0.02166666666666667, 0.02166666666666667, 0.04)
    #: centre-to-rotor distance [m]; x500 rotors at (±0.174, ±0.174) → 0.174·√2
    arm_length: float = 0.174 * math.sqrt(2.0)
    #: thrust coefficient [N s²]: x500 motorConstant
    k_T: float = X500_MOTOR_CONSTANT
    #: reaction-torque coefficient [N m s²] = momentConstant · motorConstant of the x500
    k_Q: float = X500_MOMENT_CONSTANT * X500_MOTOR_CONSTANT
    #: "quad_x" or "hexa_x" (PX4 motor order, see LAYOUTS)
    layout: str = "quad_x"
    #: rotor spins (+1 CCW seen from above, -1 CW); empty = the layout's default
    spin: tuple[int, ...] = ()
    #: rotor azimuths [deg], counter-clockwise from body x; empty = the layout's default
    rotor_angles_deg: tuple[float, ...] = ()
    #: linear drag coefficients along body x, y, z [N s/m] (0 = no drag)
    drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: rotor speed range [rad/s]; x500 maxRotVelocity 1000, a 10 % idle
    omega_min: float = 100.0
    omega_max: float = 1000.0
    #: gravity [m/s²]
    gravity: float = GRAVITY
    #: initial position [m] and yaw [rad] used by ``reset()``
    x0: float = 0.0
    y0: float = 0.0
    z0: float = 0.0
    yaw0: float = 0.0
    #: longest RK4 sub-step [s]
    max_substep: float = 1.0e-3
    #: free-form provenance note
    source: str = field(default="PX4 x500 Gazebo model", compare=False)

    def __post_init__(self) -> None:
        V.positive("mass", self.mass)
        object.__setattr__(self, "inertia", V.vector("inertia", self.inertia, 3, kind=V.positive))
        for name in ("arm_length", "k_T", "gravity", "max_substep", "omega_max"):
            V.positive(name, getattr(self, name))
        V.non_negative("k_Q", self.k_Q)
        V.non_negative("omega_min", self.omega_min)
        if not self.omega_min < self.omega_max:
            raise ValueError(
                f"omega_min must be < omega_max, got {self.omega_min!r} >= {self.omega_max!r}"
            )
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {sorted(LAYOUTS)}, got {self.layout!r}")
        angles, spins = LAYOUTS[self.layout]
        n = len(angles)
        if not self.spin:
            object.__setattr__(self, "spin", spins)
        if not self.rotor_angles_deg:
            object.__setattr__(self, "rotor_angles_deg", angles)
        if len(self.spin) != n or any(s not in (1, -1) for s in self.spin):
            raise ValueError(f"spin must be {n} values, each +1 or -1, got {self.spin!r}")
        object.__setattr__(self, "spin", tuple(int(s) for s in self.spin))
        object.__setattr__(
            self, "rotor_angles_deg", V.vector("rotor_angles_deg", self.rotor_angles_deg, n)
        )
        object.__setattr__(self, "drag", V.vector("drag", self.drag, 3, kind=V.non_negative))
        for name in ("x0", "y0", "z0", "yaw0"):
            V.finite(name, getattr(self, name))
        for name in ("mass", "arm_length", "k_T", "k_Q", "omega_min", "omega_max", "gravity",
                     "x0", "y0", "z0", "yaw0", "max_substep"):  # fmt: skip
            object.__setattr__(self, name, float(getattr(self, name)))

    @property
    def n_rotors(self) -> int:
        return len(self.spin)

    def rotor_positions(self) -> np.ndarray:
        """Rotor positions (n, 2) in the body frame [m]."""
        a = np.radians(np.asarray(self.rotor_angles_deg))
        return self.arm_length * np.stack([np.cos(a), np.sin(a)], axis=1)

    def hover_omega(self) -> float:
        """Rotor speed [rad/s] of hover (equal speeds, symmetric layouts)."""
        return math.sqrt(self.mass * self.gravity / (self.n_rotors * self.k_T))

    def as_dict(self) -> dict:
        return asdict(self)

    def with_(self, **changes) -> Airframe:
        return replace(self, **changes)


def x500(**changes) -> Airframe:
    """PX4's x500 quadrotor (Gazebo model values), optionally modified."""
    return Airframe(**changes)


def hexa_x500(**changes) -> Airframe:
    """A hexa-X built from x500 parts: same arms and propellers (k_T, k_Q) and six of them;
    mass 2.4 kg (two more motor/arm/ESC sets ≈ 0.2 kg each) and inertia scaled accordingly
    (Ixx = Iyy = 0.026, Izz = 0.048 kg m²). Derived, not an official PX4 model."""
    base = dict(mass=2.4, inertia=(0.026, 0.026, 0.048), layout="hexa_x",
                source="x500 parts in hexa-X (derived)")  # fmt: skip
    base.update(changes)
    return Airframe(**base)


class MultirotorBody:
    """The rigid body. ``step(dt, omega_1=..., ..., omega_n=...)``, ``outputs()``."""

    state_names = ("x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r")

    def __init__(self, airframe: Airframe | None = None) -> None:
        self.airframe = airframe if airframe is not None else x500()
        if not isinstance(self.airframe, Airframe):
            raise ValueError("airframe must be an Airframe")
        self.mixer = Mixer(self.airframe)
        af = self.airframe
        self.input_names = tuple(f"omega_{i + 1}" for i in range(af.n_rotors))
        self.output_names = (
            "x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz",
            "roll", "pitch", "yaw", "p", "q", "r",
        )  # fmt: skip
        self._ixx, self._iyy, self._izz = af.inertia
        self._input_index = {name: i for i, name in enumerate(self.input_names)}
        #: columns (k_T, k_T y_i, -k_T x_i, -s_i k_Q) of the mixer matrix, plain floats
        self._mix_columns = tuple(tuple(col) for col in self.mixer.matrix.T.tolist())
        self._rhs = self._make_deriv()
        self.reset()

    def reset(self) -> None:
        af = self.airframe
        q = euler_to_quat(0.0, 0.0, af.yaw0)
        self.state = [af.x0, af.y0, af.z0, 0.0, 0.0, 0.0, *q, 0.0, 0.0, 0.0]
        self.omega = [0.0] * af.n_rotors
        self.time = 0.0

    def set_state(self, **values: float) -> None:
        """Overwrite state entries by name (x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r);
        the quaternion is renormalised."""
        for k, v in values.items():
            if k not in self.state_names:
                raise ValueError(f"unknown state {k!r}; accepted: {', '.join(self.state_names)}")
            self.state[self.state_names.index(k)] = V.finite(k, v)
        qn = math.sqrt(sum(c * c for c in self.state[6:10]))
        if not qn > 0.0:
            raise ValueError("quaternion (qw, qx, qy, qz) must be non-zero")
        self.state[6:10] = [c / qn for c in self.state[6:10]]

    def wrench(self) -> tuple[float, float, float, float]:
        """Body thrust [N] and torques [N m] of the held rotor speeds."""
        t = tx = ty = tz = 0.0
        for (c0, c1, c2, c3), w in zip(self._mix_columns, self.omega, strict=True):
            w2 = w * abs(w)
            t += c0 * w2
            tx += c1 * w2
            ty += c2 * w2
            tz += c3 * w2
        return t, tx, ty, tz

    def _make_deriv(self):
        """The right-hand side as a closure over the airframe constants (plain floats)."""
        af = self.airframe
        m = af.mass
        mg = m * af.gravity
        dx, dy, dz = af.drag
        has_drag = bool(dx or dy or dz)
        ixx, iyy, izz = self._ixx, self._iyy, self._izz
        c_p, c_q, c_r = izz - iyy, ixx - izz, iyy - ixx

        def deriv(s, thrust, tx, ty, tz):
            _, _, _, vx, vy, vz, qw, qx, qy, qz, p, q, r = s
            r02 = 2 * (qx * qz + qw * qy)
            r12 = 2 * (qy * qz - qw * qx)
            r22 = 1 - 2 * (qx * qx + qy * qy)
            fx = r02 * thrust
            fy = r12 * thrust
            fz = r22 * thrust - mg
            if has_drag:
                # body velocity, drag in body frame, back to world
                r00 = 1 - 2 * (qy * qy + qz * qz)
                r01 = 2 * (qx * qy - qw * qz)
                r10 = 2 * (qx * qy + qw * qz)
                r11 = 1 - 2 * (qx * qx + qz * qz)
                r20 = 2 * (qx * qz - qw * qy)
                r21 = 2 * (qy * qz + qw * qx)
                bu = r00 * vx + r10 * vy + r20 * vz
                bv = r01 * vx + r11 * vy + r21 * vz
                bw = r02 * vx + r12 * vy + r22 * vz
                bu, bv, bw = -dx * bu, -dy * bv, -dz * bw
                fx += r00 * bu + r01 * bv + r02 * bw
                fy += r10 * bu + r11 * bv + r12 * bw
                fz += r20 * bu + r21 * bv + r22 * bw
            return (
                vx, vy, vz, fx / m, fy / m, fz / m,
                0.5 * (-qx * p - qy * q - qz * r),
                0.5 * (qw * p + qy * r - qz * q),
                0.5 * (qw * q + qz * p - qx * r),
                0.5 * (qw * r + qx * q - qy * p),
                (tx - c_p * q * r) / ixx,
                (ty - c_q * r * p) / iyy,
                (tz - c_r * p * q) / izz,
            )  # fmt: skip

        return deriv

    def _deriv(self, s, thrust, tx, ty, tz):
        return self._rhs(s, thrust, tx, ty, tz)

    def step(self, dt: float, **inputs: float) -> None:
        """Advance by ``dt`` with rotor speeds ``omega_1..omega_n`` [rad/s] held (omitted
        ones keep their last value)."""
        if type(dt) is not float or not dt > 0.0 or dt == math.inf:
            dt = V.step_size(dt)
        index = self._input_index
        omega = self.omega
        for k, v in inputs.items():
            i = index.get(k)
            if i is None:
                raise ValueError(f"unknown input {k!r}; accepted: {', '.join(self.input_names)}")
            if type(v) is not float or not isfinite(v):
                v = V.finite(k, v)
            omega[i] = v
        self._integrate(dt)

    def _integrate(self, dt: float) -> None:
        thrust, tx, ty, tz = self.wrench()
        n = max(1, math.ceil(dt / self.airframe.max_substep - 1e-9))
        h = dt / n
        hh = 0.5 * h
        h6 = h / 6.0
        s = self.state
        f = self._rhs
        sqrt = math.sqrt
        for _ in range(n):
            k1 = f(s, thrust, tx, ty, tz)
            k2 = f([a + hh * b for a, b in zip(s, k1, strict=False)], thrust, tx, ty, tz)
            k3 = f([a + hh * b for a, b in zip(s, k2, strict=False)], thrust, tx, ty, tz)
            k4 = f([a + h * b for a, b in zip(s, k3, strict=False)], thrust, tx, ty, tz)
            s = [
                a + h6 * (b + 2.0 * c + 2.0 * d + e)
                for a, b, c, d, e in zip(s, k1, k2, k3, k4, strict=False)
            ]
            qn = sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9])
            s[6] /= qn
            s[7] /= qn
            s[8] /= qn
            s[9] /= qn
        if not isfinite(sum(s)):  # a non-finite entry makes the sum non-finite
            if not all(isfinite(v) for v in s):
                raise ValueError("MultirotorBody: state became non-finite (check inputs)")
        self.state = s
        self.time += dt

    def rotation(self) -> np.ndarray:
        return np.array(quat_to_matrix(tuple(self.state[6:10])))

    def outputs(self) -> dict[str, float]:
        s = self.state
        roll, pitch, yaw = quat_to_euler(tuple(s[6:10]))
        return {
            "x": s[0], "y": s[1], "z": s[2], "vx": s[3], "vy": s[4], "vz": s[5],
            "qw": s[6], "qx": s[7], "qy": s[8], "qz": s[9],
            "roll": roll, "pitch": pitch, "yaw": yaw, "p": s[10], "q": s[11], "r": s[12],
        }  # fmt: skip
