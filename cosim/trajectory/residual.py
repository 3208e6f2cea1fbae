"""Residual vibration of a damped mode driven by a planned move: closed form and quadrature.

The mode is the oscillator driven by the move's acceleration a(t),

    x'' + 2ζω x' + ω² x = −a(t),     x(0) = x'(0) = 0,

(for a pendulum of length L in small angles, x = L·θ and ω² = g/L: x is the payload's swing
relative to the suspension point, in the units of the distance). The **residual** is the
amplitude of the free oscillation left when the move ends at T,

    r = √(x(T)² + (x'(T)/ω)²) = √(2E)/ω,        E = x'(T)²/2 + ω² x(T)²/2,

the energy amplitude (for ζ = 0 the swing's amplitude ever after; with damping it then decays
as e^{−ζω(t − T)}).

Duhamel's integral with λ = −ζω + iω_d, ω_d = ω√(1 − ζ²), gives both states from one number,

    z = ∫₀^T a(τ) e^{λ(T − τ)} dτ,     x(T) = −Im z / ω_d,    x'(T) = −Re z + (ζω/ω_d) Im z,

and z = e^{λT} L_a(λ), L_a the Laplace transform of the acceleration. For a member of the
family (docs/planner.md) the velocity is D times the convolution of unit-area windows, the
Hann pulse of period P and the boxes of widths w_k, so L_a is a product: with
shc(u) = sinh(u)/u, T = P + Σ w_k, Ω = 2π/P and u = λ − iΩ,

    z = −D e^{iω_d T/2} · shc(uP/2) · Ω²/(λ + iΩ) · Π_k shc(λ w_k/2)

(the Hann pulse's transform (1 − e^{−λP})/(λP) · Ω²/(λ² + Ω²), written with
sinh(λP/2) = −sinh(uP/2) so that its removable singularity at λ = iΩ is harmless; the factor
e^{−ζωT/2} is spread over the factors, each shc scaled by e^{Re u}, so nothing overflows). A
box's factor vanishes at ω_d w = 2πm (exactly only without damping: with ζ > 0 it is about ζ
there), the Hann pulse's at ω_d P = 2πm, m ≥ 2. An input shaper (impulses A_i at t_i,
cosim/trajectory/shaping.py) multiplies z by Σ A_i e^{λ(t_n − t_i)}.

:func:`residual` uses the closed form for :class:`SmoothProfile` and shaped ones and
quadrature for any other profile; :func:`integrated_residual` is the quadrature (Gauss–Legendre
on panels between the profile's breakpoints), the independent check the tests compare with.
"""

from __future__ import annotations

import math

import numpy as np

from .family import SmoothProfile, pulse_starts
from .profile import Profile
from .shaping import ShapedProfile, Shaper

#: below this |u| the scaled sinh(u)/u is its Taylor series (error < 1e-17 relative)
_SERIES = 1e-3


def _check(omega, zeta) -> tuple[np.ndarray, float]:
    w = np.asarray(omega, dtype=float)
    if not np.all(np.isfinite(w) & (w > 0)):
        raise ValueError(f"omega (angular frequency, rad/s) must be finite and > 0, got {omega!r}")
    z = float(zeta)
    if not (math.isfinite(z) and 0.0 <= z < 1.0):
        raise ValueError(f"zeta (damping ratio) must be in [0, 1), got {zeta!r}")
    return w, z


def _shc_scaled(u: np.ndarray) -> np.ndarray:
    """e^{Re u}·sinh(u)/u for Re u ≤ 0 (bounded by 1 in modulus)."""
    re = u.real
    small = np.abs(u) < _SERIES
    safe = np.where(small, 1.0, u)
    big = (np.exp(safe + re) - np.exp(-safe + re)) / (2.0 * safe)
    u2 = u * u
    series = np.exp(re) * (1.0 + u2 / 6.0 + u2 * u2 / 120.0)
    return np.where(small, series, big)


def _lambda(omega: np.ndarray, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    return -zeta * omega + 1j * wd, wd


def window_transfer(distance: float, period: float, widths, omega, zeta: float = 0.0):
    """z (above) for a member of the family: ``distance`` (signed), P, the box ``widths``
    (shape (..., k): broadcast against ``omega``'s shape + (k,)), at each ``omega``."""
    w, z = _check(omega, zeta)
    lam, wd = _lambda(w, z)
    widths = np.asarray(widths, dtype=float)
    big_omega = 2.0 * math.pi / period
    total = period + widths.sum(axis=-1)
    boxes = np.prod(_shc_scaled(lam[..., None] * widths / 2.0), axis=-1)
    u = lam - 1j * big_omega
    hann = _shc_scaled(u * period / 2.0) * big_omega**2 / (lam + 1j * big_omega)
    return -distance * np.exp(0.5j * wd * total) * hann * boxes


def shaper_factor(shaper: Shaper, omega, zeta: float = 0.0):
    """Σ A_i e^{λ(t_n − t_i)}: what a shaper multiplies z by (1 for the identity shaper)."""
    w, z = _check(omega, zeta)
    lam, _ = _lambda(w, z)
    tn = shaper.times[-1]
    return sum(
        a * np.exp(lam * (tn - t)) for a, t in zip(shaper.amplitudes, shaper.times, strict=True)
    )


def transfer(profile: Profile, omega, zeta: float = 0.0):
    """z for a :class:`SmoothProfile`, possibly shaped (closed form); None for other kinds."""
    if isinstance(profile, ShapedProfile):
        inner = transfer(profile.base, omega, zeta)
        return None if inner is None else inner * shaper_factor(profile.shaper, omega, zeta)
    if isinstance(profile, SmoothProfile):
        return window_transfer(profile.distance, profile.period, profile.widths, omega, zeta)
    return None


def amplitude(z, omega, zeta: float = 0.0):
    """The residual √(x² + (x'/ω)²) from z (module docstring)."""
    w, zt = _check(omega, zeta)
    wd = w * math.sqrt(1.0 - zt * zt)
    x = -z.imag / wd
    v = -z.real + (zt * w / wd) * z.imag
    return np.hypot(x, v / w)


def residual(profile: Profile, omega, zeta: float = 0.0):
    """Residual amplitude (units of the distance) of the mode (ω [rad/s], ζ) after ``profile``.

    Closed form for the family (and shaped members), quadrature otherwise. Vectorised over
    ``omega``; returns a float for a scalar ``omega``."""
    z = transfer(profile, omega, zeta)
    out = integrated_residual(profile, omega, zeta) if z is None else amplitude(z, omega, zeta)
    return float(out) if np.ndim(out) == 0 else out


def sensitivity(profile: Profile, omega: float, zeta: float = 0.0, ratios=None):
    """The sensitivity curve: residual at ``ratios`` × ω (default 0.5 .. 1.5, 201 points).

    Returns ``(ratios, residuals)``."""
    ratios = np.linspace(0.5, 1.5, 201) if ratios is None else np.asarray(ratios, dtype=float)
    return ratios, np.asarray(residual(profile, omega * ratios, zeta))


def _breaks(profile: Profile) -> list[float]:
    """Times where a derivative of the profile may be non-smooth (panel edges)."""
    if isinstance(profile, ShapedProfile):
        inner = _breaks(profile.base)
        return sorted({b + t for t in profile.shaper.times for b in inner})
    if isinstance(profile, SmoothProfile):
        starts, _ = pulse_starts(profile.widths)
        return sorted({0.0, profile.duration, *starts, *(starts + profile.period)})
    return [0.0, float(profile.duration)]


def integrated_residual(
    profile: Profile, omega, zeta: float = 0.0, panels: int = 400, nodes: int = 12
):
    """The residual by quadrature of Duhamel's integral (module docstring): Gauss–Legendre with
    ``nodes`` points on ``panels`` equal panels between consecutive breakpoints of the profile
    (pulse edges for the family; shaper copies shifted), of the profile's own acceleration.
    For the family's smooth pieces its error is below 1e-12 of the unsuppressed residual for
    ω T up to ~1e4 (tested against the closed form)."""
    w, zt = _check(omega, zeta)
    shape = w.shape
    w = w.reshape(-1)
    edges = _breaks(profile)
    x, q = np.polynomial.legendre.leggauss(nodes)
    taus, weights = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        if hi <= lo:
            continue
        sub = np.linspace(lo, hi, panels + 1)
        half, mid = np.diff(sub) / 2, (sub[1:] + sub[:-1]) / 2
        taus.append((mid[:, None] + half[:, None] * x).ravel())
        weights.append((half[:, None] * q).ravel())
    tau, weight = np.concatenate(taus), np.concatenate(weights)
    a = profile.derivatives(tau)[2]
    t_end = float(profile.duration)
    lam, _ = _lambda(w, zt)
    z = np.exp(np.outer(lam, t_end - tau)) @ (weight * a)
    out = amplitude(z, w, zt).reshape(shape)
    return float(out) if out.ndim == 0 else out
