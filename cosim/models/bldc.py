"""BLDC motor with a propeller load: the paper's eqs. (3)-(11), and a digital ESC speed loop.

A thin binding of the C model ``fmus/bldc_motor/bldc_motor.c``, where the equations, the
integrator (exponential Rosenbrock-Euler with the 8 kHz ESC PI loop and its sub-steps), the
units and the sources of every default number live. Here: the parameter dataclass (its
defaults read from the C variable table, its checks done by the C code) and the model class.

``v = L_e di/dt + R_e i + K_b ω`` (3), ``K_τ i − τ_L = J_M dω/dt + γ_M ω`` (4),
``τ_L = J_R dω/dt + K_d ω|ω|`` (5); see docs/physics.md.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from math import isfinite

import numpy as np

from cosim import _native as N
from cosim._native import ffi, lib

from . import _validate as V

_INF = math.inf

#: PX4 x500 Gazebo model (PX4-gazebo-models, models/x500_base/model.sdf): motorConstant [N s²]
X500_MOTOR_CONSTANT = 8.54858e-06
#: PX4 x500 Gazebo model: momentConstant [m] (reaction torque = momentConstant × thrust)
X500_MOMENT_CONSTANT = 0.016

_DEFAULT = ffi.new("bldc_params *")
lib.bldc_params_default(_DEFAULT)
_FLAGS = ("mode", "esc_feedforward", "esc_bidirectional", "winding_open", "rotor_stuck",
          "esc_cutoff")
#: the faults: tunable parameters (the FMU's hosts may set them between steps; physics in
#: fmus/bldc_motor/bldc_motor.c)
FAULTS = ("efficiency", "winding_open", "rotor_stuck", "esc_cutoff")


@dataclass(frozen=True)
class BldcParams:
    """Motor + propeller + ESC parameters (SI); defaults and their sources: the variable table
    of ``fmus/bldc_motor/bldc_motor.c`` (a Holybro 2216 KV920 motor, 10x4.5" propeller, 4S
    LiPo — the X500 kit's power train; PX4's x500 Gazebo model for the propeller). Checked on
    construction by ``bldc_params_check`` (ValueError naming the field and its range)."""

    #: armature (phase-to-phase) resistance [Ω]
    R_e: float = _DEFAULT.R_e
    #: armature inductance [H]
    L_e: float = _DEFAULT.L_e
    #: back-EMF constant [V s/rad]
    K_b: float = _DEFAULT.K_b
    #: torque constant [N m/A]
    K_tau: float = _DEFAULT.K_tau
    #: rotor (bell + shaft) inertia [kg m²]
    J_M: float = _DEFAULT.J_M
    #: propeller inertia [kg m²]
    J_R: float = _DEFAULT.J_R
    #: viscous friction [N m s/rad]
    gamma_M: float = _DEFAULT.gamma_M
    #: propeller drag [N m s²]
    K_d: float = _DEFAULT.K_d
    #: supply voltage [V] (the ESC saturates its output here)
    v_supply: float = _DEFAULT.v_supply
    #: 0 = the ``voltage`` input drives the motor; 1 = the ESC speed loop follows ``omega_ref``
    mode: int = _DEFAULT.mode
    #: ESC proportional gain [V s/rad]
    esc_kp: float = _DEFAULT.esc_kp
    #: ESC integral gain [V/rad]
    esc_ki: float = _DEFAULT.esc_ki
    #: 1 = add the stationary voltage of ``omega_ref`` (eq. 8) as feed-forward, 0 = pure PI
    esc_feedforward: int = _DEFAULT.esc_feedforward
    #: 1 = the ESC may apply negative voltage (bidirectional, 3D mode), 0 = ``[0, v_supply]``
    esc_bidirectional: int = _DEFAULT.esc_bidirectional
    #: ESC control-loop rate [Hz]
    esc_rate: float = _DEFAULT.esc_rate
    #: initial rotor speed [rad/s]; the initial current is the stationary current there
    omega0: float = _DEFAULT.omega0
    #: longest internal integration sub-step [s]
    max_substep: float = _DEFAULT.max_substep
    #: fault: thrust/torque efficiency of the propeller, 0..1 (the drag torque here, the
    #: thrust in the body through the ``thrust_efficiency`` output)
    efficiency: float = _DEFAULT.efficiency
    #: fault: 1 = the armature circuit is open (no current, no torque)
    winding_open: int = _DEFAULT.winding_open
    #: fault: 1 = the rotor is locked (speed 0)
    rotor_stuck: int = _DEFAULT.rotor_stuck
    #: fault: 1 = the ESC cuts the drive (0 V, windings shorted: braked)
    esc_cutoff: int = _DEFAULT.esc_cutoff

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            v = N.integer(f.name, v) if f.name in _FLAGS else N.real(f.name, v)
            object.__setattr__(self, f.name, v)
        N.params_struct(self, "bldc_params *", lib.bldc_params_check)

    def _c(self):
        """The C ``bldc_params`` of these values."""
        return self._cp

    @property
    def inertia(self) -> float:
        """Total rotating inertia ``J_M + J_R`` [kg m²]."""
        return self.J_M + self.J_R

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def with_(self, **changes) -> BldcParams:
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)


# ----------------------------------------------------------------------------- stationary / P


def stationary_current(params: BldcParams, omega: float) -> float:
    """Current [A] holding the stationary speed ``omega`` (eqs. 4-5 with dω/dt = 0)."""
    return lib.bldc_stationary_current(params._c(), V.finite("omega", omega))


def stationary_voltage(params: BldcParams, omega: float) -> float:
    """Voltage [V] of the stationary speed ``omega`` [rad/s]: eq. (8) with the transient side 0,
    ``v = K_b ω + R_e (γ_M ω + K_d ω|ω|) / K_τ``."""
    return lib.bldc_stationary_voltage(params._c(), V.finite("omega", omega))


def stationary_omega(params: BldcParams, voltage: float) -> float:
    """Stationary speed [rad/s] under a constant ``voltage`` [V]: the inverse of
    :func:`stationary_voltage` (the positive root of the quadratic of eq. 8; odd in voltage)."""
    return lib.bldc_stationary_omega(params._c(), V.finite("voltage", voltage))


def transient_constants(params: BldcParams, omega_stat: float) -> dict[str, float]:
    """The constants ``A, B, C, D, E`` of eqs. (8)-(11) for the transient that ends at
    ``omega_stat`` (``B = L_e J``, ``C = R_e J + L_e γ_M``, ``D = L_e K_d``,
    ``A = (C + D ω_stat)/B``; derivation in the C file)."""
    out = ffi.new("double[5]")
    lib.bldc_transient_constants(params._c(), V.finite("omega_stat", omega_stat), out)
    return dict(zip("ABCDE", ffi.unpack(out, 5), strict=True))


def settling_time(params: BldcParams, omega_stat: float) -> float:
    """The transient settling time ``P = 2π/A`` [s] of eq. (11): 2π electrical time constants
    up to small corrections (not the speed's time constant, see
    :func:`mechanical_time_constant`)."""
    return lib.bldc_settling_time(params._c(), V.finite("omega_stat", omega_stat))


def transient_omega(params: BldcParams, omega_stat: float, t):
    """Eq. (10): ``ω_t(t) = ω_stat/2 (1 + tanh(π/P (t - P/4)))`` with ``P`` of eq. (11);
    ``t`` a float or an array."""
    t = np.asarray(t, dtype=float)
    flat = np.ascontiguousarray(t.ravel())
    out = np.empty_like(flat)
    lib.bldc_transient_omega(
        params._c(), V.finite("omega_stat", omega_stat), ffi.from_buffer("double[]", flat),
        flat.size, ffi.from_buffer("double[]", out),
    )  # fmt: skip
    return out.reshape(t.shape) if t.ndim else float(out[0])


def mechanical_time_constant(params: BldcParams, omega: float) -> float:
    """Small-signal time constant [s] of the speed under voltage control at ``omega``:
    ``J / (K_b K_τ/R_e + γ_M + 2 K_d |ω|)`` (electrical transient neglected)."""
    return lib.bldc_mechanical_time_constant(params._c(), V.finite("omega", omega))


def exp_rosenbrock_2x2(a11, a12, a21, a22, f1, f2, h) -> tuple[float, float]:
    """``h φ₁(h A) f`` for the 2×2 matrix ``A``: the increment of one exponential
    Rosenbrock-Euler step (the C integrator's kernel)."""
    out = ffi.new("double[2]")
    lib.bldc_exp_rosenbrock_2x2(a11, a12, a21, a22, f1, f2, h, out)
    return out[0], out[1]


class BldcMotor:
    """One BLDC motor with its propeller (and, in mode 1, its ESC).

    ``step(dt, voltage=..., omega_ref=...)`` advances by ``dt`` with the inputs held;
    ``outputs()`` returns ``omega`` [rad/s], ``current`` [A], ``torque`` (load torque τ_L of
    eq. 5) [N m], ``power`` (electrical, v·i) [W], ``energy`` (∫ v i dt) [J] and also
    ``voltage`` (the applied voltage) [V], ``omega_dot`` [rad/s²] and ``thrust_efficiency``
    (the propeller's, for the body). Faults: :meth:`set_fault`.
    """

    input_names = ("voltage", "omega_ref")
    output_names = ("omega", "current", "torque", "power", "energy", "voltage", "omega_dot",
                    "thrust_efficiency")

    def __init__(self, params: BldcParams | None = None) -> None:
        self.params = params if params is not None else BldcParams()
        if not isinstance(self.params, BldcParams):
            raise ValueError("params must be a BldcParams")
        self._m = ffi.new("bldc_motor *")
        N.fail_if(lib.bldc_init(self._m, self.params._c()), self._m)
        self._u = self._m.u
        self._y = ffi.cast("double *", ffi.addressof(self._m, "y"))

    def reset(self) -> None:
        lib.bldc_reset(self._m)

    def set_fault(self, **faults) -> None:
        """Set fault parameters (:data:`FAULTS`) while running, as an FMU host sets tunable
        parameters between steps; checked at the next step (ValueError naming the one out of
        range)."""
        for name, value in faults.items():
            if name not in FAULTS:
                raise ValueError(f"fault must be one of {', '.join(FAULTS)}, got {name!r}")
            value = N.integer(name, value) if name in _FLAGS else N.real(name, value)
            setattr(self._m.p, name, value)

    def step(self, dt: float, voltage: float | None = None, omega_ref: float | None = None):
        """Advance by ``dt`` [s] with ``voltage`` [V] (mode 0) or ``omega_ref`` [rad/s]
        (mode 1) held; the other input is ignored. Omitted inputs keep their last value."""
        if type(dt) is not float or not dt > 0.0 or dt == _INF:
            dt = V.step_size(dt)
        if voltage is not None:
            if type(voltage) is not float or not isfinite(voltage):
                voltage = V.finite("voltage", voltage)
            self._u.voltage = voltage
        if omega_ref is not None:
            if type(omega_ref) is not float or not isfinite(omega_ref):
                omega_ref = V.finite("omega_ref", omega_ref)
            self._u.omega_ref = omega_ref
        if lib.bldc_step(self._m, dt):
            raise ValueError(N.message(self._m))

    def outputs(self) -> dict[str, float]:
        return dict(zip(self.output_names, ffi.unpack(self._y, 8), strict=True))

    # -- state, read-only views of the C struct
    time = property(lambda self: self._m.time, doc="simulated time [s]")
    omega = property(lambda self: self._m.omega, doc="rotor speed [rad/s]")
    current = property(lambda self: self._m.current, doc="armature current [A]")
    energy = property(lambda self: self._m.energy, doc="∫ v i dt [J]")
    voltage = property(lambda self: self._m.voltage, doc="applied voltage [V]")
    esc_integral = property(lambda self: self._m.esc_integral, doc="ESC error integral [rad]")
