"""Paths through waypoints: legs blended inside a corridor; the smooth spline (Faà di Bruno,
per-axis limits, continuity to pop)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import Polynomial
from scipy.optimize import brentq

from cosim.trajectory import Limits
from cosim.trajectory.path import (
    DEFAULT_CORRIDOR,
    SmoothPath,
    bell_polynomials,
    compose_derivatives,
    corridor_path,
    polyline_distances,
    smooth_path,
)
from cosim.trajectory.waypoints import rest_to_rest

WAYPOINTS = [(0, 0, 0, 0), (10, 0, 2, 1), (10, 10, 2, 2), (0, 10, 0, 0)]
LIMITS = Limits(velocity=2, acceleration=1, jerk=1, snap=2, crackle=5, pop=20)


def test_bell_polynomials_known_values():
    x = [np.array(v, dtype=float) for v in (2.0, 3.0, 5.0, 7.0, 11.0, 13.0)]
    b = bell_polynomials(x)
    x1, x2, x3 = 2.0, 3.0, 5.0
    assert b[(3, 1)] == pytest.approx(x3)
    assert b[(3, 2)] == pytest.approx(3 * x1 * x2)
    assert b[(3, 3)] == pytest.approx(x1**3)
    assert b[(6, 6)] == pytest.approx(x1**6)
    assert b[(4, 2)] == pytest.approx(4 * x1 * x3 + 3 * x2**2)
    # complete Bell numbers: with all x_j = 1, Σ_k B_{n,k} = Bell number
    ones = bell_polynomials([np.array(1.0)] * 6)
    assert [sum(float(ones[(n, k)]) for k in range(1, n + 1)) for n in range(1, 7)] == [
        1, 2, 5, 15, 52, 203,
    ]  # fmt: skip


def test_faa_di_bruno_matches_exact_polynomial_composition():
    f = Polynomial([0.3, -1.0, 0.5, 2.0, -0.7, 0.1, 0.05, -0.02])
    s = Polynomial([0.1, 0.4, -0.3, 0.2, 0.15])
    q = f(s)  # exact composition
    t = np.linspace(-1.0, 1.0, 11)
    s_d = np.stack([s.deriv(k)(t) if k else s(t) for k in range(7)])
    f_d = np.stack([f.deriv(k)(s_d[0]) if k else f(s_d[0]) for k in range(7)])[:, None, :]
    got = compose_derivatives(f_d, s_d)[:, 0, :]
    want = np.stack([q.deriv(k)(t) if k else q(t) for k in range(7)])
    assert np.allclose(got, want, rtol=1e-10, atol=1e-10)


def test_path_interpolates_and_two_points_give_the_line():
    path = SmoothPath(WAYPOINTS)
    assert np.allclose(path.derivatives(path.knots)[0].T, WAYPOINTS)
    line = SmoothPath([(0, 0, 0, 0), (3, 4, 0, 0)])
    u = np.linspace(0, line.length, 9)
    assert np.allclose(line.derivatives(u)[0].T, np.outer(u / 5.0, [3, 4, 0, 0]), atol=1e-9)
    assert np.allclose(line.derivatives(u)[2:], 0.0, atol=1e-9)


@pytest.fixture(scope="module")
def trajectory():
    return smooth_path(WAYPOINTS, limits=LIMITS, period=0.5, corridor=math.inf)


def test_smooth_path_respects_every_per_axis_limit(trajectory):
    tr = trajectory
    assert 0 < tr.speed_factor <= 1 and tr.verified_ratio <= 1.0
    peaks = tr.peaks(200001)  # an independent, denser check
    for axis in tr.axes:
        for name, value in LIMITS.as_dict().items():
            assert peaks[axis][name] <= value * (1 + 1e-6), (axis, name)
    # time-optimal in the speed factor: some limit is (nearly) active
    worst = max(peaks[a][n] / v for a in tr.axes for n, v in LIMITS.as_dict().items())
    assert worst > 0.99


def test_curvature_makes_the_path_slower_than_the_straight_line_bound():
    # a tight turn: straight-line limits on s alone would violate the acceleration limit
    lim = Limits(velocity=3.0, acceleration=0.5)
    tr = smooth_path(
        [(0, 0), (5, 0), (5, 1)], axes=("x", "y"), limits=lim, period=0.5, corridor=math.inf
    )
    assert tr.speed_factor < 0.95
    peaks = tr.peaks(100001)
    assert max(peaks["x"]["acceleration"], peaks["y"]["acceleration"]) <= 0.5 * (1 + 1e-6)


def test_path_norm_limit(trajectory):
    tr = smooth_path(
        WAYPOINTS, path_limits=Limits(velocity=1.5, acceleration=0.8), period=0.5, corridor=math.inf
    )
    t = np.linspace(0, tr.duration, 50001)
    d = tr.derivatives(t)
    assert np.linalg.norm(d[1, :3], axis=0).max() <= 1.5 * (1 + 1e-6)
    assert np.linalg.norm(d[2, :3], axis=0).max() <= 0.8 * (1 + 1e-6)


def test_rest_at_the_ends_and_passes_every_waypoint(trajectory):
    tr = trajectory
    before, after = (
        tr.derivatives(np.array([-1.0, 0.0])),
        tr.derivatives(np.array([tr.duration, 99.0])),
    )
    assert np.allclose(before[0].T, WAYPOINTS[0]) and np.allclose(after[0].T, WAYPOINTS[-1])
    assert np.allclose(before[1:], 0.0, atol=1e-12) and np.allclose(after[1:], 0.0, atol=1e-9)


def test_continuous_to_pop_at_the_waypoints(trajectory):
    """Jumps q⁽ⁿ⁾(t_j + h) − q⁽ⁿ⁾(t_j − h) at the inner waypoints shrink linearly with h."""
    tr = trajectory
    s_of_t = lambda t: tr.profile.derivatives(t)[0] * tr._scale  # noqa: E731
    for knot in tr.path.knots[1:-1]:
        tj = brentq(lambda t, k=knot: s_of_t(t) - k, 0.0, tr.duration, xtol=1e-14)
        jumps = []
        for h in (1e-2, 1e-3, 1e-4):
            d = tr.derivatives(np.array([tj - h, tj + h]))
            jumps.append(np.abs(d[:, :, 1] - d[:, :, 0]).max(axis=1))  # per order
        jumps = np.array(jumps)  # (h, order)
        for order in range(7):
            scale = max(jumps[0, order], 1e-12)
            assert jumps[2, order] <= 0.02 * scale + 1e-10, order
    # pop by finite differences of crackle agrees with the composed pop (smooth to 6th order)
    t = np.linspace(0.5, tr.duration - 0.5, 201)
    h = 1e-5
    fd = (tr.derivatives(t + h)[5] - tr.derivatives(t - h)[5]) / (2 * h)
    assert np.allclose(fd, tr.derivatives(t)[6], atol=1e-4 * np.abs(tr.derivatives(t)[6]).max())


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(waypoints=[(0, 0, 0, 0)]), "at least 2"),
        (dict(waypoints=[(0, 0, 0, 0), (0, 0, 0, 0)]), "coincide"),
        (dict(waypoints=WAYPOINTS, weights=[1, 1, 1, 0]), "weights"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        smooth_path(period=1.0, **kwargs)


def test_yaw_turn_along_a_path():
    points = [(0, 0, 0, 0), (5, 5, 0, math.pi), (10, 0, 0, 2 * math.pi)]
    tr = smooth_path(points, period=1.0, corridor=math.inf)
    assert tr.derivatives(tr.duration)[0, 3] == pytest.approx(2 * math.pi)


# -- paths inside a corridor ------------------------------------------------------------------
CORNER_LIMITS = Limits(velocity=2, acceleration=1, jerk=2)
CORRIDOR_CASES = {
    # the review's cases: a lawnmower of 50 m legs and 2 m hops (y within [0, 4]), 10 m legs
    # with a 0.3 m hop, a 10 m square
    "lawnmower": [(0, 0), (50, 0), (50, 2), (0, 2), (0, 4), (50, 4)],
    "hop": [(0, 0), (10, 0), (10, 0.3), (0, 0.3), (0, 0.6), (10, 0.6)],
    "square": [(0, 0), (10, 0), (10, 10), (0, 10), (0, 0)],
}


def _jumps_shrink_at(tr, instants, orders=range(7)):
    """q⁽ⁿ⁾(t + h) − q⁽ⁿ⁾(t − h) at each instant shrinks linearly with h (continuity)."""
    for tj in instants:
        jumps = []
        for h in (1e-3, 1e-4, 1e-5):
            d = tr.derivatives(np.array([tj - h, tj + h]))
            jumps.append(np.abs(d[:, :, 1] - d[:, :, 0]).max(axis=1))
        jumps = np.array(jumps)
        for order in orders:
            assert jumps[2, order] <= 0.02 * jumps[0, order] + 1e-9, (tj, order, jumps[:, order])


@pytest.fixture(scope="module", params=sorted(CORRIDOR_CASES))
def corridor_case(request):
    points = CORRIDOR_CASES[request.param]
    kwargs = dict(axes=("x", "y"), limits=CORNER_LIMITS, period=0.25)
    return request.param, points, corridor_path(points, **kwargs), rest_to_rest(points, **kwargs)


def test_corridor_path_stays_in_its_corridor_and_beats_stopping(corridor_case):
    name, points, tr, stops = corridor_case
    assert tr.corridor == DEFAULT_CORRIDOR
    t = np.linspace(0.0, tr.duration, 60013)  # another grid than the planner's own check
    d = tr.derivatives(t)
    off = polyline_distances(d[0].T, np.asarray(points, dtype=float))
    assert off.max() <= DEFAULT_CORRIDOR
    assert off.max() == pytest.approx(tr.max_deviation, rel=0.05, abs=1e-3)
    lo, hi = np.min(points, axis=0), np.max(points, axis=0)
    # inside the waypoints' bounding box (the lawnmower's y within [0, 4])
    assert np.all(d[0].T >= lo - 1e-9) and np.all(d[0].T <= hi + 1e-9)
    assert tr.duration < stops.duration  # every corner blended
    assert tr.stop_duration == pytest.approx(stops.duration, rel=1e-12)
    for axis in range(2):  # every limit on every axis, on the dense grid
        for name_, order in (("velocity", 1), ("acceleration", 2), ("jerk", 3)):
            assert np.abs(d[order, axis]).max() <= getattr(CORNER_LIMITS, name_) * (1 + 1e-9)
    assert np.allclose(tr.derivatives(np.array([0.0, tr.duration]))[0].T, [points[0], points[-1]])
    assert np.allclose(tr.derivatives(np.array([0.0, tr.duration]))[1:], 0.0, atol=1e-12)


def test_corridor_path_is_continuous_to_pop_at_every_junction(corridor_case):
    _, _, tr, _ = corridor_case
    instants = sorted(
        {float(s) for s in tr.starts[1:]}
        | {float(s + leg.duration) for s, leg in zip(tr.starts[:-1], tr.legs[:-1], strict=True)}
    )
    assert np.all(tr.overlaps > 0)  # every corner is blended, not stopped at
    _jumps_shrink_at(tr, instants)


def test_the_global_spline_is_refused_beyond_its_corridor():
    points = CORRIDOR_CASES["lawnmower"]
    with pytest.raises(ValueError, match=r"^corridor: the spline .* 0\.5 m; use mode 'path'"):
        smooth_path(points, axes=("x", "y"), limits=CORNER_LIMITS, period=0.25)


def test_corridor_zero_stops_and_a_wider_one_is_faster():
    points = CORRIDOR_CASES["square"]
    kwargs = dict(axes=("x", "y"), limits=CORNER_LIMITS, period=0.25)
    stop = corridor_path(points, corridor=0.0, **kwargs)
    assert stop.duration == pytest.approx(rest_to_rest(points, **kwargs).duration, rel=1e-12)
    assert stop.max_deviation == pytest.approx(0.0, abs=1e-12)
    narrow = corridor_path(points, corridor=0.1, **kwargs)
    wide = corridor_path(points, corridor=1.0, **kwargs)
    assert stop.duration > narrow.duration > wide.duration
    assert narrow.max_deviation <= 0.1 and wide.max_deviation <= 1.0
    paused = corridor_path(points, pauses=[0, 0, 1.5, 0, 0], **kwargs)  # stops where it waits
    assert paused.overlaps[1] == 0.0 and paused.overlaps[0] > 0
    assert np.allclose(paused.derivatives(paused.starts[2] - 0.75)[1:], 0.0, atol=1e-12)


@pytest.mark.parametrize("corridor", [-0.1, math.nan, "1"])
def test_corridor_bad_input(corridor):
    with pytest.raises(ValueError, match=r"corridor \(m\) must be a number >= 0 or inf"):
        corridor_path(CORRIDOR_CASES["square"], axes=("x", "y"), corridor=corridor, period=1.0)


@settings(max_examples=10, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-6, 6), st.floats(-6, 6), st.floats(-2, 2)),
        min_size=3,
        max_size=5,
    ).filter(lambda p: all(math.dist(a, b) > 0.2 for a, b in zip(p, p[1:], strict=False))),
    st.sampled_from([0.05, 0.5, 2.0, math.inf]),
)
def test_corridor_path_properties(points, corridor):
    """Any polyline and corridor, with per-axis and path-norm limits: within the corridor and
    the limits, never slower than stopping, at rest at both ends."""
    lim = Limits(velocity=3.0, acceleration=2.0, jerk=4.0)
    axis = Limits(velocity=2.5, acceleration=1.5, jerk=3.0, snap=20.0)
    kwargs = dict(axes=("x", "y", "z"), limits=axis, path_limits=lim, period=0.2)
    tr = corridor_path(points, corridor=corridor, **kwargs)
    assert tr.max_deviation <= corridor and tr.verified_ratio <= 1 + 1e-9
    assert tr.duration <= rest_to_rest(points, **kwargs).duration * (1 + 1e-12)
    t = np.linspace(0.0, tr.duration, 20011)
    d = tr.derivatives(t)
    for name, order in (("velocity", 1), ("acceleration", 2), ("jerk", 3)):
        assert np.linalg.norm(d[order], axis=0).max() <= getattr(lim, name) * (1 + 1e-6)
    for name, order in (("velocity", 1), ("acceleration", 2), ("jerk", 3), ("snap", 4)):
        assert np.abs(d[order]).max() <= getattr(axis, name) * (1 + 1e-6)
    end = tr.derivatives(np.array([tr.duration]))
    assert np.allclose(end[0, :, 0], points[-1]) and np.allclose(end[1:], 0.0, atol=1e-9)


def test_corridor_path_keeps_both_sides_of_asymmetric_limits():
    """A descent slower than a climb: the blend keeps each side's bound on the summed legs."""
    from cosim.trajectory.limits import AsymmetricLimits

    z = AsymmetricLimits(velocity=2, acceleration=1, jerk=2, min_velocity=-0.5,
                         min_acceleration=-0.5)  # fmt: skip
    points = [(0, 0, 5), (6, 0, 3), (6, 6, 1), (0, 6, 3)]
    limits = {"x": CORNER_LIMITS, "y": CORNER_LIMITS, "z": z}
    tr = corridor_path(points, axes=("x", "y", "z"), limits=limits, period=0.25, corridor=1.0)
    assert np.all(tr.overlaps > 0) and tr.duration < tr.stop_duration
    d = tr.derivatives(np.linspace(0.0, tr.duration, 100001))
    assert d[1, 2].min() >= -0.5 * (1 + 1e-9) and d[1, 2].max() <= 2 * (1 + 1e-9)
    assert d[2, 2].min() >= -0.5 * (1 + 1e-9) and d[2, 2].max() <= 1 * (1 + 1e-9)
