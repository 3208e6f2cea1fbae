"""The reduced smooth families (the sine at crackle or snap: the paper's suggestion for cranes
and manipulators): limits, continuity up to the sine, exact end, time optimality, suppression."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from planner_helpers import numeric_optimum, residual_amplitude

from cosim.trajectory import Limits, plan
from cosim.trajectory.family import pulse_starts

ORDER = ("displacement", "velocity", "acceleration", "jerk", "snap", "crackle", "pop")
BOXES = {"crackle": 3, "snap": 2}


def random_case(seed: int, sine_at: str):
    rng = np.random.default_rng(seed)
    k = BOXES[sine_at]
    names = ORDER[1 : k + 3]  # the continuous derivatives: up to the sine
    limits = Limits(**{n: (float(10 ** rng.uniform(-1, 2)) if rng.random() < 0.7 else None)
                       for n in names})  # fmt: skip
    return limits, float(10 ** rng.uniform(-1, 0.5)), float(10 ** rng.uniform(-1, 2.5))


@pytest.mark.parametrize("sine_at", ["crackle", "snap"])
@pytest.mark.parametrize("seed", range(15))
def test_limits_continuity_and_exact_end(sine_at, seed):
    limits, period, distance = random_case(seed, sine_at)
    k = BOXES[sine_at]
    p = plan(-distance, limits, period=period, sine_at=sine_at)
    assert len(p.widths) == k
    peaks = p.peaks()
    t = np.linspace(0, p.duration, 20001)
    d = p.derivatives(t)
    for order in range(1, k + 3):
        name = ORDER[order]
        sampled = np.abs(d[order]).max()
        assert sampled <= peaks[name] * (1 + 1e-9), name
        if getattr(limits, name) is not None:
            assert peaks[name] <= getattr(limits, name) * (1 + 1e-9), name
    end = p.derivatives(np.nextafter(p.duration, 0.0))
    assert abs(end[0] + distance) <= 1e-12 * distance
    assert p.derivatives(p.duration)[0] == -distance
    # continuous up to the sine (order k + 2); the pulse boundaries are where it could break
    starts, _ = pulse_starts(p.widths)
    b = np.concatenate([starts, starts + p.period])
    h = 1e-7 * p.period
    left, right = p.derivatives(b - h), p.derivatives(b + h)
    omega = 2 * math.pi / p.period
    bound = [peaks[ORDER[o]] for o in range(1, k + 3)] + [p.gain * omega**2]
    for order in range(k + 3):
        jump = np.abs(right[order] - left[order]).max()
        assert jump <= 2.5 * h * bound[order] + 1e-12 * distance, order
    # the next derivative does jump (the pulse edges)
    assert np.abs(right[k + 3] - left[k + 3]).max() > 0.5 * p.gain * omega**2


@pytest.mark.parametrize("sine_at", ["crackle", "snap"])
@pytest.mark.parametrize("seed", range(10))
def test_duration_equals_a_numerical_optimum(sine_at, seed):
    limits, period, distance = random_case(100 + seed, sine_at)
    ours = plan(distance, limits, period=period, sine_at=sine_at).duration
    numeric = numeric_optimum(distance, limits, period, boxes=BOXES[sine_at])
    assert numeric is not None
    assert ours == pytest.approx(numeric, rel=1e-7)


def test_free_period_with_a_jerk_limit_for_the_snap_family():
    lim = Limits(velocity=0.5, acceleration=0.5, jerk=2.0)
    p = plan(2.0, lim, sine_at="snap")  # the jerk pulse bounds G: P is free
    scan = [plan(2.0, lim, period=float(x), sine_at="snap").duration
            for x in np.geomspace(0.01, 2.0, 600)]  # fmt: skip
    assert p.duration <= min(scan) * (1 + 1e-9)
    with pytest.raises(ValueError, match="jerk or snap or crackle or pop"):
        plan(2.0, Limits(velocity=0.5, acceleration=0.5), sine_at="snap")


@pytest.mark.parametrize("sine_at", ["crackle", "snap"])
def test_suppression_and_duration(sine_at):
    omega = math.sqrt(9.81 / 0.5)
    lim = Limits(velocity=0.5, acceleration=0.5, jerk=2.0)
    base = plan(1.0, lim, period=0.2, sine_at=sine_at)
    p = plan(1.0, lim, period=0.2, sine_at=sine_at, suppress=[omega])
    assert p.duration - base.duration <= math.pi / omega
    assert residual_amplitude(p, omega) <= 1e-9
    q = plan(1.0, lim, period=0.2, sine_at=sine_at, duration=1.5 * p.duration, suppress=[omega])
    assert q.duration == pytest.approx(1.5 * p.duration, rel=1e-9)
    assert residual_amplitude(q, omega) <= 1e-9


@pytest.mark.parametrize("distance", [3.0, 30.0])
def test_snap_family_with_free_period_is_the_s_curve_plus_one_pulse(distance):
    """Jerk pulses 2G ≤ J, acceleration G·P ≤ A: the optimum takes P = 2A/J, w1 = V/A,
    w2 = D/V, so T = 2A/J + V/A + D/V (a jerk-limited S-curve whose jerk ramps are one P)."""
    v, a, j = 1.0, 1.0, 5.0
    p = plan(distance, Limits(velocity=v, acceleration=a, jerk=j), sine_at="snap")
    assert p.period == pytest.approx(2 * a / j, rel=1e-9)
    assert p.duration == pytest.approx(2 * a / j + v / a + distance / v, rel=1e-9)
    peaks = p.peaks()
    for name, value in (("velocity", v), ("acceleration", a), ("jerk", j)):
        assert peaks[name] == pytest.approx(value, rel=1e-9)


def test_bad_sine_at():
    with pytest.raises(ValueError, match="sine_at must be one of pop, crackle, snap"):
        plan(1.0, period=1.0, sine_at="jerk")


def test_cli_sine_at():
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "plan", "--distance", "1", "--period",
                        "0.5", "--sine-at", "snap", "--json"], capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert len(info["widths"]) == 2 and info["duration"] == pytest.approx(2.0)


@pytest.mark.parametrize("boxes", [2, 3])
def test_c_closed_form_equals_the_bisection(boxes):
    """traj_optimal_windows_k (the lexicographic rule in closed form for 2 or 3 boxes) against
    the same rule solved by bisection (windows_with_fixed with nothing prescribed)."""
    from cosim.trajectory import Limits
    from cosim.trajectory.windows import optimal_windows, windows_with_fixed

    rng = np.random.default_rng(boxes)
    names = ("velocity", "acceleration", "jerk", "snap", "crackle", "pop")
    for _ in range(60):
        lim = Limits(**{n: float(10 ** rng.uniform(-1, 3)) if rng.random() < 0.6 else None
                        for n in names})  # fmt: skip
        d, p = float(10 ** rng.uniform(-2, 3)), float(10 ** rng.uniform(-2.5, 0))
        fast = optimal_windows(d, lim, p, boxes)
        slow = windows_with_fixed(d, lim, p, {}, boxes)
        assert fast.duration == pytest.approx(slow.duration, rel=1e-9)
        np.testing.assert_allclose(fast.widths, slow.widths, rtol=1e-7)
        assert fast.gain == pytest.approx(slow.gain, rel=1e-7)
