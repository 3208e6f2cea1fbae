"""Paths through waypoints: legs blended inside a corridor, or one global smooth spline.

:func:`corridor_path` (the waypoint files' ``mode = "path"``): the rest-to-rest straight legs
of the family, the next one started before the previous one ends (a superposition, so every
derivative to pop stays continuous), each overlap the largest for which the path stays within
``corridor`` metres of the polyline and within every limit; never slower than stopping at each
waypoint. :func:`max_deviation` measures any trajectory's distance from its polyline.

:func:`smooth_path` (``mode = "spline"``), one global interpolating spline, described below;
being global it can swing far from the polyline, so it is refused beyond its corridor.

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
#: the default corridor (m): the largest distance a path may come off its waypoint polyline
DEFAULT_CORRIDOR = 0.5


def check_corridor(corridor) -> float:
    """``corridor`` (m) as a float: a number >= 0, ``inf`` (or None) = unbounded."""
    if corridor is None:
        return math.inf
    if isinstance(corridor, bool) or not isinstance(corridor, int | float):
        raise ValueError(f"corridor (m) must be a number >= 0 or inf, got {corridor!r}")
    value = float(corridor)
    if math.isnan(value) or value < 0:
        raise ValueError(f"corridor (m) must be a number >= 0 or inf, got {corridor!r}")
    return value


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


def _axis_ratio(values: np.ndarray, lim, name: str) -> float:
    """Sampled peak / limit of one axis's derivative ``name``: |value| against the bound, or,
    for the two-sided velocity and acceleration of :class:`AsymmetricLimits`, each sign
    against its own side."""
    lower = getattr(lim, f"min_{name}", None)
    if lower is None:
        return float(np.abs(values).max()) / lim.bound(name)
    return max(float(values.max()) / lim.bound(name), float(-values.min()) / -lower, 0.0)


def _violation(traj: PathTrajectory, axis_limits, path_limits, trans, samples: int) -> float:
    """max over orders, axes (and the path norm) of sampled peak / limit."""
    t = np.linspace(0.0, traj.duration, samples)
    d = traj.derivatives(t)
    worst = 0.0
    for name, k in LIMIT_ORDER.items():
        for i, lim in axis_limits.items():
            value = lim.bound(name)
            if math.isfinite(value):
                worst = max(worst, _axis_ratio(d[k, i], lim, name))
        if path_limits is not None and trans:
            value = path_limits.bound(name)
            if math.isfinite(value):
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
    corridor: float | None = DEFAULT_CORRIDOR,
) -> PathTrajectory:
    """A C⁶ path through ``waypoints`` whose composed derivatives respect the limits.

    ``limits``: one ``Limits`` for every axis or a mapping axis -> ``Limits``; ``path_limits``:
    ``Limits`` on the norm of the (x, y, z) derivatives; ``period`` / ``settling_time``: the
    pop period for the 1-D profile (as in ``plan``). The sampled peaks are kept below
    (1 − ``margin``)·limit during the search; the final trajectory is checked on a 4× denser
    grid (``verified_ratio`` ≤ 1). ``speed_factor`` is the λ found (1 = straight-line bound).
    ``corridor`` (m; default :data:`DEFAULT_CORRIDOR`, ``inf`` = unchecked): the spline is
    global, so it may swing far from the waypoints' polyline (a lawnmower of 50 m legs and 2 m
    hops: 16 m); a spline that comes further off than ``corridor`` is refused in one line
    (:func:`corridor_path` always keeps its corridor). ``max_deviation``: the distance found.
    """
    from cosim.trajectory.smooth import Limits, plan

    corridor = check_corridor(corridor)
    path = SmoothPath(waypoints, axes, weights)
    if not math.isinf(corridor):
        # the geometry alone decides the deviation: refuse before the (slower) timing search
        u = np.linspace(0.0, path.length, max(4001, int(40 * path.length) + 1))
        trans = [i for i, a in enumerate(path.axes) if a in TRANSLATION_AXES]
        if trans:
            off = polyline_distances(path.derivatives(u)[0][trans].T, path.points[:, trans])
            k = int(np.argmax(off))
            if off[k] > corridor:
                raise ValueError(
                    f"corridor: the spline through the waypoints comes {off[k]:.4g} m off their "
                    f"polyline (at {u[k]:.4g} m along it), beyond its corridor of {corridor:g} m; "
                    "use mode 'path' (legs blended within the corridor) or a wider corridor"
                )
    axes = path.axes
    per_axis = _limits_per_axis(limits, axes)
    axis_limits = {axes.index(a): lim for a, lim in per_axis.items() if lim is not None}
    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    tangent = path.max_tangent()
    base: dict[str, float] = {}
    for name in LIMIT_ORDER:
        bounds = [
            lim.bound(name) / tangent[i]
            for i, lim in axis_limits.items()
            if math.isfinite(lim.bound(name)) and tangent[i] > 0
        ]
        if path_limits is not None and path_limits.bounded(name) and tangent[-1] > 0:
            bounds.append(path_limits.bound(name) / tangent[-1])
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
    traj.corridor = corridor
    traj.max_deviation, traj.deviation_time = max_deviation(traj, path.points)
    traj.verified_ratio = ratio(traj, 4 * samples_per_second) if base else 0.0
    if traj.verified_ratio > 1.0:
        raise ValueError(
            f"smooth path: sampled peaks exceed the limits by {traj.verified_ratio - 1:.2e} "
            "on the verification grid; raise samples_per_second or margin"
        )
    return traj


# ------------------------------------------------------------------------- corridor paths


def segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point (rows of ``points``, shape (N, d)) to the segment [a, b]."""
    ab = b - a
    length2 = float(ab @ ab)
    rel = points - a
    if length2 == 0.0:
        return np.linalg.norm(rel, axis=1)
    lam = np.clip(rel @ ab / length2, 0.0, 1.0)
    return np.linalg.norm(rel - lam[:, None] * ab, axis=1)


def polyline_distances(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Distance of each point (N, d) to the polyline through ``vertices`` (M, d)."""
    out = np.full(len(points), math.inf)
    for a, b in zip(vertices[:-1], vertices[1:], strict=True):
        out = np.minimum(out, segment_distances(points, a, b))
    return out


def max_deviation(trajectory, waypoints, samples_per_second: float = 400.0) -> tuple[float, float]:
    """The largest distance (m) of the trajectory's (x, y, z) position from the polyline of
    ``waypoints`` (one row per waypoint, the trajectory's axes), sampled at
    ``samples_per_second`` (at least 4001 samples), and the time (s) where it occurs.
    (0, 0) when the trajectory has no translational axis."""
    axes = tuple(trajectory.axes)
    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    if not trans:
        return 0.0, 0.0
    vertices = np.asarray(waypoints, dtype=float)[:, trans]
    n = max(4001, int(samples_per_second * trajectory.duration) + 1)
    t = np.linspace(0.0, trajectory.duration, n)
    position = np.asarray(trajectory.derivatives(t))[0][trans].T
    dist = polyline_distances(position, vertices)
    k = int(np.argmax(dist))
    return float(dist[k]), float(t[k])


class CorridorPath(MultiAxisTrajectory):
    """Rest-to-rest legs overlapped in time (blended by superposition)::

        q(t) = w₀ + Σᵢ (legᵢ(t − tᵢ) − wᵢ)

    legᵢ the straight move from waypoint wᵢ to wᵢ₊₁ (a member of the family on each axis,
    holding wᵢ before its start and wᵢ₊₁ after its end), tᵢ its start. Each leg is continuous
    to pop everywhere, at rest with every derivative zero at its ends, so the sum is continuous
    to pop at every junction whatever the overlaps. Leg i + 1 starts ``overlaps[i]`` seconds
    before leg i ends (0 = a stop at the waypoint); at most two legs move at any time.
    """

    def __init__(
        self,
        legs: Sequence[MultiAxisTrajectory],
        starts: Sequence[float],
        *,
        hold_after: float = 0.0,
    ):
        legs = list(legs)
        if not legs:
            raise ValueError("legs must contain at least one trajectory")
        if len(starts) != len(legs):
            raise ValueError(f"starts must hold one time per leg ({len(legs)}), got {len(starts)}")
        self.legs = legs
        self.starts = np.array([float(s) for s in starts])
        self.axes = legs[0].axes
        self.start = legs[0].start
        self.end = legs[-1].end
        ends = self.starts + np.array([leg.duration for leg in legs])
        if not (np.all(np.isfinite(self.starts)) and self.starts[0] >= 0):
            raise ValueError(f"starts (s) must be finite and >= 0, got {list(starts)!r}")
        if np.any(np.diff(self.starts) < 0) or np.any(self.starts[2:] < ends[:-2]):
            raise ValueError("starts: legs must start in order, at most two moving at a time")
        self.overlaps = np.maximum(ends[:-1] - self.starts[1:], 0.0)
        self.duration = float(ends[-1] + hold_after)

    def derivatives(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        flat = t.ravel()
        out = np.zeros((7, len(self.axes), flat.size))
        out[0] = self.start[:, None]
        for leg, t0 in zip(self.legs, self.starts.tolist(), strict=True):
            tau = flat - t0
            after = tau >= leg.duration
            if np.any(after):
                out[0][:, after] += (leg.end - leg.start)[:, None]
            moving = (tau > 0.0) & ~after
            if np.any(moving):
                d = leg.derivatives(tau[moving])
                d[0] -= leg.start[:, None]
                out[:, :, moving] += d
        return out.reshape((7, len(self.axes), *t.shape))


def _blend_window(a, b, overlap: float, samples: int):
    """Over the overlap (times relative to b's start): the derivatives of ``a`` ending
    ``overlap`` s after ``b`` starts, of ``b``, and their sum, each (7, n_axes, samples)."""
    t = np.linspace(0.0, overlap, samples)
    da, db = a.derivatives(a.duration - overlap + t), b.derivatives(t)
    d = da + db
    d[0] -= a.end[:, None]  # both legs count the shared waypoint once
    return da, db, d


def _peaks_by_limit(d, axis_limits, path_limits, trans) -> dict:
    """Sampled peak / limit of ``d`` for every finite limit: (order name, axis or 'path')."""
    out = {}
    for name, k in LIMIT_ORDER.items():
        for i, lim in axis_limits.items():
            value = lim.bound(name)
            if math.isfinite(value):
                out[(name, i)] = _axis_ratio(d[k, i], lim, name)
        if path_limits is not None and trans:
            value = path_limits.bound(name)
            if math.isfinite(value):
                out[(name, "path")] = float(np.linalg.norm(d[k, trans], axis=0).max()) / value
    return out


def _blend_within_limits(da, db, d, axis_limits, path_limits, trans, target: float) -> bool:
    """The sum keeps every limit: below ``target``·limit, or no higher than the larger of the
    two legs alone (which keep their limits by construction; where one leg alone moves an
    axis, the sum is that leg)."""
    total = _peaks_by_limit(d, axis_limits, path_limits, trans)
    if not total or max(total.values()) <= target:
        return True
    alone_a = _peaks_by_limit(da, axis_limits, path_limits, trans)
    alone_b = _peaks_by_limit(db, axis_limits, path_limits, trans)
    return all(v <= max(target, alone_a[key], alone_b[key]) for key, v in total.items())


def corridor_path(
    waypoints,
    *,
    corridor: float | None = DEFAULT_CORRIDOR,
    axes: Sequence[str] = DEFAULT_AXES,
    limits=None,
    path_limits=None,
    period=None,
    settling_time: float | None = None,
    pauses: float | Sequence[float] = 0.0,
    margin: float = 1e-3,
) -> CorridorPath:
    """A path through ``waypoints`` that stays within ``corridor`` (m) of their polyline.

    Each leg is the time-optimal rest-to-rest straight move (``point_to_point``, with
    ``limits``, ``path_limits``, ``period`` — one number or one per leg — and
    ``settling_time``); at each waypoint without a pause the next leg starts before the
    previous one has ended (:class:`CorridorPath`), cutting the corner inside the two legs.
    The overlap is the largest one (at most half of the shorter leg, so only two legs move at a
    time) for which the sampled distance from the two legs' segments stays below
    (1 − ``margin``)·corridor and the summed derivatives below (1 − ``margin``)·every limit;
    bisection, from the full half-leg down. An overlap of 0 is the stop at the waypoint, so
    the path is never slower than stopping at each waypoint. The result is checked on a dense
    grid (``max_deviation`` ≤ corridor, ``verified_ratio`` ≤ 1 for the limits), else refused
    with one ``ValueError`` line. ``corridor = 0`` stops at every waypoint; ``inf`` (or None)
    blends as far as the limits allow. ``stop_duration``: the same legs stopping at each
    waypoint.
    """
    from cosim.trajectory.waypoints import checked_legs

    corridor = check_corridor(corridor)
    axes, points, dwell, legs = checked_legs(waypoints, axes, pauses, limits, path_limits,
                                             period, settling_time)  # fmt: skip
    per_axis = _limits_per_axis(limits, axes)
    axis_limits = {axes.index(a): lim for a, lim in per_axis.items() if lim is not None}
    trans = [i for i, a in enumerate(axes) if a in TRANSLATION_AXES]
    target = 1.0 - margin

    def feasible(j: int, overlap: float, density: int = 2) -> bool:
        """Leg j starting ``overlap`` s before leg j − 1 ends keeps the corridor and limits."""
        a, b = legs[j - 1], legs[j]
        step = min(a.profile.period, b.profile.period) / 32.0
        samples = min(50001, max(257, int(overlap / step) + 1)) * density
        da, db, d = _blend_window(a, b, overlap, samples)
        if not _blend_within_limits(da, db, d, axis_limits, path_limits, trans, target):
            return False
        if not trans or math.isinf(corridor):
            return True
        position = d[0][trans].T
        dist = np.minimum(
            segment_distances(position, points[j - 1, trans], points[j, trans]),
            segment_distances(position, points[j, trans], points[j + 1, trans]),
        )
        return float(dist.max()) <= target * corridor

    overlaps = []
    for j in range(1, len(legs)):
        if dwell[j] > 0 or corridor == 0.0:
            overlaps.append(0.0)
            continue
        hi = 0.5 * min(legs[j - 1].duration, legs[j].duration)
        if feasible(j, hi):
            best = hi
        else:
            lo = 0.0
            while hi - lo > 1e-6 * hi:
                mid = 0.5 * (lo + hi)
                if feasible(j, mid):
                    lo = mid
                else:
                    hi = mid
            best = lo
        tries = 0  # a denser grid may find a slightly larger peak: back off by 2 % steps
        while best > 0 and not feasible(j, best, density=4):
            tries += 1
            best = best * 0.98 if tries < 100 else 0.0
        overlaps.append(best)
    starts = [dwell[0]]
    for j in range(1, len(legs)):
        starts.append(starts[-1] + legs[j - 1].duration + dwell[j] - overlaps[j - 1])
    traj = CorridorPath(legs, starts, hold_after=dwell[-1])
    traj.corridor = corridor
    traj.waypoints = points
    traj.stop_duration = float(sum(leg.duration for leg in legs) + sum(dwell))
    traj.max_deviation, traj.deviation_time = max_deviation(traj, points)
    samples = max(4001, int(400.0 * traj.duration) + 1)
    traj.verified_ratio = (
        _violation(traj, axis_limits, path_limits, trans, samples) if axis_limits or
        path_limits is not None else 0.0
    )  # fmt: skip
    rounding = 1e-12 * (1.0 + float(np.max(np.abs(points))))  # of the summed positions
    if traj.max_deviation > corridor + rounding:
        raise ValueError(
            f"corridor: the blended path comes {traj.max_deviation:.4g} m off the polyline "
            f"(t = {traj.deviation_time:.4g} s), beyond its corridor of {corridor:g} m"
        )
    if traj.verified_ratio > 1.0 + 1e-9:
        raise ValueError(
            f"corridor path: sampled peaks exceed the limits by {traj.verified_ratio - 1:.2e} "
            "on the verification grid; raise margin"
        )
    return traj
