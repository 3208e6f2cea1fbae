"""Nonlinear 3D overhead crane (INTECO 3D crane family) and the metrics of the paper's Table 1.

Coordinates: rail (bridge) position X along world x, cart (trolley) position Y along world y,
cable length R, swing angles α, β. The suspension point is ``s = (X, Y, 0)`` and the payload

    p = s + R u(α, β),   u = (sin α cos β, sin β, -cos α cos β)

(α: swing in the x-z plane, β: out of it; the total swing from the vertical is Θ with
``cos Θ = cos α cos β``). With the cable straight and massless, the payload equations are the
projections of ``m (p̈ + g e₃) = -T u`` on the tangents ``∂p/∂α = R u_α``, ``∂p/∂β = R u_β``
(``u_α·u_β = 0``, ``|u_α| = cos β``, ``|u_β| = 1``):

    R cos β α̈ + 2 Ṙ cos β α̇ - 2 R sin β α̇ β̇ + cos α Ẍ + g sin α = 0
    R β̈ + 2 Ṙ β̇ + R sin β cos β α̇² - sin α sin β Ẍ + cos β Ÿ + g cos α sin β = 0

Small angles, constant R: ``α̈ = -(g α + Ẍ)/R`` — a pendulum of ω₀ = √(g/R).

Inputs (mode 0, the paper's section 7 feed-forward set-up): rail and cart accelerations ``ax``,
``ay`` and the cable-length acceleration ``ar`` are imposed (the drives follow them exactly, as
in the paper, which neglects the actuator dynamics). The drive forces needed for that,
``force_x = (m_rail + m_cart) Ẍ + b_x Ẋ + m p̈_x`` and ``force_y = m_cart Ÿ + b_y Ẏ + m p̈_y``,
are outputs (they give the torque/energy cost). Mode 1 drives rail and cart by the forces
``fx``, ``fy`` instead (the full coupled Lagrangian: the four accelerations are solved from a
linear system at every evaluation); the cable length stays acceleration-driven.

Integration: classical RK4, sub-steps of at most ``max_substep`` (default 1 ms), inputs held.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from math import cos, isfinite, sin

import numpy as np

from . import _validate as V


@dataclass(frozen=True)
class CraneParams:
    """Crane parameters (SI). Defaults: the INTECO 3D Crane laboratory set-up as modelled in its
    user's manual (masses of payload, cart and rail; rail/cart friction coefficients); the
    cable length is a free parameter (the INTECO lift range is about 0.5 m)."""

    #: payload mass m_c [kg] (INTECO 3D crane: 1.0 kg payload)
    payload_mass: float = 1.0
    #: cart (trolley) mass m_w [kg] (INTECO 3D crane: 1.155 kg)
    cart_mass: float = 1.155
    #: moving rail (bridge) mass m_s [kg] (INTECO 3D crane: 2.2 kg)
    rail_mass: float = 2.2
    #: viscous friction of the rail drive T_x [N s/m] (INTECO model: 100)
    friction_x: float = 100.0
    #: viscous friction of the cart drive T_y [N s/m] (INTECO model: 82)
    friction_y: float = 82.0
    #: cable length R [m] at reset (ω₀ = √(g/R))
    length: float = 0.5
    #: shortest admissible cable length [m] (the model stops with ValueError below it)
    length_min: float = 0.05
    #: gravity [m/s²]
    gravity: float = 9.81
    #: 0 = rail/cart accelerations imposed (feed-forward), 1 = forces fx, fy drive them
    mode: int = 0
    #: initial rail and cart positions [m], swing angles [rad] and their rates [rad/s]
    x0: float = 0.0
    y0: float = 0.0
    alpha0: float = 0.0
    beta0: float = 0.0
    alpha_dot0: float = 0.0
    beta_dot0: float = 0.0
    #: longest RK4 sub-step [s]
    max_substep: float = 1.0e-3

    def __post_init__(self) -> None:
        for name in ("payload_mass", "length", "length_min", "gravity", "max_substep"):
            V.positive(name, getattr(self, name))
        for name in ("cart_mass", "rail_mass", "friction_x", "friction_y"):
            V.non_negative(name, getattr(self, name))
        if self.length < self.length_min:
            raise ValueError(f"length must be >= length_min={self.length_min}, got {self.length}")
        if self.mode not in (0, 1):
            raise ValueError(f"mode must be 0 or 1, got {self.mode!r}")
        object.__setattr__(self, "mode", int(self.mode))
        for name in ("x0", "y0", "alpha_dot0", "beta_dot0"):
            V.finite(name, getattr(self, name))
        for name in ("alpha0", "beta0"):
            V.in_range(name, getattr(self, name), -1.5, 1.5)
        if self.mode == 1 and self.cart_mass + self.rail_mass <= 0.0:
            raise ValueError("cart_mass + rail_mass must be > 0 in mode 1 (force input)")
        if self.mode == 1 and self.cart_mass <= 0.0:
            raise ValueError("cart_mass must be > 0 in mode 1 (force input)")

    @property
    def omega0(self) -> float:
        """Small-angle pendulum frequency √(g/R) [rad/s] at the initial length."""
        return math.sqrt(self.gravity / self.length)

    def as_dict(self) -> dict:
        return asdict(self)


class Crane:
    """``Crane(params)``; ``step(dt, ax=, ay=, ar=)`` (mode 0) or ``step(dt, fx=, fy=, ar=)``
    (mode 1); ``outputs()``: ``x_rail, vx_rail, y_cart, vy_cart, length, alpha, beta,
    alpha_dot, beta_dot, theta, payload_x, payload_y, payload_z`` plus ``length_dot``,
    ``force_x``, ``force_y`` [N], ``ax_rail``, ``ay_cart`` [m/s²], ``energy`` (mechanical
    energy of the payload, J)."""

    output_names = (
        "x_rail", "vx_rail", "y_cart", "vy_cart", "length", "alpha", "beta",
        "alpha_dot", "beta_dot", "theta", "payload_x", "payload_y", "payload_z",
        "length_dot", "force_x", "force_y", "ax_rail", "ay_cart", "energy",
    )  # fmt: skip

    def __init__(self, params: CraneParams | None = None) -> None:
        self.params = params if params is not None else CraneParams()
        if not isinstance(self.params, CraneParams):
            raise ValueError("params must be a CraneParams")
        self.input_names = ("ax", "ay", "ar") if self.params.mode == 0 else ("fx", "fy", "ar")
        p = self.params
        self._c = (p.gravity, p.payload_mass, p.mode, p.rail_mass + p.cart_mass, p.cart_mass,
                   p.friction_x, p.friction_y)  # fmt: skip
        self.reset()

    def reset(self) -> None:
        p = self.params
        # state: X, Ẋ, Y, Ẏ, R, Ṙ, α, α̇, β, β̇
        self.state = [p.x0, 0.0, p.y0, 0.0, p.length, 0.0, p.alpha0, p.alpha_dot0, p.beta0,
                      p.beta_dot0]  # fmt: skip
        self.inputs = {"ax": 0.0, "ay": 0.0, "ar": 0.0, "fx": 0.0, "fy": 0.0}
        self.time = 0.0

    # -- dynamics
    def _accelerations(self, s, u1, u2, ar):
        """``(Ẍ, Ÿ, α̈, β̈, force_x, force_y)`` for state ``s``; (u1, u2) = (ax, ay) in
        mode 0 or (fx, fy) in mode 1."""
        g, m, mode, mx, my, bx, by = self._c
        _, vx, _, vy, R, vR, a, da, b, db = s
        sa, ca, sb, cb = sin(a), cos(a), sin(b), cos(b)
        # u = (sa cb, sb, -ca cb), u_α = (ca cb, 0, sa cb), u_β = (-sa sb, cb, ca sb),
        # u_αα = (-sa cb, 0, ca cb), u_αβ = (-ca sb, 0, -sa sb), u_ββ = (-sa cb, -sb, ca cb)
        ua0, ua2 = ca * cb, sa * cb
        ub0, ub1, ub2 = -sa * sb, cb, ca * sb
        uaa0, uaa2 = -sa * cb, ca * cb
        uab0, uab2 = -ca * sb, -sa * sb
        ubb0, ubb1, ubb2 = -sa * cb, -sb, ca * cb
        vR2 = 2.0 * vR
        rest0 = (
            ar * (sa * cb) + vR2 * (ua0 * da + ub0 * db)
            + R * (uaa0 * da * da + 2.0 * uab0 * da * db + ubb0 * db * db)
        )  # fmt: skip
        rest1 = ar * sb + vR2 * (ub1 * db) + R * (ubb1 * db * db)  # u_α,y = u_αα,y = u_αβ,y = 0
        rest2 = (
            ar * (-ca * cb) + vR2 * (ua2 * da + ub2 * db)
            + R * (uaa2 * da * da + 2.0 * uab2 * da * db + ubb2 * db * db)
        )  # fmt: skip
        qa = ua0 * rest0 + ua2 * (rest2 + g)  # u_α·(rest + g e3), u_α,y = 0
        qb = ub0 * rest0 + ub1 * rest1 + ub2 * (rest2 + g)
        ra = R * cb * cb
        if mode == 0:
            xdd, ydd = u1, u2
        else:
            # α̈ = -(qa + ua_x Ẍ)/ra ; β̈ = -(qb + ub_x Ẍ + ub_y Ÿ)/R
            # p̈_x = Ẍ + rest_x + R(ua_x α̈ + ub_x β̈), p̈_y = Ÿ + rest_y + R ub_y β̈
            # p̈_x = c0x + cxx Ẍ + cxy Ÿ ; p̈_y = c0y + cyx Ẍ + cyy Ÿ
            c0x = rest0 - R * ua0 * qa / ra - ub0 * qb
            cxx = 1.0 - R * ua0 * ua0 / ra - ub0 * ub0
            cxy = -ub0 * ub1
            c0y = rest1 - ub1 * qb
            cyx = -ub1 * ub0
            cyy = 1.0 - ub1 * ub1
            # mx Ẍ + m p̈_x = fx - bx Ẋ ; my Ÿ + m p̈_y = fy - by Ẏ
            a11, a12 = mx + m * cxx, m * cxy
            a21, a22 = m * cyx, my + m * cyy
            r1 = u1 - bx * vx - m * c0x
            r2 = u2 - by * vy - m * c0y
            det = a11 * a22 - a12 * a21
            xdd = (r1 * a22 - a12 * r2) / det
            ydd = (a11 * r2 - a21 * r1) / det
        add = -(qa + ua0 * xdd) / ra
        bdd = -(qb + ub0 * xdd + ub1 * ydd) / R
        pxdd = xdd + rest0 + R * (ua0 * add + ub0 * bdd)
        pydd = ydd + rest1 + R * (ub1 * bdd)
        fx = mx * xdd + bx * vx + m * pxdd
        fy = my * ydd + by * vy + m * pydd
        return xdd, ydd, add, bdd, fx, fy

    def _deriv(self, s, u1, u2, ar):
        xdd, ydd, add, bdd, _, _ = self._accelerations(s, u1, u2, ar)
        return (s[1], xdd, s[3], ydd, s[5], ar, s[7], add, s[9], bdd)

    def step(self, dt: float, **inputs: float) -> None:
        """Advance by ``dt`` with the inputs held (omitted ones keep their last value)."""
        if type(dt) is not float or not dt > 0.0 or dt == math.inf:
            dt = V.step_size(dt)
        names, store = self.input_names, self.inputs
        for k, v in inputs.items():
            if k not in names:
                raise ValueError(f"unknown input {k!r}; accepted: {', '.join(names)}")
            if type(v) is not float or not isfinite(v):
                v = V.finite(k, v)
            store[k] = v
        p = self.params
        if p.mode == 0:
            u1, u2 = store["ax"], store["ay"]
        else:
            u1, u2 = store["fx"], store["fy"]
        ar = store["ar"]
        n = max(1, math.ceil(dt / p.max_substep - 1e-9))
        h = dt / n
        hh = 0.5 * h
        h6 = h / 6.0
        length_min = p.length_min
        s = self.state
        f = self._deriv
        for _ in range(n):
            k1 = f(s, u1, u2, ar)
            k2 = f([a + hh * b for a, b in zip(s, k1, strict=False)], u1, u2, ar)
            k3 = f([a + hh * b for a, b in zip(s, k2, strict=False)], u1, u2, ar)
            k4 = f([a + h * b for a, b in zip(s, k3, strict=False)], u1, u2, ar)
            s = [
                a + h6 * (b + 2.0 * c + 2.0 * d + e)
                for a, b, c, d, e in zip(s, k1, k2, k3, k4, strict=False)
            ]
            if s[4] < length_min:
                raise ValueError(
                    f"Crane: cable length {s[4]:.4g} m fell below length_min={length_min} m"
                )
        if not isfinite(sum(s)) and not all(isfinite(v) for v in s):
            raise ValueError("Crane: state became non-finite (check inputs)")
        self.state = s
        self.time += dt

    def payload_position(self) -> tuple[float, float, float]:
        X, _, Y, _, R, _, a, _, b, _ = self.state
        return (
            X + R * math.sin(a) * math.cos(b),
            Y + R * math.sin(b),
            -R * math.cos(a) * math.cos(b),
        )

    def mechanical_energy(self) -> float:
        """Kinetic + potential energy of the payload [J] (zero potential at the rail level)."""
        p = self.params
        X, vx, Y, vy, R, vR, a, da, b, db = self.state
        sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
        u = (sa * cb, sb, -ca * cb)
        ua = (ca * cb, 0.0, sa * cb)
        ub = (-sa * sb, cb, ca * sb)
        v = [(vx, vy, 0.0)[k] + vR * u[k] + R * (ua[k] * da + ub[k] * db) for k in range(3)]
        pz = -R * ca * cb
        m = p.payload_mass
        return 0.5 * m * (v[0] ** 2 + v[1] ** 2 + v[2] ** 2) + m * p.gravity * pz

    def outputs(self) -> dict[str, float]:
        s = self.state
        p = self.params
        u1, u2 = (
            (self.inputs["ax"], self.inputs["ay"])
            if p.mode == 0
            else (self.inputs["fx"], self.inputs["fy"])
        )
        xdd, ydd, _, _, fx, fy = self._accelerations(s, u1, u2, self.inputs["ar"])
        px, py, pz = self.payload_position()
        # Θ = angle between the cable and the downward vertical (atan2: exact for tiny Θ)
        sa, ca, sb, cb = math.sin(s[6]), math.cos(s[6]), math.sin(s[8]), math.cos(s[8])
        theta = math.atan2(math.hypot(sa * cb, sb), ca * cb)
        return {
            "x_rail": s[0], "vx_rail": s[1], "y_cart": s[2], "vy_cart": s[3], "length": s[4],
            "alpha": s[6], "beta": s[8], "alpha_dot": s[7], "beta_dot": s[9],
            "theta": theta,
            "payload_x": px, "payload_y": py, "payload_z": pz, "length_dot": s[5],
            "force_x": fx, "force_y": fy, "ax_rail": xdd, "ay_cart": ydd,
            "energy": self.mechanical_energy(),
        }  # fmt: skip


# ----------------------------------------------------------------------------- feed-forward run


def simulate_feedforward(params: CraneParams | None, t, ax, ay, ar=None) -> dict[str, np.ndarray]:
    """Drive a mode-0 :class:`Crane` with sampled accelerations ``ax(t)``, ``ay(t)``
    (and ``ar(t)``) and return every output at the sample times ``t`` (arrays).

    Between samples the input is held at the interval's mean ``(a_k + a_{k+1})/2``, which makes
    the drive positions second-order accurate in the sample spacing."""
    p = params if params is not None else CraneParams()
    if p.mode != 0:
        raise ValueError("params.mode must be 0 (acceleration inputs) for simulate_feedforward")
    t = np.asarray(t, dtype=float)
    ax = np.asarray(ax, dtype=float)
    ay = np.asarray(ay, dtype=float)
    ar = np.zeros_like(t) if ar is None else np.asarray(ar, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.diff(t) > 0):
        raise ValueError("t must be a 1-D increasing array of at least 2 samples")
    for name, arr in (("ax", ax), ("ay", ay), ("ar", ar)):
        if arr.shape != t.shape or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite with the shape of t {t.shape}")
    crane = Crane(p)
    out = {k: np.empty(t.size) for k in Crane.output_names}

    def record(i):
        o = crane.outputs()
        for k in out:
            out[k][i] = o[k]

    crane.inputs.update(ax=float(ax[0]), ay=float(ay[0]), ar=float(ar[0]))
    record(0)
    for i in range(t.size - 1):
        crane.step(
            float(t[i + 1] - t[i]),
            ax=0.5 * float(ax[i] + ax[i + 1]),
            ay=0.5 * float(ay[i] + ay[i + 1]),
            ar=0.5 * float(ar[i] + ar[i + 1]),
        )
        crane.inputs.update(ax=float(ax[i + 1]), ay=float(ay[i + 1]), ar=float(ar[i + 1]))
        record(i + 1)
    return out


@dataclass(frozen=True)
class CraneMetrics:
    """The paper's Table 1 columns plus the residual swing."""

    #: maximum swing angle Θ [rad] over the whole run
    max_theta: float
    #: maximum |payload_x - x_ref| [m]
    max_error_x: float
    #: maximum |payload_y - y_ref| [m]
    max_error_y: float
    #: ∫ (force_x² + force_y²) dt [N² s]: proportional to the drives' copper losses (i ∝ F)
    torque_cost: float
    #: maximum Θ after the move has ended (t >= t_end) [rad]
    residual_swing: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def crane_metrics(
    t, theta, payload_x, payload_y, x_ref, y_ref, force_x=None, force_y=None, *, t_end=None
) -> CraneMetrics:
    """Metrics of a crane run from sampled signals (arrays of equal length).

    ``x_ref``, ``y_ref``: the reference payload (= trolley) positions; ``t_end``: end of the
    move (default: the last sample, so the residual swing is Θ there)."""
    t = np.asarray(t, dtype=float)
    arrs = {"theta": theta, "payload_x": payload_x, "payload_y": payload_y, "x_ref": x_ref,
            "y_ref": y_ref}  # fmt: skip
    arrs = {k: np.asarray(v, dtype=float) for k, v in arrs.items()}
    for k, v in arrs.items():
        if v.shape != t.shape:
            raise ValueError(f"{k} must have the shape of t {t.shape}, got {v.shape}")
    if t.size < 2:
        raise ValueError("t must have at least 2 samples")
    if force_x is None or force_y is None:
        cost = float("nan")
    else:
        f2 = np.asarray(force_x, dtype=float) ** 2 + np.asarray(force_y, dtype=float) ** 2
        cost = float(np.trapezoid(f2, t))
    te = float(t[-1]) if t_end is None else V.finite("t_end", t_end)
    after = t >= te - 1e-12
    residual = float(np.max(np.abs(arrs["theta"][after]))) if np.any(after) else float("nan")
    return CraneMetrics(
        max_theta=float(np.max(np.abs(arrs["theta"]))),
        max_error_x=float(np.max(np.abs(arrs["payload_x"] - arrs["x_ref"]))),
        max_error_y=float(np.max(np.abs(arrs["payload_y"] - arrs["y_ref"]))),
        torque_cost=cost,
        residual_swing=residual,
    )
