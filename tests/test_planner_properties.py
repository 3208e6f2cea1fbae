"""Property tests of the smooth planner over random limit sets (hypothesis), its optimality
against a numerical optimiser and Ruckig, and vibration suppression in an oscillator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from planner_helpers import gap_maxima, numeric_optimum, residual_amplitude

from cosim.trajectory import Limits, plan
from cosim.trajectory.windows import optimal_windows, windows_with_fixed

NAMES = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")
ORDER = {"velocity": 1, "acceleration": 2, "jerk": 3, "snap": 4, "crackle": 5, "pop": 6}

positive = st.floats(min_value=-1.5, max_value=3.0).map(lambda e: 10.0**e)
limit_sets = st.fixed_dictionaries({name: st.one_of(st.none(), positive) for name in NAMES})
distances = st.tuples(
    st.floats(min_value=-3, max_value=3).map(lambda e: 10.0**e), st.sampled_from([-1.0, 1.0])
).map(lambda x: x[0] * x[1])
periods = st.floats(min_value=-2.0, max_value=0.5).map(lambda e: 10.0**e)


def breakpoints(profile) -> np.ndarray:
    """Starts and ends of the 16 crackle pulses (where the piecewise formulas switch)."""
    from cosim.trajectory.family import pulse_starts

    starts, _ = pulse_starts(profile.widths)
    return np.concatenate([starts, starts + profile.period])


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(limits=limit_sets, distance=distances, period=periods)
def test_limits_end_and_continuity(limits, distance, period):
    lim = Limits(**limits)
    p = plan(distance, lim, period=period)
    peaks = p.peaks()
    # analytic peaks within the limits
    for name in NAMES:
        if limits[name] is not None:
            assert peaks[name] <= limits[name] * (1 + 1e-9), name
    # dense sampling agrees with the analytic peaks and the limits
    t = np.linspace(0.0, p.duration, 8001)
    t = np.concatenate([t, breakpoints(p)])
    d = p.derivatives(t)
    for name in NAMES:
        sampled = np.abs(d[ORDER[name]]).max()
        assert sampled <= peaks[name] * (1 + 1e-9) + 1e-300, name
        if limits[name] is not None:
            assert sampled <= limits[name] * (1 + 1e-9), name
    # exact end, at rest
    end = p.derivatives(np.nextafter(p.duration, 0.0))
    assert abs(end[0] - distance) <= 1e-12 * abs(distance)
    assert p.derivatives(p.duration)[0] == distance
    for k in range(1, 7):
        scale = peaks[["displacement", *NAMES][k]]
        assert abs(end[k]) <= 1e-9 * scale + 1e-12 * abs(distance), k
    # continuity of every derivative (position .. pop) at every breakpoint
    b = breakpoints(p)
    h = 1e-7 * p.period
    left, right = p.derivatives(b - h), p.derivatives(b + h)
    slope_bound = [peaks[n] for n in NAMES] + [(2 * math.pi / p.period) ** 2 * p.gain]
    for k in range(7):
        jump = np.abs(right[k] - left[k]).max()
        assert jump <= 2.5 * h * slope_bound[k] + 1e-12 * abs(distance), k


@pytest.mark.parametrize("seed", range(30))
def test_duration_equals_a_numerical_optimum(seed):
    rng = np.random.default_rng(seed)
    limits = Limits(
        **{n: (float(10 ** rng.uniform(-1, 2)) if rng.random() < 0.7 else None) for n in NAMES}
    )
    period = float(10 ** rng.uniform(-1, 0.3))
    distance = float(10 ** rng.uniform(-1, 3))
    ours = plan(distance, limits, period=period).duration
    numeric = numeric_optimum(distance, limits, period)
    assert numeric is not None
    assert ours <= numeric * (1 + 1e-7)  # never longer than the optimiser's
    assert ours >= numeric * (1 - 1e-7)  # and feasible: not shorter than the true optimum


@pytest.mark.parametrize("seed", range(12))
def test_fixed_width_solution_is_optimal(seed):
    rng = np.random.default_rng(100 + seed)
    limits = Limits(
        velocity=float(10 ** rng.uniform(-1, 1)),
        acceleration=float(10 ** rng.uniform(-1, 1)),
        jerk=float(10 ** rng.uniform(-1, 1.5)),
    )
    period, distance = 0.2, float(10 ** rng.uniform(0, 2))
    base = optimal_windows(distance, limits, period)
    j = int(rng.integers(1, 5))
    fixed = {j: base.widths[j - 1] * float(rng.uniform(1.0, 1.5))}
    w = windows_with_fixed(distance, limits, period, fixed)
    numeric = numeric_optimum(distance, limits, period, fixed=fixed)
    if w is None:
        assert numeric is None
        return
    assert w.widths[j - 1] == fixed[j]
    assert numeric is not None and w.duration == pytest.approx(numeric, rel=1e-7)


def ruckig_duration(distance, v, a, j) -> float:
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [distance]
    inp.current_velocity = inp.current_acceleration = [0.0]
    inp.target_velocity = inp.target_acceleration = [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    traj = Trajectory(1)
    assert Ruckig(1).calculate(inp, traj) in (Result.Working, Result.Finished)
    return traj.duration


@pytest.mark.parametrize("seed", range(25))
def test_long_moves_come_within_2p_of_ruckig(seed):
    """With every plateau present the family is Ruckig's profile widened by 2P exactly."""
    pytest.importorskip("ruckig")
    rng = np.random.default_rng(seed)
    v, a, j = (float(10 ** rng.uniform(-0.5, 1)) for _ in range(3))
    a = max(a, 0.05 * j)  # jerk phase ≥ 0.05 s > the 2P transition
    v = max(v, 3.0 * a * a / j)  # acceleration plateau longer than the jerk phase
    distance = 3.0 * v * (v / a + a / j)  # a cruise as well
    period = 0.002
    ours = plan(distance, Limits(velocity=v, acceleration=a, jerk=j), period=period).duration
    reference = ruckig_duration(distance, v, a, j)
    assert reference <= ours <= reference + 2 * period * (1 + 1e-6)


@pytest.mark.parametrize("seed", range(40))
def test_approaches_ruckig_jerk_limited_optimum(seed):
    """Any move: within 8P/3 (+ O(P²)), the cost of the nesting conditions on a short,
    purely jerk-limited move (x2 (x2 + 2P)² = τ³ gives T = 4τ + 8P/3); → 0 as P → 0."""
    pytest.importorskip("ruckig")
    rng = np.random.default_rng(seed)
    v, a, j = (float(10 ** rng.uniform(-0.5, 1)) for _ in range(3))
    distance = float(10 ** rng.uniform(-2, 2))
    for period in (0.004, 0.001):
        ours = plan(distance, Limits(velocity=v, acceleration=a, jerk=j), period=period).duration
        reference = ruckig_duration(distance, v, a, j)
        assert reference * (1 - 1e-9) <= ours <= reference + 2.75 * period


@pytest.mark.parametrize(
    "distance, limits, period, omegas, in_family",
    [
        (2.0, dict(velocity=0.5, acceleration=0.5, jerk=2.0), 0.1, [math.sqrt(9.81 / 1.0)], True),
        (2.0, dict(velocity=0.5, acceleration=0.5, jerk=2.0), 0.1, [math.sqrt(9.81 / 0.35)], True),
        (0.3, dict(velocity=0.5, acceleration=1.0, jerk=5.0), 0.05, [math.sqrt(9.81 / 0.6)], True),
        (64.0, {}, 1.0, [0.77], True),
        (5.0, dict(velocity=1.0, acceleration=0.7, jerk=1.5, snap=10.0), 0.2, [2.0, 5.3], True),
        (1.0, dict(velocity=0.3, acceleration=0.3, jerk=0.8), 0.1, [12.0], True),
        # a mode slower than the whole move: every width change costs more, ZV is the answer
        (10.0, dict(velocity=2.0, acceleration=2.0, jerk=4.0), 0.1, [0.5], False),
    ],
)
def test_suppression_leaves_no_residual_vibration(distance, limits, period, omegas, in_family):
    from cosim.trajectory import SmoothProfile
    from cosim.trajectory.shaping import ShapedProfile

    lim = Limits(**limits)
    base = plan(distance, lim, period=period)
    p = plan(distance, lim, period=period, suppress=omegas)
    added = p.duration - base.duration
    zv_cost = sum(math.pi / w for w in omegas)
    assert added <= zv_cost * (1 + 1e-12)
    if in_family:  # the widths carry the zero: strictly cheaper than a ZV shaper
        assert isinstance(p, SmoothProfile)
        assert added < 0.9 * zv_cost
    else:
        assert isinstance(p, ShapedProfile) and added == pytest.approx(zv_cost, rel=1e-12)
    for w in omegas:
        assert residual_amplitude(base, w) > 1e-6 * abs(distance), w  # it was there
    for w in omegas:
        assert residual_amplitude(p, w) <= 1e-9 * abs(distance), w
    peaks = p.peaks()
    for name, value in limits.items():
        assert peaks[name] <= value * (1 + 1e-9), name
    end = p.derivatives(np.nextafter(p.duration, 0.0))
    assert abs(end[0] - distance) <= 1e-12 * abs(distance)


def test_suppression_beats_zv_shaping_for_a_crane_move():
    """Choosing the widths with the zero costs less than the ZV shaper's π/ω."""
    omega = math.sqrt(9.81 / 1.0)
    lim = Limits(velocity=0.5, acceleration=0.5, jerk=2.0)
    base = plan(2.0, lim, period=0.1)
    p = plan(2.0, lim, period=0.1, suppress=[omega])
    assert hasattr(p, "widths")  # in the family, not shaped
    assert p.duration - base.duration < 0.5 * math.pi / omega
    # the unsuppressed profile does swing
    assert residual_amplitude(base, omega) > 1e-4 * 2.0


@pytest.mark.parametrize("stretch", [1.0, 1.02, 1.6, 3.0])
@pytest.mark.parametrize(
    "distance, limits, period, omega",
    [
        (2.0, dict(velocity=0.5, acceleration=0.5, jerk=2.0), 0.1, math.sqrt(9.81)),
        (64.0, {}, 1.0, math.sqrt(9.81)),
        (5.0, dict(velocity=1.0, acceleration=0.7, jerk=1.5, snap=10.0), 0.2, 1.3),
    ],
)
def test_target_duration_with_suppression(distance, limits, period, omega, stretch):
    lim = Limits(**limits)
    fastest = plan(distance, lim, period=period, suppress=[omega])
    target = fastest.duration * stretch
    p = plan(distance, lim, period=period, duration=target, suppress=[omega])
    assert p.duration == pytest.approx(target, rel=1e-9)
    assert residual_amplitude(p, omega) <= 1e-9 * abs(distance)
    peaks = p.peaks()
    for name, value in limits.items():
        assert peaks[name] <= value * (1 + 1e-9), name
    assert p.derivatives(p.duration)[0] == distance


pulse_limit_sets = limit_sets.filter(lambda d: d["crackle"] is not None or d["pop"] is not None)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(limits=pulse_limit_sets, distance=distances, settling=periods,
       boxes=st.sampled_from([2, 3, 4]))  # fmt: skip
def test_c_period_searches_match_the_scan(limits, distance, settling, boxes):
    """The C searches (samples refined by the convexity bound, relying on log T being convex
    in log P: the programme with P free is a geometric programme) against the Python scan of
    cosim/trajectory/period.py, which assumes nothing: never longer; the best multiple of a
    settling time equals the exhaustive comparison of every candidate."""
    from cosim.trajectory.period import best_multiple, free_period
    from cosim.trajectory.windows import fast_best_multiple, fast_free_period

    lim = Limits(**limits)

    def duration_of(p: float) -> float:
        return optimal_windows(distance, lim, p, boxes).duration

    floor = float(2**boxes)
    scan = duration_of(free_period(duration_of, floor=floor))
    fast = duration_of(fast_free_period(distance, lim, boxes))
    assert fast <= scan * (1 + 1e-12)
    ts = settling / 10.0
    if duration_of(ts) / (floor * ts) < 4096:  # the exhaustive branch of best_multiple
        assert duration_of(fast_best_multiple(distance, lim, ts, boxes)) == pytest.approx(
            duration_of(best_multiple(duration_of, ts, floor)), rel=1e-15
        )


@settings(max_examples=60, deadline=None)
@given(limits=limit_sets, distance=distances, period=periods,
       stretch=st.floats(min_value=1.0, max_value=1e4),
       sine_at=st.sampled_from(["pop", "crackle", "snap"]))  # fmt: skip
def test_target_duration_is_exact_and_lowers_only_the_velocity(
    limits, distance, period, stretch, sine_at
):
    lim = Limits(**limits)
    fastest = plan(distance, lim, period=period, sine_at=sine_at)
    target = fastest.duration * stretch
    p = plan(distance, lim, period=period, duration=target, sine_at=sine_at)
    assert p.duration == pytest.approx(target, rel=4e-16)
    peaks = p.peaks()
    assert peaks["velocity"] <= fastest.peaks()["velocity"] * (1 + 1e-12)
    for name in NAMES:  # every other limit as given (docs/planner.md, "Target duration")
        assert peaks[name] <= lim.bound(name) * (1 + 1e-9)
    # it is the time-optimal member for the velocity limit it reached
    same = optimal_windows(distance, Limits(**{**lim.as_dict(), "velocity": peaks["velocity"]}),
                           p.period, p.windows.boxes)  # fmt: skip
    assert same.duration == pytest.approx(p.duration, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(limits=limit_sets, distance=distances,
       log_period=st.floats(min_value=-7.0, max_value=0.0),
       sine_at=st.sampled_from(["pop", "crackle", "snap"]))  # fmt: skip
def test_gaps_at_exact_rest(limits, distance, log_period, sine_at):
    """Between pulses the orders that are constant carry no rounding residue, at any T/P
    (the distances up to 1e3 and periods down to 1e-7 s reach T/P ≈ 1e9; tests/test_planner.py
    goes to 2e15 on purpose-built moves)."""
    p = plan(distance, Limits(**limits), period=10.0**log_period, sine_at=sine_at)
    worst = gap_maxima(p)
    assert all(v == 0.0 for v in worst.values()), worst
