"""Geometric tracking controller on SE(3) with flatness feed-forward, and the mixer.

Lee, Leok, McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)", CDC 2010,
written for this package's z-up world frame (thrust along +b₃):

    e_x = x - x_d,  e_v = v - v_d
    F   = -k_x e_x - k_v e_v - k_i ∫e_x + m g e₃ + m a_d     (+ drag feed-forward D v_d)
    f   = F · R e₃                                             (collective thrust)
    b₃d = F/|F| (tilt limited to ``max_tilt``), b₁c = (cos ψ_d, sin ψ_d, 0)
    b₂d = b₃d × b₁c / |·|, b₁d = b₂d × b₃d,  R_d = [b₁d b₂d b₃d]
    e_R = ½ vee(R_dᵀ R - Rᵀ R_d),  e_Ω = Ω - Rᵀ R_d Ω_d
    M   = -k_R e_R - k_Ω e_Ω + Ω × J Ω - J (Ω̂ Rᵀ R_d Ω_d - Rᵀ R_d Ω̇_d)

The feed-forward Ω_d, Ω̇_d come from the reference by differential flatness
(:func:`reference_attitude`): the same construction of R applied to the reference thrust
direction ``t = a_d + g e₃`` and its derivatives j_d, s_d, ψ̇_d, ψ̈_d, differentiated in closed
form. ``(f, M)`` go through :class:`~cosim.models.mixer.Mixer` (saturation with priority
roll/pitch > thrust > yaw) to rotor speed references ``omega_ref_1..n``.

The controller is static apart from the integral of the position error: ``step(dt, ...)``
computes the outputs for the inputs given (direct feed-through) and then advances the
integrator by ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from math import isfinite
from operator import itemgetter

from . import _validate as V
from .mixer import Mixer
from .multirotor import Airframe, x500


@dataclass(frozen=True)
class ControllerParams:
    """Gains (SI). Defaults tuned for the x500: position loop ω_n ≈ 3 rad/s, ζ ≈ 1 (with the
    x500's 2 kg), attitude loop ω_n ≈ 25 rad/s, ζ ≈ 0.9 (with its inertia)."""

    #: position gain [N/m] per axis
    k_x: tuple[float, float, float] = (18.0, 18.0, 18.0)
    #: velocity gain [N s/m] per axis
    k_v: tuple[float, float, float] = (12.0, 12.0, 12.0)
    #: integral gain [N/(m s)] per axis (0 = none)
    k_i: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: limit of each component of the position-error integral [m s]
    integral_limit: float = 2.0
    #: attitude gain [N m/rad] about body x, y, z
    k_R: tuple[float, float, float] = (13.5, 13.5, 12.5)
    #: angular-rate gain [N m s/rad] about body x, y, z
    k_Omega: tuple[float, float, float] = (0.98, 0.98, 1.4)
    #: maximum tilt of the commanded thrust direction [rad]
    max_tilt: float = math.radians(60.0)
    #: 1 = use the flatness feed-forward (a_d, Ω_d, Ω̇_d), 0 = pure feedback + gravity
    feedforward: int = 1

    def __post_init__(self) -> None:
        for name in ("k_x", "k_v", "k_i", "k_R", "k_Omega"):
            object.__setattr__(self, name, V.vector(name, getattr(self, name), 3,
                                                    kind=V.non_negative))  # fmt: skip
        V.positive("integral_limit", self.integral_limit)
        V.in_range("max_tilt", self.max_tilt, 1e-3, math.pi / 2 - 1e-3)
        if self.feedforward not in (0, 1):
            raise ValueError(f"feedforward must be 0 or 1, got {self.feedforward!r}")
        object.__setattr__(self, "feedforward", int(self.feedforward))

    def as_dict(self) -> dict:
        return asdict(self)


# ----------------------------------------------------------------------------- vector helpers


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _add(*vs):
    if len(vs) == 2:
        a, b = vs
        return (a[0] + b[0], a[1] + b[1], a[2] + b[2])
    if len(vs) == 3:
        a, b, c = vs
        return (a[0] + b[0] + c[0], a[1] + b[1] + c[1], a[2] + b[2] + c[2])
    return (sum(v[0] for v in vs), sum(v[1] for v in vs), sum(v[2] for v in vs))


def _scale(k, v):
    return (k * v[0], k * v[1], k * v[2])


def _unit_jet(n, dn, ddn):
    """``u = n/|n|`` and its first two derivatives from those of ``n``."""
    n0, n1, n2 = n
    d0, d1, d2 = dn
    e0, e1, e2 = ddn
    k = 1.0 / math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    u0, u1, u2 = k * n0, k * n1, k * n2
    m = -(u0 * d0 + u1 * d1 + u2 * d2)
    du0, du1, du2 = k * (d0 + m * u0), k * (d1 + m * u1), k * (d2 + m * u2)
    dd = -(du0 * d0 + du1 * d1 + du2 * d2 + (u0 * e0 + u1 * e1 + u2 * e2))
    m2 = 2.0 * m
    return (
        (u0, u1, u2),
        (du0, du1, du2),
        (
            k * (e0 + m2 * du0 + dd * u0),
            k * (e1 + m2 * du1 + dd * u1),
            k * (e2 + m2 * du2 + dd * u2),
        ),
    )


def reference_attitude(t, dt_, ddt, psi, dpsi, ddpsi):
    """Flatness map of one instant (plain floats): thrust direction ``t`` (= a + g e₃ [+ drag])
    with derivatives ``dt_``, ``ddt`` and yaw ψ, ψ̇, ψ̈ → ``(R, Ω, Ω̇)``: R as columns
    (b₁, b₂, b₃), body rate Ω and body angular acceleration Ω̇ (body frame).

    R = [b₁ b₂ b₃] with b₃ = t/|t|, b₂ = b₃ × b₁c/|·|, b₁ = b₂ × b₃, b₁c = (cos ψ, sin ψ, 0);
    Ω̂ = RᵀṘ, so Ω = (b₃·ḃ₂, b₁·ḃ₃, b₂·ḃ₁) and Ω̇ = (ḃ₃·ḃ₂ + b₃·b̈₂, ...).
    The vectorised version to higher orders is :mod:`cosim.models.flatness`.
    """
    b3, db3, ddb3 = _unit_jet(t, dt_, ddt)
    c, s = math.cos(psi), math.sin(psi)
    # b1c = (c, s, 0), its derivatives (-s ψ̇, c ψ̇, 0) and (-s ψ̈ - c ψ̇², c ψ̈ - s ψ̇², 0);
    # crosses with a vector of zero z written out (the same products and sums)
    e0, e1 = -s * dpsi, c * dpsi
    f0, f1 = -s * ddpsi - c * dpsi * dpsi, c * ddpsi - s * dpsi * dpsi
    b30, b31, b32 = b3
    d30, d31, d32 = db3
    dd30, dd31, dd32 = ddb3
    n = (b31 * 0.0 - b32 * s, b32 * c - b30 * 0.0, b30 * s - b31 * c)
    dn = (
        (d31 * 0.0 - d32 * s) + (b31 * 0.0 - b32 * e1),
        (d32 * c - d30 * 0.0) + (b32 * e0 - b30 * 0.0),
        (d30 * s - d31 * c) + (b30 * e1 - b31 * e0),
    )
    ddn = (
        (dd31 * 0.0 - dd32 * s) + 2.0 * (d31 * 0.0 - d32 * e1) + (b31 * 0.0 - b32 * f1),
        (dd32 * c - dd30 * 0.0) + 2.0 * (d32 * e0 - d30 * 0.0) + (b32 * f0 - b30 * 0.0),
        (dd30 * s - dd31 * c) + 2.0 * (d30 * e1 - d31 * e0) + (b30 * f1 - b31 * f0),
    )
    b2, db2, ddb2 = _unit_jet(n, dn, ddn)
    b1 = _cross(b2, b3)
    db1 = _add(_cross(db2, b3), _cross(b2, db3))
    ddb1 = _add(_cross(ddb2, b3), _scale(2.0, _cross(db2, db3)), _cross(b2, ddb3))
    omega = (_dot(b3, db2), _dot(b1, db3), _dot(b2, db1))
    domega = (
        _dot(db3, db2) + _dot(b3, ddb2),
        _dot(db1, db3) + _dot(b1, ddb3),
        _dot(db2, db1) + _dot(b2, ddb1),
    )
    return (b1, b2, b3), omega, domega


class GeometricController:
    """``GeometricController(params, airframe)``; ``step(dt, **inputs)``; ``outputs()``.

    Inputs: ``x_ref, y_ref, z_ref, psi_ref, vx_ref, vy_ref, vz_ref, ax_ref, ay_ref, az_ref,
    jx_ref, jy_ref, jz_ref, sx_ref, sy_ref, sz_ref, vpsi_ref, apsi_ref`` and the body state
    ``x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r``. Outputs: ``omega_ref_1..n`` [rad/s],
    plus ``thrust`` [N], ``torque_x/y/z`` [N m] and ``saturated`` (1.0 when the mixer clipped).
    """

    reference_names = (
        "x_ref", "y_ref", "z_ref", "psi_ref", "vx_ref", "vy_ref", "vz_ref",
        "ax_ref", "ay_ref", "az_ref", "jx_ref", "jy_ref", "jz_ref",
        "sx_ref", "sy_ref", "sz_ref", "vpsi_ref", "apsi_ref",
    )  # fmt: skip
    state_names = ("x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "p", "q", "r")

    def __init__(self, params: ControllerParams | None = None, airframe: Airframe | None = None):
        self.params = params if params is not None else ControllerParams()
        self.airframe = airframe if airframe is not None else x500()
        if not isinstance(self.params, ControllerParams):
            raise ValueError("params must be a ControllerParams")
        if not isinstance(self.airframe, Airframe):
            raise ValueError("airframe must be an Airframe")
        self.mixer = Mixer(self.airframe)
        self.input_names = self.reference_names + self.state_names
        n = self.airframe.n_rotors
        self.output_names = tuple(f"omega_ref_{i + 1}" for i in range(n)) + (
            "thrust", "torque_x", "torque_y", "torque_z", "saturated",
        )  # fmt: skip
        self._constants()
        self.reset()

    def reset(self) -> None:
        af = self.airframe
        self.inputs = dict.fromkeys(self.input_names, 0.0)
        self.inputs.update(x=af.x0, y=af.y0, z=af.z0, qw=1.0)
        self.inputs.update(x_ref=af.x0, y_ref=af.y0, z_ref=af.z0)
        self.integral = [0.0, 0.0, 0.0]
        w = af.hover_omega()
        self._out = {f"omega_ref_{i + 1}": w for i in range(af.n_rotors)}
        self._out.update(thrust=af.mass * af.gravity, torque_x=0.0, torque_y=0.0,
                         torque_z=0.0, saturated=0.0)  # fmt: skip

    def step(self, dt: float, **inputs: float) -> None:
        if type(dt) is not float or not dt > 0.0 or dt == math.inf:
            dt = V.step_size(dt)
        store = self.inputs
        for k, v in inputs.items():
            if k not in store:
                raise ValueError(f"unknown input {k!r}; accepted: {', '.join(self.input_names)}")
            if type(v) is not float or not isfinite(v):
                v = V.finite(k, v)
            store[k] = v
        self._compute()
        if self._has_integral:
            u = self.inputs
            lim = self.params.integral_limit
            for i, a in enumerate("xyz"):
                e = u[a] - u[a + "_ref"]
                self.integral[i] = min(max(self.integral[i] + e * dt, -lim), lim)

    def _constants(self) -> None:
        """Parameters as plain floats, computed once (the per-step work is scalar)."""
        pr, af = self.params, self.airframe
        m, g = af.mass, af.gravity
        drag = af.drag
        iso = drag[0] == drag[1] == drag[2]
        self._has_integral = any(pr.k_i)
        self._c = (
            m, g, bool(pr.feedforward), drag[0] / m if iso else 0.0,
            pr.k_x, pr.k_v, pr.k_i, math.tan(pr.max_tilt), pr.k_R, pr.k_Omega, af.inertia,
        )  # fmt: skip
        self._get_inputs = itemgetter(*self.input_names)
        self._omega_names = tuple(f"omega_ref_{i + 1}" for i in range(af.n_rotors))

    def _compute(self) -> None:
        m, g, ff, dm, k_x, k_v, k_i, tmax, k_R, k_Om, J = self._c
        (x_ref, y_ref, z_ref, psi, vx_ref, vy_ref, vz_ref, ax, ay, az, jx, jy, jz, sx, sy, sz,
         dpsi, ddpsi, x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r) = self._get_inputs(
            self.inputs)  # fmt: skip
        ex = (x - x_ref, y - y_ref, z - z_ref)
        ev = (vx - vx_ref, vy - vy_ref, vz - vz_ref)
        if ff:
            a_d = (ax, ay, az)
            j_d = (jx, jy, jz)
            s_d = (sx, sy, sz)
        else:
            a_d = j_d = s_d = (0.0, 0.0, 0.0)
            dpsi = ddpsi = 0.0
        # reference thrust direction t = a + g e3 + (d/m) v and its derivatives
        t_ref = (a_d[0] + dm * vx_ref, a_d[1] + dm * vy_ref, a_d[2] + g + dm * vz_ref)
        dt_ref = (j_d[0] + dm * a_d[0], j_d[1] + dm * a_d[1], j_d[2] + dm * a_d[2])
        ddt_ref = (s_d[0] + dm * j_d[0], s_d[1] + dm * j_d[1], s_d[2] + dm * j_d[2])
        integral = self.integral
        F = [
            -k_x[i] * ex[i] - k_v[i] * ev[i] - k_i[i] * integral[i] + m * t_ref[i]
            for i in (0, 1, 2)
        ]
        # tilt limit on the commanded direction
        if F[2] <= 0.0:
            F[2] = 1e-3 * m * g
        horiz = math.hypot(F[0], F[1])
        if horiz > tmax * F[2]:
            k = tmax * F[2] / horiz
            F[0] *= k
            F[1] *= k
        qn = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        if not qn > 0.0:
            raise ValueError("GeometricController: body quaternion (qw, qx, qy, qz) is zero")
        qw, qx, qy, qz = qw / qn, qx / qn, qy / qn, qz / qn
        # body axes in world (columns of R)
        c0 = (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qw * qz), 2 * (qx * qz - qw * qy))
        c1 = (2 * (qx * qy - qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz + qw * qx))
        c2 = (2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy))
        F0, F1, F2 = F
        thrust = F0 * c2[0] + F1 * c2[1] + F2 * c2[2]
        # desired attitude from F and psi_ref; feed-forward rates from the reference
        inv = 1.0 / math.sqrt(F0 * F0 + F1 * F1 + F2 * F2)
        b3d = (inv * F0, inv * F1, inv * F2)
        b1c = (math.cos(psi), math.sin(psi), 0.0)
        n = _cross(b3d, b1c)
        nn = math.sqrt(_dot(n, n))
        if nn < 1e-9:  # thrust direction along b1c: keep the current heading axis
            n = _cross(b3d, c0)
            nn = math.sqrt(_dot(n, n))
        inv = 1.0 / nn
        b2d = (inv * n[0], inv * n[1], inv * n[2])
        b1d = _cross(b2d, b3d)
        if ff:
            _, om_d, dom_d = reference_attitude(t_ref, dt_ref, ddt_ref, psi, dpsi, ddpsi)
        else:
            om_d, dom_d = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        # RtRd[i][j] = c_i . Rd_j
        r00, r01, r02 = _dot(c0, b1d), _dot(c0, b2d), _dot(c0, b3d)
        r10, r11, r12 = _dot(c1, b1d), _dot(c1, b2d), _dot(c1, b3d)
        r20, r21, r22 = _dot(c2, b1d), _dot(c2, b2d), _dot(c2, b3d)
        # e_R = 1/2 vee(Rd^T R - R^T Rd); (R^T Rd)^T = Rd^T R
        eR = (0.5 * (r12 - r21), 0.5 * (r20 - r02), 0.5 * (r01 - r10))
        o0, o1, o2 = om_d
        om_b = (  # R^T Rd Ω_d
            r00 * o0 + r01 * o1 + r02 * o2,
            r10 * o0 + r11 * o1 + r12 * o2,
            r20 * o0 + r21 * o1 + r22 * o2,
        )
        o0, o1, o2 = dom_d
        dom_b = (
            r00 * o0 + r01 * o1 + r02 * o2,
            r10 * o0 + r11 * o1 + r12 * o2,
            r20 * o0 + r21 * o1 + r22 * o2,
        )
        Om = (p, q, r)
        eOm = (p - om_b[0], q - om_b[1], r - om_b[2])
        JOm = (J[0] * p, J[1] * q, J[2] * r)
        gyro = _cross(Om, JOm)
        cor = _cross(Om, om_b)  # Ω̂ Rᵀ R_d Ω_d
        M0, M1, M2 = (
            -k_R[i] * eR[i] - k_Om[i] * eOm[i] + gyro[i] - J[i] * (cor[i] - dom_b[i])
            for i in (0, 1, 2)
        )
        mixer = self.mixer
        w = mixer.rotor_speeds(thrust, M0, M1, M2)
        out = dict(zip(self._omega_names, w, strict=True))
        out["thrust"] = thrust
        out["torque_x"] = M0
        out["torque_y"] = M1
        out["torque_z"] = M2
        out["saturated"] = 1.0 if mixer.saturated else 0.0
        self._out = out

    def outputs(self) -> dict[str, float]:
        return dict(self._out)
