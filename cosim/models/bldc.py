"""BLDC motor with a propeller load: the paper's eqs. (3)-(11), and a digital ESC speed loop.

Equations (SI units), per motor:

* electrical, eq. (3):  ``v = L_e di/dt + R_e i + K_b ω``
* mechanical, eq. (4):  ``K_τ i - τ_L = J_M dω/dt + γ_M ω``
* load (rotor), eq. (5): ``τ_L = J_R dω/dt + K_d ω|ω|`` (``ω|ω|`` keeps the drag opposing the spin)

so ``(J_M + J_R) dω/dt = K_τ i - γ_M ω - K_d ω|ω|``.

Integration. The state ``x = (i, ω)`` is advanced with the exponential Rosenbrock-Euler method
``x⁺ = x + h φ₁(h A) f(x)``, ``A = ∂f/∂x`` evaluated at the start of each sub-step, ``φ₁(z) =
(eᶻ-1)/z`` computed in closed form for the 2×2 Jacobian (Newton divided differences of its
eigenvalues). The scheme is exact for the linear part (so the electrical time constant
``L_e/R_e`` ≈ 0.5 ms imposes no step-size limit, it is integrated exactly), second-order
accurate in the only nonlinearity ``K_d ω|ω|``, and L-stable. Sub-steps are at most
``max_substep`` long (default 0.25 ms); with the default parameters the result after a 0.2 s
transient differs between caller steps of 10 µs, 1 ms and 20 ms by less than 1e-5 relative in
ω and i (checked in ``tests/test_bldc.py``): the *stated tolerance* is 1e-4 relative.

Inputs are held constant over a call of :meth:`BldcMotor.step` (zero-order hold). In mode 1 the
ESC is a sampled-data PI speed controller with voltage feed-forward, updated at ``esc_rate``
(Hz) on its own clock, with the voltage saturated to ``[0, v_supply]`` (or ``±v_supply`` when
``esc_bidirectional``) and conditional-integration anti-windup; the motor integration is split
at every ESC tick, so the closed loop does not depend on the caller's step either.

Default parameters: a Holybro 2216 KV920 motor with a 10x4.5" propeller on a 4S battery, the
power train of the Holybro X500 (V2) kit, made consistent with PX4's x500 Gazebo model (see
:class:`BldcParams`).
"""

from __future__ import annotations

import cmath
import math
from dataclasses import asdict, dataclass, replace
from math import isfinite

from . import _validate as V

_INF = math.inf

#: PX4 x500 Gazebo model (PX4-gazebo-models, models/x500_base/model.sdf): motorConstant [N s²]
X500_MOTOR_CONSTANT = 8.54858e-06
#: PX4 x500 Gazebo model: momentConstant [m] (reaction torque = momentConstant × thrust)
X500_MOMENT_CONSTANT = 0.016


@dataclass(frozen=True)
class BldcParams:
    """Motor + propeller + ESC parameters (SI). Every field is validated on construction.

    Sources of the defaults (Holybro 2216 KV920 motor, 10x4.5" propeller, 4S LiPo — the X500
    kit's power train; PX4's x500 Gazebo model for the propeller):
    """

    #: armature (phase-to-phase) resistance [Ω]; 2216 KV920 class datasheets give ≈ 0.1 Ω
    R_e: float = 0.1
    #: armature inductance [H]; estimate for this motor size (not in the datasheet), L/R = 0.5 ms
    L_e: float = 5.0e-5
    #: back-EMF constant [V s/rad] = 60 / (2π · KV) with KV = 920 rpm/V
    K_b: float = 60.0 / (2.0 * math.pi * 920.0)
    #: torque constant [N m/A]; equal to K_b in SI units for an ideal machine
    K_tau: float = 60.0 / (2.0 * math.pi * 920.0)
    #: rotor (bell + shaft) inertia [kg m²]; ≈ 20 g bell at 12 mm radius (estimate)
    J_M: float = 3.0e-6
    #: propeller inertia [kg m²]; x500 Gazebo model rotor link izz
    J_R: float = 2.649858234714004e-05
    #: viscous friction [N m s/rad]; from a no-load current ≈ 0.4 A at ≈ 960 rad/s (datasheet)
    gamma_M: float = 4.0e-6
    #: propeller drag [N m s²] = k_Q = momentConstant × motorConstant of the x500 model
    K_d: float = X500_MOMENT_CONSTANT * X500_MOTOR_CONSTANT
    #: supply voltage [V]: 4S LiPo nominal (the ESC saturates its output here)
    v_supply: float = 14.8
    #: 0 = the ``voltage`` input drives the motor; 1 = the ESC speed loop follows ``omega_ref``
    mode: int = 1
    #: ESC proportional gain [V s/rad]. With ``esc_ki`` a PI whose zero cancels the
    #: mechanical pole at hover (ki/kp = 1/τ_m, τ_m ≈ 23 ms): first-order closed loop with a
    #: time constant ≈ 12.5 ms at hover, PX4's x500 timeConstantUp
    esc_kp: float = 0.0228
    #: ESC integral gain [V/rad]
    esc_ki: float = 1.0
    #: 1 = add the stationary voltage of ``omega_ref`` (eq. 8) as feed-forward, 0 = pure PI
    esc_feedforward: int = 0
    #: 1 = the ESC may apply negative voltage (bidirectional, 3D mode), 0 = ``[0, v_supply]``
    esc_bidirectional: int = 0
    #: ESC control-loop rate [Hz]
    esc_rate: float = 8000.0
    #: initial rotor speed [rad/s]; the initial current is the stationary current there
    omega0: float = 0.0
    #: longest internal integration sub-step [s]
    max_substep: float = 2.5e-4

    def __post_init__(self) -> None:
        for name in ("R_e", "L_e", "K_b", "K_tau", "v_supply", "esc_rate", "max_substep"):
            V.positive(name, getattr(self, name))
        for name in ("J_M", "J_R", "gamma_M", "K_d", "esc_kp", "esc_ki"):
            V.non_negative(name, getattr(self, name))
        if self.J_M + self.J_R <= 0.0:
            raise ValueError("J_M + J_R must be > 0 (total rotor inertia)")
        for name in ("mode", "esc_feedforward", "esc_bidirectional"):
            v = getattr(self, name)
            if v not in (0, 1) or isinstance(v, float) and not v.is_integer():
                raise ValueError(f"{name} must be 0 or 1, got {v!r}")
            object.__setattr__(self, name, int(v))
        V.finite("omega0", self.omega0)
        for name in (
            "R_e", "L_e", "K_b", "K_tau", "J_M", "J_R", "gamma_M", "K_d", "v_supply",
            "esc_kp", "esc_ki", "esc_rate", "omega0", "max_substep",
        ):  # fmt: skip
            object.__setattr__(self, name, float(getattr(self, name)))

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
    w = V.finite("omega", omega)
    return (params.gamma_M * w + params.K_d * w * abs(w)) / params.K_tau


def stationary_voltage(params: BldcParams, omega: float) -> float:
    """Voltage [V] of the stationary speed ``omega`` [rad/s]: eq. (8) with the transient side 0.

    ``v = K_b ω + R_e (γ_M ω + K_d ω|ω|) / K_τ`` (= ``W (K² + R_e γ_M + R_e K_d W) / K`` for
    ``K_b = K_τ = K``).
    """
    w = V.finite("omega", omega)
    return params.K_b * w + params.R_e * stationary_current(params, w)


def stationary_omega(params: BldcParams, voltage: float) -> float:
    """Stationary speed [rad/s] under a constant ``voltage`` [V]: the inverse of
    :func:`stationary_voltage` (the positive root of the quadratic of eq. 8; odd in voltage)."""
    v = V.finite("voltage", voltage)
    if v < 0.0:
        return -stationary_omega(params, -v)
    a = params.R_e * params.K_d / params.K_tau
    b = params.K_b + params.R_e * params.gamma_M / params.K_tau
    if a == 0.0:
        return v / b
    # numerically stable root of a ω² + b ω - v = 0
    return 2.0 * v / (b + math.sqrt(b * b + 4.0 * a * v))


def transient_constants(params: BldcParams, omega_stat: float) -> dict[str, float]:
    """The constants of eqs. (8)-(11): ``B = L_e J``, ``C = R_e J + L_e γ_M``, ``D = L_e K_d``,
    ``E`` and ``A`` of eq. (9) for the transient that ends at ``omega_stat``.

    The transient side of eq. (8) is ``B ω'' + (C + D ω) ω' = 0``; once integrated,
    ``B ω' = B E - C ω - D ω²/2``, a Riccati equation whose solution is eq. (9),
    ``ω(t) = -C/D - (A B/D) tanh(A (T_h - t)/2)`` with ``A = √(C²/B² + 2 D E/B)``. It ends at
    ``ω(∞) = (A B - C)/D``; requiring ``ω(∞) = ω_stat`` gives ``E = (C ω_stat + D ω_stat²/2)/B``
    and ``A = (C + D ω_stat)/B``. (Eq. 11 of the paper writes ``B D E/B²`` where eq. 9 has
    ``2 D E/B``: its ``E`` is twice this one; both give the same ``A``.)
    """
    w = abs(V.finite("omega_stat", omega_stat))
    J = params.inertia
    B = params.L_e * J
    C = params.R_e * J + params.L_e * params.gamma_M
    D = params.L_e * params.K_d
    E = (C * w + 0.5 * D * w * w) / B
    A = math.sqrt(C * C / (B * B) + 2.0 * D * E / B)
    return {"A": A, "B": B, "C": C, "D": D, "E": E}


def settling_time(params: BldcParams, omega_stat: float) -> float:
    """The transient settling time ``P`` [s] of eq. (11): ``P = 2π/A``

    ``= 2π L_e J / √((R_e J + L_e γ_M)² + 2 E L_e J L_e K_d) = 2π L_e J/(R_e J + L_e γ_M +
    L_e K_d ω_stat)`` with ``J = J_M + J_R``. It is 2π times the electrical time constant
    ``L_e/R_e`` up to the small ``L_e γ_M`` and ``L_e K_d ω`` corrections: the time after which
    the electrical transient has decayed to ``e^{-2π}`` ≈ 0.19 %. (The paper's eq. 8 puts the
    back-EMF coupling ``K²`` on the stationary side, so this P is not the mechanical speed
    time constant; see :func:`mechanical_time_constant`.)
    """
    return 2.0 * math.pi / transient_constants(params, omega_stat)["A"]


def transient_omega(params: BldcParams, omega_stat: float, t):
    """Eq. (10): ``ω_t(t) = ω_stat/2 (1 + tanh(π/P (t - P/4)))`` with ``P`` of eq. (11).

    ``t`` may be a float or a numpy array."""
    import numpy as np

    p = settling_time(params, omega_stat)
    return 0.5 * omega_stat * (1.0 + np.tanh(math.pi / p * (np.asarray(t) - p / 4.0)))


def mechanical_time_constant(params: BldcParams, omega: float) -> float:
    """Small-signal time constant [s] of the speed under voltage control at ``omega``:
    ``J / (K_b K_τ/R_e + γ_M + 2 K_d |ω|)`` (electrical transient neglected)."""
    w = abs(V.finite("omega", omega))
    return params.inertia / (
        params.K_b * params.K_tau / params.R_e + params.gamma_M + 2.0 * params.K_d * w
    )


# ----------------------------------------------------------------------------- integrator


def _phi1(z):
    """φ₁(z) = (eᶻ - 1)/z, accurate near 0 (real or complex ``z``)."""
    if abs(z) < 1e-4:
        return 1.0 + z / 2.0 + z * z / 6.0 + z * z * z / 24.0
    if isinstance(z, complex):
        return (cmath.exp(z) - 1.0) / z
    return math.expm1(z) / z


def _dphi1(z):
    """dφ₁/dz = (z eᶻ - eᶻ + 1)/z², accurate near 0."""
    if abs(z) < 1e-3:
        return 0.5 + z / 3.0 + z * z / 8.0 + z * z * z / 30.0
    if isinstance(z, complex):
        return (z * cmath.exp(z) - cmath.exp(z) + 1.0) / (z * z)
    return (z * math.exp(z) - math.expm1(z)) / (z * z)


def exp_rosenbrock_2x2(a11, a12, a21, a22, f1, f2, h):
    """``h φ₁(h A) f`` for the 2×2 matrix ``A`` — the increment of one exponential
    Rosenbrock-Euler step. Uses ``φ(A) = φ(λ₁) I + φ[λ₁, λ₂] (A - λ₁ I)`` (Newton divided
    difference of the eigenvalues; real arithmetic when they are real)."""
    tr = a11 + a22
    disc = 0.25 * (a11 - a22) ** 2 + a12 * a21
    if disc >= 0.0:  # real eigenvalues (the usual case): φ₁ inline, no complex arithmetic
        sq = math.sqrt(disc)
        l1 = 0.5 * tr + sq
        l2 = 0.5 * tr - sq
        z1 = h * l1
        g1 = math.expm1(z1) / z1 if abs(z1) >= 1e-4 else _phi1(z1)
        gap = l1 - l2
        if abs(h * gap) < 1e-6:
            dd = h * _dphi1(0.5 * h * (l1 + l2))
        else:
            z2 = h * l2
            dd = (g1 - (math.expm1(z2) / z2 if abs(z2) >= 1e-4 else _phi1(z2))) / gap
        m11 = g1 + dd * (a11 - l1)
        m22 = g1 + dd * (a22 - l1)
        return h * (m11 * f1 + dd * a12 * f2), h * (dd * a21 * f1 + m22 * f2)
    sq = cmath.sqrt(disc)
    l1 = 0.5 * tr + sq
    l2 = 0.5 * tr - sq
    g1 = _phi1(h * l1)
    gap = l1 - l2
    if abs(h * gap) < 1e-6:
        dd = h * _dphi1(0.5 * h * (l1 + l2))
    else:
        dd = (g1 - _phi1(h * l2)) / gap
    # M = g1 I + dd (A - l1 I)
    m11 = g1 + dd * (a11 - l1)
    m12 = dd * a12
    m21 = dd * a21
    m22 = g1 + dd * (a22 - l1)
    d1 = h * (m11 * f1 + m12 * f2)
    d2 = h * (m21 * f1 + m22 * f2)
    if isinstance(d1, complex):
        return d1.real, d2.real
    return d1, d2


class BldcMotor:
    """One BLDC motor with its propeller (and, in mode 1, its ESC).

    ``step(dt, voltage=..., omega_ref=...)`` advances by ``dt`` with the inputs held;
    ``outputs()`` returns ``omega`` [rad/s], ``current`` [A], ``torque`` (load torque τ_L of
    eq. 5) [N m], ``power`` (electrical, v·i) [W], ``energy`` (∫ v i dt) [J] and also
    ``voltage`` (the applied voltage) [V] and ``omega_dot`` [rad/s²].
    """

    input_names = ("voltage", "omega_ref")
    output_names = ("omega", "current", "torque", "power", "energy", "voltage", "omega_dot")

    def __init__(self, params: BldcParams | None = None) -> None:
        self.params = params if params is not None else BldcParams()
        if not isinstance(self.params, BldcParams):
            raise ValueError("params must be a BldcParams")
        p = self.params
        self._inv_L = 1.0 / p.L_e
        self._inv_J = 1.0 / p.inertia
        self._esc_period = 1.0 / p.esc_rate
        self._consts = self._constants()
        self.reset()

    # -- state
    def reset(self) -> None:
        p = self.params
        self.time = 0.0
        self.omega = p.omega0
        self.current = stationary_current(p, p.omega0)
        self.energy = 0.0
        # integrator preset so that the ESC holds omega0 without a transient
        v_ff = stationary_voltage(p, p.omega0) if p.esc_feedforward else 0.0
        v0 = stationary_voltage(p, p.omega0)
        self.esc_integral = (v0 - v_ff) / p.esc_ki if p.esc_ki > 0.0 else 0.0
        self._esc_timer = 0.0  # time until the next ESC update; 0 = update now
        self.voltage = stationary_voltage(p, p.omega0)
        self._omega_ref = p.omega0
        self._input_voltage = self.voltage

    # -- dynamics
    def _derivative(self, i: float, w: float, v: float) -> tuple[float, float]:
        p = self.params
        di = (v - p.R_e * i - p.K_b * w) * self._inv_L
        dw = (p.K_tau * i - p.gamma_M * w - p.K_d * w * abs(w)) * self._inv_J
        return di, dw

    def _constants(self) -> tuple[float, ...]:
        """Per-sub-step constants (computed once per step, as in the equations)."""
        p = self.params
        inv_l, inv_j = self._inv_L, self._inv_J
        return (
            p.R_e, p.K_b, p.K_tau, p.gamma_M, p.K_d, inv_l, inv_j,
            -p.R_e * inv_l, -p.K_b * inv_l, p.K_tau * inv_j, p.L_e,
        )  # fmt: skip

    def _advance(self, h: float, v: float, c=None) -> None:
        """One exponential Rosenbrock-Euler sub-step of length ``h`` under voltage ``v``."""
        r_e, k_b, k_tau, gamma, k_d, inv_l, inv_j, a11, a12, a21, l_e = c or self._constants()
        i, w = self.current, self.omega
        aw = abs(w)
        f1 = (v - r_e * i - k_b * w) * inv_l
        f2 = (k_tau * i - gamma * w - k_d * w * aw) * inv_j
        a22 = -(gamma + 2.0 * k_d * aw) * inv_j
        d1, d2 = exp_rosenbrock_2x2(a11, a12, a21, a22, f1, f2, h)
        # energy v ∫ i dt with the charge from eq. (3) integrated over the sub-step:
        # ∫ i dt = (v h - L_e Δi - K_b ∫ ω dt)/R_e, ∫ ω dt by the trapezoid (ω is slow)
        charge = (v * h - l_e * d1 - k_b * h * (w + 0.5 * d2)) / r_e
        self.energy += v * charge
        self.current, self.omega = i + d1, w + d2

    def _esc_update(self) -> None:
        """One tick of the digital ESC: PI + feed-forward, saturation, anti-windup."""
        p = self.params
        ref = self._omega_ref
        err = ref - self.omega
        v_ff = stationary_voltage(p, ref) if p.esc_feedforward else 0.0
        v_unsat = v_ff + p.esc_kp * err + p.esc_ki * self.esc_integral
        v_lo = -p.v_supply if p.esc_bidirectional else 0.0
        v_hi = p.v_supply
        v = min(max(v_unsat, v_lo), v_hi)
        # conditional integration: freeze the integrator when it would deepen saturation
        if (v_unsat <= v_hi or err < 0.0) and (v_unsat >= v_lo or err > 0.0):
            self.esc_integral += err * self._esc_period
        self.voltage = v

    def _run_esc(self, dt: float, tol: float) -> None:
        """Mode 1 over ``dt``: the ESC ticks (:meth:`_esc_update`) and the sub-steps between
        them (:meth:`_advance`), the same arithmetic written out on local variables."""
        p = self.params
        r_e, k_b, k_tau, gamma, k_d, inv_l, inv_j, a11, a12, a21, l_e = self._consts
        a12a21 = a12 * a21
        kp, ki = p.esc_kp, p.esc_ki
        feedforward = p.esc_feedforward
        v_hi = p.v_supply
        v_lo = -v_hi if p.esc_bidirectional else 0.0
        esc_period, max_substep = self._esc_period, p.max_substep
        n_tick = max(1, math.ceil(esc_period / max_substep - 1e-9))
        ref = self._omega_ref
        v_ff = stationary_voltage(p, ref) if feedforward else 0.0
        i, w, energy = self.current, self.omega, self.energy
        integral, timer, v = self.esc_integral, self._esc_timer, self.voltage
        sqrt, expm1 = math.sqrt, math.expm1
        remaining = dt
        while remaining > tol:
            if timer <= tol:  # ESC tick: PI + feed-forward, saturation, anti-windup
                err = ref - w
                v_unsat = v_ff + kp * err + ki * integral
                v = min(max(v_unsat, v_lo), v_hi)
                if (v_unsat <= v_hi or err < 0.0) and (v_unsat >= v_lo or err > 0.0):
                    integral += err * esc_period
                timer = esc_period
            h = timer if timer < remaining else remaining
            n = n_tick if h == esc_period else max(1, math.ceil(h / max_substep - 1e-9))
            hs = h / n
            for _ in range(n):
                aw = abs(w)
                f1 = (v - r_e * i - k_b * w) * inv_l
                f2 = (k_tau * i - gamma * w - k_d * w * aw) * inv_j
                a22 = -(gamma + 2.0 * k_d * aw) * inv_j
                disc = 0.25 * (a11 - a22) ** 2 + a12a21
                if disc >= 0.0:  # exp_rosenbrock_2x2, real eigenvalues
                    tr = a11 + a22
                    sq = sqrt(disc)
                    l1 = 0.5 * tr + sq
                    l2 = 0.5 * tr - sq
                    z1 = hs * l1
                    g1 = expm1(z1) / z1 if abs(z1) >= 1e-4 else _phi1(z1)
                    gap = l1 - l2
                    if abs(hs * gap) < 1e-6:
                        dd = hs * _dphi1(0.5 * hs * (l1 + l2))
                    else:
                        z2 = hs * l2
                        dd = (g1 - (expm1(z2) / z2 if abs(z2) >= 1e-4 else _phi1(z2))) / gap
                    m11 = g1 + dd * (a11 - l1)
                    m22 = g1 + dd * (a22 - l1)
                    d1 = hs * (m11 * f1 + dd * a12 * f2)
                    d2 = hs * (dd * a21 * f1 + m22 * f2)
                else:
                    d1, d2 = exp_rosenbrock_2x2(a11, a12, a21, a22, f1, f2, hs)
                charge = (v * hs - l_e * d1 - k_b * hs * (w + 0.5 * d2)) / r_e
                energy += v * charge
                i, w = i + d1, w + d2
            remaining -= h
            timer -= h
        self.current, self.omega, self.energy = i, w, energy
        self.esc_integral, self._esc_timer, self.voltage = integral, timer, v

    def step(self, dt: float, voltage: float | None = None, omega_ref: float | None = None):
        """Advance by ``dt`` [s] with ``voltage`` [V] (mode 0) or ``omega_ref`` [rad/s]
        (mode 1) held; the other input is ignored. Omitted inputs keep their last value."""
        if type(dt) is not float or not dt > 0.0 or dt == _INF:
            dt = V.step_size(dt)
        p = self.params
        if voltage is not None:
            if type(voltage) is not float or not isfinite(voltage):
                voltage = V.finite("voltage", voltage)
            self._input_voltage = voltage
        if omega_ref is not None:
            if type(omega_ref) is not float or not isfinite(omega_ref):
                omega_ref = V.finite("omega_ref", omega_ref)
            self._omega_ref = omega_ref
        c = self._consts
        advance = self._advance
        esc_period = self._esc_period
        tol = 1e-12 * max(dt, esc_period)
        max_substep = p.max_substep
        if p.mode == 0:
            self.voltage = self._input_voltage
            n = max(1, math.ceil(dt / max_substep - 1e-9))
            h = dt / n
            for _ in range(n):
                advance(h, self.voltage, c)
        else:
            self._run_esc(dt, tol)
        self.time += dt
        if not (isfinite(self.omega) and isfinite(self.current)):
            raise ValueError("BldcMotor: state became non-finite (check parameters and inputs)")

    # -- outputs
    def outputs(self) -> dict[str, float]:
        p = self.params
        _, dw = self._derivative(self.current, self.omega, self.voltage)
        w = self.omega
        return {
            "omega": w,
            "current": self.current,
            "torque": p.J_R * dw + p.K_d * w * abs(w),
            "power": self.voltage * self.current,
            "energy": self.energy,
            "voltage": self.voltage,
            "omega_dot": dw,
        }
