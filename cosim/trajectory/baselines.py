"""The classical rest-to-rest trajectories of the paper's Table 1, as :class:`Profile` objects.

Each baseline moves ``distance`` in exactly ``duration`` seconds, at rest (position 0) before
``t = 0`` and at rest (position ``distance``) after ``duration``:

- ``min_acceleration``: cubic, minimises ½∫s̈² dt (s⁽⁴⁾ = 0); velocity zero at the ends,
  acceleration jumps there.
- ``min_jerk``: quintic, minimises ½∫s⃛² dt (s⁽⁶⁾ = 0); rest to rest up to acceleration.
- ``min_snap``: 7th-order, minimises ½∫(s⁽⁴⁾)² dt (s⁽⁸⁾ = 0); rest up to jerk.
- ``min_crackle``: 9th-order, minimises ½∫(s⁽⁵⁾)² dt (s⁽¹⁰⁾ = 0); rest up to snap.
- ``bang_bang``: acceleration ±4D/T², switching at T/2 (triangular velocity). Jerk and higher
  are Dirac impulses at 0, T/2 and T; as functions they are zero almost everywhere, which is
  what :meth:`derivatives` returns.
- ``vmax``: the paper's "Vmax lightning", constant velocity D/T; acceleration and higher are
  impulses at the ends (zero almost everywhere).
- ``min_torque``: the paper's minimal-torque (minimal electric energy) trajectory, minimising
  the dimensionless cost ½∫(r̈² + ṙ² + r²) dt with r(0) = ṙ(0) = 0, r(T) = D, ṙ(T) = 0. Its
  Euler–Lagrange equation is r⁽⁴⁾ − r̈ + r = 0, a linear ODE whose characteristic roots
  λ⁴ − λ² + 1 = 0 are λ = ±√3/2 ± i/2; the boundary-value problem is solved exactly as a 4×4
  linear system on that basis (no numerical integration).

The rest-to-rest polynomials are the regularised incomplete beta functions
s(τ) = D · I_τ(n, n), τ = t/T, i.e. s'(τ) ∝ τ^(n−1) (1−τ)^(n−1): the unique polynomial of degree
2n−1 with derivatives 1..n−1 zero at both ends, which is the minimiser of ½∫(s⁽ⁿ⁾)² dt
(its Euler–Lagrange equation s⁽²ⁿ⁾ = 0 with n boundary conditions at each end).
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable

import numpy as np
from numpy.polynomial import Polynomial

from cosim.trajectory.profile import Profile


def _check_move(distance: float, duration: float) -> tuple[float, float]:
    try:
        d, t = float(distance), float(duration)
    except (TypeError, ValueError):
        raise ValueError(
            f"distance (m) and duration (s) must be numbers, got {distance!r}, {duration!r}"
        ) from None
    if not math.isfinite(d):
        raise ValueError(f"distance (m) must be a finite number, got {distance!r}")
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"duration (s) must be a finite number > 0, got {duration!r}")
    return d, t


class _PiecewiseRestToRest(Profile):
    """Helper: a profile defined on [0, T] by ``_inside``; at rest outside."""

    name = "baseline"

    def __init__(self, distance: float, duration: float):
        self.distance, self.duration = _check_move(distance, duration)

    def _inside(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros((7, *t.shape))
        out[0] = np.where(t >= self.duration, self.distance, 0.0)
        inside = (t >= 0.0) & (t < self.duration)  # right-continuous: at rest from T on
        if np.any(inside):
            out[:, inside] = self._inside(t[inside])
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}(distance={self.distance!r}, duration={self.duration!r})"


class RestToRestPolynomial(_PiecewiseRestToRest):
    """The minimiser of ½∫(s⁽ⁿ⁾)² dt: degree 2n−1, derivatives 1..n−1 zero at both ends."""

    def __init__(self, distance: float, duration: float, order: int):
        super().__init__(distance, duration)
        if not (isinstance(order, int) and 1 <= order <= 5):
            raise ValueError(
                f"order (the minimised derivative) must be an integer in 1..5, got {order!r}"
            )
        self.order = order
        # s'(τ) ∝ τ^(n-1) (1-τ)^(n-1), normalised so that s(1) = 1
        shape = (Polynomial([0.0, 1.0]) * Polynomial([1.0, -1.0])) ** (order - 1)
        s = shape.integ()
        s = s / s(1.0)
        #: position polynomial in normalised time τ = t/T (s(0) = 0, s(1) = 1)
        self.normalised = s
        self._polys = [s.deriv(k) if k else s for k in range(7)]

    def _inside(self, t: np.ndarray) -> np.ndarray:
        tau = t / self.duration
        return np.stack(
            [self.distance * p(tau) / self.duration**k for k, p in enumerate(self._polys)]
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(distance={self.distance!r}, duration={self.duration!r}, "
            f"order={self.order})"
        )


class MinimumAcceleration(RestToRestPolynomial):
    """Cubic 3τ² − 2τ³ (minimises ½∫s̈² dt)."""

    name = "min_acceleration"

    def __init__(self, distance: float, duration: float):
        super().__init__(distance, duration, 2)


class MinimumJerk(RestToRestPolynomial):
    """Quintic 10τ³ − 15τ⁴ + 6τ⁵ (minimises ½∫s⃛² dt)."""

    name = "min_jerk"

    def __init__(self, distance: float, duration: float):
        super().__init__(distance, duration, 3)


class MinimumSnap(RestToRestPolynomial):
    """7th order 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷ (minimises ½∫(s⁽⁴⁾)² dt)."""

    name = "min_snap"

    def __init__(self, distance: float, duration: float):
        super().__init__(distance, duration, 4)


class MinimumCrackle(RestToRestPolynomial):
    """9th order 126τ⁵ − 420τ⁶ + 540τ⁷ − 315τ⁸ + 70τ⁹ (minimises ½∫(s⁽⁵⁾)² dt)."""

    name = "min_crackle"

    def __init__(self, distance: float, duration: float):
        super().__init__(distance, duration, 5)


class AccelerationBangBang(_PiecewiseRestToRest):
    """Acceleration +4D/T² on [0, T/2), −4D/T² on [T/2, T]: peak velocity 2D/T at T/2."""

    name = "bang_bang"

    def _inside(self, t: np.ndarray) -> np.ndarray:
        d, T = self.distance, self.duration
        a = 4.0 * d / T**2
        first = t < 0.5 * T
        out = np.zeros((7, *t.shape))
        out[0] = np.where(first, 0.5 * a * t**2, d - 0.5 * a * (T - t) ** 2)
        out[1] = np.where(first, a * t, a * (T - t))
        out[2] = np.where(first, a, -a)
        return out


class ConstantVelocity(_PiecewiseRestToRest):
    """The paper's "Vmax lightning": velocity D/T on [0, T), a jump start and an abrupt stop."""

    name = "vmax"

    def _inside(self, t: np.ndarray) -> np.ndarray:
        out = np.zeros((7, *t.shape))
        v = self.distance / self.duration
        out[0] = v * t
        out[1] = np.where(t < self.duration, v, 0.0)
        return out


#: the characteristic roots of λ⁴ − λ² + 1 = 0 (λ² = e^{±iπ/3})
MIN_TORQUE_ROOTS = (
    complex(math.sqrt(3) / 2, 0.5),
    complex(math.sqrt(3) / 2, -0.5),
    complex(-math.sqrt(3) / 2, 0.5),
    complex(-math.sqrt(3) / 2, -0.5),
)


class MinimumTorque(_PiecewiseRestToRest):
    """Minimiser of ½∫(r̈² + ṙ² + r²) dt, r(0)=ṙ(0)=0, r(T)=D, ṙ(T)=0: r⁽⁴⁾ − r̈ + r = 0.

    The paper calls the cost dimensionless: time is measured in units of ``time_unit`` (s),
    by default the duration itself (τ = t/T), so the shape is the same for every move and the
    three terms weigh alike whatever T is. A physical ``time_unit`` (e.g. 1 s, or 1/ω0 of a
    crane) gives the seconds-based variant, which for T ≫ time_unit lingers near the start and
    rushes at the end, because the r² term penalises being away from the origin.

    r(t) = Re Σ c_j exp(λ_j (t − t_j)/time_unit), with t_j = T for the
    growing roots and 0 for the decaying ones, so no exponential exceeds 1 on [0, T] and the
    4×4 boundary system stays well conditioned for any duration.
    """

    name = "min_torque"

    def __init__(self, distance: float, duration: float, time_unit: float | None = None):
        super().__init__(distance, duration)
        u = self.duration if time_unit is None else float(time_unit)
        if not (math.isfinite(u) and u > 0):
            raise ValueError(f"time_unit (s) must be a finite number > 0, got {time_unit!r}")
        self.time_unit = u
        T = self.duration / u
        self._roots = np.array(MIN_TORQUE_ROOTS)
        self._shift = np.array([T if lam.real > 0 else 0.0 for lam in MIN_TORQUE_ROOTS])
        rows = []
        for tau, order in ((0.0, 0), (0.0, 1), (T, 0), (T, 1)):
            rows.append(
                [
                    lam**order * cmath.exp(lam * (tau - sh))
                    for lam, sh in zip(self._roots, self._shift, strict=True)
                ]
            )
        rhs = np.array([0.0, 0.0, self.distance, 0.0], dtype=complex)
        self._coefficients = np.linalg.solve(np.array(rows), rhs)

    def _inside(self, t: np.ndarray) -> np.ndarray:
        tau = t / self.time_unit
        e = np.exp(self._roots[:, None] * (tau.ravel()[None, :] - self._shift[:, None]))
        ce = self._coefficients[:, None] * e
        out = np.stack(
            [
                np.real(np.sum(ce * self._roots[:, None] ** k, axis=0)) / self.time_unit**k
                for k in range(7)
            ]
        )
        return out.reshape((7, *t.shape))

    def cost(self, samples: int = 200001) -> float:
        """½∫(r̈² + ṙ² + r²) dτ over the move, τ = t/time_unit (trapezoidal on a dense grid)."""
        t = np.linspace(0.0, self.duration, samples)
        d = self._inside(t)  # the closed interval [0, T], end values from the inside
        u = self.time_unit
        integrand = d[0] ** 2 + (d[1] * u) ** 2 + (d[2] * u * u) ** 2
        return float(0.5 * np.sum((integrand[1:] + integrand[:-1]) * 0.5 * np.diff(t / u)))


#: name -> constructor ``(distance, duration) -> Profile``
BASELINES: dict[str, Callable[[float, float], Profile]] = {
    "min_jerk": MinimumJerk,
    "min_snap": MinimumSnap,
    "min_crackle": MinimumCrackle,
    "bang_bang": AccelerationBangBang,
    "min_acceleration": MinimumAcceleration,
    "min_torque": MinimumTorque,
    "vmax": ConstantVelocity,
}
