"""A smooth path through waypoints, parametrised in time by the 1-D profile.

Geometry: f(u), an interpolating B-spline of degree 7 through the waypoints (all axes,
yaw included), with u the cumulative chord length (weighted per axis), so |f'| ≈ 1. A degree-7
spline is C⁶ at its knots; its ends have f'' = f''' = f'''' = 0. Time: q(t) = f(s(t)), s a
rest-to-rest profile from 0 to the total chord length U. The composition is continuous to the
6th derivative (pop) because both f (C⁶) and s (C⁶) are, and it is at rest at both ends.

The derivatives of the composition follow from the chain rule to 6th order — Faà di Bruno:

    q⁽ⁿ⁾(t) = Σ_{k=1..n} f⁽ᵏ⁾(s(t)) · B_{n,k}(ṡ, s̈, …, s⁽ⁿ⁻ᵏ⁺¹⁾)

with B_{n,k} the partial Bell polynomials (e.g. q̈ = f''ṡ² + f's̈, q⃛ = f'''ṡ³ + 3f''ṡs̈ + f's⃛).
The path's curvature terms (k ≥ 2) add to the straight-line term f's⁽ⁿ⁾, so limits on s alone
do not bound the axes. :func:`smooth_path` therefore plans s with limits λᵏ·L_k/max|f'| (the
straight-line bound scaled by a speed factor λ ≤ 1, order k), composes, samples every axis's
derivatives densely, and bisects on λ for the largest one whose sampled peaks all satisfy the
per-axis (and path-norm) limits; the result is verified on a denser grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from cosim.trajectory.multiaxis import (
    DEFAULT_AXES,
    LIMIT_ORDER,
    TRANSLATION_AXES,
    MultiAxisTrajectory,
    _limits_per_axis,
    check_axes,
)
from cosim.trajectory.profile import Profile
from cosim.trajectory.waypoints import check_waypoints

SPLINE_DEGREE = 7


def bell_polynomials(x: Sequence[np.ndarray], n_max: int = 6) -> dict[tuple[int, int], np.ndarray]:
    """Partial Bell polynomials B_{n,k}(x₁, x₂, …) for 1 ≤ k ≤ n ≤ n_max (x[j-1] = x_j).

    Recurrence: B_{n,k} = Σ_{i=1..n−k+1} C(n−1, i−1) x_i B_{n−i,k−1}, B_{0,0} = 1.
    """
    shape = np.shape(x[0])
    bell: dict[tuple[int, int], np.ndarray] = {(0, 0): np.ones(shape)}
    for n in range(1, n_max + 1):
        bell[(n, 0)] = np.zeros(shape)
        for k in range(1, n + 1):
            acc = np.zeros(shape)
            for i in range(1, n - k + 2):
                prev = bell.get((n - i, k - 1))
                if prev is not None:
                    acc = acc + math.comb(n - 1, i - 1) * x[i - 1] * prev
            bell[(n, k)] = acc
    return bell


def compose_derivatives(f_derivs: np.ndarray, s_derivs: np.ndarray) -> np.ndarray:
    """Derivatives 0..6 of q(t) = f(s(t)) by Faà di Bruno.

    ``f_derivs``: shape (7, n_axes, N), f⁽ᵏ⁾ evaluated at s(t); ``s_derivs``: shape (7, N),
    s⁽ʲ⁾(t). Returns shape (7, n_axes, N).
    """
    bell = bell_polynomials([s_derivs[j] for j in range(1, 7)])
    out = np.empty_like(f_derivs)
    out[0] = f_derivs[0]
    for n in range(1, 7):
        out[n] = sum(f_derivs[k] * bell[(n, k)][None, :] for k in range(1, n + 1))
    return out


class SmoothPath:
    """The geometric path f(u), u ∈ [0, U]: a degree-7 interpolating spline (C⁶)."""

    def __init__(self, waypoints, axes: Sequence[str] = DEFAULT_AXES, weights=None):
        self.axes = check_axes(axes)
        points = check_waypoints(waypoints, self.axes)
        w = np.ones(len(self.axes)) if weights is None else np.asarray(weights, dtype=float)
        if w.shape != (len(self.axes),) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f"weights must be one finite number > 0 per axis, got {weights!r}")
        chords = np.linalg.norm(np.diff(points, axis=0) * w, axis=1)
        #: the parameter of each waypoint (cumulative weighted chord length)
        self.knots = np.concatenate(([0.0], np.cumsum(chords)))
        self.length = float(self.knots[-1])
        self.points = points
        zero = np.zeros(len(self.axes))
        ends = [(2, zero), (3, zero), (4, zero)]
        # with two waypoints this is the straight line (the only such degree-7 polynomial)
        self.spline: BSpline = make_interp_spline(
            self.knots, points, k=SPLINE_DEGREE, bc_type=(ends, ends)
        )
        self._derivs = [self.spline] + [self.spline.derivative(k) for k in range(1, 7)]

    def derivatives(self, u) -> np.ndarray:
        """f and its u-derivatives 1..6 at ``u`` (clamped to [0, U]): (7, n_axes, *u.shape)."""
        u = np.clip(np.asarray(u, dtype=float), 0.0, self.length)
        flat = u.ravel()
        out = np.stack([d(flat).T for d in self._derivs])
        return out.reshape((7, len(self.axes), *u.shape))

    def max_tangent(self, samples: int = 20001) -> np.ndarray:
        """max over u of |f_i'(u)| per axis, and of ‖f'_xyz‖ as the last entry."""
        d1 = self.derivatives(np.linspace(0.0, self.length, samples))[1]
        trans = [i for i, a in enumerate(self.axes) if a in TRANSLATION_AXES]
        norm = np.linalg.norm(d1[trans], axis=0).max() if trans else 0.0
        return np.append(np.abs(d1).max(axis=1), norm)


class PathTrajectory(MultiAxisTrajectory):
    """q(t) = f(s(t)·U/S): the path traversed by a rest-to-rest profile of distance S."""

    def __init__(self, path: SmoothPath, profile: Profile):
        if not isinstance(profile, Profile):
            raise ValueError(f"profile must be a Profile, got {type(profile).__name__}")
        self.path = path
        self.profile = profile
        self.axes = path.axes
        self.duration = float(profile.duration)
        self.start = path.points[0]
        self.end = path.points[-1]
        self._scale = path.length / float(profile.distance)

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        flat = t.ravel()
        s = self.profile.derivatives(flat) * self._scale
        f = self.path.derivatives(s[0])
        return compose_derivatives(f, s).reshape((7, len(self.axes), *t.shape))


def _violation(traj: PathTrajectory, axis_limits, path_limits, trans, samples: int) -> float:
    """max over orders, axes (and the path norm) of sampled peak / limit."""
    t = np.linspace(0.0, traj.duration, samples)
    d = traj.derivatives(t)
    worst = 0.0
    for name, k in LIMIT_ORDER.items():
        for i, lim in axis_limits.items():
            value = getattr(lim, name)
            if value is not None:
                worst = max(worst, float(np.abs(d[k, i]).max()) / value)
        if path_limits is not None and trans:
            value = getattr(path_limits, name)
            if value is not None:
                worst = max(worst, float(np.linalg.norm(d[k, trans], axis=0).max()) / value)
    return worst


def smooth_path(
    waypoints,
    *,
    axes: Sequence[str] = DEFAULT_AXES,
    limits=None,
    path_limits=None,
    period: float | None = None,
    settling_time: float | None = None,
    weights=None,
    margin: float = 1e-3,
    samples_per_second: float = 400.0,
    tolerance: float = 1e-3,
) -> PathTrajectory:
    """A C⁶ path through ``waypoints`` whose composed derivatives respect the limits.

    ``limits``: one ``Limits`` for every axis or a mapping axis -> ``Limits``; ``path_limits``:
    ``Limits`` on the norm of the (x, y, z) derivatives; ``period`` / ``settling_time``: the
    pop period for the 1-D profile (as in ``plan``). The sampled peaks are kept below
    (1 − ``margin``)·limit during the search; the final trajectory is checked on a 4× denser
    grid (``verified_ratio`` ≤ 1). ``speed_factor`` is the λ found (1 = straight-line bound).
    """
    from cosim.trajectory.smooth import Limits, plan

    path = SmoothPath(waypoints, axes, weights)
    axes = path.axes
    per_axis = _limits_per_axis(limits, axes)
    axis_limits = {axes.index(a): lim for a, lim in per_axis.items() if lim is not None}
    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    tangent = path.max_tangent()
    base: dict[str, float] = {}
    for name in LIMIT_ORDER:
        bounds = [
            getattr(lim, name) / tangent[i]
            for i, lim in axis_limits.items()
            if getattr(lim, name) is not None and tangent[i] > 0
        ]
        if path_limits is not None and getattr(path_limits, name) is not None and tangent[-1] > 0:
            bounds.append(getattr(path_limits, name) / tangent[-1])
        if bounds:
            base[name] = min(bounds)

    def build(lam: float) -> PathTrajectory:
        s_limits = Limits(**{n: v * lam ** LIMIT_ORDER[n] for n, v in base.items()})
        profile = plan(path.length, s_limits, period=period, settling_time=settling_time)
        return PathTrajectory(path, profile)

    def ratio(traj: PathTrajectory, density: float) -> float:
        samples = max(4001, int(density * traj.duration) + 1)
        return _violation(traj, axis_limits, path_limits, trans, samples)

    target = 1.0 - margin
    traj = build(1.0)
    lam = 1.0
    if base and ratio(traj, samples_per_second) > target:
        lo, hi = 0.0, 1.0
        # shrink until feasible, then bisect between the last infeasible and feasible factors
        while True:
            hi_traj = build(hi * 0.5)
            if ratio(hi_traj, samples_per_second) <= target:
                lo, hi = hi * 0.5, hi
                traj, lam = hi_traj, lo
                break
            hi *= 0.5
            if hi < 1e-9:
                raise ValueError("limits cannot be met on this path (speed factor below 1e-9)")
        while (hi - lo) > tolerance * lo:
            mid = 0.5 * (lo + hi)
            candidate = build(mid)
            if ratio(candidate, samples_per_second) <= target:
                lo, traj, lam = mid, candidate, mid
            else:
                hi = mid
    traj.speed_factor = lam
    traj.verified_ratio = ratio(traj, 4 * samples_per_second) if base else 0.0
    if traj.verified_ratio > 1.0:
        raise ValueError(
            f"smooth path: sampled peaks exceed the limits by {traj.verified_ratio - 1:.2e} "
            "on the verification grid; raise samples_per_second or margin"
        )
    return traj
