"""The true minimum time of a rest-to-rest move under bounds on every derivative.

A reference for the smooth family's optimality claim (docs/planner.md, "Optimality: the gap to
the true minimum time"): the family is time-optimal *among its members*; this module computes
the shortest motion of *any* shape under the same limits, so the difference is the price of the
family's fixed shape.

Method: a linear programme over a uniform time grid, and a root search on the duration.

- The highest bounded derivative, of order m (pop = 6 when every limit is given), is the input:
  piecewise constant on N intervals of h = T/N. The states (position .. order m − 1) follow the
  exact discretisation of the chain of integrators, ``x_{k+1} = Φ(h) x_k + Γ(h) u_k`` with
  ``Φ_ij = h^(j−i)/(j−i)!`` and ``Γ_i = h^(m−i)/(m−i)!``: no integration error at the grid
  points.
- Bounds: ``|x_k^(j)| ≤ L_j`` at every grid point for j = 1 .. m − 1 and ``|u_k| ≤ L_m``;
  ``x_0 = 0``, ``x_N = (D, 0, ..., 0)``. Feasibility is an LP (HiGHS through
  ``scipy.optimize.linprog``) with the states scaled by their limits (every bound ±1).
- The largest distance reachable at rest in T, R(T), is also an LP (maximise the final
  position) and grows monotonically with T (time-scaling a feasible motion by T'/T > 1 maps the
  grid onto itself and divides derivative j by (T'/T)^j), so the minimum duration solves
  R(T) = |D|: a bracket, then regula falsi (Illinois) in log–log coordinates, about ten LPs.

Two discretisation effects, both O(h): the switching instants of the optimum fall on the grid
(the grid's optimum is longer) and the bounds hold at the grid points only (between them a state
of order j < m − 1 may exceed its bound slightly). :func:`minimum_time` reports both: the
duration on N and on N/2 intervals, and the largest excess of any derivative over its bound
between the grid points of the solution found, so a caller sees how converged the number is.
Against Ruckig's jerk-limited optimum (snap and above unbounded) it agrees to 1.5e-3 at
N = 100 and 3e-5 at N = 800 (moves of 0.05 to 50 m; tests/test_optimal.py checks a sample).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .limits import LIMIT_NAMES, Limits, check_nonzero

#: derivative order of each limit
_ORDER = {name: k for k, name in enumerate(LIMIT_NAMES, start=1)}


@dataclass(frozen=True)
class MinimumTime:
    """The LP's answer for one move.

    ``duration`` (s): the shortest feasible duration on ``intervals`` grid intervals (to the
    bisection's relative tolerance ``rtol``); ``coarse_duration`` (s): the same on half as many
    intervals (their difference estimates the discretisation error, O(1/N); None when not
    asked for);
    ``order``: the order of the input (the highest bounded derivative); ``excess``: the largest
    ratio |derivative| / bound − 1 of the solution found, sampled 16 times per interval (≤ 0: no
    bound broken between the grid points).
    """

    distance: float
    duration: float
    coarse_duration: float | None
    intervals: int
    order: int
    excess: float
    rtol: float

    @property
    def grid_error(self) -> float:
        """|duration − coarse_duration| / duration: how far the grid is from converged (NaN
        when the coarse grid was not solved)."""
        if self.coarse_duration is None:
            return math.nan
        return abs(self.duration - self.coarse_duration) / self.duration


def _bounds(limits: Limits) -> tuple[int, list[float]]:
    """The input order m and the bounds L_1 .. L_m (inf where unbounded below m)."""
    finite = [k for name, k in _ORDER.items() if math.isfinite(limits.bound(name))]
    if not finite:
        raise ValueError("limits: at least one finite limit is needed for a finite minimum time")
    m = max(finite)
    return m, [limits.bound(LIMIT_NAMES[k - 1]) for k in range(1, m + 1)]


def _transition(m: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Φ(h) (m × m) and Γ(h) (m) of the chain of m integrators driven by a constant input."""
    phi = np.zeros((m, m))
    for i in range(m):
        for j in range(i, m):
            phi[i, j] = h ** (j - i) / math.factorial(j - i)
    gamma = np.array([h ** (m - i) / math.factorial(m - i) for i in range(m)])
    return phi, gamma


def _lp(distance: float, m: int, bounds: list[float], duration: float, n: int, reach=False):
    """Solve the LP on n intervals of ``duration``: with ``reach``, the largest distance
    reachable at rest (a float); else the input sequence u (n values) that moves by
    ``distance``, or None when infeasible."""
    from scipy.optimize import linprog
    from scipy.sparse import coo_matrix

    h = duration / n
    phi, gamma = _transition(m, h)
    # scale of each state variable: order j by its bound (by |D|/T^j when unbounded, the
    # natural magnitude), the input by its bound, the position by what the velocity's scale
    # covers in one step (so that no coefficient of the position's rows is tiny)
    scale = np.empty(m + 1)
    for j in range(1, m + 1):
        b = bounds[j - 1]
        scale[j] = b if math.isfinite(b) else abs(distance) / duration**j
    scale[0] = scale[1] * h
    nx = m * (n + 1)  # the states x_k (k = 0..n), m each, then the n inputs
    # row (k, i), in variables scaled to z = x / scale:
    #   z_{k+1,i} − Σ_{j ≥ i} Φ_ij (scale_j / scale_i) z_{k,j} − Γ_i (scale_m / scale_i) w_k = 0
    pattern = []  # (state i, column: m + i for z_{k+1,i}, j for z_{k,j}, -1 for w_k, value)
    for i in range(m):
        pattern.append((i, m + i, 1.0))
        pattern += [(i, j, -phi[i, j] * scale[j] / scale[i]) for j in range(i, m)]
        pattern.append((i, -1, -gamma[i] * scale[m] / scale[i]))
    pi, pc, pv = (np.array(c) for c in zip(*pattern, strict=True))
    k = np.arange(n)[:, None]
    rows = (k * m + pi).ravel()
    cols = np.where(pc >= 0, k * m + pc, nx + k).ravel()
    vals = np.broadcast_to(pv, (n, pv.size)).ravel()
    a_eq = coo_matrix((vals, (rows, cols)), shape=(m * n, nx + n)).tocsr()
    lo = np.full(nx + n, -math.inf)
    hi = np.full(nx + n, math.inf)
    for i in range(1, m):
        if math.isfinite(bounds[i - 1]):
            lo[i:nx:m], hi[i:nx:m] = -1.0, 1.0
    lo[nx:], hi[nx:] = -1.0, 1.0
    lo[:m] = hi[:m] = 0.0  # at rest at 0
    lo[nx - m : nx] = hi[nx - m : nx] = 0.0  # at rest at D
    cost = np.zeros(nx + n)
    if reach:
        lo[nx - m], hi[nx - m] = -math.inf, math.inf
        cost[nx - m] = -1.0  # maximise the final position
    else:
        lo[nx - m] = hi[nx - m] = distance / scale[0]
    # the next configuration when one reports numerical trouble (status 4, seen on long grids)
    for method, presolve in (("highs", True), ("highs-ds", True), ("highs-ipm", True),
                             ("highs-ds", False), ("highs-ipm", False)):  # fmt: skip
        res = linprog(
            cost,
            A_eq=a_eq,
            b_eq=np.zeros(m * n),
            bounds=np.column_stack([lo, hi]),
            method=method,
            options={"primal_feasibility_tolerance": 1e-10, "presolve": presolve},
        )
        if res.status in (0, 2):  # solved, or proven infeasible
            break
    if reach:
        if res.status != 0:
            raise ValueError(
                f"minimum_time: the LP failed at T = {duration!r} s (status {res.status}): "
                f"{res.message}"
            )
        return float(res.x[nx - m]) * scale[0]
    if res.status != 0:
        return None
    return res.x[nx:] * scale[m]


def _excess(m: int, bounds: list[float], duration: float, u) -> float:
    """Largest |derivative| / bound − 1 of the piecewise-constant input ``u``, 16 samples per
    interval (the states are polynomials in between)."""
    n = len(u)
    h = duration / n
    phi, gamma = _transition(m, h)
    x = np.zeros((m, n))  # the state at the start of each interval
    state = np.zeros(m)
    for k in range(n - 1):
        state = phi @ state + gamma * u[k]
        x[:, k + 1] = state
    worst = -math.inf
    finite = np.array([j for j in range(1, m) if math.isfinite(bounds[j - 1])], dtype=int)
    if finite.size:
        limit = np.array([bounds[j - 1] for j in finite])[:, None]
        for s in range(1, 17):
            phi_s, gamma_s = _transition(m, h * s / 16)
            inner = phi_s @ x + np.outer(gamma_s, u)
            worst = max(worst, float((np.abs(inner[finite]) / limit).max()) - 1.0)
    if math.isfinite(bounds[m - 1]):
        worst = max(worst, float(np.max(np.abs(u))) / bounds[m - 1] - 1.0)
    return worst


def _shortest(distance, m, bounds, n, upper, rtol):
    """The shortest T on n intervals that reaches |distance|, and the input that moves by
    ``distance`` then.

    The largest distance reachable at rest, R(T), is an LP and grows monotonically (and
    smoothly, about as a power of T), so T solves log R(T) = log |D|: a bracket by doubling
    and halving, then the Illinois variant of regula falsi in log–log coordinates.
    """
    target = math.log(abs(distance))

    def g(t: float) -> float:
        r = _lp(distance, m, bounds, t, n, reach=True)
        return math.log(r) - target if r > 0 else -math.inf

    hi = upper
    g_hi = g(hi)
    while g_hi < 0:
        hi *= 2.0
        g_hi = g(hi)
    lo = hi / 2.0
    g_lo = g(lo)
    while g_lo >= 0:
        hi, g_hi, lo = lo, g_lo, lo / 2.0
        g_lo = g(lo)
    side = 0
    while hi - lo > rtol * hi and g_hi > 0:
        a, b = math.log(lo), math.log(hi)
        if math.isinf(g_lo):
            x = 0.5 * (a + b)
        else:
            x = b - g_hi * (b - a) / (g_hi - g_lo)
            x = min(max(x, a + 0.01 * (b - a)), b - 0.01 * (b - a))  # keep inside
        mid = math.exp(x)
        g_mid = g(mid)
        if g_mid >= 0:
            hi, g_hi = mid, g_mid
            if side == 1:
                g_lo *= 0.5  # Illinois: halve the stale end's value
            side = 1
        else:
            lo, g_lo = mid, g_mid
            if side == -1:
                g_hi *= 0.5
            side = -1
    u = _lp(distance, m, bounds, hi, n)
    if u is None:  # R(hi) ≥ |D| to the LP's tolerance only: step out by the bracket's width
        hi *= 1.0 + rtol
        u = _lp(distance, m, bounds, hi, n)
    if u is None:
        raise ValueError(f"minimum_time: no motion found at T = {hi!r} s (numerical trouble)")
    return hi, u


def minimum_time(
    distance: float,
    limits: Limits,
    *,
    intervals: int = 400,
    rtol: float = 1e-5,
    upper: float | None = None,
    coarse: bool = True,
) -> MinimumTime:
    """The shortest rest-to-rest motion over ``distance`` under ``limits`` (any shape).

    ``intervals``: N, the grid's number of intervals (even, 8 .. 20000); ``rtol``: the relative
    width of the final bisection bracket (1e-9 .. 0.1); ``upper``: a duration (s) known to be
    feasible, e.g. the family's (found by doubling when absent or wrong); ``coarse``: also
    solve on N/2 intervals (``coarse_duration``, ``grid_error``).
    """
    distance = check_nonzero("distance", distance)
    if not isinstance(limits, Limits):
        raise ValueError(f"limits must be a Limits instance, got {type(limits).__name__}")
    if (
        isinstance(intervals, bool)
        or not isinstance(intervals, int)
        or not (8 <= intervals <= 20000 and intervals % 2 == 0)
    ):
        raise ValueError(f"intervals must be an even integer in 8 .. 20000, got {intervals!r}")
    if not (isinstance(rtol, int | float) and 1e-9 <= rtol <= 0.1):
        raise ValueError(f"rtol must be a number in 1e-9 .. 0.1, got {rtol!r}")
    m, bounds = _bounds(limits)
    if upper is None:
        # a feasible guess: each bounded order j alone needs about (c D / L_j)^(1/j)
        upper = max(
            (2.0**j * abs(distance) / b) ** (1.0 / j) for j, b in enumerate(bounds, 1)
            if math.isfinite(b)
        )  # fmt: skip
    elif not (isinstance(upper, int | float) and math.isfinite(upper) and upper > 0):
        raise ValueError(f"upper (s) must be a finite number > 0, got {upper!r}")
    fine, u = _shortest(distance, m, bounds, intervals, float(upper), rtol)
    half = None
    if coarse:
        half, _ = _shortest(distance, m, bounds, intervals // 2, fine * (1 + 4 * rtol), rtol)
    return MinimumTime(
        distance=distance,
        duration=fine,
        coarse_duration=half,
        intervals=intervals,
        order=m,
        excess=_excess(m, bounds, fine, u),
        rtol=rtol,
    )


@dataclass(frozen=True)
class Gap:
    """The smooth family's duration against the true minimum under the same limits."""

    distance: float
    family: float
    reference: MinimumTime

    @property
    def ratio(self) -> float:
        """family / minimum − 1 (0.425 = the family takes 42.5 % longer)."""
        return self.family / self.reference.duration - 1.0


def family_gap(
    distance: float,
    limits: Limits,
    *,
    period: float | None = None,
    sine_at: str = "pop",
    intervals: int = 200,
    coarse: bool = True,
) -> Gap:
    """Plan ``distance`` with the family (:func:`cosim.trajectory.smooth.plan`, ``period`` and
    ``sine_at`` as there) and compare its duration with :func:`minimum_time` under the same
    ``limits`` (on ``intervals`` grid intervals)."""
    from .smooth import plan

    profile = plan(distance, limits, period=period, sine_at=sine_at)
    reference = minimum_time(
        distance, limits, intervals=intervals, upper=profile.duration, coarse=coarse
    )
    return Gap(distance=float(distance), family=profile.duration, reference=reference)
